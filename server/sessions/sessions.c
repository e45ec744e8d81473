#include "sessions.h"

#include <jansson.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/random.h>
#include <sys/statvfs.h>
#include <time.h>

#include "animation.h"
#include "compute_pool.h"
#include "pose_frames.h"
#include "pose_json.h"
#include "server.h"
#include "session_edit.h"
#include "session_state.h"
#include "session_store.h"
#include "symmetry.h"
#include "websocket.h"

#define HISTORY 100        /* undo steps kept per session */
/* A participant this far behind (messages queued, or bytes not yet taken
 * by its socket) is sent only the latest state once it catches up. */
#define STALE_QUEUE 8
#define STALE_BYTES (512u << 10)
/* Edits waiting behind the one being posed, per session. Each participant
 * has at most one waiting (its further input is held), so this only bites
 * with very many editors at once. */
#define MAX_WAITING_EDITS 128

typedef struct sf_session sf_session;

typedef struct participant {
    sf_conn *conn;
    sf_session *session;
    int id;
    char name[64];
    int stale;             /* skipped states: send the latest when it drains */
    int stream;            /* SF_SESSION_MESH_*: what its pose frames carry */
    int edits_pending;     /* its edits waiting or being posed: its input is held */
    int ack_owed;          /* an answer queued: input held until it left the queue */
    unsigned seen_list;    /* the participants list version it was last sent */
    struct participant *next;
} participant;

/* A message from a participant, waiting for its turn. */
typedef struct edit_msg {
    struct edit_msg *next;
    participant *from;     /* NULL once it left: the edit is still applied */
    int by;
    int binary;
    size_t len;
    unsigned char data[];
} edit_msg;

/* An accepted edit, checked against the current state, about to be
 * committed (after posing, when it changes the pose). */
typedef struct edit_plan {
    participant *from;     /* NULL once it left */
    int by;
    char type[24];
    json_t *ref;           /* echoed in the ack (a reference held) */
    sf_session_state *next; /* the new state, or NULL for a cursor move */
    int cursor;
    int repose;
    char *logged;          /* the edit as the log keeps it */
    int64_t key;           /* keyframe_add: its id */
    int replace;           /* next takes the current state's place (a drag gesture's next step) */
    char gesture[40];      /* drag_fp: its gesture, for the next step's coalescing */
} edit_plan;

typedef struct session_job session_job;

struct sf_session {
    char id[SF_SESSION_ID_CAP];
    sf_sessions *all;
    const sf_entry *entry;
    double created;
    int64_t seq;
    sf_session_state *history[HISTORY];
    int n_history, cursor;
    int64_t base_idx;      /* store index of history[0] */
    sf_pose_outcome current; /* the pose of history[cursor]; .mesh: its full Draco mesh once encoded */
    int mesh_ready;        /* current.mesh holds the full mesh */
    sfp_buf stream_mesh;   /* the same pose as a pose stream frame's point cloud */
    int stream_ready;
    sfp_buf weights_mesh;  /* the same pose as morph weights (SFP_MESH_WEIGHTS) */
    int weights_ready;
    participant *participants;
    int n_participants, n_full, n_stream, next_pid;
    unsigned list_version; /* bumped by every join and leave */
    int list_dirty;        /* in all->dirty: some participant may not have the latest list */
    sf_session *next_dirty;
    sfp_buf text;          /* the latest state message */
    sfp_buf frame, stream_frame, weights_frame; /* its pose frames (empty until needed) */
    /* Edits apply strictly in order: one posed at a time (in the compute
     * pool), the rest wait here. */
    session_job *job;
    edit_msg *waiting, *waiting_tail;
    int n_waiting;
    int busy;              /* applying edits: new messages only queue */
    /* The drag gesture whose step is the current state (its sender and
     * seq): a drag of the same gesture replaces it (one undo step). */
    char gesture[40];
    int gesture_by;
    int64_t gesture_seq;
    int64_t log_bytes;     /* its edit log's payloads in the store (--max-session-bytes) */
};

struct sf_sessions {
    sf_server *srv;
    sf_store *store;
    /* A second connection to the same file for the compute pool's jobs,
     * which commit their edits there (WAL: the fsync off the loop); its
     * threads take turns on it. */
    sf_store *job_store;
    pthread_mutex_t job_store_lock;
    int job_lock_ready;
    sf_session **list;
    int n, cap;
    int lists_changed;     /* a list changed since send_lists last ran */
    sf_session *dirty;     /* the sessions send_lists is to walk (list_dirty) */
    char (*unreadable)[SF_SESSION_ID_CAP]; /* stored sessions that could not be restored */
    int n_unreadable;
    int lists_hooked;      /* send_lists runs before the loop sleeps */
    char data_dir[1024];   /* the store's folder: its free space for /healthz */
    char store_error[256]; /* the last write's failure, "" once one succeeds again */
    uint64_t store_failures;
};

/* The store's health for /healthz: the last write's outcome (loop thread). */
static void note_store(sf_sessions *all, int ok, const sf_error *err)
{
    if (ok) {
        all->store_error[0] = 0;
        return;
    }
    all->store_failures++;
    snprintf(all->store_error, sizeof all->store_error, "%.*s",
             (int)sizeof all->store_error - 1, err && err->message[0] ? err->message : "write failed");
}

/* Posing a state off the loop: the job owns a copy of what it poses. */
struct session_job {
    sf_job job;            /* job.owner: the session, NULL once it is deleted */
    const sf_entry *entry;
    sf_sessions *all;      /* its job_store */
    edit_plan plan;
    sf_session_state *target; /* plan.next, or a copy of the state a cursor move lands on */
    int want_mesh, want_stream;
    /* the result */
    int status;
    sf_error err;
    sf_pose_outcome o;     /* o.mesh: the full mesh, when wanted */
    sfp_buf stream_mesh;
    int mesh_ok, stream_ok;
    /* the edit's commit, made by the job once its pose is known good */
    char session_id[SF_SESSION_ID_CAP];
    sf_store_edit record;
    sfp_buf record_state;
    int stored;            /* committed: the loop only makes it current */
    int store_failed;
    int dropped;           /* the session was deleted: no commit (under job_store_lock) */
};

static double wall_seconds(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_REALTIME, &ts);
    return (double)ts.tv_sec + ts.tv_nsec * 1e-9;
}

static sf_session_state *current_state(const sf_session *s) { return s->history[s->cursor]; }

/* ---- posing a state ---- */

static int n_coeffs(const sf_entry *e) { return (int)sf_regions_n_coeffs(&e->model.regions); }

/* The pose of st (session_state.h: from its input, or without one its
 * origin and coefficients as stored), vertices included, no encoding; st's
 * result is updated. Thread-safe: only st, o and the model. */
static int pose_state(const sf_entry *e, sf_session_state *st, sf_pose_outcome *o, sf_error *err)
{
    const sf_model *model = &e->model;
    size_t nf3 = 3 * (size_t)model->character.n_features;
    sf_stroke strokes[SF_MAX_STROKES];
    sf_fixed_fp fixed[256];
    sf_dragged_fp dragged[256];
    sf_pose_request req;
    memset(o, 0, sizeof *o);
    sf_session_state_request(st, SF_METHOD_DEFAULT, strokes, fixed, dragged, &req);
    if (req.n_strokes || req.n_fixed || req.n_dragged) {
        req.want_mesh = 1;
        req.want_alternatives = 1; /* the state's JSON lists them */
        sf_code rc = sf_pose(&e->poser, &req, &o->result, err);
        if (rc != SF_OK)
            return sf_status_of(rc);
        for (int i = 0; i < 3; i++)
            o->stage_seconds[i] = o->result.stage_seconds[i];
        if (o->result.coeffs) {
            memcpy(st->coeffs, o->result.coeffs, sizeof(double) * (size_t)st->n_coeffs);
        } else { /* infer: the pose is its own origin */
            memcpy(st->origin, o->result.fps, sizeof(double) * nf3);
            memset(st->coeffs, 0, sizeof(double) * (size_t)st->n_coeffs);
        }
    } else {
        /* Nothing to pose from: keep shows the pose edited (a saved pose
         * applied, every stroke of an edit deleted), infer the neutral. */
        if (st->rest == SF_REST_KEEP) {
            memcpy(st->coeffs, st->base_coeffs, sizeof(double) * (size_t)st->n_coeffs);
        } else {
            memcpy(st->origin, model->fp_poses, sizeof(double) * nf3);
            memset(st->coeffs, 0, sizeof(double) * (size_t)st->n_coeffs);
            st->component = -1;
        }
        o->result.fps = malloc(sizeof(double) * nf3);
        o->result.vertices = malloc(sizeof(double) * 3 * (size_t)model->character.n_vertices);
        if (!o->result.fps || !o->result.vertices)
            return sf_fail(err, SF_ERR_NOMEM, "out of memory"), 503;
        sf_code rc = sf_pose_layered(model, st->origin, st->coeffs, o->result.fps,
                                     o->result.vertices, err);
        if (rc != SF_OK)
            return sf_status_of(rc);
        o->result.component = st->component;
    }
    memcpy(st->fps, o->result.fps, sizeof(double) * nf3);
    st->component = o->result.component;
    return 200;
}

/* ---- messages ---- */

static json_t *participants_json(const sf_session *s)
{
    json_t *a = json_array();
    for (const participant *p = s->participants; p; p = p->next)
        json_array_append_new(a, json_pack("{s:i, s:s}", "id", p->id, "name", p->name));
    return a;
}

static json_t *keyframes_json(const sf_session_state *st)
{
    json_t *a = json_array();
    for (int k = 0; k < st->n_keys; k++)
        json_array_append_new(a, json_pack("{s:I, s:f, s:s, s:s}", "id", (json_int_t)st->keys[k].id,
                                           "time", st->keys[k].time, "interpolation",
                                           sf_interp_name(st->keys[k].timing.interp), "ease",
                                           sf_ease_name(st->keys[k].timing.ease)));
    return a;
}

/* The FP ids set in mask (n_features). */
static json_t *fp_ids_json(const sf_entry *e, const unsigned char *mask)
{
    json_t *a = json_array();
    for (int f = 0; f < e->model.character.n_features; f++)
        if (mask[f])
            json_array_append_new(a, json_string(e->model.character.features[f].id));
    return a;
}

/* The library's poses: names only, or whole (GET .../poses). */
static json_t *poses_json(const sf_entry *e, const sf_session_state *st, int whole)
{
    json_t *a = json_array();
    for (int k = 0; k < st->n_poses; k++) {
        const sf_session_pose *p = &st->poses[k];
        if (!whole) {
            json_array_append_new(a, json_string(p->name));
            continue;
        }
        json_t *fps = json_object();
        for (int f = 0; f < e->model.character.n_features; f++)
            json_object_set_new(fps, e->model.character.features[f].id,
                                json_pack("[f,f,f]", p->fps[3 * f], p->fps[3 * f + 1],
                                          p->fps[3 * f + 2]));
        json_array_append_new(a, json_pack("{s:s, s:o, s:s, s:f}", "name", p->name,
                                           "feature_points", fps, "saved_by", p->saved_by,
                                           "time", p->time));
    }
    return a;
}

/* The input the pose is computed from, so every participant can draw it:
 * {"view": {"right", "up"}, "strokes": [[[u, v], ...], ...], "dragged":
 * {"8.3": [u, v]}, "rest"}. */
static json_t *input_json(const sf_entry *e, const sf_session_state *st)
{
    json_t *strokes = json_array();
    const double *uv = st->points;
    for (int i = 0; i < st->n_strokes; uv += 2 * st->stroke_n[i], i++) {
        json_t *points = json_array();
        for (int t = 0; t < st->stroke_n[i]; t++)
            json_array_append_new(points, json_pack("[f,f]", uv[2 * t], uv[2 * t + 1]));
        json_array_append_new(strokes, points);
    }
    json_t *dragged = json_object();
    for (int f = 0; f < st->n_fp3 / 3; f++)
        if (st->dragged_mask[f])
            json_object_set_new(dragged, e->model.character.features[f].id,
                                json_pack("[f,f]", st->dragged_uv[2 * f],
                                          st->dragged_uv[2 * f + 1]));
    const sf_character *c = &e->model.character;
    json_t *drawn = json_array();
    for (int k = 0; k < st->n_drawn; k++) {
        const sf_drawn_stroke *d = &st->drawn[k];
        json_t *points = json_array();
        for (int t = 0; t < d->n; t++)
            json_array_append_new(points, json_pack("[f,f]", d->uv[2 * t], d->uv[2 * t + 1]));
        json_t *group = d->group >= 0 && d->group < c->n_groups
                            ? json_string(c->groups[d->group].name)
                            : json_null();
        json_array_append_new(drawn, json_pack("{s:{s:[f,f,f], s:[f,f,f]}, s:o, s:o}", "view",
                                               "right", d->right[0], d->right[1], d->right[2],
                                               "up", d->up[0], d->up[1], d->up[2], "points",
                                               points, "group", group));
    }
    const double *r = st->view.right, *u = st->view.up;
    return json_pack("{s:{s:[f,f,f], s:[f,f,f]}, s:o, s:o, s:s, s:o}", "view", "right", r[0], r[1],
                     r[2], "up", u[0], u[1], u[2], "strokes", strokes, "dragged", dragged, "rest",
                     st->rest == SF_REST_KEEP ? "keep" : "infer", "drawn", drawn);
}

/* {"session", "character", "seq", "pose", "input", "keyframes", "pins", "poses",
 * "can_undo", "can_redo"[, "participants"]}: the list in the welcome and the
 * HTTP state, not in every state message (the "participants" message says
 * when it changes; at 1 000 participants the list was 30 KB of every state
 * to every participant). */
static json_t *state_json(const sf_session *s, int with_participants)
{
    const sf_session_state *st = current_state(s);
    sf_stroke strokes[SF_MAX_STROKES];
    sf_fixed_fp fixed[256];
    sf_dragged_fp dragged[256];
    sf_pose_request req;
    sf_session_state_request(st, SF_METHOD_DEFAULT, strokes, fixed, dragged, &req);
    json_t *pose = sf_pose_outcome_json(s->entry, &req, &s->current);
    json_t *doc = json_pack("{s:s, s:s, s:I, s:o, s:o, s:o, s:o, s:o, s:b, s:b}", "session", s->id,
                            "character", s->entry->id, "seq", (json_int_t)s->seq, "pose",
                            pose ? pose : json_null(), "input", input_json(s->entry, st),
                            "keyframes", keyframes_json(st), "pins",
                            fp_ids_json(s->entry, st->pins), "poses", poses_json(s->entry, st, 0),
                            "can_undo", s->cursor > 0, "can_redo", s->cursor + 1 < s->n_history);
    if (doc && with_participants)
        json_object_set_new(doc, "participants", participants_json(s));
    return doc;
}

static int send_json(participant *p, json_t *doc)
{
    char *text = doc ? json_dumps(doc, JSON_COMPACT | JSON_REAL_PRECISION(7)) : NULL;
    json_decref(doc);
    sf_ws_msg m = {.binary = 0, .data = text, .len = text ? strlen(text) : 0};
    int rc = text ? sf_ws_send_msgs(p->conn, &m, 1) : -1;
    free(text);
    if (rc != 0)
        sf_ws_close(p->conn, 1008, "too far behind"); /* its queue is full: a slow consumer */
    return rc;
}

/* The pose frame of the current state around mesh (full or stream). */
static void build_frame(sf_session *s, sfp_buf *frame, const sfp_buf *mesh, uint8_t format)
{
    sf_pose_outcome o = s->current;
    o.mesh = *mesh;
    sfp_pose_request m = {.mesh_format = format};
    frame->len = 0;
    frame->failed = 0;
    sf_frame_pose_reply(frame, (uint32_t)s->seq, s->entry, &m, &o);
}

/* Rebuild the latest state message; its pose frames are built when first
 * sent (frame_for, full_frame), around the state's encodings. */
static void render_latest(sf_session *s, int by, const char *edit)
{
    json_t *doc = state_json(s, 0);
    json_object_set_new(doc, "type", json_string("state"));
    json_object_set_new(doc, "by", by ? json_integer(by) : json_null());
    json_object_set_new(doc, "edit", json_string(edit));
    char *text = json_dumps(doc, JSON_COMPACT | JSON_REAL_PRECISION(7));
    json_decref(doc);
    s->text.len = 0;
    if (text)
        sfp_put_bytes(&s->text, text, strlen(text));
    free(text);
    s->frame.len = s->stream_frame.len = s->weights_frame.len = 0;
    s->weights_ready = 0;
}

/* The full pose frame, encoding the mesh now (on the loop) if no one
 * needed it so far: a joiner of a session of stream participants. */
static const sfp_buf *full_frame(sf_session *s)
{
    if (!s->mesh_ready) {
        sf_error err = {0};
        double seconds;
        s->current.mesh.len = 0;
        s->current.mesh.failed = 0;
        if (sf_pose_encode_mesh(s->entry, s->current.result.vertices, SF_MESH_FORMAT_DRACO,
                                &s->current.mesh, &seconds, &err) != SF_OK)
            return NULL; /* (a buffer out of memory is an error too) */
        s->current.stage_seconds[3] = seconds;
        s->mesh_ready = 1;
        s->all->srv->metrics.session_encodes[0]++;
        s->frame.len = 0;
    }
    if (s->frame.len == 0)
        build_frame(s, &s->frame, &s->current.mesh, SFP_MESH_DRACO);
    return s->frame.failed ? NULL : &s->frame;
}

/* The latest pose frame for p: the full mesh, or for a stream participant
 * (who got a full one on joining) positions only; each encoded once per
 * state for all who need it. A stream frame that can't be made falls back
 * to the full one. */
/* The weights frame of the current state: from its origin and region
 * coefficients, microseconds on the loop, once per state. */
static const sfp_buf *weights_frame(sf_session *s)
{
    if (!s->weights_ready) {
        const sf_model *m = &s->entry->model;
        const sf_session_state *st = current_state(s);
        float *w = malloc(sizeof *w * (m->morph.n_targets + 1));
        sf_error err = {0};
        s->weights_mesh.len = 0;
        s->weights_mesh.failed = 0;
        int ok = w && sf_morph_weights(m, st->origin, st->coeffs, w, &err) == SF_OK &&
                 sf_weights_encode(s->entry, w, SF_MESH_FORMAT_WEIGHTS_RUNS, &s->weights_mesh,
                                   &err) == SF_OK;
        free(w);
        if (!ok)
            return NULL;
        s->weights_ready = 1;
        s->weights_frame.len = 0;
    }
    if (s->weights_frame.len == 0)
        build_frame(s, &s->weights_frame, &s->weights_mesh, SFP_MESH_WEIGHTS);
    return s->weights_frame.failed ? NULL : &s->weights_frame;
}

static const sfp_buf *frame_for(participant *p)
{
    sf_session *s = p->session;
    if (p->stream == SF_SESSION_MESH_WEIGHTS) {
        const sfp_buf *f = weights_frame(s);
        if (f)
            return f;
    }
    if (p->stream == SF_SESSION_MESH_STREAM && !s->stream_ready) {
        sf_error err = {0};
        s->stream_mesh.len = 0;
        s->stream_mesh.failed = 0;
        s->stream_ready = sf_mesh_encode(s->entry, s->current.result.vertices,
                                         SF_MESH_FORMAT_DRACO_STREAM, &s->stream_mesh,
                                         &err) == SF_OK && !s->stream_mesh.failed;
        s->stream_frame.len = 0;
        s->all->srv->metrics.session_encodes[1]++;
    }
    if (p->stream == SF_SESSION_MESH_STREAM && s->stream_ready) {
        if (s->stream_frame.len == 0)
            build_frame(s, &s->stream_frame, &s->stream_mesh, SFP_MESH_DRACO_POINTS);
        if (!s->stream_frame.failed)
            return &s->stream_frame;
    }
    return full_frame(s);
}

static void send_latest(participant *p)
{
    sf_session *s = p->session;
    const sfp_buf *frame = frame_for(p);
    sf_ws_msg m[2] = {{0, s->text.data, s->text.len}, {1, frame ? frame->data : NULL,
                                                        frame ? frame->len : 0}};
    if (!frame)
        sf_ws_close(p->conn, 1011, "cannot encode the mesh");
    else if (sf_ws_send_msgs(p->conn, m, 2) != 0)
        sf_ws_close(p->conn, 1008, "too far behind");
    p->stale = 0;
}

/* Write what is queued on p's connection (inside that connection's own
 * input handling, when that returns: sf_conn_progress). This may close
 * (and free) that connection and its participant, and only that one. */
static void flush_one(participant *p)
{
    sf_conn_progress(p->conn);
}

/* The same for each participant of the list from p on (the next is taken
 * first) with something to write. One with nothing queued is left alone:
 * progressing it would change nothing, as only a sender's hold on its
 * input changes (flush_one) and a drained queue is seen by the
 * connection's own write. */
static void flush_participants(participant *p)
{
    for (participant *next; p; p = next) {
        next = p->next;
        if (sf_conn_pending(p->conn) || sf_ws_queued(p->conn))
            sf_conn_progress(p->conn);
    }
}

/* Queue the latest state to everyone but except; a participant far behind
 * gets it when its queue drains (older states are skipped). */
static void queue_latest(sf_session *s, const participant *except)
{
    for (participant *p = s->participants; p; p = p->next) {
        if (p == except)
            continue;
        if (sf_ws_queued(p->conn) > STALE_QUEUE || sf_conn_pending(p->conn) > STALE_BYTES)
            p->stale = 1;
        else
            send_latest(p);
    }
}

/* ---- the participants list: one message per loop iteration ---- */

static void run_edits(sf_session *s);

/* s's list is to be sent: s into all->dirty, once however often it changes. */
static void mark_dirty(sf_session *s)
{
    if (!s->list_dirty) {
        s->list_dirty = 1;
        s->next_dirty = s->all->dirty;
        s->all->dirty = s;
    }
}

/* Joins and leaves only mark the list changed; once the loop is through
 * its current events, everyone who has not seen the latest list gets it,
 * as one message encoded once (200 joins are 200 messages, not 200²).
 * Only the sessions marked are walked; a change while they are (a leave
 * during a flush) marks its session again, for the next time. Nothing
 * frees a session meanwhile (only an HTTP request deletes one). */
static void send_lists(sf_sessions *all)
{
    sf_session *s = all->dirty, *next;
    all->dirty = NULL;
    for (; s; s = next) {
        next = s->next_dirty;
        s->list_dirty = 0;
        s->next_dirty = NULL;
        char *text = NULL;
        for (participant *p = s->participants; p; p = p->next) {
            if (p->seen_list == s->list_version)
                continue;
            if (!text) {
                json_t *doc = json_pack("{s:s, s:o}", "type", "participants", "participants",
                                        participants_json(s));
                text = doc ? json_dumps(doc, JSON_COMPACT) : NULL;
                json_decref(doc);
                if (!text) {
                    mark_dirty(s); /* out of memory: the next change retries */
                    break;
                }
            }
            p->seen_list = s->list_version;
            sf_ws_msg m = {.binary = 0, .data = text, .len = strlen(text)};
            if (sf_ws_send_msgs(p->conn, &m, 1) != 0)
                sf_ws_close(p->conn, 1008, "too far behind");
        }
        if (text) {
            /* Flushing may read a participant's waiting edit; as in
             * job_done, it waits for run_edits, so that no nested flush
             * frees a participant (a close) this walk is about to visit. */
            int was_busy = s->busy;
            s->busy = 1;
            flush_participants(s->participants);
            s->busy = was_busy;
            run_edits(s);
        }
        free(text);
    }
}

static void before_sleep(sf_loop *loop, void *ctx)
{
    (void)loop;
    sf_sessions *all = ctx;
    if (all->lists_changed) {
        all->lists_changed = 0;
        send_lists(all);
    }
}

static void list_changed(sf_session *s)
{
    sf_sessions *all = s->all;
    s->list_version++;
    mark_dirty(s);
    all->lists_changed = 1;
    if (!all->lists_hooked && all->srv->loop)
        all->lists_hooked = sf_loop_before_sleep(all->srv->loop, before_sleep, all) == 0;
}

static void reply_error(participant *p, json_t *ref, int status, const char *error,
                        const char *detail)
{
    if (!p)
        return; /* it left */
    send_json(p, json_pack("{s:s, s:O, s:i, s:s, s:s}", "type", "error", "ref",
                           ref ? ref : json_null(), "status", status, "error", error, "detail",
                           detail ? detail : ""));
}

/* ---- edits ---- */

/* The store's record of the edit that makes next (or, with next NULL, a
 * cursor move to new_cursor) current; blob receives next's bytes, which
 * e points to (blob NULL: the caller stores them later, once next is
 * posed: its resulting FPs are part of them). 0, or -1 with err set. */
/* A new state goes after the cursor, or with replace takes the cursor's
 * place (the next step of one drag gesture: one undo step). */
static int edit_record(const sf_session *s, const char *kind, const char *payload,
                       const sf_session_state *next, int new_cursor, int replace,
                       sf_store_edit *e, sfp_buf *blob, sf_error *err)
{
    int cursor = next ? s->cursor + !replace : new_cursor;
    int drop = next && cursor == HISTORY; /* the oldest history entry goes */
    if (next && blob)
        sf_session_state_encode(next, blob);
    if (blob && blob->failed)
        return sf_fail(err, SF_ERR_NOMEM, "out of memory"), -1;
    *e = (sf_store_edit){.session = s->id, .seq = s->seq + 1, .kind = kind, .payload = payload,
                         .at = wall_seconds(), .state_idx = s->base_idx + cursor,
                         .state = blob ? blob->data : NULL, .state_len = blob ? blob->len : 0,
                         .cursor = s->base_idx + cursor, .keep_from = s->base_idx + drop};
    return 0;
}

static void make_current(sf_session *s, sf_session_state *next, int new_cursor, int replace);

/* Commit a new state (or, with next NULL, a cursor move to new_cursor) and
 * make it current. Returns 0, or -1 with err set (nothing changed). */
static int commit(sf_sessions *all, sf_session *s, const char *kind, const char *payload,
                  sf_session_state *next, int new_cursor, int replace, sf_error *err)
{
    sfp_buf blob = {0};
    sf_store_edit e;
    int rc = edit_record(s, kind, payload, next, new_cursor, replace, &e, &blob, err);
    if (rc == 0) {
        sf_code c = sf_store_commit_edit(all->store, &e, err);
        note_store(all, c == SF_OK, err);
        rc = c == SF_OK ? 0 : -1;
    }
    sfp_buf_free(&blob);
    if (rc == 0)
        make_current(s, next, new_cursor, replace);
    return rc;
}

/* The in-memory side of a committed edit (what edit_record described). */
static void make_current(sf_session *s, sf_session_state *next, int new_cursor, int replace)
{
    int cursor = next ? s->cursor + !replace : new_cursor;
    int drop = next && cursor == HISTORY;
    s->seq++;
    if (next) {
        for (int i = cursor; i < s->n_history; i++) /* the redo branch is gone */
            sf_session_state_free(s->history[i]);
        s->n_history = cursor;
        if (drop) {
            sf_session_state_free(s->history[0]);
            memmove(s->history, s->history + 1, sizeof *s->history * (HISTORY - 1));
            s->base_idx++;
            s->n_history--;
            cursor--;
        }
        s->history[s->n_history++] = next;
    }
    s->cursor = cursor;
}

static void plan_free(edit_plan *pl)
{
    sf_session_state_free(pl->next);
    json_decref(pl->ref);
    free(pl->logged);
    memset(pl, 0, sizeof *pl);
}

/* Its sender's edit is answered (ack or error): that sender may be read on. */
static void answered(edit_plan *pl, int acked)
{
    if (pl->from) {
        pl->from->edits_pending--;
        pl->from->ack_owed |= acked;
    }
}

/* Refuse pl's edit: the error to its sender (if still there), answered,
 * and the sender's connection written. */
static void refuse_edit(edit_plan *pl, int status, const char *error, const char *detail)
{
    reply_error(pl->from, pl->ref, status, error, detail);
    answered(pl, 0);
    if (pl->from)
        flush_one(pl->from);
}

/* Before a keep edit replaces the input, its strokes join the drawn ones
 * (read as the current pose read them); the next step of a drag gesture
 * has the drawn strokes of the step it replaces; an infer edit shows its
 * own input only. 0, or -1 on OOM. */
static int keep_drawn(const sf_session *s, const sf_session_state *cur,
                      const sf_pose_request *input, int replace, sf_session_state *next)
{
    if (input->rest == SF_REST_INFER) {
        sf_session_state_drop_drawn(next);
        return 0;
    }
    if (replace)
        return sf_session_state_copy_drawn(next, current_state(s));
    int groups[SF_MAX_STROKES];
    const sf_pose_result *res = &s->current.result;
    int known = res->n_strokes == cur->n_strokes && cur->n_strokes <= SF_MAX_STROKES;
    for (int k = 0; known && k < cur->n_strokes; k++)
        groups[k] = res->labels[k].group;
    return sf_session_state_keep_drawn(next, known ? groups : NULL);
}

/* The editing tools (docs/sessions.md) on next, a copy of the current
 * state: NULL, or why the edit is refused. *repose: the pose changes. */
static const char *plan_tool(sf_session *s, const sf_edit *ed, const edit_msg *msg,
                             sf_session_state *next, int *repose, sf_error *err)
{
    const sf_model *m = &s->entry->model;
    int nf = m->character.n_features;
    switch (ed->kind) {
    case SF_EDIT_PIN:
    case SF_EDIT_UNPIN:
        for (int f = 0; f < nf; f++)
            if (ed->mask[f])
                next->pins[f] = ed->kind == SF_EDIT_PIN;
        return NULL;
    case SF_EDIT_MIRROR: {
        int pair[256];
        double plane;
        if (nf > 256)
            return "mirror: at most 256 FPs";
        if (sf_symmetry_pairs(m, pair, &plane, err) != SF_OK)
            return err->message;
        /* The receiving side's FPs given, mirrored from the other side's;
         * the regions there meet them, the rest keeps its pose. */
        double mirrored[3 * 256];
        int side = ed->to_left ? 1 : -1;
        sf_symmetry_mirror(m, pair, plane, side, next->fps, mirrored);
        const sf_pose_request keep = {.rest = SF_REST_KEEP};
        if (keep_drawn(s, current_state(s), &keep, 0, next))
            return "out of memory";
        sf_session_state_begin(next, SF_REST_KEEP);
        for (int f = 0; f < nf; f++)
            if (sf_symmetry_side(m, plane, f) == side && !next->pinned[f]) {
                next->fixed_mask[f] = 1;
                memcpy(next->fixed + 3 * f, mirrored + 3 * f, sizeof(double) * 3);
            }
        *repose = 1;
        return NULL;
    }
    case SF_EDIT_DELETE_STROKE:
        if (sf_session_state_delete_stroke(next, ed->index) != 0)
            return "no stroke of that index in the current input";
        *repose = 1;
        return NULL;
    case SF_EDIT_RELABEL: /* the same edit again with the stroke read so */
        if (ed->index >= next->n_strokes)
            return "no stroke of that index in the current input";
        next->labels[ed->index] = ed->reading;
        *repose = 1;
        return NULL;
    case SF_EDIT_SAVE_POSE:
        if (sf_session_state_find_pose(next, ed->name) >= 0)
            return "a pose of that name is saved already (delete it first, or pick another name)";
        if (sf_session_state_save_pose(next, ed->name, msg->from ? msg->from->name : "",
                                       wall_seconds()) != 0)
            return "the pose library is full (256 poses)";
        return NULL;
    case SF_EDIT_APPLY_POSE: {
        int k = sf_session_state_find_pose(next, ed->name);
        if (k < 0)
            return "no saved pose of that name";
        sf_session_state_apply_pose(next, k);
        *repose = 1;
        return NULL;
    }
    case SF_EDIT_DELETE_POSE:
        return sf_session_state_delete_pose(next, ed->name) ? "no saved pose of that name" : NULL;
    case SF_EDIT_RENAME_POSE:
        if (sf_session_state_find_pose(next, ed->name) < 0)
            return "no saved pose of that name";
        return sf_session_state_rename_pose(next, ed->name, ed->to)
                   ? "a pose of that name is saved already"
                   : NULL;
    default:
        return "not an editing tool";
    }
}

/* Undo only the pose's or only the keyframes' last change: a new state, the
 * current one with that part as it was before the latest history step that
 * changed it (plain undo takes it back). NULL or why it is refused. */
static const char *plan_scoped_undo(sf_session *s, int keys, sf_session_state **next,
                                    int *repose)
{
    int k = s->cursor;
    while (k > 0 && (keys ? sf_session_state_same_keys(s->history[k], s->history[k - 1])
                          : sf_session_state_same_pose(s->history[k], s->history[k - 1])))
        k--;
    if (k == 0)
        return keys ? "no keyframe edit to undo" : "no pose edit to undo";
    if (!(*next = sf_session_state_copy(current_state(s))))
        return "out of memory";
    if ((keys ? sf_session_state_take_keys(*next, s->history[k - 1])
              : sf_session_state_take_pose(*next, s->history[k - 1])) != 0) {
        sf_session_state_free(*next);
        *next = NULL;
        return "out of memory";
    }
    *repose = !keys;
    return NULL;
}

/* Check the decoded edit ed against the current state into pl (which takes
 * ed's ref and log text). 0: accepted; -1: refused, why says so. */
static int plan_edit(sf_session *s, sf_edit *ed, const edit_msg *msg, edit_plan *pl,
                     sf_edit_error *why)
{
    memset(pl, 0, sizeof *pl);
    pl->from = msg->from;
    pl->by = msg->by;
    const sf_session_state *cur = current_state(s);
    const sf_pose_request *input = ed->input;
    sf_session_state *next = NULL;
    int cursor = s->cursor, repose = 0, status = 400;
    const char *problem = NULL;
    sf_error tool_err = {0};
    int64_t key = ed->key;
    switch (ed->kind) {
    case SF_EDIT_UNDO:
        if (ed->scope) {
            problem = plan_scoped_undo(s, ed->scope == 2, &next, &repose);
            status = problem && !strcmp(problem, "out of memory") ? 503 : 400;
            break;
        }
        /* fall through */
    case SF_EDIT_REDO:
        cursor += ed->kind == SF_EDIT_UNDO ? -1 : 1;
        if (cursor < 0 || cursor >= s->n_history)
            problem = ed->kind == SF_EDIT_UNDO ? "nothing to undo" : "nothing to redo";
        repose = 1;
        break;
    case SF_EDIT_INPUT:
        /* The next step of the drag gesture that made the current state
         * replaces it, edited from the pose before the gesture. */
        pl->replace = ed->gesture[0] && !strcmp(ed->gesture, s->gesture) &&
                      s->gesture_by == msg->by && s->gesture_seq == s->seq && s->cursor > 0 &&
                      s->cursor == s->n_history - 1;
        if (pl->replace)
            cur = s->history[s->cursor - 1];
        snprintf(pl->gesture, sizeof pl->gesture, "%s", ed->gesture);
        /* An edit of the pose as it is, unless it asks for infer. */
        if (!(next = sf_session_state_copy(cur)) || keep_drawn(s, cur, input, pl->replace, next)) {
            problem = "out of memory", status = 503;
            break;
        }
        sf_session_state_begin(next, input->rest == SF_REST_INFER ? SF_REST_INFER : SF_REST_KEEP);
        if (input->n_strokes &&
            sf_session_state_add_strokes(next, &input->view, input->n_strokes, input->strokes,
                                         input->labels, &s->current.result) != 0) {
            problem = "too many strokes in this pose (clear it, or keep it as a keyframe)";
        } else {
            int nf = next->n_fp3 / 3;
            for (int i = 0; i < input->n_fixed; i++) {
                int f = input->fixed[i].feature;
                next->fixed_mask[f] = 1;
                memcpy(next->fixed + 3 * f, input->fixed[i].xyz, sizeof(double) * 3);
            }
            if (input->n_dragged)
                next->view = input->view;
            for (int i = 0; i < input->n_dragged; i++) {
                int f = input->dragged[i].feature;
                next->dragged_mask[f] = 1;
                memcpy(next->dragged_uv + 2 * f, input->dragged[i].uv, sizeof(double) * 2);
            }
            for (int f = 0; input->pinned && f < nf; f++)
                next->pinned[f] |= input->pinned[f];
            /* An infer edit holds the session's pins as given FPs, where
             * the pose has them now. */
            for (int f = 0; next->rest == SF_REST_INFER && f < nf; f++)
                if (next->pins[f] && !next->fixed_mask[f]) {
                    next->fixed_mask[f] = 1;
                    memcpy(next->fixed + 3 * f, cur->fps + 3 * f, sizeof(double) * 3);
                }
            repose = 1;
        }
        break;
    case SF_EDIT_CLEAR:
        if ((next = sf_session_state_copy(cur))) {
            sf_session_state_clear(next, s->entry->model.fp_poses);
            repose = 1;
        } else {
            problem = "out of memory", status = 503;
        }
        break;
    case SF_EDIT_PIN:
    case SF_EDIT_UNPIN:
    case SF_EDIT_MIRROR:
    case SF_EDIT_DELETE_STROKE:
    case SF_EDIT_RELABEL:
    case SF_EDIT_SAVE_POSE:
    case SF_EDIT_APPLY_POSE:
    case SF_EDIT_DELETE_POSE:
    case SF_EDIT_RENAME_POSE:
        if (!(next = sf_session_state_copy(cur)))
            problem = "out of memory", status = 503;
        else
            problem = plan_tool(s, ed, msg, next, &repose, &tool_err);
        break;
    case SF_EDIT_KEYFRAME_SET:
        if (!(next = sf_session_state_copy(cur)))
            problem = "out of memory", status = 503;
        else if (sf_session_state_time_keyframe(next, key, ed->timing) != 0)
            problem = "no such keyframe";
        break;
    case SF_EDIT_KEYFRAME_ADD:
    case SF_EDIT_KEYFRAME_MOVE:
    case SF_EDIT_KEYFRAME_DELETE:
        if (!(next = sf_session_state_copy(cur)))
            problem = "out of memory", status = 503;
        else if (ed->kind == SF_EDIT_KEYFRAME_ADD && ed->name[0] &&
                 sf_session_state_find_pose(next, ed->name) < 0)
            problem = "no saved pose of that name";
        else if (ed->kind == SF_EDIT_KEYFRAME_ADD
                     ? sf_session_state_add_keyframe(next, ed->time,
                                                     sf_session_state_find_pose(next, ed->name),
                                                     &key)
                 : ed->kind == SF_EDIT_KEYFRAME_MOVE
                     ? sf_session_state_move_keyframe(next, key, ed->time)
                     : sf_session_state_delete_keyframe(next, key))
            problem = "no such keyframe, a keyframe already at that time, or too many";
        else if (ed->has_timing && ed->kind != SF_EDIT_KEYFRAME_DELETE)
            sf_session_state_time_keyframe(next, key, ed->timing);
        break;
    }
    if (problem) {
        sf_session_state_free(next);
        why->status = status;
        why->error = "edit refused";
        snprintf(why->detail, sizeof why->detail, "%.*s", (int)sizeof why->detail - 1, problem);
        why->ref = json_incref(ed->ref);
        return -1;
    }
    snprintf(pl->type, sizeof pl->type, "%s", ed->type);
    pl->ref = ed->ref;
    ed->ref = NULL;
    pl->logged = ed->logged;
    ed->logged = NULL;
    pl->next = next;
    pl->cursor = cursor;
    pl->repose = repose;
    pl->key = key;
    return 0;
}

/* Commit an accepted edit (posed by j, or NULL when the pose stays) and
 * push the new state: the sender's ack first, then the state to everyone,
 * the sender's connection written first. */
static void finish_edit(sf_session *s, edit_plan *pl, session_job *j)
{
    sf_sessions *all = s->all;
    sf_error err = {0};
    if (j && j->stored)
        make_current(s, pl->next, pl->cursor, pl->replace);
    else if (commit(all, s, pl->type, pl->logged, pl->next, pl->cursor, pl->replace, &err) != 0) {
        refuse_edit(pl, 500, "edit not saved", err.message);
        return;
    }
    pl->next = NULL; /* the history's now */
    s->log_bytes += pl->logged ? (int64_t)strlen(pl->logged) : 0;
    snprintf(s->gesture, sizeof s->gesture, "%s", pl->gesture);
    s->gesture_by = pl->by;
    s->gesture_seq = s->seq;
    if (j) {
        sf_session_state *st = current_state(s);
        if (st != j->target) { /* a cursor move: the state posed was a copy */
            memcpy(st->fps, j->target->fps, sizeof(double) * (size_t)st->n_fp3);
            memcpy(st->origin, j->target->origin, sizeof(double) * (size_t)st->n_fp3);
            memcpy(st->coeffs, j->target->coeffs, sizeof(double) * (size_t)st->n_coeffs);
            st->component = j->target->component;
        } else {
            j->target = NULL;
        }
        sf_pose_outcome_free(&s->current);
        s->current = j->o;
        memset(&j->o, 0, sizeof j->o);
        s->mesh_ready = j->mesh_ok;
        sfp_buf t = s->stream_mesh;
        s->stream_mesh = j->stream_mesh;
        j->stream_mesh = t;
        s->stream_ready = j->stream_ok;
    }
    render_latest(s, pl->by, pl->type);
    participant *from = pl->from;
    if (from) {
        json_t *ack = json_pack("{s:s, s:O, s:I}", "type", "ack", "ref",
                                pl->ref ? pl->ref : json_null(), "seq", (json_int_t)s->seq);
        if (!strcmp(pl->type, "keyframe_add"))
            json_object_set_new(ack, "keyframe", json_integer(pl->key));
        if (send_json(from, ack) == 0) {
            if (sf_ws_queued(from->conn) > STALE_QUEUE + 1 ||
                sf_conn_pending(from->conn) > STALE_BYTES)
                from->stale = 1;
            else
                send_latest(from);
        }
    }
    answered(pl, 1);
    queue_latest(s, from);
    if (from)
        flush_one(from); /* may free it: not used after */
    flush_participants(s->participants);
}

/* On a compute thread: pose the job's own copy, commit the edit (the loop
 * acknowledges it once back, so only after this), and encode. */
static void job_run(sf_job *job)
{
    session_job *j = (session_job *)job;
    j->status = pose_state(j->entry, j->target, &j->o, &j->err);
    if (j->status != 200)
        return;
    if (j->plan.next) { /* a new state: stored as posed */
        sf_session_state_encode(j->plan.next, &j->record_state);
        if (j->record_state.failed) {
            j->status = 503;
            sf_fail(&j->err, SF_ERR_NOMEM, "out of memory");
            return;
        }
        j->record.state = j->record_state.data;
        j->record.state_len = j->record_state.len;
    }
    sf_sessions *all = j->all;
    pthread_mutex_lock(&all->job_store_lock);
    j->record.at = wall_seconds();
    j->stored = !j->dropped &&
                sf_store_commit_edit(all->job_store, &j->record, &j->err) == SF_OK;
    pthread_mutex_unlock(&all->job_store_lock);
    if (!j->stored) {
        j->status = 500;
        j->store_failed = 1;
        return;
    }
    if (j->want_mesh)
        j->mesh_ok = sf_pose_encode_mesh(j->entry, j->o.result.vertices, SF_MESH_FORMAT_DRACO,
                                         &j->o.mesh, &j->o.stage_seconds[3], &j->err) == SF_OK;
    if (j->want_stream) {
        sf_error err = {0};
        j->stream_ok = sf_pose_encode_mesh(j->entry, j->o.result.vertices,
                                           SF_MESH_FORMAT_DRACO_STREAM, &j->stream_mesh,
                                           j->want_mesh ? NULL : &j->o.stage_seconds[3],
                                           &err) == SF_OK;
    }
}

static void job_free(session_job *j)
{
    if (j->target == j->plan.next)
        j->target = NULL; /* the plan's */
    plan_free(&j->plan);
    sf_session_state_free(j->target);
    sf_pose_outcome_free(&j->o);
    sfp_buf_free(&j->stream_mesh);
    sfp_buf_free(&j->record_state);
    sf_entry_release(j->entry);
    free(j);
}

/* Back on the loop: commit and push, then the next waiting edit. */
static void job_done(sf_job *job)
{
    session_job *j = (session_job *)job;
    sf_session *s = job->owner;
    if (!s) { /* the session was deleted meanwhile */
        job_free(j);
        return;
    }
    s->job = NULL;
    s->busy = 1; /* what the pushes make readable waits for run_edits */
    if (j->stored || j->store_failed)
        note_store(s->all, j->stored, &j->err);
    if (j->status == 200) {
        sf_metrics *m = &s->all->srv->metrics;
        sf_metrics_stages(m, j->o.stage_seconds);
        m->session_encodes[0] += (uint64_t)j->want_mesh;
        m->session_encodes[1] += (uint64_t)j->want_stream;
        finish_edit(s, &j->plan, j);
    } else {
        refuse_edit(&j->plan, j->status, j->store_failed ? "edit not saved" : "edit refused",
                    j->err.message);
    }
    job_free(j);
    s->busy = 0;
    run_edits(s);
}

/* Apply one message: refuse it, commit it now (no new pose), or hand its
 * pose to the compute pool (then s->job is set). */
static void apply_edit(sf_session *s, const edit_msg *msg)
{
    edit_plan pl;
    sf_edit ed;
    sf_edit_error why;
    int ok = sf_edit_decode(msg->data, msg->len, msg->binary, s->entry,
                            s->all->srv->cfg.max_frame_bytes, &ed, &why) == 0;
    if (ok && s->log_bytes + (int64_t)strlen(ed.logged) > s->all->srv->cfg.max_session_bytes) {
        /* Bounded storage: the session's log may not grow past the limit. */
        why = (sf_edit_error){.status = 507, .error = "session storage full",
                              .ref = json_incref(ed.ref)};
        snprintf(why.detail, sizeof why.detail,
                 "the session's edit log holds %lld of %lld bytes (--max-session-bytes): "
                 "start a new session", (long long)s->log_bytes,
                 (long long)s->all->srv->cfg.max_session_bytes);
        sf_edit_free(&ed);
        ok = 0;
    } else if (ok) {
        ok = plan_edit(s, &ed, msg, &pl, &why) == 0;
        sf_edit_free(&ed);
    }
    if (!ok) {
        reply_error(msg->from, why.ref, why.status, why.error, why.detail);
        sf_edit_error_free(&why);
        if (msg->from) {
            msg->from->edits_pending--;
            flush_one(msg->from);
        }
        return;
    }
    if (!pl.repose) {
        finish_edit(s, &pl, NULL);
        plan_free(&pl);
        return;
    }
    session_job *j = calloc(1, sizeof *j);
    sf_session_state *target = !j ? NULL : pl.next ? pl.next : sf_session_state_copy(s->history[pl.cursor]);
    if (!target) {
        free(j);
        refuse_edit(&pl, 503, "edit refused", "out of memory");
        plan_free(&pl);
        return;
    }
    j->job.run = job_run;
    j->job.done = job_done;
    j->job.owner = s;
    j->entry = sf_entry_hold(s->entry);
    j->all = s->all;
    j->plan = pl;
    j->target = target;
    /* What the job will commit, described now: the session's seq, cursor
     * and history stay as they are until the job is back. The id is
     * copied, the session may be deleted meanwhile. */
    sf_error err = {0};
    if (edit_record(s, j->plan.type, j->plan.logged, j->plan.next, j->plan.cursor,
                    j->plan.replace, &j->record,
                    NULL, &err) != 0) {
        refuse_edit(&j->plan, 503, "edit refused", err.message);
        job_free(j);
        return;
    }
    snprintf(j->session_id, sizeof j->session_id, "%s", s->id);
    j->record.session = j->session_id;
    /* Encode what the participants here need; a joiner, or one that needs
     * the other kind later, has it encoded then (lazily, on the loop). */
    j->want_mesh = s->n_full > 0;
    j->want_stream = s->n_stream > 0;
    s->job = j;
    sf_pool_submit(s->all->srv->pool, &j->job);
}

/* Apply the waiting messages in order until one is being posed. */
static void run_edits(sf_session *s)
{
    if (s->busy)
        return;
    s->busy = 1;
    edit_msg *m;
    while (!s->job && (m = s->waiting)) {
        if (!(s->waiting = m->next))
            s->waiting_tail = NULL;
        s->n_waiting--;
        apply_edit(s, m);
        free(m);
    }
    s->busy = 0;
}

/* ---- WebSocket handler ---- */

static void on_open(sf_conn *c, void *ctx)
{
    participant *p = ctx;
    p->conn = c;
    sf_session *s = p->session;
    p->next = s->participants;
    s->participants = p;
    s->n_participants++;
    s->n_full += p->stream == SF_SESSION_MESH_FULL;
    s->n_stream += p->stream == SF_SESSION_MESH_STREAM;
    list_changed(s);
    p->seen_list = s->list_version; /* the welcome has the list */
    json_t *hello = state_json(s, 1);
    json_object_set_new(hello, "type", json_string("welcome"));
    json_object_set_new(hello, "you", json_pack("{s:i, s:s}", "id", p->id, "name", p->name));
    /* The full mesh is a stream participant's base too; weights need none. */
    const sfp_buf *frame = p->stream == SF_SESSION_MESH_WEIGHTS ? frame_for(p) : full_frame(s);
    if (!frame)
        sf_ws_close(c, 1011, "cannot encode the mesh");
    else if (send_json(p, hello) == 0 &&
             sf_ws_send_msgs(c, &(sf_ws_msg){1, frame->data, frame->len}, 1) != 0)
        sf_ws_close(c, 1008, "too far behind");
}

static void on_message(sf_conn *c, void *ctx, int binary, const unsigned char *data, size_t len)
{
    (void)c;
    participant *p = ctx;
    sf_session *s = p->session;
    if (!s) /* NULL once the session was deleted: the close is on its way */
        return;
    if (s->n_waiting >= MAX_WAITING_EDITS) {
        reply_error(p, NULL, 503, "too many edits waiting",
                    "the session is applying other edits; send this one again later");
        return;
    }
    edit_msg *m = malloc(sizeof *m + len);
    if (!m) {
        reply_error(p, NULL, 503, "edit refused", "out of memory");
        return;
    }
    *m = (edit_msg){.from = p, .by = p->id, .binary = binary, .len = len};
    if (len) /* an empty message may come with data == NULL */
        memcpy(m->data, data, len);
    if (s->waiting_tail)
        s->waiting_tail->next = m;
    else
        s->waiting = m;
    s->waiting_tail = m;
    s->n_waiting++;
    p->edits_pending++; /* no more of its input is parsed until this one is answered */
    run_edits(s);
}

static int on_hold(sf_conn *c, void *ctx)
{
    participant *p = ctx;
    if (p->ack_owed && sf_ws_queued(c) == 0)
        p->ack_owed = 0; /* its answer is in the connection's buffer, ahead of anything read now */
    return p->edits_pending > 0 || p->ack_owed;
}

static void on_drained(sf_conn *c, void *ctx)
{
    (void)c;
    participant *p = ctx;
    if (p->stale && p->session)
        send_latest(p);
}

static void on_close(sf_conn *c, void *ctx)
{
    (void)c;
    participant *p = ctx;
    sf_session *s = p->session;
    if (s) {
        for (participant **pp = &s->participants; *pp; pp = &(*pp)->next)
            if (*pp == p) {
                *pp = p->next;
                s->n_participants--;
                s->n_full -= p->stream == SF_SESSION_MESH_FULL;
                s->n_stream -= p->stream == SF_SESSION_MESH_STREAM;
                break;
            }
        /* Its edits still apply; there is just no one to answer. */
        for (edit_msg *m = s->waiting; m; m = m->next)
            if (m->from == p)
                m->from = NULL;
        if (s->job && s->job->plan.from == p)
            s->job->plan.from = NULL;
        list_changed(s);
    }
    free(p);
}

static const sf_ws_handler ws_handler = {
    .on_open = on_open,
    .on_message = on_message,
    .on_drained = on_drained,
    .on_close = on_close,
    .hold = on_hold,
};

/* ---- the session table ---- */

sf_session *sf_sessions_find(const sf_sessions *all, const char *id, size_t len)
{
    for (int i = 0; i < all->n; i++)
        if (strlen(all->list[i]->id) == len && memcmp(all->list[i]->id, id, len) == 0)
            return all->list[i];
    return NULL;
}

static void session_free(sf_session *s)
{
    for (participant *p = s->participants; p; p = p->next) {
        p->session = NULL; /* their connections close on their own */
        p->edits_pending = p->ack_owed = 0;
    }
    if (s->job) {
        s->job->job.owner = NULL; /* dropped when it comes back */
        /* Nor committed, if it has not been yet: a session created again
         * with this id must not receive it. */
        pthread_mutex_lock(&s->all->job_store_lock);
        s->job->dropped = 1;
        pthread_mutex_unlock(&s->all->job_store_lock);
    }
    for (edit_msg *m; (m = s->waiting);) {
        s->waiting = m->next;
        free(m);
    }
    if (s->list_dirty)
        for (sf_session **d = &s->all->dirty; *d; d = &(*d)->next_dirty)
            if (*d == s) {
                *d = s->next_dirty;
                break;
            }
    for (int i = 0; i < s->n_history; i++)
        sf_session_state_free(s->history[i]);
    sf_pose_outcome_free(&s->current);
    sf_entry_release(s->entry);
    sfp_buf_free(&s->text);
    sfp_buf_free(&s->frame);
    sfp_buf_free(&s->stream_frame);
    sfp_buf_free(&s->stream_mesh);
    sfp_buf_free(&s->weights_frame);
    sfp_buf_free(&s->weights_mesh);
    free(s);
}

static int add(sf_sessions *all, sf_session *s)
{
    if (all->n == all->cap) {
        int cap = all->cap ? 2 * all->cap : 16;
        sf_session **l = realloc(all->list, sizeof *l * (size_t)cap);
        if (!l)
            return -1;
        all->list = l;
        all->cap = cap;
    }
    all->list[all->n++] = s;
    return 0;
}

/* A stored session that can't be restored is logged and marked, not fatal:
 * the others serve, and its id answers 503 saying why (its rows stay in
 * the store for a later build or a person to recover). */
__attribute__((format(printf, 3, 4)))
static sf_code unreadable(sf_sessions *all, const char *id, const char *fmt, ...)
{
    char why[256];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(why, sizeof why, fmt, ap);
    va_end(ap);
    fprintf(stderr, "sketchfaced: session %s: %s; not restored (the other sessions are)\n", id, why);
    char (*more)[SF_SESSION_ID_CAP] = realloc(all->unreadable, sizeof *more * (size_t)(all->n_unreadable + 1));
    if (more) {
        all->unreadable = more;
        snprintf(all->unreadable[all->n_unreadable++], sizeof *more, "%s", id);
    }
    return SF_OK;
}

static sf_code restore_one(void *ctx, const sf_stored_session *ss, sf_error *err)
{
    sf_sessions *all = ctx;
    const sf_entry *e = sf_registry_find(all->srv->registry, ss->character, strlen(ss->character));
    if (!e) {
        fprintf(stderr, "sketchfaced: session %s: character %s is not loaded; skipped\n", ss->id,
                ss->character);
        return SF_OK;
    }
    sf_session *s = calloc(1, sizeof *s);
    if (!s)
        return sf_fail(err, SF_ERR_NOMEM, "out of memory");
    snprintf(s->id, sizeof s->id, "%s", ss->id);
    s->entry = sf_entry_hold(e);
    s->created = ss->created;
    s->seq = ss->seq;
    int n = ss->n_states < HISTORY ? ss->n_states : HISTORY;
    int first = ss->n_states - n;
    s->base_idx = n ? ss->states[first].idx : 0;
    for (int i = 0; i < n; i++) {
        const sf_stored_state *st = &ss->states[first + i];
        sf_session_state *x = st->idx == s->base_idx + i
                                  ? sf_session_state_decode(st->blob, st->len,
                                                            3 * e->model.character.n_features,
                                                            n_coeffs(e))
                                  : NULL;
        if (!x) {
            session_free(s);
            return unreadable(all, ss->id, "state %lld can't be read", (long long)st->idx);
        }
        s->history[s->n_history++] = x;
    }
    s->cursor = (int)(ss->cursor - s->base_idx);
    if (s->n_history == 0 || s->cursor < 0 || s->cursor >= s->n_history) {
        session_free(s);
        return unreadable(all, ss->id, "its cursor is outside its history");
    }
    s->all = all;
    sf_error why = {0};
    if (pose_state(e, current_state(s), &s->current, &why) != 200) {
        session_free(s);
        return why.code == SF_ERR_NOMEM ? sf_fail(err, SF_ERR_NOMEM, "out of memory")
                                        : unreadable(all, ss->id, "%s", why.message);
    }
    if (add(all, s) != 0) {
        session_free(s);
        return sf_fail(err, SF_ERR_NOMEM, "out of memory");
    }
    s->log_bytes = sf_store_log_bytes(all->store, s->id);
    render_latest(s, 0, "restore");
    return SF_OK;
}

int64_t sf_sessions_store_bytes(sf_sessions *all) { return sf_store_bytes(all->store); }

int sf_sessions_storage(const sf_sessions *all, char *why, size_t cap, int64_t *free_bytes,
                        uint64_t *failures)
{
    struct statvfs v;
    *free_bytes = statvfs(all->data_dir, &v) == 0 ? (int64_t)v.f_bavail * (int64_t)v.f_frsize : -1;
    *failures = all->store_failures;
    if (all->store_error[0]) {
        snprintf(why, cap, "the last write to the sessions store failed: %s", all->store_error);
        return 0;
    }
    if (*free_bytes >= 0 && *free_bytes < SF_STORE_MIN_FREE_BYTES) {
        snprintf(why, cap, "%s has %lld bytes free: edits will soon fail", all->data_dir,
                 (long long)*free_bytes);
        return 0;
    }
    why[0] = 0;
    return 1;
}

int sf_sessions_unreadable(const sf_sessions *all, const char *id, size_t len)
{
    for (int k = 0; k < all->n_unreadable; k++)
        if (strlen(all->unreadable[k]) == len && !memcmp(all->unreadable[k], id, len))
            return 1;
    return 0;
}

sf_code sf_sessions_open(sf_server *srv, const char *data_dir, sf_sessions **out, sf_error *err)
{
    sf_sessions *all = calloc(1, sizeof *all);
    if (!all)
        return sf_fail(err, SF_ERR_NOMEM, "out of memory");
    all->srv = srv;
    if (pthread_mutex_init(&all->job_store_lock, NULL) != 0) {
        free(all);
        return sf_fail(err, SF_ERR_NOMEM, "cannot create a mutex");
    }
    all->job_lock_ready = 1;
    snprintf(all->data_dir, sizeof all->data_dir, "%s", data_dir);
    sf_code rc = sf_store_open(data_dir, &all->store, err);
    if (rc == SF_OK)
        rc = sf_store_load(all->store, restore_one, all, err);
    if (rc == SF_OK)
        rc = sf_store_open(data_dir, &all->job_store, err);
    if (rc != SF_OK) {
        sf_sessions_free(all);
        return rc;
    }
    *out = all;
    return SF_OK;
}

void sf_sessions_free(sf_sessions *all)
{
    if (!all)
        return;
    for (int i = 0; i < all->n; i++)
        session_free(all->list[i]);
    free(all->list);
    free(all->unreadable);
    sf_store_close(all->store);
    sf_store_close(all->job_store);
    if (all->job_lock_ready)
        pthread_mutex_destroy(&all->job_store_lock);
    free(all);
}

/* ---- the table's API (api/api_sessions.c) ---- */

int sf_sessions_count(const sf_sessions *all) { return all->n; }
sf_session *sf_sessions_at(const sf_sessions *all, int i) { return all->list[i]; }
const char *sf_session_id(const sf_session *s) { return s->id; }
const sf_entry *sf_session_entry(const sf_session *s) { return s->entry; }
int64_t sf_session_seq(const sf_session *s) { return s->seq; }
int sf_session_n_participants(const sf_session *s) { return s->n_participants; }
json_t *sf_session_json(const sf_session *s) { return state_json(s, 1); }

const double *sf_session_vertices(const sf_session *s) { return s->current.result.vertices; }

json_t *sf_session_poses_json(const sf_session *s)
{
    return json_pack("{s:o}", "poses", poses_json(s->entry, current_state(s), 1));
}

sf_code sf_sessions_create(sf_sessions *all, const sf_entry *e, const char *proposed,
                           sf_session **out, sf_error *err)
{
    unsigned char raw[16];
    sf_session *s = calloc(1, sizeof *s);
    if (!s || (!proposed && getrandom(raw, sizeof raw, 0) != (ssize_t)sizeof raw)) {
        free(s);
        return sf_fail(err, SF_ERR_NOMEM, "out of memory or entropy");
    }
    const char *home = all->srv->cfg.instance_name;
    if (proposed) {
        snprintf(s->id, sizeof s->id, "%s", proposed);
    } else {
        /* The home names the server that holds it: a proxy routes by it. */
        int at = home ? snprintf(s->id, sizeof s->id, "%s.", home) : 0, bytes = home ? 12 : 16;
        for (int i = 0; i < bytes; i++)
            snprintf(s->id + at + 2 * i, 3, "%02x", raw[i]);
    }
    s->entry = sf_entry_hold(e);
    s->all = all;
    s->created = wall_seconds();
    s->history[0] =
        sf_session_state_new(e->model.character.n_features, e->model.fp_poses, n_coeffs(e));
    s->n_history = s->history[0] ? 1 : 0;
    sfp_buf blob = {0};
    if (s->history[0])
        sf_session_state_encode(s->history[0], &blob);
    sf_code rc = !s->history[0] || blob.failed ? sf_fail(err, SF_ERR_NOMEM, "out of memory")
                 : sf_store_create_session(all->store, s->id, e->id, s->created, blob.data,
                                           blob.len, err);
    if (s->history[0] && !blob.failed)
        note_store(all, rc == SF_OK, err);
    sfp_buf_free(&blob);
    if (rc == SF_OK && pose_state(e, s->history[0], &s->current, err) != 200)
        rc = err->code ? err->code : SF_ERR_NOMEM;
    if (rc == SF_OK && add(all, s) != 0)
        rc = sf_fail(err, SF_ERR_NOMEM, "out of memory");
    if (rc != SF_OK) {
        session_free(s);
        return rc;
    }
    render_latest(s, 0, "create");
    *out = s;
    return SF_OK;
}

sf_code sf_sessions_delete(sf_sessions *all, sf_session *s, sf_error *err)
{
    sf_code rc = sf_store_delete_session(all->store, s->id, err);
    note_store(all, rc == SF_OK, err);
    if (rc != SF_OK)
        return rc;
    for (participant *p = s->participants; p; p = p->next)
        sf_ws_close(p->conn, 4000, "session deleted");
    for (int i = 0; i < all->n; i++)
        if (all->list[i] == s) {
            all->list[i] = all->list[--all->n];
            break;
        }
    participant *closing = s->participants;
    session_free(s); /* the participants outlive it until their connections close */
    /* Every one: their holds are lifted, so input held behind an edit (a
     * close frame, say) is read now, queued output or not. */
    for (participant *next; closing; closing = next) {
        next = closing->next;
        sf_conn_progress(closing->conn);
    }
    return SF_OK;
}

int sf_session_join(sf_conn *c, const sf_http_request *r, sf_session *s, int stream,
                    const char *name)
{
    participant *p = calloc(1, sizeof *p);
    if (!p)
        return 503;
    p->session = s;
    p->stream = stream;
    p->id = ++s->next_pid;
    char clean[64];
    snprintf(clean, sizeof clean, "%s", name ? name : "");
    for (char *ch = clean; *ch; ch++)
        if ((unsigned char)*ch < 0x20)
            *ch = '?';
    json_t *valid = clean[0] ? json_string(clean) : NULL; /* NULL: not UTF-8 */
    if (!valid)
        clean[0] = 0; /* it could not go into the participants list: a guest */
    json_decref(valid);
    if (clean[0])
        snprintf(p->name, sizeof p->name, "%s", clean);
    else
        snprintf(p->name, sizeof p->name, "guest %d", p->id);
    int status = sf_ws_accept(c, r, &ws_handler, p);
    if (status)
        free(p);
    return status;
}

int sf_session_n_keyframes(const sf_session *s) { return current_state(s)->n_keys; }

sf_code sf_session_keyframes(const sf_session *s, sf_keyframes *k, sf_error *err)
{
    const sf_session_state *st = current_state(s);
    sf_code rc = sf_keyframes_alloc(k, st->n_keys, st->n_fp3, err);
    if (rc != SF_OK)
        return rc;
    /* Each keyframe's mesh as the session showed it: its origin's with its
     * region coefficients (not the global map of its FPs). */
    const sf_model *m = &s->entry->model;
    size_t nv3 = 3 * (size_t)m->character.n_vertices;
    k->timing = malloc(sizeof *k->timing * (size_t)st->n_keys);
    k->n_weights = m->morph.n_targets;
    k->weights = malloc(sizeof *k->weights * (size_t)k->n_weights * st->n_keys);
    if (!(k->meshes = malloc(sizeof *k->meshes * nv3 * (size_t)st->n_keys)) || !k->timing ||
        !k->weights) {
        sf_keyframes_free(k);
        return sf_fail(err, SF_ERR_NOMEM, "out of memory for %d keyframe meshes", st->n_keys);
    }
    for (int i = 0; i < st->n_keys; i++) {
        k->times[i] = st->keys[i].time;
        memcpy(k->values + (size_t)i * st->n_fp3, st->keys[i].fps,
               sizeof(double) * (size_t)st->n_fp3);
        snprintf(k->labels[i], sizeof k->labels[i], "keyframe %lld", (long long)st->keys[i].id);
        k->timing[i] = st->keys[i].timing;
        if ((rc = sf_pose_layered(m, st->keys[i].origin, st->keys[i].coeffs, NULL,
                                  k->meshes + nv3 * (size_t)i, err)) != SF_OK ||
            (rc = sf_morph_weights(m, st->keys[i].origin, st->keys[i].coeffs,
                                   k->weights + (size_t)k->n_weights * i, err)) != SF_OK) {
            sf_keyframes_free(k);
            return rc;
        }
    }
    return SF_OK;
}
