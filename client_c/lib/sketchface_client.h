/* libsketchface-client: a small blocking C client for the sketchface server,
 * for studio tools.
 *
 * One sfc_client is one connection (not thread-safe: use one per thread) to a
 * numeric IPv4 or IPv6 address, over one of two transports:
 *   SFC_HTTP    HTTP/1.1 keep-alive to the server's HTTP port. The character
 *               list comes as JSON; pose requests and replies travel as binary
 *               protocol frames (Content-Type: application/x-sketchface).
 *   SFC_BINARY  the server's binary port: protocol frames back to back
 *               (proto/sketchface_proto.h).
 * Both transports give the same result types.
 *
 * Every call blocks for at most the client's timeout (connect, send and
 * receive together). A connection the server has closed (idle keep-alive,
 * restart) is reopened once, transparently, before a call fails; after a
 * timeout or a malformed reply the connection is dropped and the next call
 * opens a fresh one.
 *
 * Errors, in the SQLite style of the model library: every fallible call
 * returns an sfc_code and, when given an sfc_error, leaves a message there.
 * When the server itself refused a request (an SFP_ERROR frame, or an HTTP
 * 4xx/5xx reply) the code is SFC_ERR_SERVER and err->status, err->error and
 * err->detail hold what the server said.
 *
 * Example:
 *     sfc_error err;
 *     sfc_client *c = sfc_connect("127.0.0.1", 8080, SFC_HTTP, 5000, &err);
 *     if (!c) { fprintf(stderr, "%s\n", err.message); return 1; }
 *     sfc_characters list;
 *     if (sfc_list_characters(c, &list, &err) == SFC_OK) {
 *         printf("%s has %d FPs\n", list.characters[0].id,
 *                list.characters[0].n_features);
 *         sfc_characters_free(&list);
 *     }
 *     sfc_close(c);
 */
#ifndef SKETCHFACE_CLIENT_H
#define SKETCHFACE_CLIENT_H

#include <stddef.h>
#include <stdint.h>

#include "sketchface_proto.h"

#ifdef __cplusplus
extern "C" {
#endif

/* ---- Errors ---- */

typedef enum sfc_code {
    SFC_OK = 0,
    SFC_ERR_INVALID,  /* a bad argument or request (nothing was sent) */
    SFC_ERR_CONNECT,  /* the connection could not be opened */
    SFC_ERR_TIMEOUT,  /* the call did not complete within the timeout */
    SFC_ERR_IO,       /* send/receive failed, or the server closed the connection */
    SFC_ERR_PROTOCOL, /* the server's reply is malformed or unexpected */
    SFC_ERR_SERVER,   /* the server refused the request: see status/error/detail */
    SFC_ERR_NOMEM     /* allocation failed */
} sfc_code;

typedef struct sfc_error {
    sfc_code code;
    int status;        /* SFC_ERR_SERVER: HTTP-style status (400, 404, 413, 503...) */
    char error[64];    /* SFC_ERR_SERVER: the server's short error */
    char detail[512];  /* SFC_ERR_SERVER: the server's detail (may be empty) */
    char message[640]; /* always: one human-readable line */
} sfc_error;

/* Short name of a code, e.g. "timeout". */
const char *sfc_code_name(sfc_code code);

/* ---- Connections ---- */

typedef enum sfc_transport {
    SFC_HTTP = 0,
    SFC_BINARY = 1
} sfc_transport;

typedef struct sfc_client sfc_client;

#define SFC_DEFAULT_TIMEOUT_MS 30000

/* Connect to addr:port. addr is a numeric IPv4 or IPv6 address ("127.0.0.1",
 * "::1", "[::1]"); host names are refused (no DNS). timeout_ms bounds every
 * later call (<= 0: SFC_DEFAULT_TIMEOUT_MS). NULL on failure, with err set. */
sfc_client *sfc_connect(const char *addr, int port, sfc_transport transport,
                        int timeout_ms, sfc_error *err);

/* Close the connection and free c (NULL is ignored). */
void sfc_close(sfc_client *c);

void sfc_set_timeout(sfc_client *c, int timeout_ms);
sfc_transport sfc_client_transport(const sfc_client *c);

/* ---- Characters ---- */

/* Library-owned, NUL-terminated copies of the server's character table; all
 * of it lives until sfc_characters_free. */
typedef struct sfc_feature {
    const char *id;    /* MPEG-4 FP id, e.g. "8.3" */
    const char *name;  /* e.g. "lip_corner_l" */
    const char *group; /* e.g. "outer_lip" */
    int sketchable, boundary;
} sfc_feature;

typedef struct sfc_character {
    const char *id;
    uint32_t n_vertices, n_faces;
    int n_features;
    const sfc_feature *features; /* FP table order: index = sfp_fixed_fp.feature */
    int n_poses;
    const char *const *poses;    /* training pose names */
} sfc_character;

typedef struct sfc_characters {
    int n;
    const sfc_character *characters;
    void *storage_;
} sfc_characters;

sfc_code sfc_list_characters(sfc_client *c, sfc_characters *out, sfc_error *err);
void sfc_characters_free(sfc_characters *list);

/* The character called id, or NULL. */
const sfc_character *sfc_find_character(const sfc_characters *list, const char *id);
/* Index of FP id (e.g. "8.3") in ch's FP table, or -1. */
int sfc_feature_index(const sfc_character *ch, const char *fp_id);

/* ---- Posing ---- */

/* A decoded SFP_POSE_REPLY. reply.fps, reply.strokes and reply.mesh (the
 * mesh_size bytes in reply.mesh_format) stay valid until sfc_pose_result_free. */
typedef struct sfc_pose_result {
    sfp_pose_reply reply;
    void *payload_;
} sfc_pose_result;

/* Pose character from req (strokes in view coordinates and/or fixed FPs, as
 * in sfp_pose_request; req->mesh_format picks the mesh encoding in the
 * reply). character may be NULL to use req->character. On success the
 * caller frees out with sfc_pose_result_free; on failure out is zeroed. */
sfc_code sfc_pose(sfc_client *c, const char *character, const sfp_pose_request *req,
                  sfc_pose_result *out, sfc_error *err);
/* The same with the request's header flags: SFP_FLAG_RIG_WEIGHTS fills
 * reply.n_rig and reply.rig_weights (the rig's targets' weights, from a
 * server that knows the flag; an older one leaves n_rig 0). */
sfc_code sfc_pose_flags(sfc_client *c, const char *character, const sfp_pose_request *req,
                        uint16_t flags, sfc_pose_result *out, sfc_error *err);
void sfc_pose_result_free(sfc_pose_result *r);

/* ---- Training meshes ---- */

typedef struct sfc_mesh_result {
    sfp_mesh_format format;
    uint32_t n_vertices;   /* 0 where the transport does not say (Draco over HTTP) */
    size_t size;
    unsigned char *data;   /* size bytes: a Draco bitstream, or float32 xyz per vertex */
} sfc_mesh_result;

/* A training pose's mesh (pose NULL or "": neutral) as SFP_MESH_DRACO or
 * SFP_MESH_RAW. The caller frees out with sfc_mesh_result_free. */
sfc_code sfc_mesh(sfc_client *c, const char *character, const char *pose,
                  sfp_mesh_format format, sfc_mesh_result *out, sfc_error *err);
void sfc_mesh_result_free(sfc_mesh_result *m);

/* ---- Shared sessions (WebSocket) ---- */

/* A session is created over HTTP (c must be an SFC_HTTP client); id
 * receives its id. Then any number of participants join it, each on its own
 * WebSocket connection (an sfc_session). The server orders every edit: each
 * participant sees the same states, with the same sequence numbers, in the
 * same order (README "Shared sessions"). */
#define SFC_SESSION_ID_SIZE 96
sfc_code sfc_session_create(sfc_client *c, const char *character, char id[SFC_SESSION_ID_SIZE],
                            sfc_error *err);

typedef struct sfc_session sfc_session;

typedef struct sfc_session_options {
    const char *name; /* shown to the others; NULL: the server names a guest */
    int timeout_ms;   /* bounds the join and every send (<= 0: SFC_DEFAULT_TIMEOUT_MS) */
    int rcvbuf;       /* > 0: the socket's SO_RCVBUF (tests of slow consumers) */
    int pose_stream;  /* 1: ?mesh=stream, pose stream frames after the joining full mesh */
    int weights;      /* 1: ?mesh=weights, every pose frame the morph basis's weights
                         (SFP_MESH_WEIGHTS; sfp_decode_weights reads them) */
} sfc_session_options;

/* Join session_id on the server's HTTP port at addr:port: the WebSocket
 * upgrade (the server's Sec-WebSocket-Accept is checked). opt may be NULL.
 * NULL on failure with err set (SFC_ERR_SERVER with the server's status,
 * e.g. 404 unknown session, 503 session full). */
sfc_session *sfc_session_join(const char *addr, int port, const char *session_id,
                              const sfc_session_options *opt, sfc_error *err);

/* Sends one message (every frame masked with a fresh random key). Edits are
 * JSON text, e.g. {"type": "undo", "ref": 7} (README lists them); a binary
 * message is an SFP_POSE frame (sfc_session_send_pose builds it). */
sfc_code sfc_session_send(sfc_session *s, int binary, const void *data, size_t len,
                          sfc_error *err);
sfc_code sfc_session_send_json(sfc_session *s, const char *text, sfc_error *err);
sfc_code sfc_session_send_pose(sfc_session *s, const sfp_pose_request *req, uint32_t id,
                               sfc_error *err);
/* Bytes written to the socket as they are, bypassing the framing: only for
 * tests of the server's protocol checks. */
sfc_code sfc_session_send_raw(sfc_session *s, const void *bytes, size_t n, sfc_error *err);

typedef enum sfc_event_kind {
    SFC_EVENT_JSON,   /* a text message: type is its "type" (welcome, state, ack,
                         error, participants); seq its "seq" (-1 if none);
                         status an error's status */
    SFC_EVENT_POSE,   /* a binary SFP_POSE_REPLY: seq is its request id (the state's
                         sequence number); pose is decoded, its mesh Draco */
    SFC_EVENT_CLOSED  /* the connection is over: close_code is the server's close
                         code (1000, 1001, 1002, 1007, 1008, 1009, 4000), 0 without one */
} sfc_event_kind;

typedef struct sfc_event {
    sfc_event_kind kind;
    char type[32];
    int64_t seq;
    int status;
    const unsigned char *data; /* the message as received (text NUL-terminated) */
    size_t len;
    sfp_pose_reply pose;
    int close_code;
    void *storage_;
} sfc_event;

/* The next message of the session. Waits at most timeout_ms (0: only what
 * has already arrived, never blocking: for an event loop polling
 * sfc_session_fd; < 0: the session's timeout); SFC_ERR_TIMEOUT when nothing
 * came. Once closed, every call gives SFC_EVENT_CLOSED. Free ev with
 * sfc_event_free (also after a failed call). */
sfc_code sfc_session_next_event(sfc_session *s, int timeout_ms, sfc_event *ev, sfc_error *err);
void sfc_event_free(sfc_event *ev);
/* The socket, for poll/epoll (readable: call sfc_session_next_event with 0). */
int sfc_session_fd(const sfc_session *s);
/* Sends a close (1000) when the connection is still open, and frees s. */
void sfc_session_close(sfc_session *s);

/* ---- Pose requests from JSON ---- */

/* A request parsed from the JSON of the `sketchface pose` tool and the HTTP
 * API (server/pose_json.h):
 *   {"view": "front" | {"right": [x,y,z], "up": [x,y,z]},
 *    "method": "default" | "paper",
 *    "strokes": [[[u,v], ...], ...],
 *    "feature_points": {"8.3": [x,y,z], ...},
 *    "rest": "keep" | "infer",
 *    "base": "pose name" | {"8.3": [x,y,z], ... every FP},
 *    "pins": ["8.3", "brow_l", ...]}   (FP ids or region names)
 * FP ids are mapped to indices with ch's FP table (ch may be NULL when the
 * request has no "feature_points", FP base or FP pins; pins that are not FP
 * ids go as region names, for the server to check). "rest", "base" and
 * "pins" fill the request's local control (a version-2 POSE frame,
 * proto/PROTOCOL.md); without them the frame is version 1, as before.
 * req.character is ch->id (or empty) and req.mesh_format SFP_MESH_DRACO;
 * both may be changed before sending. */
typedef struct sfc_pose_json {
    sfp_pose_request req;
    void *storage_;
} sfc_pose_json;

sfc_code sfc_pose_json_parse(const char *text, size_t len, const sfc_character *ch,
                             sfc_pose_json *out, sfc_error *err);
void sfc_pose_json_free(sfc_pose_json *p);

/* The whole of a request file ("-": standard input), malloc'd, at most
 * 256 MiB; NULL if it can't be read. */
char *sfc_read_file(const char *path, size_t *len);

/* Set req's view to a named one ("front", "left", "right", "top"; the server
 * checks the name). name must outlive req. */
void sfc_request_set_view(sfp_pose_request *req, const char *name);
/* Parse a method name: "default" -> 0, "paper" -> 1; -1 if unknown. */
int sfc_method_parse(const char *name);

#ifdef __cplusplus
}
#endif

#endif
