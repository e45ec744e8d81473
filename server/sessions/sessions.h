/* Shared posing sessions: several clients pose one character together over
 * WebSocket. The server is the single ordering point: an accepted edit gets
 * the next sequence number, is committed to SQLite, applied, and the new
 * state (JSON + a binary pose frame with the Draco mesh, encoded once) is
 * pushed to every participant. This is the sessions' core: the table, the
 * participants and their edits; api/api_sessions.c is its HTTP side. */
#ifndef SF_SESSIONS_H
#define SF_SESSIONS_H

#include <stddef.h>
#include <stdint.h>

#include "animation.h"
#include "http_session.h"
#include "registry.h"
#include "sf_error.h"

typedef struct sf_sessions sf_sessions;
typedef struct sf_session sf_session;

/* Open the store in data_dir and restore every session in it (their
 * characters from srv's registry; edits are posed on srv's pool). */
sf_code sf_sessions_open(sf_server *srv, const char *data_dir, sf_sessions **out, sf_error *err);
void sf_sessions_free(sf_sessions *all);

int sf_sessions_count(const sf_sessions *all);
sf_session *sf_sessions_at(const sf_sessions *all, int i);
sf_session *sf_sessions_find(const sf_sessions *all, const char *id, size_t len);
/* The sessions' database size in bytes (-1 if unknown), for /metrics. */
int64_t sf_sessions_store_bytes(sf_sessions *all);
/* Below this much free space in the data folder /healthz reports trouble. */
#define SF_STORE_MIN_FREE_BYTES (16LL << 20)

/* Whether the store can take edits, for /healthz: 1, or 0 with why (the
 * last write failed and none has succeeded since, or the data folder's
 * disk is nearly full); *free_bytes the folder's free space (-1: unknown),
 * *failures the writes failed since start. */
int sf_sessions_storage(const sf_sessions *all, char *why, size_t cap, int64_t *free_bytes,
                        uint64_t *failures);
/* 1 if id names a stored session that could not be restored at start. */
int sf_sessions_unreadable(const sf_sessions *all, const char *id, size_t len);

/* A session id's bytes, its NUL included, at most: a home (the server's
 * --instance-name, up to 64), a dot and 24 hex digits. */
#define SF_SESSION_ID_CAP 96

/* A new session of e, stored, with the id proposed (a valid one: the
 * caller checks), else a random one: 32 hex digits, or, where the server
 * has an --instance-name, that name, a dot and 24 hex digits (96 random
 * bits), so that a proxy can route the session to its home and say so when
 * that server is down (deploy/nginx). */
sf_code sf_sessions_create(sf_sessions *all, const sf_entry *e, const char *proposed,
                           sf_session **out, sf_error *err);
/* Delete s from the store and the table; its participants are closed
 * (4000 "session deleted"). s is gone unless this fails. */
sf_code sf_sessions_delete(sf_sessions *all, sf_session *s, sf_error *err);

const char *sf_session_id(const sf_session *s);
const sf_entry *sf_session_entry(const sf_session *s);
/* The current pose's mesh (n_vertices×3), as the participants see it. */
const double *sf_session_vertices(const sf_session *s);
int64_t sf_session_seq(const sf_session *s);
int sf_session_n_participants(const sf_session *s);
/* The current state: {"session", "character", "seq", "pose", "input",
 * "keyframes", "can_undo", "can_redo", "participants"}. */
struct json_t *sf_session_json(const sf_session *s);
/* {"poses": [{"name", "feature_points": {"8.3": [x, y, z]}, "saved_by", "time"}]} */
struct json_t *sf_session_poses_json(const sf_session *s);

/* What a participant's pose frames carry (?mesh=): the full Draco mesh,
 * positions only after a full first one, or the morph basis's weights. */
enum { SF_SESSION_MESH_FULL = 0, SF_SESSION_MESH_STREAM = 1, SF_SESSION_MESH_WEIGHTS = 2 };

/* Answer the upgrade request r on c: c becomes a participant of s named
 * name (NULL or unusable: "guest N"), sent frames of kind stream
 * (SF_SESSION_MESH_*). 0, or the status to refuse with (sf_ws_accept's, or
 * 503). */
int sf_session_join(sf_conn *c, const sf_http_request *r, sf_session *s, int stream,
                    const char *name);

/* The current state's keyframes as an animation's input. */
int sf_session_n_keyframes(const sf_session *s);
sf_code sf_session_keyframes(const sf_session *s, sf_keyframes *k, sf_error *err);

#endif
