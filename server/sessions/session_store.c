#include "session_store.h"

#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include <sqlite3.h>

#include "file_io.h"

#define DB_NAME "sketchface.db"
/* Only another process (a backup, the sqlite3 shell) can hold the lock; wait
 * for it a while rather than failing an edit outright. */
#define BUSY_TIMEOUT_MS 5000

static const char schema_sql[] =
    "CREATE TABLE sessions("
    " id TEXT PRIMARY KEY NOT NULL,"
    " character TEXT NOT NULL,"
    " created REAL NOT NULL,"
    " seq INTEGER NOT NULL,"
    " cursor INTEGER NOT NULL);"
    "CREATE TABLE states("
    " session TEXT NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,"
    " idx INTEGER NOT NULL,"
    " blob BLOB NOT NULL,"
    " PRIMARY KEY(session, idx));"
    "CREATE TABLE edits("
    " session TEXT NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,"
    " seq INTEGER NOT NULL,"
    " kind TEXT NOT NULL,"
    " payload TEXT,"
    " at REAL NOT NULL,"
    " PRIMARY KEY(session, seq));";

enum {
    Q_BEGIN, Q_BEGIN_READ, Q_COMMIT, Q_ROLLBACK,
    Q_INS_SESSION, Q_DEL_SESSION, Q_SESSION_SEQ, Q_SET_CURSOR,
    Q_INS_STATE, Q_DEL_REDO, Q_DEL_PRUNED, Q_HAS_STATE, Q_INS_EDIT,
    Q_SESSIONS, Q_STATES, Q_EDITS, Q_INTEGRITY, Q_FK_CHECK,
    N_QUERIES
};

static const char *const query_sql[N_QUERIES] = {
    [Q_BEGIN] = "BEGIN IMMEDIATE",
    [Q_BEGIN_READ] = "BEGIN",
    [Q_COMMIT] = "COMMIT",
    [Q_ROLLBACK] = "ROLLBACK",
    [Q_INS_SESSION] = "INSERT INTO sessions(id, character, created, seq, cursor)"
                      " VALUES(?1, ?2, ?3, 0, 0)",
    [Q_DEL_SESSION] = "DELETE FROM sessions WHERE id = ?1",
    [Q_SESSION_SEQ] = "SELECT seq FROM sessions WHERE id = ?1",
    [Q_SET_CURSOR] = "UPDATE sessions SET seq = ?2, cursor = ?3 WHERE id = ?1",
    [Q_INS_STATE] = "INSERT INTO states(session, idx, blob) VALUES(?1, ?2, ?3)",
    [Q_DEL_REDO] = "DELETE FROM states WHERE session = ?1 AND idx >= ?2",
    [Q_DEL_PRUNED] = "DELETE FROM states WHERE session = ?1 AND idx < ?2",
    [Q_HAS_STATE] = "SELECT 1 FROM states WHERE session = ?1 AND idx = ?2",
    [Q_INS_EDIT] = "INSERT INTO edits(session, seq, kind, payload, at)"
                   " VALUES(?1, ?2, ?3, ?4, ?5)",
    [Q_SESSIONS] = "SELECT id, character, created, seq, cursor FROM sessions"
                   " ORDER BY created, id",
    [Q_STATES] = "SELECT idx, blob FROM states WHERE session = ?1 ORDER BY idx",
    /* The newest `limit` rows, handed back oldest first. */
    [Q_EDITS] = "SELECT seq, kind, payload, at FROM"
                " (SELECT seq, kind, payload, at FROM edits"
                "  WHERE session = ?1 AND seq > ?2 ORDER BY seq DESC LIMIT ?3)"
                " ORDER BY seq",
    [Q_INTEGRITY] = "PRAGMA integrity_check",
    [Q_FK_CHECK] = "PRAGMA foreign_key_check",
};

struct sf_store {
    sqlite3 *db;
    sqlite3_stmt *q[N_QUERIES];
    char path[PATH_MAX];
};

static sf_code code_of(int rc)
{
    switch (rc & 0xff) {
    case SQLITE_CORRUPT:
    case SQLITE_NOTADB:
        return SF_ERR_CORRUPT;
    case SQLITE_CONSTRAINT:
    case SQLITE_MISMATCH:
    case SQLITE_RANGE:
    case SQLITE_TOOBIG:
        return SF_ERR_INVALID;
    case SQLITE_NOMEM:
        return SF_ERR_NOMEM;
    default: /* FULL, IOERR, CANTOPEN, BUSY, LOCKED, READONLY, PERM... */
        return SF_ERR_IO;
    }
}

/* Called right after the failing call, before a reset or rollback can
 * replace sqlite3_errmsg. */
static sf_code db_fail(sf_store *s, sf_error *err, int rc, const char *what)
{
    return sf_fail(err, code_of(rc), "%s: %s: %s", s->path, what, sqlite3_errmsg(s->db));
}

/* Step a statement that returns no rows and reset it for the next call. */
static sf_code run(sf_store *s, int q, const char *what, sf_error *err)
{
    int rc = sqlite3_step(s->q[q]);
    sf_code c = rc == SQLITE_DONE ? SF_OK : db_fail(s, err, rc, what);
    sqlite3_reset(s->q[q]);
    return c;
}

/* Leave no transaction open after a failure; SQLite may have rolled back
 * already (SQLITE_FULL, some IOERRs), hence the autocommit test. */
static void rollback(sf_store *s)
{
    for (int i = 0; i < N_QUERIES; i++)
        if (s->q[i])
            sqlite3_reset(s->q[i]);
    if (!sqlite3_get_autocommit(s->db)) {
        sqlite3_step(s->q[Q_ROLLBACK]);
        sqlite3_reset(s->q[Q_ROLLBACK]);
    }
}

static sf_code finish(sf_store *s, sf_code c, sf_error *err)
{
    if (c == SF_OK)
        c = run(s, Q_COMMIT, "commit", err);
    if (c != SF_OK)
        rollback(s);
    return c;
}

/* ---- opening ---- */

/* A one-off statement at open; the first column of its first row, if any,
 * goes to buf as text. */
static sf_code once(sf_store *s, const char *sql, char *buf, size_t cap, sf_error *err)
{
    sqlite3_stmt *st = NULL;
    if (buf)
        buf[0] = '\0';
    int rc = sqlite3_prepare_v2(s->db, sql, -1, &st, NULL);
    if (rc != SQLITE_OK)
        return db_fail(s, err, rc, sql);
    rc = sqlite3_step(st);
    if (rc == SQLITE_ROW && buf) {
        const unsigned char *t = sqlite3_column_text(st, 0);
        snprintf(buf, cap, "%s", t ? (const char *)t : "");
    }
    sf_code c = rc == SQLITE_ROW || rc == SQLITE_DONE ? SF_OK : db_fail(s, err, rc, sql);
    sqlite3_finalize(st);
    return c;
}

static sf_code once_int(sf_store *s, const char *sql, long *v, sf_error *err)
{
    char buf[32];
    sf_code c = once(s, sql, buf, sizeof buf, err);
    *v = strtol(buf, NULL, 10);
    return c;
}

int64_t sf_store_log_bytes(sf_store *s, const char *id)
{
    sqlite3_stmt *st = NULL;
    int64_t n = -1;
    static const char sql[] =
        "SELECT coalesce(sum(length(payload)), 0) FROM edits WHERE session = ?";
    if (sqlite3_prepare_v2(s->db, sql, -1, &st, NULL) == SQLITE_OK &&
        sqlite3_bind_text(st, 1, id, -1, SQLITE_STATIC) == SQLITE_OK &&
        sqlite3_step(st) == SQLITE_ROW)
        n = sqlite3_column_int64(st, 0);
    sqlite3_finalize(st);
    return n;
}

int64_t sf_store_bytes(sf_store *s)
{
    long pages, size;
    if (once_int(s, "PRAGMA page_count", &pages, NULL) != SF_OK ||
        once_int(s, "PRAGMA page_size", &size, NULL) != SF_OK)
        return -1;
    return (int64_t)pages * size;
}

/* A damaged b-tree would start and serve, then fail every edit with 500:
 * refused at start instead, saying what to do. */
static sf_code quick_check(sf_store *s, sf_error *err)
{
    char result[160];
    sf_code c = once(s, "PRAGMA quick_check", result, sizeof result, err);
    if (c != SF_OK || !strcmp(result, "ok"))
        return c;
    return sf_fail(err, SF_ERR_CORRUPT,
                   "%s is damaged (PRAGMA quick_check: %s); move it aside to start without its "
                   "sessions, or put back a copy from a backup",
                   s->path, result);
}

static sf_code refuse_newer(sf_store *s, long version, sf_error *err)
{
    /* FORMAT, not CORRUPT: the file is sound, so nothing should move it aside. */
    return sf_fail(err, SF_ERR_FORMAT,
                   "%s: schema version %ld was written by a newer sketchface (this build "
                   "reads up to %d); refusing to open it",
                   s->path, version, SF_STORE_SCHEMA_VERSION);
}

/* WAL: a commit appends to one file and readers never block the writer.
 * synchronous=FULL: the WAL is fsynced at every commit, so an acknowledged
 * edit survives power loss, not only a killed process (NORMAL would only
 * promise the latter). Read back, since a pragma that cannot apply (WAL on a
 * filesystem without shared memory) says so only in its result. */
static sf_code configure(sf_store *s, sf_error *err)
{
    char mode[16];
    long v;
    sf_code c;
    if ((c = once(s, "PRAGMA journal_mode=WAL", mode, sizeof mode, err)) != SF_OK)
        return c;
    if (strcmp(mode, "wal") != 0)
        return sf_fail(err, SF_ERR_IO, "%s: cannot use WAL mode (journal_mode is %s)",
                       s->path, mode);
    if ((c = once(s, "PRAGMA synchronous=FULL", NULL, 0, err)) != SF_OK ||
        (c = once_int(s, "PRAGMA synchronous", &v, err)) != SF_OK)
        return c;
    if (v != 2)
        return sf_fail(err, SF_ERR_IO, "%s: synchronous=FULL did not apply", s->path);
    if ((c = once(s, "PRAGMA foreign_keys=ON", NULL, 0, err)) != SF_OK ||
        (c = once_int(s, "PRAGMA foreign_keys", &v, err)) != SF_OK)
        return c;
    if (v != 1)
        return sf_fail(err, SF_ERR_IO, "%s: this SQLite has no foreign keys", s->path);
    return SF_OK;
}

/* Create the schema in a fresh file. Under the write lock, so two processes
 * opening a new store at once create it once. */
static sf_code create_schema(sf_store *s, sf_error *err)
{
    long version, tables;
    sf_code c;
    if ((c = once(s, "BEGIN IMMEDIATE", NULL, 0, err)) != SF_OK)
        return c;
    if ((c = once_int(s, "PRAGMA user_version", &version, err)) == SF_OK &&
        (c = once_int(s, "SELECT count(*) FROM sqlite_master", &tables, err)) == SF_OK) {
        if (version > SF_STORE_SCHEMA_VERSION)
            c = refuse_newer(s, version, err);
        else if (version == 0 && tables > 0)
            c = sf_fail(err, SF_ERR_FORMAT,
                        "%s: holds tables but no schema version: not a sketchface store",
                        s->path);
        else if (version == 0) {
            int rc = sqlite3_exec(s->db, schema_sql, NULL, NULL, NULL);
            if (rc != SQLITE_OK)
                c = db_fail(s, err, rc, "create the schema");
            else
                c = once(s, "PRAGMA user_version=1", NULL, 0, err);
        }
    }
    if (c == SF_OK)
        c = once(s, "COMMIT", NULL, 0, err);
    if (c != SF_OK && !sqlite3_get_autocommit(s->db))
        sqlite3_exec(s->db, "ROLLBACK", NULL, NULL, NULL);
    return c;
}

static sf_code prepare_all(sf_store *s, sf_error *err)
{
    for (int i = 0; i < N_QUERIES; i++) {
        int rc = sqlite3_prepare_v3(s->db, query_sql[i], -1, SQLITE_PREPARE_PERSISTENT,
                                    &s->q[i], NULL);
        if (rc != SQLITE_OK) {
            /* A plain SQL error here means the tables are not the ones the
             * schema version promises. */
            sf_code c = (rc & 0xff) == SQLITE_ERROR ? SF_ERR_CORRUPT : code_of(rc);
            return sf_fail(err, c, "%s: %s: %s", s->path, query_sql[i], sqlite3_errmsg(s->db));
        }
    }
    return SF_OK;
}

sf_code sf_store_open(const char *dir, sf_store **out, sf_error *err)
{
    *out = NULL;
    char fallback[PATH_MAX];
    if (!dir) {
        if (sf_store_default_dir(fallback, sizeof fallback) != 0)
            return sf_fail(err, SF_ERR_INVALID,
                           "no data folder: set SKETCHFACE_DATA, XDG_DATA_HOME or HOME");
        dir = fallback;
    }
    sf_code c = sf_make_dirs(dir, err);
    if (c != SF_OK)
        return c;
    if (access(dir, W_OK | X_OK) != 0)
        return sf_fail(err, SF_ERR_IO,
                       "%s: the data folder can't be written (%s); give --data a folder this "
                       "user can write", dir, strerror(errno));
    sf_store *s = calloc(1, sizeof *s);
    if (!s)
        return sf_fail(err, SF_ERR_NOMEM, "out of memory opening the store");
    if (snprintf(s->path, sizeof s->path, "%s/%s", dir, DB_NAME) >= (int)sizeof s->path) {
        free(s);
        return sf_fail(err, SF_ERR_INVALID, "%s: folder name too long", dir);
    }
    /* NOMUTEX: one connection, one thread (the event loop). */
    int rc = sqlite3_open_v2(s->path, &s->db,
                             SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX,
                             NULL);
    if (rc != SQLITE_OK) {
        c = s->db ? db_fail(s, err, rc, "open")
                  : sf_fail(err, SF_ERR_NOMEM, "%s: out of memory", s->path);
        goto fail;
    }
    sqlite3_extended_result_codes(s->db, 1);
    sqlite3_busy_timeout(s->db, BUSY_TIMEOUT_MS);

    /* The first read: a file that is not a database fails here, untouched,
     * and so does a newer schema, before WAL mode rewrites its header. */
    long version;
    if ((c = once_int(s, "PRAGMA user_version", &version, err)) != SF_OK)
        goto fail;
    if (version > SF_STORE_SCHEMA_VERSION) {
        c = refuse_newer(s, version, err);
        goto fail;
    }
    if ((c = configure(s, err)) != SF_OK || (c = quick_check(s, err)) != SF_OK)
        goto fail;
    if (version < SF_STORE_SCHEMA_VERSION && (c = create_schema(s, err)) != SF_OK)
        goto fail;
    if ((c = prepare_all(s, err)) != SF_OK)
        goto fail;
    *out = s;
    return SF_OK;
fail:
    sf_store_close(s);
    return c;
}

void sf_store_close(sf_store *s)
{
    if (!s)
        return;
    for (int i = 0; i < N_QUERIES; i++)
        sqlite3_finalize(s->q[i]);
    sqlite3_close_v2(s->db); /* the last connection checkpoints and drops the WAL */
    free(s);
}

static const char *env(const char *name)
{
    const char *v = getenv(name);
    return v && *v ? v : NULL;
}

int sf_store_default_dir(char *buf, size_t cap)
{
    const char *v;
    int n;
    if ((v = env("SKETCHFACE_DATA")))
        n = snprintf(buf, cap, "%s", v);
    else if ((v = env("XDG_DATA_HOME")) && v[0] == '/') /* relative: invalid per XDG */
        n = snprintf(buf, cap, "%s/sketchface", v);
    else if ((v = env("HOME")))
        n = snprintf(buf, cap, "%s/.local/share/sketchface", v);
    else
        n = -1;
    if (n >= 0 && (size_t)n < cap)
        return 0;
    if (cap)
        buf[0] = '\0';
    return -1;
}

/* ---- writing ---- */

sf_code sf_store_create_session(sf_store *s, const char *id, const char *character,
                                double created, const void *state0, size_t len0,
                                sf_error *err)
{
    if (!id || !character || !state0)
        return sf_fail(err, SF_ERR_INVALID, "create session: id, character and state 0 are required");
    sf_code c = run(s, Q_BEGIN, "begin", err);
    if (c != SF_OK)
        return c;
    sqlite3_stmt *q = s->q[Q_INS_SESSION];
    int rc;
    if ((rc = sqlite3_bind_text(q, 1, id, -1, SQLITE_STATIC)) != SQLITE_OK ||
        (rc = sqlite3_bind_text(q, 2, character, -1, SQLITE_STATIC)) != SQLITE_OK ||
        (rc = sqlite3_bind_double(q, 3, created)) != SQLITE_OK)
        c = db_fail(s, err, rc, "create session");
    else
        c = run(s, Q_INS_SESSION, "create session", err);
    if (c == SF_OK) {
        q = s->q[Q_INS_STATE];
        if ((rc = sqlite3_bind_text(q, 1, id, -1, SQLITE_STATIC)) != SQLITE_OK ||
            (rc = sqlite3_bind_int64(q, 2, 0)) != SQLITE_OK ||
            (rc = sqlite3_bind_blob64(q, 3, state0, len0, SQLITE_STATIC)) != SQLITE_OK)
            c = db_fail(s, err, rc, "store state 0");
        else
            c = run(s, Q_INS_STATE, "store state 0", err);
    }
    return finish(s, c, err);
}

sf_code sf_store_delete_session(sf_store *s, const char *id, sf_error *err)
{
    if (!id)
        return sf_fail(err, SF_ERR_INVALID, "delete session: no id");
    /* One statement is its own transaction; the foreign keys cascade to the
     * states and edits inside it. */
    sqlite3_stmt *q = s->q[Q_DEL_SESSION];
    int rc = sqlite3_bind_text(q, 1, id, -1, SQLITE_STATIC);
    if (rc != SQLITE_OK)
        return db_fail(s, err, rc, "delete session");
    sf_code c = run(s, Q_DEL_SESSION, "delete session", err);
    if (c == SF_OK && sqlite3_changes(s->db) == 0)
        c = sf_fail(err, SF_ERR_INVALID, "delete session %s: no such session", id);
    return c;
}

/* Bind (session, n) to the first two parameters and run the statement. */
static sf_code run_pair(sf_store *s, int q, const char *session, int64_t n, const char *what,
                        sf_error *err)
{
    int rc;
    if ((rc = sqlite3_bind_text(s->q[q], 1, session, -1, SQLITE_STATIC)) != SQLITE_OK ||
        (rc = sqlite3_bind_int64(s->q[q], 2, n)) != SQLITE_OK)
        return db_fail(s, err, rc, what);
    return run(s, q, what, err);
}

/* The session's current seq (its row must exist). */
static sf_code session_seq(sf_store *s, const char *session, int64_t *seq, sf_error *err)
{
    sqlite3_stmt *q = s->q[Q_SESSION_SEQ];
    int rc = sqlite3_bind_text(q, 1, session, -1, SQLITE_STATIC);
    if (rc != SQLITE_OK)
        return db_fail(s, err, rc, "read session");
    rc = sqlite3_step(q);
    sf_code c = SF_OK;
    if (rc == SQLITE_ROW)
        *seq = sqlite3_column_int64(q, 0);
    else if (rc == SQLITE_DONE)
        c = sf_fail(err, SF_ERR_INVALID, "session %s: no such session", session);
    else
        c = db_fail(s, err, rc, "read session");
    sqlite3_reset(q);
    return c;
}

static sf_code has_state(sf_store *s, const char *session, int64_t idx, sf_error *err)
{
    sqlite3_stmt *q = s->q[Q_HAS_STATE];
    int rc;
    if ((rc = sqlite3_bind_text(q, 1, session, -1, SQLITE_STATIC)) != SQLITE_OK ||
        (rc = sqlite3_bind_int64(q, 2, idx)) != SQLITE_OK)
        return db_fail(s, err, rc, "read state");
    rc = sqlite3_step(q);
    sf_code c = SF_OK;
    if (rc == SQLITE_DONE)
        c = sf_fail(err, SF_ERR_INVALID, "session %s: cursor %lld names no stored state",
                    session, (long long)idx);
    else if (rc != SQLITE_ROW)
        c = db_fail(s, err, rc, "read state");
    sqlite3_reset(q);
    return c;
}

static sf_code apply_edit(sf_store *s, const sf_store_edit *e, sf_error *err)
{
    int64_t last = 0;
    sf_code c = session_seq(s, e->session, &last, err);
    if (c != SF_OK)
        return c;
    if (e->seq <= last)
        return sf_fail(err, SF_ERR_INVALID, "session %s: edit seq %lld is not after %lld",
                       e->session, (long long)e->seq, (long long)last);
    if (e->state) {
        if ((c = run_pair(s, Q_DEL_REDO, e->session, e->state_idx, "drop the redo branch",
                          err)) != SF_OK)
            return c;
        sqlite3_stmt *q = s->q[Q_INS_STATE];
        int rc;
        if ((rc = sqlite3_bind_text(q, 1, e->session, -1, SQLITE_STATIC)) != SQLITE_OK ||
            (rc = sqlite3_bind_int64(q, 2, e->state_idx)) != SQLITE_OK ||
            (rc = sqlite3_bind_blob64(q, 3, e->state, e->state_len, SQLITE_STATIC)) != SQLITE_OK)
            return db_fail(s, err, rc, "store state");
        if ((c = run(s, Q_INS_STATE, "store state", err)) != SF_OK)
            return c;
    }
    if (e->keep_from > 0 &&
        (c = run_pair(s, Q_DEL_PRUNED, e->session, e->keep_from, "prune states", err)) != SF_OK)
        return c;

    sqlite3_stmt *q = s->q[Q_SET_CURSOR];
    int rc;
    if ((rc = sqlite3_bind_text(q, 1, e->session, -1, SQLITE_STATIC)) != SQLITE_OK ||
        (rc = sqlite3_bind_int64(q, 2, e->seq)) != SQLITE_OK ||
        (rc = sqlite3_bind_int64(q, 3, e->cursor)) != SQLITE_OK)
        return db_fail(s, err, rc, "move the cursor");
    if ((c = run(s, Q_SET_CURSOR, "move the cursor", err)) != SF_OK)
        return c;

    q = s->q[Q_INS_EDIT];
    if ((rc = sqlite3_bind_text(q, 1, e->session, -1, SQLITE_STATIC)) != SQLITE_OK ||
        (rc = sqlite3_bind_int64(q, 2, e->seq)) != SQLITE_OK ||
        (rc = sqlite3_bind_text(q, 3, e->kind, -1, SQLITE_STATIC)) != SQLITE_OK ||
        (rc = sqlite3_bind_text(q, 4, e->payload, -1, SQLITE_STATIC)) != SQLITE_OK ||
        (rc = sqlite3_bind_double(q, 5, e->at)) != SQLITE_OK)
        return db_fail(s, err, rc, "log the edit");
    if ((c = run(s, Q_INS_EDIT, "log the edit", err)) != SF_OK)
        return c;
    /* Last, so a restore never finds a cursor past the history it kept. */
    return has_state(s, e->session, e->cursor, err);
}

sf_code sf_store_commit_edit(sf_store *s, const sf_store_edit *e, sf_error *err)
{
    if (!e || !e->session || !e->kind)
        return sf_fail(err, SF_ERR_INVALID, "commit edit: session and kind are required");
    if ((e->state && e->state_idx < 0) || e->cursor < 0 || e->keep_from < 0)
        return sf_fail(err, SF_ERR_INVALID, "session %s: negative state index", e->session);
    sf_code c = run(s, Q_BEGIN, "begin", err);
    if (c != SF_OK)
        return c;
    return finish(s, apply_edit(s, e, err), err);
}

/* ---- reading ---- */

/* One session's states, copied out of SQLite (whose column pointers last only
 * until the next row) into a buffer reused across sessions. */
typedef struct loader {
    sf_stored_state *states;
    size_t *offsets;
    int n, cap;
    unsigned char *bytes;
    size_t used, bytes_cap;
} loader;

static int loader_add(loader *l, int64_t idx, const void *blob, size_t len)
{
    if (l->n == l->cap) {
        if (l->cap > INT_MAX / 2)
            return -1;
        int cap = l->cap ? 2 * l->cap : 16;
        sf_stored_state *st = realloc(l->states, sizeof *st * (size_t)cap);
        if (!st)
            return -1;
        l->states = st;
        size_t *off = realloc(l->offsets, sizeof *off * (size_t)cap);
        if (!off)
            return -1;
        l->offsets = off;
        l->cap = cap;
    }
    if (len > l->bytes_cap - l->used) {
        if (len > SIZE_MAX / 2 - l->used)
            return -1;
        size_t cap = l->bytes_cap ? l->bytes_cap : 4096;
        while (cap - l->used < len)
            cap *= 2;
        unsigned char *b = realloc(l->bytes, cap);
        if (!b)
            return -1;
        l->bytes = b;
        l->bytes_cap = cap;
    }
    if (len)
        memcpy(l->bytes + l->used, blob, len);
    l->states[l->n] = (sf_stored_state){idx, NULL, len};
    l->offsets[l->n++] = l->used;
    l->used += len;
    return 0;
}

static sf_code load_states(sf_store *s, loader *l, const char *id, sf_error *err)
{
    l->n = 0;
    l->used = 0;
    sqlite3_stmt *q = s->q[Q_STATES];
    int rc = sqlite3_bind_text(q, 1, id, -1, SQLITE_STATIC);
    if (rc != SQLITE_OK)
        return db_fail(s, err, rc, "read states");
    while ((rc = sqlite3_step(q)) == SQLITE_ROW) {
        const void *blob = sqlite3_column_blob(q, 1);
        size_t len = (size_t)sqlite3_column_bytes(q, 1);
        if ((!blob && len) || loader_add(l, sqlite3_column_int64(q, 0), blob, len) != 0)
            return sf_fail(err, SF_ERR_NOMEM, "session %s: out of memory reading states", id);
    }
    if (rc != SQLITE_DONE)
        return db_fail(s, err, rc, "read states");
    sqlite3_reset(q);
    for (int i = 0; i < l->n; i++) /* the buffer has stopped moving */
        l->states[i].blob = l->bytes + l->offsets[i];
    return SF_OK;
}

static sf_code load_all(sf_store *s, loader *l, sf_store_visit fn, void *ctx, sf_error *err)
{
    sqlite3_stmt *q = s->q[Q_SESSIONS];
    int rc;
    while ((rc = sqlite3_step(q)) == SQLITE_ROW) {
        sf_stored_session ss = {
            .id = (const char *)sqlite3_column_text(q, 0),
            .character = (const char *)sqlite3_column_text(q, 1),
            .created = sqlite3_column_double(q, 2),
            .seq = sqlite3_column_int64(q, 3),
            .cursor = sqlite3_column_int64(q, 4),
        };
        if (!ss.id || !ss.character)
            return sf_fail(err, SF_ERR_NOMEM, "out of memory reading sessions");
        sf_code c = load_states(s, l, ss.id, err);
        if (c != SF_OK)
            return c;
        ss.n_states = l->n;
        ss.states = l->states;
        if ((c = fn(ctx, &ss, err)) != SF_OK)
            return c;
    }
    if (rc != SQLITE_DONE)
        return db_fail(s, err, rc, "read sessions");
    sqlite3_reset(q);
    return SF_OK;
}

sf_code sf_store_load(sf_store *s, sf_store_visit fn, void *ctx, sf_error *err)
{
    /* A read transaction: one snapshot, even if another process writes. */
    sf_code c = run(s, Q_BEGIN_READ, "begin", err);
    if (c != SF_OK)
        return c;
    loader l = {0};
    c = load_all(s, &l, fn, ctx, err);
    free(l.states);
    free(l.offsets);
    free(l.bytes);
    return finish(s, c, err);
}

sf_code sf_store_edits(sf_store *s, const char *session, int64_t after_seq, int limit,
                       sf_store_edit_fn fn, void *ctx, sf_error *err)
{
    if (!session)
        return sf_fail(err, SF_ERR_INVALID, "edits: no session");
    sqlite3_stmt *q = s->q[Q_EDITS];
    int rc;
    if ((rc = sqlite3_bind_text(q, 1, session, -1, SQLITE_STATIC)) != SQLITE_OK ||
        (rc = sqlite3_bind_int64(q, 2, after_seq)) != SQLITE_OK ||
        (rc = sqlite3_bind_int64(q, 3, limit > 0 ? limit : -1)) != SQLITE_OK)
        return db_fail(s, err, rc, "read edits");
    sf_code c = SF_OK;
    while ((rc = sqlite3_step(q)) == SQLITE_ROW) {
        const char *kind = (const char *)sqlite3_column_text(q, 1);
        const char *payload = sqlite3_column_type(q, 2) == SQLITE_NULL
                                  ? NULL : (const char *)sqlite3_column_text(q, 2);
        if (!kind || (!payload && sqlite3_column_type(q, 2) != SQLITE_NULL)) {
            c = sf_fail(err, SF_ERR_NOMEM, "session %s: out of memory reading edits", session);
            break;
        }
        fn(ctx, sqlite3_column_int64(q, 0), kind, payload, sqlite3_column_double(q, 3));
    }
    if (c == SF_OK && rc != SQLITE_DONE)
        c = db_fail(s, err, rc, "read edits");
    sqlite3_reset(q);
    return c;
}

sf_code sf_store_check(sf_store *s, sf_error *err)
{
    sqlite3_stmt *q = s->q[Q_INTEGRITY];
    int rc = sqlite3_step(q);
    sf_code c = SF_OK;
    if (rc != SQLITE_ROW)
        c = db_fail(s, err, rc, "integrity check");
    else {
        const char *r = (const char *)sqlite3_column_text(q, 0);
        if (!r || strcmp(r, "ok") != 0)
            c = sf_fail(err, SF_ERR_CORRUPT, "%s: integrity check: %s", s->path,
                        r ? r : "no answer");
    }
    sqlite3_reset(q);
    if (c != SF_OK)
        return c;
    /* integrity_check does not look at foreign keys. */
    q = s->q[Q_FK_CHECK];
    rc = sqlite3_step(q);
    if (rc == SQLITE_ROW)
    {
        const char *table = (const char *)sqlite3_column_text(q, 0);
        c = sf_fail(err, SF_ERR_CORRUPT, "%s: %s row %lld has no session", s->path,
                    table ? table : "a", (long long)sqlite3_column_int64(q, 1));
    }
    else if (rc != SQLITE_DONE)
        c = db_fail(s, err, rc, "foreign key check");
    sqlite3_reset(q);
    return c;
}
