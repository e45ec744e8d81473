#include "binary_session.h"

#include <stdlib.h>
#include <string.h>

#include "event_loop.h"
#include "pose_frames.h"
#include "pose_job.h"
#include "access_log.h"
#include "server.h"

typedef struct binary_session {
    double frame_started; /* monotonic seconds at the current frame's first byte; 0: none */
} binary_session;

static const char *type_name(unsigned type)
{
    switch (type) {
    case SFP_LIST_CHARACTERS: return "LIST_CHARACTERS";
    case SFP_POSE: return "POSE";
    case SFP_MESH: return "MESH";
    default: return "UNKNOWN";
    }
}

static void account(sf_conn *c, unsigned type, int status, size_t bytes)
{
    binary_session *b = c->session;
    double seconds = sf_monotonic_seconds() - b->frame_started;
    sf_metrics_request(&c->srv->metrics, SF_ROUTE_BINARY, status, seconds);
    const char *name = type_name(type);
    sf_access_log(c, "FRAME", name, strlen(name), status, bytes, seconds);
    b->frame_started = 0;
    c->request_started_ms = 0;
}

/* After a reply was appended (from byte before): account it; -1 when the
 * connection is to close. */
static int finish_frame(sf_conn *c, unsigned type, int status, size_t before)
{
    if (c->out.failed) {
        sf_conn_close_after_write(c); /* a reply was lost: don't leave the client waiting */
        return -1;
    }
    account(c, type, status, c->out.len - before);
    if (c->srv->draining) {
        sf_conn_close_after_write(c);
        return -1;
    }
    return 0;
}

/* Framing can't be trusted after a bad header: say why, then close. */
static void framing_error(sf_conn *c, sfp_status st)
{
    size_t before = c->out.len;
    int status = st == SFP_TOO_LARGE ? 413 : 400;
    sfp_encode_error(&c->out, 0, (uint16_t)status,
                     st == SFP_TOO_LARGE ? "frame too large" : "malformed frame header",
                     sfp_status_message(st));
    account(c, 0, status, c->out.len - before);
    c->in_off = c->in.len;
    sf_conn_close_after_write(c);
}

/* A computed pose comes back: its frame, then go on with the input. */
static void pose_reply(sf_pose_job *j, sf_conn *c)
{
    size_t before = c->out.len;
    int status = sf_frame_pose_job_reply(&c->out, j);
    finish_frame(c, SFP_POSE, status, before);
}

static int answer(sf_conn *c, const sfp_header *h, const unsigned char *payload)
{
    const sf_registry *reg = c->srv->registry;
    switch (h->type) {
    case SFP_LIST_CHARACTERS:
        if (h->length != 0) {
            sfp_encode_error(&c->out, h->request_id, 400, "malformed request",
                             sfp_status_message(SFP_TRAILING));
            return 400;
        }
        sf_frame_characters(&c->out, h->request_id, reg);
        return 200;
    case SFP_POSE: {
        sf_pose_job *j;
        int status = sf_frame_pose_job(&c->out, h, reg, "", 0, payload, h->length, &j);
        if (j) {
            j->reply = pose_reply;
            sf_pose_job_submit(j, c);
        }
        return status; /* 0: answered by pose_reply */
    }
    case SFP_MESH:
        return sf_frame_serve_mesh(&c->out, h->request_id, reg, payload, h->length);
    default:
        sfp_encode_error(&c->out, h->request_id, 400, "unknown message type",
                         "requests: LIST_CHARACTERS (1), POSE (2), MESH (3)");
        return 400;
    }
}

static void binary_feed(sf_conn *c)
{
    binary_session *b = c->session;
    while (!c->close_after_write && !c->job && c->in_off < c->in.len) {
        if (sf_conn_output_full(c)) {
            c->read_paused = 1;
            return;
        }
        if (!b->frame_started) {
            b->frame_started = sf_monotonic_seconds();
            c->request_started_ms = sf_loop_now_ms(c->srv->loop) | 1;
        }
        const unsigned char *at = c->in.data + c->in_off;
        size_t avail = c->in.len - c->in_off;
        sfp_header h;
        sfp_status st = sfp_header_decode(at, avail, c->srv->cfg.max_frame_bytes, &h);
        if (st == SFP_NEED_MORE)
            return;
        if (st != SFP_OK) {
            framing_error(c, st);
            return;
        }
        if (avail - SFP_HEADER_SIZE < h.length)
            return; /* the rest of the payload is on its way */
        size_t before = c->out.len;
        int status = answer(c, &h, at + SFP_HEADER_SIZE);
        c->in_off += SFP_HEADER_SIZE + h.length;
        if (status == 0)
            return; /* computing: no further frame until its reply */
        if (finish_frame(c, h.type, status, before) != 0)
            return;
    }
}

static int binary_init(sf_conn *c)
{
    c->session = calloc(1, sizeof(binary_session));
    return c->session ? 0 : -1;
}

static int binary_idle(const sf_conn *c) { return !c->job && c->in_off == c->in.len; }

static void binary_timeout(sf_conn *c)
{
    size_t before = c->out.len;
    sfp_encode_error(&c->out, 0, 408, "request timeout", "the frame was not received in time");
    account(c, 0, 408, c->out.len - before);
    sf_conn_close_after_write(c);
}

static void binary_free(sf_conn *c) { free(c->session); }

static void binary_refuse(int status, const char *error, sfp_buf *out)
{
    sfp_encode_error(out, 0, (uint16_t)status, error, "retry later");
}

const sf_conn_proto sf_binary_proto = {
    .name = "binary",
    .init = binary_init,
    .feed = binary_feed,
    .idle = binary_idle,
    .timeout = binary_timeout,
    .free = binary_free,
    .refuse = binary_refuse,
};
