/* The session store: what a restart restores, what a failed edit leaves
 * behind (nothing), and what survives a process killed without closing. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <dirent.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <sqlite3.h>

#include "session_store.h"

/* ---- helpers ---- */

static char *make_tmpdir(void)
{
    char tmpl[] = "/tmp/sf-store-XXXXXX";
    if (!mkdtemp(tmpl))
        abort();
    return strdup(tmpl);
}

static void rm_rf(const char *path)
{
    struct stat st;
    if (lstat(path, &st) != 0)
        return;
    if (S_ISDIR(st.st_mode)) {
        DIR *d = opendir(path);
        if (d) {
            for (struct dirent *de; (de = readdir(d));) {
                if (!strcmp(de->d_name, ".") || !strcmp(de->d_name, ".."))
                    continue;
                char sub[4096];
                snprintf(sub, sizeof sub, "%s/%s", path, de->d_name);
                rm_rf(sub);
            }
            closedir(d);
        }
        rmdir(path);
    } else {
        unlink(path);
    }
}

static void done(char *dir)
{
    rm_rf(dir);
    free(dir);
}

static char *join(const char *dir, const char *name)
{
    static char buf[4][4096];
    static int next;
    char *p = buf[next++ % 4];
    snprintf(p, sizeof buf[0], "%s/%s", dir, name);
    return p;
}

static sf_store *open_ok(const char *dir)
{
    sf_store *s = NULL;
    sf_error err = {0};
    sf_code c = sf_store_open(dir, &s, &err);
    if (c != SF_OK)
        print_error("open %s: %s\n", dir ? dir : "(the default folder)", err.message);
    assert_int_equal(c, SF_OK);
    assert_non_null(s);
    return s;
}

static sf_code create(sf_store *s, const char *id, double created, const char *state0)
{
    sf_error err = {0};
    return sf_store_create_session(s, id, "ict-generic", created, state0, strlen(state0), &err);
}

/* An edit storing `state` as state_idx (state NULL: a cursor move). */
static sf_code commit(sf_store *s, const char *id, int64_t seq, const char *kind,
                      int64_t state_idx, const char *state, int64_t cursor, int64_t keep_from,
                      sf_error *err)
{
    char payload[64];
    snprintf(payload, sizeof payload, "{\"seq\":%lld}", (long long)seq);
    sf_store_edit e = {
        .session = id, .seq = seq, .kind = kind, .payload = payload, .at = 1000.0 + (double)seq,
        .state_idx = state_idx, .state = state, .state_len = state ? strlen(state) : 0,
        .cursor = cursor, .keep_from = keep_from,
    };
    return sf_store_commit_edit(s, &e, err);
}

#define COMMIT_OK(...) do { \
        sf_error e_ = {0}; \
        sf_code c_ = commit(__VA_ARGS__, &e_); \
        if (c_ != SF_OK) print_error("commit: %s\n", e_.message); \
        assert_int_equal(c_, SF_OK); \
    } while (0)

/* What a load saw, copied (its pointers last only during the callback). */
typedef struct got_session {
    char id[64], character[64];
    double created;
    int64_t seq, cursor;
    int n;
    int64_t idx[16];
    char blob[16][64];
    size_t len[16];
} got_session;

typedef struct got {
    int n;
    got_session s[8];
} got;

static sf_code collect(void *ctx, const sf_stored_session *ss, sf_error *err)
{
    (void)err;
    got *g = ctx;
    if (g->n == 8 || ss->n_states > 16)
        return SF_ERR_INVALID;
    got_session *o = &g->s[g->n++];
    snprintf(o->id, sizeof o->id, "%s", ss->id);
    snprintf(o->character, sizeof o->character, "%s", ss->character);
    o->created = ss->created;
    o->seq = ss->seq;
    o->cursor = ss->cursor;
    o->n = ss->n_states;
    for (int i = 0; i < ss->n_states; i++) {
        o->idx[i] = ss->states[i].idx;
        o->len[i] = ss->states[i].len;
        memset(o->blob[i], 0, sizeof o->blob[i]);
        if (ss->states[i].len < sizeof o->blob[i])
            memcpy(o->blob[i], ss->states[i].blob, ss->states[i].len);
    }
    return SF_OK;
}

static got load(sf_store *s)
{
    got g = {0};
    sf_error err = {0};
    sf_code c = sf_store_load(s, collect, &g, &err);
    if (c != SF_OK)
        print_error("load: %s\n", err.message);
    assert_int_equal(c, SF_OK);
    return g;
}

static void assert_same(const got *a, const got *b)
{
    assert_int_equal(a->n, b->n);
    for (int i = 0; i < a->n; i++) {
        const got_session *x = &a->s[i], *y = &b->s[i];
        assert_string_equal(x->id, y->id);
        assert_string_equal(x->character, y->character);
        assert_float_equal(x->created, y->created, 0);
        assert_int_equal(x->seq, y->seq);
        assert_int_equal(x->cursor, y->cursor);
        assert_int_equal(x->n, y->n);
        for (int j = 0; j < x->n; j++) {
            assert_int_equal(x->idx[j], y->idx[j]);
            assert_int_equal(x->len[j], y->len[j]);
            assert_memory_equal(x->blob[j], y->blob[j], sizeof x->blob[j]);
        }
    }
}

/* The session's states must be exactly these "idx=blob" pairs. */
static void assert_states(const got_session *gs, int n, const int64_t *idx, const char *const *blob)
{
    assert_int_equal(gs->n, n);
    for (int i = 0; i < n; i++) {
        assert_int_equal(gs->idx[i], idx[i]);
        assert_int_equal(gs->len[i], strlen(blob[i]));
        assert_string_equal(gs->blob[i], blob[i]);
    }
}

typedef struct got_edits {
    int n;
    int64_t seq[32];
    char kind[32][32];
    char payload[32][64];
    int null_payload[32];
    double at[32];
} got_edits;

static void collect_edit(void *ctx, int64_t seq, const char *kind, const char *payload, double at)
{
    got_edits *g = ctx;
    if (g->n == 32)
        return;
    g->seq[g->n] = seq;
    snprintf(g->kind[g->n], sizeof g->kind[0], "%s", kind);
    snprintf(g->payload[g->n], sizeof g->payload[0], "%s", payload ? payload : "");
    g->null_payload[g->n] = payload == NULL;
    g->at[g->n++] = at;
}

static got_edits edits(sf_store *s, const char *id, int64_t after, int limit)
{
    got_edits g = {0};
    sf_error err = {0};
    assert_int_equal(sf_store_edits(s, id, after, limit, collect_edit, &g, &err), SF_OK);
    return g;
}

/* Rows in a table, through a second connection. */
static int count_rows(const char *dir, const char *table)
{
    sqlite3 *db;
    assert_int_equal(sqlite3_open_v2(join(dir, "sketchface.db"), &db, SQLITE_OPEN_READONLY, NULL),
                     SQLITE_OK);
    char sql[128];
    snprintf(sql, sizeof sql, "SELECT count(*) FROM %s", table);
    sqlite3_stmt *st;
    assert_int_equal(sqlite3_prepare_v2(db, sql, -1, &st, NULL), SQLITE_OK);
    assert_int_equal(sqlite3_step(st), SQLITE_ROW);
    int n = sqlite3_column_int(st, 0);
    sqlite3_finalize(st);
    sqlite3_close(db);
    return n;
}

/* ---- tests ---- */

static void test_open_creates_folder_and_file(void **state)
{
    (void)state;
    char *tmp = make_tmpdir();
    char dir[4096];
    snprintf(dir, sizeof dir, "%s/a/b//c/", tmp);
    sf_store *s = open_ok(dir);
    const char *made[] = {"a", "a/b", "a/b/c"};
    for (int i = 0; i < 3; i++) {
        struct stat st;
        assert_int_equal(stat(join(tmp, made[i]), &st), 0);
        assert_true(S_ISDIR(st.st_mode));
        assert_int_equal(st.st_mode & 0777, 0700);
    }
    struct stat st;
    assert_int_equal(stat(join(tmp, "a/b/c/sketchface.db"), &st), 0);
    assert_true(S_ISREG(st.st_mode));
    sf_store_close(s);

    /* WAL mode is recorded in the file; the schema version too. */
    sqlite3 *db;
    assert_int_equal(sqlite3_open(join(tmp, "a/b/c/sketchface.db"), &db), SQLITE_OK);
    sqlite3_stmt *q;
    assert_int_equal(sqlite3_prepare_v2(db, "PRAGMA journal_mode", -1, &q, NULL), SQLITE_OK);
    assert_int_equal(sqlite3_step(q), SQLITE_ROW);
    assert_string_equal((const char *)sqlite3_column_text(q, 0), "wal");
    sqlite3_finalize(q);
    assert_int_equal(sqlite3_prepare_v2(db, "PRAGMA user_version", -1, &q, NULL), SQLITE_OK);
    assert_int_equal(sqlite3_step(q), SQLITE_ROW);
    assert_int_equal(sqlite3_column_int(q, 0), SF_STORE_SCHEMA_VERSION);
    sqlite3_finalize(q);
    sqlite3_close(db);

    /* A folder under a plain file cannot be made. */
    FILE *f = fopen(join(tmp, "plain"), "w");
    assert_non_null(f);
    fclose(f);
    sf_store *bad = (sf_store *)&st;
    sf_error err = {0};
    assert_int_equal(sf_store_open(join(tmp, "plain/sub"), &bad, &err), SF_ERR_IO);
    assert_null(bad);
    assert_non_null(strstr(err.message, "plain"));
    done(tmp);
}

static void test_round_trip(void **state)
{
    (void)state;
    char *dir = make_tmpdir();
    sf_store *s = open_ok(dir);
    assert_int_equal(create(s, "s1", 50.5, "pose0"), SF_OK);
    COMMIT_OK(s, "s1", 1, "stroke", 1, "pose1", 1, 0);
    COMMIT_OK(s, "s1", 2, "stroke", 2, "pose2", 2, 0);
    COMMIT_OK(s, "s1", 3, "keyframe_add", 3, "pose3", 3, 0);

    got g = load(s);
    assert_int_equal(g.n, 1);
    assert_string_equal(g.s[0].id, "s1");
    assert_string_equal(g.s[0].character, "ict-generic");
    assert_float_equal(g.s[0].created, 50.5, 0);
    assert_int_equal(g.s[0].seq, 3);
    assert_int_equal(g.s[0].cursor, 3);
    assert_states(&g.s[0], 4, (int64_t[]){0, 1, 2, 3},
                  (const char *[]){"pose0", "pose1", "pose2", "pose3"});

    got_edits e = edits(s, "s1", 0, 0);
    assert_int_equal(e.n, 3);
    for (int i = 0; i < 3; i++) {
        assert_int_equal(e.seq[i], i + 1);
        assert_float_equal(e.at[i], 1001.0 + i, 0);
        char want[32];
        snprintf(want, sizeof want, "{\"seq\":%d}", i + 1);
        assert_string_equal(e.payload[i], want);
    }
    assert_string_equal(e.kind[0], "stroke");
    assert_string_equal(e.kind[2], "keyframe_add");
    /* The last n, newest last; after a seq; an unknown session has none. */
    e = edits(s, "s1", 0, 2);
    assert_int_equal(e.n, 2);
    assert_int_equal(e.seq[0], 2);
    assert_int_equal(e.seq[1], 3);
    e = edits(s, "s1", 2, 10);
    assert_int_equal(e.n, 1);
    assert_int_equal(e.seq[0], 3);
    assert_int_equal(edits(s, "nobody", 0, 0).n, 0);

    /* Binary and empty states, and a NULL payload, come back as given. */
    static const unsigned char bin[] = {0, 1, 0, 255, 7};
    sf_error err = {0};
    assert_int_equal(sf_store_create_session(s, "s2", "ict-identity-b", 60.0, bin, sizeof bin,
                                             &err), SF_OK);
    sf_store_edit empty = {.session = "s2", .seq = 1, .kind = "clear", .payload = NULL,
                           .at = 2.0, .state_idx = 1, .state = "", .state_len = 0,
                           .cursor = 1};
    assert_int_equal(sf_store_commit_edit(s, &empty, &err), SF_OK);
    g = load(s);
    assert_int_equal(g.n, 2);
    assert_string_equal(g.s[1].id, "s2");
    assert_int_equal(g.s[1].n, 2);
    assert_int_equal(g.s[1].len[0], sizeof bin);
    assert_memory_equal(g.s[1].blob[0], bin, sizeof bin);
    assert_int_equal(g.s[1].len[1], 0);
    e = edits(s, "s2", 0, 0);
    assert_int_equal(e.n, 1);
    assert_true(e.null_payload[0]);
    sf_store_close(s);
    done(dir);
}

static void test_redo_branch_truncated(void **state)
{
    (void)state;
    char *dir = make_tmpdir();
    sf_store *s = open_ok(dir);
    assert_int_equal(create(s, "s", 1.0, "p0"), SF_OK);
    COMMIT_OK(s, "s", 1, "stroke", 1, "p1", 1, 0);
    COMMIT_OK(s, "s", 2, "stroke", 2, "p2", 2, 0);
    COMMIT_OK(s, "s", 3, "stroke", 3, "p3", 3, 0);
    COMMIT_OK(s, "s", 4, "undo", 0, NULL, 2, 0);
    COMMIT_OK(s, "s", 5, "undo", 0, NULL, 1, 0);
    /* A new edit from state 1 replaces 2 and 3 with one new state 2. */
    COMMIT_OK(s, "s", 6, "stroke", 2, "q2", 2, 0);
    got g = load(s);
    assert_int_equal(g.s[0].seq, 6);
    assert_int_equal(g.s[0].cursor, 2);
    assert_states(&g.s[0], 3, (int64_t[]){0, 1, 2}, (const char *[]){"p0", "p1", "q2"});
    assert_int_equal(edits(s, "s", 0, 0).n, 6);
    sf_store_close(s);
    done(dir);
}

static void test_pruning(void **state)
{
    (void)state;
    char *dir = make_tmpdir();
    sf_store *s = open_ok(dir);
    assert_int_equal(create(s, "s", 1.0, "p0"), SF_OK);
    COMMIT_OK(s, "s", 1, "stroke", 1, "p1", 1, 0);
    COMMIT_OK(s, "s", 2, "stroke", 2, "p2", 2, 0);
    /* A history capped at 2 states: storing 3 drops 0 and 1. */
    COMMIT_OK(s, "s", 3, "stroke", 3, "p3", 3, 2);
    got g = load(s);
    assert_int_equal(g.s[0].cursor, 3);
    assert_states(&g.s[0], 2, (int64_t[]){2, 3}, (const char *[]){"p2", "p3"});
    /* Undo to 2 still works; the edit log is not pruned. */
    COMMIT_OK(s, "s", 4, "undo", 0, NULL, 2, 2);
    g = load(s);
    assert_int_equal(g.s[0].cursor, 2);
    assert_int_equal(g.s[0].n, 2);
    assert_int_equal(edits(s, "s", 0, 0).n, 4);
    sf_store_close(s);
    done(dir);
}

static void test_undo_without_state(void **state)
{
    (void)state;
    char *dir = make_tmpdir();
    sf_store *s = open_ok(dir);
    assert_int_equal(create(s, "s", 1.0, "p0"), SF_OK);
    COMMIT_OK(s, "s", 1, "stroke", 1, "p1", 1, 0);
    COMMIT_OK(s, "s", 2, "undo", 0, NULL, 0, 0);
    got g = load(s);
    assert_int_equal(g.s[0].seq, 2);
    assert_int_equal(g.s[0].cursor, 0);
    assert_states(&g.s[0], 2, (int64_t[]){0, 1}, (const char *[]){"p0", "p1"});
    COMMIT_OK(s, "s", 3, "redo", 0, NULL, 1, 0);
    g = load(s);
    assert_int_equal(g.s[0].cursor, 1);
    got_edits e = edits(s, "s", 0, 0);
    assert_int_equal(e.n, 3);
    assert_string_equal(e.kind[1], "undo");
    assert_string_equal(e.kind[2], "redo");
    sf_store_close(s);
    done(dir);
}

static void test_delete_cascades(void **state)
{
    (void)state;
    char *dir = make_tmpdir();
    sf_store *s = open_ok(dir);
    assert_int_equal(create(s, "gone", 1.0, "p0"), SF_OK);
    assert_int_equal(create(s, "kept", 2.0, "k0"), SF_OK);
    COMMIT_OK(s, "gone", 1, "stroke", 1, "p1", 1, 0);
    COMMIT_OK(s, "kept", 1, "stroke", 1, "k1", 1, 0);
    sf_error err = {0};
    assert_int_equal(sf_store_delete_session(s, "gone", &err), SF_OK);
    got g = load(s);
    assert_int_equal(g.n, 1);
    assert_string_equal(g.s[0].id, "kept");
    assert_int_equal(g.s[0].n, 2);
    assert_int_equal(edits(s, "gone", 0, 0).n, 0);
    assert_int_equal(count_rows(dir, "states"), 2);
    assert_int_equal(count_rows(dir, "edits"), 1);
    /* Deleting it again, or editing it, is refused. */
    assert_int_equal(sf_store_delete_session(s, "gone", &err), SF_ERR_INVALID);
    assert_non_null(strstr(err.message, "no such session"));
    assert_int_equal(commit(s, "gone", 2, "stroke", 2, "p2", 2, 0, &err), SF_ERR_INVALID);
    /* The id is free again. */
    assert_int_equal(create(s, "gone", 3.0, "n0"), SF_OK);
    g = load(s);
    assert_int_equal(g.n, 2);
    assert_int_equal(g.s[1].seq, 0);
    assert_states(&g.s[1], 1, (int64_t[]){0}, (const char *[]){"n0"});
    sf_store_close(s);
    done(dir);
}

static void test_refused_edits_roll_back(void **state)
{
    (void)state;
    char *dir = make_tmpdir();
    sf_store *s = open_ok(dir);
    assert_int_equal(create(s, "s", 1.0, "p0"), SF_OK);
    COMMIT_OK(s, "s", 1, "stroke", 1, "p1", 1, 0);
    COMMIT_OK(s, "s", 2, "stroke", 2, "p2", 2, 0);
    got before = load(s);

    /* A duplicate (or older) seq, carrying a state that would truncate and prune. */
    sf_error err = {0};
    assert_int_equal(commit(s, "s", 2, "stroke", 1, "X", 1, 1, &err), SF_ERR_INVALID);
    assert_non_null(strstr(err.message, "seq 2"));
    assert_int_equal(commit(s, "s", 1, "stroke", 1, "X", 1, 1, &err), SF_ERR_INVALID);
    /* Refused late, after the states were rewritten: the cursor would name
     * a pruned state. */
    err = (sf_error){0};
    assert_int_equal(commit(s, "s", 3, "stroke", 1, "X", 0, 1, &err), SF_ERR_INVALID);
    assert_non_null(strstr(err.message, "cursor 0"));
    /* A cursor past the history, an unknown session, a duplicate id. */
    assert_int_equal(commit(s, "s", 3, "redo", 0, NULL, 7, 0, &err), SF_ERR_INVALID);
    assert_int_equal(commit(s, "nobody", 1, "stroke", 1, "X", 1, 0, &err), SF_ERR_INVALID);
    assert_int_equal(create(s, "s", 9.0, "dup"), SF_ERR_INVALID);
    assert_int_equal(commit(s, "s", 3, "stroke", -1, "X", 0, 0, &err), SF_ERR_INVALID);

    got after = load(s);
    assert_int_equal(after.n, 1);
    assert_same(&after, &before);
    assert_int_equal(edits(s, "s", 0, 0).n, 2);
    /* Nothing was left open: the next edit commits. */
    COMMIT_OK(s, "s", 3, "stroke", 3, "p3", 3, 0);
    assert_int_equal(load(s).s[0].n, 4);
    sf_store_close(s);
    done(dir);
}

static void test_reopen_restores(void **state)
{
    (void)state;
    char *dir = make_tmpdir();
    sf_store *s = open_ok(dir);
    /* Created out of order: load goes by created. */
    assert_int_equal(create(s, "late", 30.0, "l0"), SF_OK);
    assert_int_equal(create(s, "early", 10.0, "e0"), SF_OK);
    COMMIT_OK(s, "early", 1, "stroke", 1, "e1", 1, 0);
    COMMIT_OK(s, "early", 2, "undo", 0, NULL, 0, 0);
    COMMIT_OK(s, "late", 1, "stroke", 1, "l1", 1, 1);
    got before = load(s);
    sf_store_close(s);

    s = open_ok(dir);
    got after = load(s);
    assert_int_equal(after.n, 2);
    assert_string_equal(after.s[0].id, "early");
    assert_string_equal(after.s[1].id, "late");
    assert_same(&after, &before);
    assert_int_equal(after.s[0].cursor, 0);
    assert_states(&after.s[1], 1, (int64_t[]){1}, (const char *[]){"l1"});
    got_edits e = edits(s, "early", 0, 0);
    assert_int_equal(e.n, 2);
    assert_string_equal(e.kind[1], "undo");
    sf_error err = {0};
    assert_int_equal(sf_store_check(s, &err), SF_OK);
    sf_store_close(s);
    done(dir);
}

static void test_integrity_check(void **state)
{
    (void)state;
    char *dir = make_tmpdir();
    sf_store *s = open_ok(dir);
    sf_error err = {0};
    assert_int_equal(sf_store_check(s, &err), SF_OK);
    assert_int_equal(create(s, "s", 1.0, "p0"), SF_OK);
    COMMIT_OK(s, "s", 1, "stroke", 1, "p1", 1, 0);
    assert_int_equal(sf_store_check(s, &err), SF_OK);
    sf_store_close(s);

    /* An orphan state written behind the store's back is found. */
    sqlite3 *db;
    assert_int_equal(sqlite3_open(join(dir, "sketchface.db"), &db), SQLITE_OK);
    assert_int_equal(sqlite3_exec(db, "INSERT INTO states VALUES('ghost', 0, x'00')", NULL, NULL,
                                  NULL), SQLITE_OK);
    sqlite3_close(db);
    s = open_ok(dir);
    assert_int_equal(sf_store_check(s, &err), SF_ERR_CORRUPT);
    assert_non_null(strstr(err.message, "states"));
    sf_store_close(s);
    done(dir);
}

static void test_garbage_file_refused(void **state)
{
    (void)state;
    char *dir = make_tmpdir();
    char junk[4096];
    for (size_t i = 0; i < sizeof junk; i++)
        junk[i] = "not a database\n"[i % 15];
    FILE *f = fopen(join(dir, "sketchface.db"), "wb");
    assert_non_null(f);
    assert_int_equal(fwrite(junk, 1, sizeof junk, f), sizeof junk);
    fclose(f);

    sf_store *s = NULL;
    sf_error err = {0};
    assert_int_equal(sf_store_open(dir, &s, &err), SF_ERR_CORRUPT);
    assert_null(s);
    assert_non_null(strstr(err.message, "sketchface.db"));
    assert_non_null(strstr(err.message, "not a database"));

    /* Left as it was, with no WAL beside it. */
    char back[sizeof junk + 1];
    f = fopen(join(dir, "sketchface.db"), "rb");
    assert_non_null(f);
    assert_int_equal(fread(back, 1, sizeof back, f), sizeof junk);
    fclose(f);
    assert_memory_equal(back, junk, sizeof junk);
    struct stat st;
    assert_int_not_equal(stat(join(dir, "sketchface.db-wal"), &st), 0);

    /* Another program's database is not taken over either. */
    unlink(join(dir, "sketchface.db"));
    sqlite3 *db;
    assert_int_equal(sqlite3_open(join(dir, "sketchface.db"), &db), SQLITE_OK);
    assert_int_equal(sqlite3_exec(db, "CREATE TABLE t(x)", NULL, NULL, NULL), SQLITE_OK);
    sqlite3_close(db);
    assert_int_equal(sf_store_open(dir, &s, &err), SF_ERR_FORMAT);
    assert_null(s);
    assert_non_null(strstr(err.message, "not a sketchface store"));
    done(dir);
}

/* A child commits an edit and dies without closing; how: 0 _exit, 1 SIGKILL. */
static void child_commits_and_dies(const char *dir, int how)
{
    fflush(NULL);
    pid_t pid = fork();
    assert_true(pid >= 0);
    if (pid == 0) {
        sf_store *s;
        sf_error err = {0};
        if (sf_store_open(dir, &s, &err) != SF_OK ||
            sf_store_create_session(s, "child", "ict-generic", 5.0, "c0", 2, &err) != SF_OK ||
            commit(s, "child", 1, "stroke", 1, "c1", 1, 0, &err) != SF_OK) {
            fprintf(stderr, "child: %s\n", err.message);
            _exit(3);
        }
        if (how)
            kill(getpid(), SIGKILL);
        _exit(0);
    }
    int status;
    assert_int_equal(waitpid(pid, &status, 0), pid);
    if (how) {
        assert_true(WIFSIGNALED(status));
        assert_int_equal(WTERMSIG(status), SIGKILL);
    } else {
        assert_true(WIFEXITED(status));
        assert_int_equal(WEXITSTATUS(status), 0);
    }
}

static void test_survives_unclean_exit(void **state)
{
    (void)state;
    for (int how = 0; how < 2; how++) {
        char *dir = make_tmpdir();
        child_commits_and_dies(dir, how);
        /* Never checkpointed: the edit lives only in the WAL. */
        struct stat st;
        assert_int_equal(stat(join(dir, "sketchface.db-wal"), &st), 0);
        assert_true(st.st_size > 0);

        sf_store *s = open_ok(dir);
        sf_error err = {0};
        assert_int_equal(sf_store_check(s, &err), SF_OK);
        got g = load(s);
        assert_int_equal(g.n, 1);
        assert_string_equal(g.s[0].id, "child");
        assert_int_equal(g.s[0].seq, 1);
        assert_int_equal(g.s[0].cursor, 1);
        assert_states(&g.s[0], 2, (int64_t[]){0, 1}, (const char *[]){"c0", "c1"});
        got_edits e = edits(s, "child", 0, 0);
        assert_int_equal(e.n, 1);
        assert_string_equal(e.kind[0], "stroke");
        /* And the store goes on from there. */
        COMMIT_OK(s, "child", 2, "undo", 0, NULL, 0, 0);
        sf_store_close(s);
        done(dir);
    }
}

static void test_newer_schema_refused(void **state)
{
    (void)state;
    char *dir = make_tmpdir();
    sf_store *s = open_ok(dir);
    assert_int_equal(create(s, "s", 1.0, "p0"), SF_OK);
    sf_store_close(s);
    sqlite3 *db;
    assert_int_equal(sqlite3_open(join(dir, "sketchface.db"), &db), SQLITE_OK);
    assert_int_equal(sqlite3_exec(db, "PRAGMA user_version=7", NULL, NULL, NULL), SQLITE_OK);
    sqlite3_close(db);

    s = (sf_store *)dir;
    sf_error err = {0};
    assert_int_equal(sf_store_open(dir, &s, &err), SF_ERR_FORMAT);
    assert_null(s);
    assert_non_null(strstr(err.message, "schema version 7"));
    assert_non_null(strstr(err.message, "newer"));
    assert_int_equal(count_rows(dir, "sessions"), 1); /* untouched */
    done(dir);
}

/* setenv, or unsetenv for NULL. */
static void set(const char *name, const char *value)
{
    if (value)
        setenv(name, value, 1);
    else
        unsetenv(name);
}

static void test_default_dir(void **state)
{
    (void)state;
    const char *names[] = {"SKETCHFACE_DATA", "XDG_DATA_HOME", "HOME"};
    char *saved[3];
    for (int i = 0; i < 3; i++) {
        const char *v = getenv(names[i]);
        saved[i] = v ? strdup(v) : NULL;
    }
    char buf[256];
    set("SKETCHFACE_DATA", "/srv/sf");
    set("XDG_DATA_HOME", "/x/data");
    set("HOME", "/home/u");
    assert_int_equal(sf_store_default_dir(buf, sizeof buf), 0);
    assert_string_equal(buf, "/srv/sf");
    set("SKETCHFACE_DATA", "");
    assert_int_equal(sf_store_default_dir(buf, sizeof buf), 0);
    assert_string_equal(buf, "/x/data/sketchface");
    set("SKETCHFACE_DATA", NULL);
    set("XDG_DATA_HOME", "relative/data"); /* XDG: relative paths are ignored */
    assert_int_equal(sf_store_default_dir(buf, sizeof buf), 0);
    assert_string_equal(buf, "/home/u/.local/share/sketchface");
    set("XDG_DATA_HOME", NULL);
    assert_int_equal(sf_store_default_dir(buf, sizeof buf), 0);
    assert_string_equal(buf, "/home/u/.local/share/sketchface");
    assert_int_equal(sf_store_default_dir(buf, 10), -1);
    assert_string_equal(buf, "");
    set("HOME", NULL);
    assert_int_equal(sf_store_default_dir(buf, sizeof buf), -1);
    sf_store *s = NULL;
    sf_error err = {0};
    assert_int_equal(sf_store_open(NULL, &s, &err), SF_ERR_INVALID);

    /* open(NULL) uses the default folder. */
    char *tmp = make_tmpdir();
    set("SKETCHFACE_DATA", join(tmp, "data"));
    s = open_ok(NULL);
    sf_store_close(s);
    struct stat st;
    assert_int_equal(stat(join(tmp, "data/sketchface.db"), &st), 0);
    done(tmp);

    for (int i = 0; i < 3; i++) {
        set(names[i], saved[i]);
        free(saved[i]);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_open_creates_folder_and_file),
        cmocka_unit_test(test_round_trip),
        cmocka_unit_test(test_redo_branch_truncated),
        cmocka_unit_test(test_pruning),
        cmocka_unit_test(test_undo_without_state),
        cmocka_unit_test(test_delete_cascades),
        cmocka_unit_test(test_refused_edits_roll_back),
        cmocka_unit_test(test_reopen_restores),
        cmocka_unit_test(test_integrity_check),
        cmocka_unit_test(test_garbage_file_refused),
        cmocka_unit_test(test_survives_unclean_exit),
        cmocka_unit_test(test_newer_schema_refused),
        cmocka_unit_test(test_default_dir),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
