/* Durable storage for shared posing sessions: one SQLite database
 * (`sketchface.db`, WAL, synchronous=FULL) holding each session's fields, its
 * undo/redo history of serialized states and its ordered edit log. The store
 * does not interpret state bytes or payloads. Every call that returns SF_OK
 * has committed, so the server may acknowledge the edit. One connection per
 * sf_store, used from one thread; don't carry an open store across fork(). */
#ifndef SF_SESSION_STORE_H
#define SF_SESSION_STORE_H

#include <stddef.h>
#include <stdint.h>

#include "sf_error.h"

#ifdef __cplusplus
extern "C" {
#endif

/* PRAGMA user_version written by this build; a newer one is refused. */
#define SF_STORE_SCHEMA_VERSION 1

typedef struct sf_store sf_store;

/* Open (creating dir like `mkdir -p`, missing folders mode 0700, and the file
 * sketchface.db in it) the store; dir NULL means sf_store_default_dir().
 * SF_ERR_CORRUPT: not a database; SF_ERR_FORMAT: written by a newer schema;
 * SF_ERR_IO: cannot create/open/lock. On failure *out is NULL. */
sf_code sf_store_open(const char *dir, sf_store **out, sf_error *err);
void sf_store_close(sf_store *s); /* NULL is fine */

/* The default data folder: $SKETCHFACE_DATA if set, else
 * $XDG_DATA_HOME/sketchface (absolute values only), else
 * $HOME/.local/share/sketchface. Returns 0, or -1 when none is set or it
 * does not fit in cap bytes. Empty variables count as unset. */
int sf_store_default_dir(char *buf, size_t cap);

/* A new session with seq 0, cursor 0 and state 0 = state0 (state0 non-NULL;
 * len0 may be 0). An existing id is SF_ERR_INVALID. */
sf_code sf_store_create_session(sf_store *s, const char *id, const char *character,
                                double created, const void *state0, size_t len0,
                                sf_error *err);

/* Delete a session with its states and edits; an unknown id is SF_ERR_INVALID. */
sf_code sf_store_delete_session(sf_store *s, const char *id, sf_error *err);

/* One accepted edit, applied in one transaction: append (seq, kind, payload,
 * at) to the log; when state is non-NULL, drop states with idx >= state_idx
 * (the redo branch) and store state as state_idx; set the session's seq and
 * cursor; drop states with idx < keep_from (0: keep all). state NULL means the
 * edit only moves the cursor (undo/redo). payload may be NULL.
 * SF_ERR_INVALID, with nothing applied, when the session is unknown, seq is
 * not after the session's seq, or the cursor would not name a stored state. */
typedef struct sf_store_edit {
    const char *session;
    int64_t seq;
    const char *kind;
    const char *payload;
    double at;
    int64_t state_idx;
    const void *state;
    size_t state_len;
    int64_t cursor;
    int64_t keep_from;
} sf_store_edit;

sf_code sf_store_commit_edit(sf_store *s, const sf_store_edit *e, sf_error *err);

/* Restore: fn is called once per session, ordered by created (then id), with
 * its states in idx order. Every pointer is valid only during the call; fn must
 * not call back into the store. A code other than SF_OK from fn stops the load
 * and is returned. */
typedef struct sf_stored_state {
    int64_t idx;
    const void *blob;
    size_t len;
} sf_stored_state;

typedef struct sf_stored_session {
    const char *id, *character;
    double created;
    int64_t seq, cursor;
    int n_states;
    const sf_stored_state *states;
} sf_stored_session;

typedef sf_code (*sf_store_visit)(void *ctx, const sf_stored_session *ss, sf_error *err);

sf_code sf_store_load(sf_store *s, sf_store_visit fn, void *ctx, sf_error *err);

/* The last `limit` edits of a session with seq > after_seq (limit <= 0: all),
 * oldest first. payload may be NULL; pointers are valid during the call. An
 * unknown session has no edits. */
typedef void (*sf_store_edit_fn)(void *ctx, int64_t seq, const char *kind,
                                 const char *payload, double at);

sf_code sf_store_edits(sf_store *s, const char *session, int64_t after_seq, int limit,
                       sf_store_edit_fn fn, void *ctx, sf_error *err);

/* The bytes of session id's edit log (its payloads), or -1. */
int64_t sf_store_log_bytes(sf_store *s, const char *id);

/* The database's size in bytes (page count x page size), or -1. */
int64_t sf_store_bytes(sf_store *s);

/* PRAGMA integrity_check says "ok" and PRAGMA foreign_key_check finds no
 * orphan: SF_OK; else SF_ERR_CORRUPT naming the first problem. */
sf_code sf_store_check(sf_store *s, sf_error *err);

#ifdef __cplusplus
}
#endif

#endif
