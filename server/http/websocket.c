#include "websocket.h"

#include <openssl/evp.h>
#include <openssl/sha.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/socket.h>
#include <sys/uio.h>
#include <wslay/wslay.h>

#include "event_loop.h"
#include "access_log.h"
#include "server.h"

#define PING_MS 20000
#define CLOSE_WAIT_MS 5000 /* for the client's answer to our close frame */

typedef struct ws_session {
    wslay_event_context_ptr ctx;
    const sf_ws_handler *h;
    void *hctx;
    uint64_t last_ping_ms;
    uint64_t close_sent_ms; /* when our close frame was first seen sent (0: not yet) */
    int opened;
    size_t frame_left;     /* bytes of the frame being handed to wslay still to come */
} ws_session;

/* Handed from sf_ws_accept to ws_init through the connection. */
typedef struct ws_pending {
    const sf_ws_handler *h;
    void *hctx;
} ws_pending;

static ws_session *ws_of(const sf_conn *c) { return c->session; }

static int holding(sf_conn *c)
{
    ws_session *w = ws_of(c);
    return w->h->hold && w->h->hold(c, w->hctx);
}

/* Bytes of the frame starting at b (header and payload), 0 while its header
 * is incomplete. A length wslay will refuse only has to be large. */
static size_t frame_bytes(const unsigned char *b, size_t avail)
{
    if (avail < 2)
        return 0;
    unsigned len7 = b[1] & 0x7fu;
    size_t ext = len7 == 126 ? 2 : len7 == 127 ? 8 : 0, head = 2 + ext + (b[1] & 0x80u ? 4 : 0);
    if (avail < head)
        return 0;
    uint64_t n = len7;
    if (ext) {
        n = 0;
        for (size_t i = 0; i < ext; i++)
            n = n << 8 | b[2 + i];
    }
    return n > SIZE_MAX - head ? SIZE_MAX : (size_t)n + head;
}

/* wslay reads ahead into its own buffer; it is handed one frame at a time,
 * so between frames the application can hold the rest (ws_handler.hold)
 * and nothing of it has been parsed yet. */
static ssize_t on_recv(wslay_event_context_ptr ctx, uint8_t *buf, size_t len, int flags,
                       void *user)
{
    (void)flags;
    sf_conn *c = user;
    ws_session *w = ws_of(c);
    size_t avail = c->in.len - c->in_off;
    if (w->frame_left == 0 && avail > 0 && !holding(c))
        w->frame_left = frame_bytes(c->in.data + c->in_off, avail);
    if (avail == 0 || w->frame_left == 0) {
        wslay_event_set_error(ctx, WSLAY_ERR_WOULDBLOCK);
        return -1;
    }
    size_t n = avail < len ? avail : len;
    if (n > w->frame_left)
        n = w->frame_left;
    memcpy(buf, c->in.data + c->in_off, n);
    c->in_off += n;
    w->frame_left -= n;
    return (ssize_t)n;
}

static ssize_t on_send(wslay_event_context_ptr ctx, const uint8_t *data, size_t len, int flags,
                       void *user)
{
    (void)flags;
    sf_conn *c = user;
    if (sf_conn_output_full(c)) {
        wslay_event_set_error(ctx, WSLAY_ERR_WOULDBLOCK); /* wslay keeps the rest queued */
        return -1;
    }
    sfp_put_bytes(&c->out, data, len);
    if (c->out.failed) {
        wslay_event_set_error(ctx, WSLAY_ERR_CALLBACK_FAILURE);
        return -1;
    }
    return (ssize_t)len;
}

static void on_msg(wslay_event_context_ptr ctx, const struct wslay_event_on_msg_recv_arg *arg,
                   void *user)
{
    sf_conn *c = user;
    ws_session *w = ws_of(c);
    /* After our close frame, what the client still sends is not acted on. */
    if ((arg->opcode == WSLAY_TEXT_FRAME || arg->opcode == WSLAY_BINARY_FRAME) &&
        !wslay_event_get_close_sent(ctx))
        w->h->on_message(c, w->hctx, arg->opcode == WSLAY_BINARY_FRAME, arg->msg, arg->msg_length);
}

static const struct wslay_event_callbacks callbacks = {
    .recv_callback = on_recv,
    .send_callback = on_send,
    .on_msg_recv_callback = on_msg,
};

static int ws_init(sf_conn *c)
{
    ws_pending *p = c->next_ctx;
    ws_session *w = calloc(1, sizeof *w);
    if (!w)
        return -1;
    if (wslay_event_context_server_init(&w->ctx, &callbacks, c) != 0) {
        free(w);
        return -1;
    }
    /* wslay answers an over-long message with close code 1009. */
    wslay_event_config_set_max_recv_msg_length(w->ctx, c->srv->cfg.max_frame_bytes);
    /* Pushed poses should wait in our queue, where a newer one can replace
     * them, not in megabytes of kernel buffer on their way to a slow client. */
    int sndbuf = 256 << 10;
    setsockopt(c->fd, SOL_SOCKET, SO_SNDBUF, &sndbuf, sizeof sndbuf);
    w->h = p->h;
    w->hctx = p->hctx;
    w->last_ping_ms = sf_loop_now_ms(c->srv->loop);
    c->session = w;
    free(p);
    c->next_ctx = NULL;
    return 0;
}

static void ws_feed(sf_conn *c)
{
    ws_session *w = ws_of(c);
    if (!w->opened) {
        w->opened = 1;
        w->h->on_open(c, w->hctx);
    }
    /* What is queued goes out before more input is parsed: a close frame
     * read now would be answered ahead of it (and end the sending). Rounds
     * until the input is parsed, held, or waits for the rest of a frame. */
    for (;;) {
        if (wslay_event_want_write(w->ctx) && wslay_event_send(w->ctx) != 0) {
            sf_conn_close_after_write(c);
            return;
        }
        size_t before = c->in_off;
        if (c->in_off < c->in.len && wslay_event_want_read(w->ctx) &&
            wslay_event_recv(w->ctx) != 0) {
            /* wslay gave up on the stream: a malformed frame header (a length
             * with the top bit set, a control frame fragmented or over 125
             * bytes) it refuses without a close frame. Say 1002 ourselves. */
            if (!wslay_event_get_close_sent(w->ctx)) {
                static const unsigned char close_1002[] = {0x88, 0x02, 0x03, 0xea};
                sfp_put_bytes(&c->out, close_1002, sizeof close_1002);
            }
            sf_conn_close_after_write(c);
            return;
        }
        if (!wslay_event_want_read(w->ctx))
            c->in_off = c->in.len; /* after a close frame, input is ignored */
        if (wslay_event_get_queued_msg_count(w->ctx) == 0 && sf_conn_pending(c) == 0)
            w->h->on_drained(c, w->hctx);
        if (wslay_event_want_write(w->ctx) && wslay_event_send(w->ctx) != 0) {
            sf_conn_close_after_write(c);
            return;
        }
        c->input_held = wslay_event_want_read(w->ctx) && holding(c);
        if (c->input_held || c->in_off == before || c->in_off >= c->in.len ||
            !wslay_event_want_read(w->ctx) || sf_conn_output_full(c))
            break;
    }
    if (!wslay_event_want_read(w->ctx) && !wslay_event_want_write(w->ctx))
        sf_conn_close_after_write(c); /* the closing handshake is over */
    else if (sf_conn_output_full(c))
        c->read_paused = 1; /* a client that does not read: nothing more is read
                             * from it (no pongs pile up in wslay) until it
                             * does, or the write timeout ends it */
}

/* Never closed as idle by the generic sweep: pings keep it alive. */
static int ws_idle(const sf_conn *c)
{
    (void)c;
    return 0;
}

static void ws_timeout(sf_conn *c) { sf_ws_close(c, 1008, "timeout"); }

/* Pings at least three times per idle timeout, so that a live client's
 * pongs always come back in time. */
static uint64_t ping_interval(const sf_conn *c)
{
    uint64_t third = (uint64_t)c->srv->cfg.idle_timeout_ms / 3;
    return third < PING_MS ? third : PING_MS;
}

static void ws_tick(sf_conn *c, uint64_t now)
{
    ws_session *w = ws_of(c);
    if (c->srv->draining) {
        if (wslay_event_get_write_enabled(w->ctx) && !wslay_event_get_close_sent(w->ctx))
            sf_ws_close(c, 1001, "server shutting down");
    } else if (wslay_event_get_close_sent(w->ctx)) {
        /* A client that ignores our close frame gets CLOSE_WAIT_MS to answer. */
        if (!w->close_sent_ms)
            w->close_sent_ms = now;
        else if (now - w->close_sent_ms > CLOSE_WAIT_MS)
            sf_conn_close_after_write(c);
    } else if (now - c->last_read_ms > (uint64_t)c->srv->cfg.idle_timeout_ms) {
        /* Our own pings are written, not read: only the client's input
         * (its pongs included) counts. */
        sf_ws_close(c, 1001, "idle timeout");
    } else if (now - w->last_ping_ms > ping_interval(c)) {
        /* The client's pong counts as activity. */
        struct wslay_event_msg ping = {.opcode = WSLAY_PING, .msg = NULL, .msg_length = 0};
        wslay_event_queue_msg(w->ctx, &ping);
        w->last_ping_ms = now;
    }
}

static void ws_free(sf_conn *c)
{
    ws_session *w = ws_of(c);
    if (!w)
        return;
    w->h->on_close(c, w->hctx);
    wslay_event_context_free(w->ctx);
    free(w);
}

const sf_conn_proto sf_ws_proto = {
    .name = "websocket",
    .init = ws_init,
    .feed = ws_feed,
    .idle = ws_idle,
    .timeout = ws_timeout,
    .tick = ws_tick,
    .free = ws_free,
};

static int header_has_token(const char *value, const char *token)
{
    size_t n = strlen(token);
    for (const char *p = value; p && *p;) {
        while (*p == ' ' || *p == ',' || *p == '\t')
            p++;
        if (strncasecmp(p, token, n) == 0 && (p[n] == 0 || p[n] == ',' || p[n] == ' '))
            return 1;
        p = strchr(p, ',');
    }
    return 0;
}

int sf_ws_accept(sf_conn *c, const sf_http_request *r, const sf_ws_handler *h, void *ctx)
{
    const char *upgrade = sf_http_header_value(r, "upgrade");
    const char *connection = sf_http_header_value(r, "connection");
    const char *key = sf_http_header_value(r, "sec-websocket-key");
    const char *version = sf_http_header_value(r, "sec-websocket-version");
    if (!upgrade || strcasecmp(upgrade, "websocket") != 0 || !connection ||
        !header_has_token(connection, "upgrade") || !key || strlen(key) != 24)
        return 400;
    if (!version || strcmp(version, "13") != 0)
        return 426;
    /* Sec-WebSocket-Accept = base64(SHA-1(key + the RFC's GUID)). */
    static const char guid[] = "258EAFA5-E914-47DA-95CA-C5AB0DC85B11";
    char joined[24 + sizeof guid];
    memcpy(joined, key, 24);
    memcpy(joined + 24, guid, sizeof guid);
    unsigned char digest[SHA_DIGEST_LENGTH];
    SHA1((const unsigned char *)joined, 24 + sizeof guid - 1, digest);
    unsigned char accept[32];
    EVP_EncodeBlock(accept, digest, SHA_DIGEST_LENGTH);
    ws_pending *p = malloc(sizeof *p);
    if (!p)
        return 503;
    *p = (ws_pending){.h = h, .hctx = ctx};
    char head[256];
    const char *instance = c->srv->cfg.instance_name;
    int n = snprintf(head, sizeof head,
                     "HTTP/1.1 101 Switching Protocols\r\nUpgrade: websocket\r\n"
                     "Connection: Upgrade\r\nSec-WebSocket-Accept: %s\r\n%s%s%s\r\n", accept,
                     instance ? "X-Sketchface-Instance: " : "", instance ? instance : "",
                     instance ? "\r\n" : "");
    sfp_put_bytes(&c->out, head, (size_t)n);
    free(c->next_ctx);
    c->next_proto = &sf_ws_proto;
    c->next_ctx = p;
    double seconds = sf_monotonic_seconds() - r->started;
    sf_metrics_request(&c->srv->metrics, r->route, 101, seconds);
    sf_access_log(c, r->method_name, r->target, r->target_len, 101, 0, seconds);
    return 0;
}

/* Queue one message through wslay; -1 past the queue's cap. */
static int ws_queue(sf_conn *c, int binary, const void *data, size_t len)
{
    if (c->proto != &sf_ws_proto || !c->session)
        return -1;
    ws_session *w = ws_of(c);
    if (wslay_event_get_queued_msg_count(w->ctx) >= SF_WS_MAX_QUEUED)
        return -1;
    struct wslay_event_msg m = {.opcode = binary ? WSLAY_BINARY_FRAME : WSLAY_TEXT_FRAME,
                                .msg = data, .msg_length = len};
    return wslay_event_queue_msg(w->ctx, &m) == 0 ? 0 : -1;
}

int sf_ws_send_msgs(sf_conn *c, const sf_ws_msg *m, int n)
{
    if (c->proto != &sf_ws_proto || !c->session)
        return -1;
    ws_session *w = ws_of(c);
    enum { MAX = 4 };
    if (n > MAX || wslay_event_get_queued_msg_count(w->ctx) > 0 ||
        !wslay_event_get_write_enabled(w->ctx) || wslay_event_get_close_sent(w->ctx) ||
        wslay_event_get_close_received(w->ctx) || sf_conn_output_full(c)) {
        /* Behind other frames (or closing): through wslay's queue, in order. */
        for (int i = 0; i < n; i++)
            if (ws_queue(c, m[i].binary, m[i].data, m[i].len) != 0)
                return -1;
        return 0;
    }
    /* A server's frames are unmasked: FIN + opcode, then the length. */
    unsigned char head[MAX][10];
    struct iovec iov[2 * MAX];
    for (int i = 0; i < n; i++) {
        size_t len = m[i].len, h = 2;
        head[i][0] = 0x80u | (m[i].binary ? WSLAY_BINARY_FRAME : WSLAY_TEXT_FRAME);
        if (len < 126) {
            head[i][1] = (unsigned char)len;
        } else if (len < 65536) {
            head[i][1] = 126;
            head[i][2] = (unsigned char)(len >> 8);
            head[i][3] = (unsigned char)len;
            h = 4;
        } else {
            head[i][1] = 127;
            for (int b = 0; b < 8; b++)
                head[i][2 + b] = (unsigned char)((uint64_t)len >> (56 - 8 * b));
            h = 10;
        }
        iov[2 * i] = (struct iovec){.iov_base = head[i], .iov_len = h};
        iov[2 * i + 1] = (struct iovec){.iov_base = (void *)m[i].data, .iov_len = len};
    }
    sf_conn_write_iov(c, iov, 2 * n);
    return c->out.failed ? -1 : 0;
}

size_t sf_ws_queued(const sf_conn *c)
{
    return c->proto == &sf_ws_proto && c->session
               ? wslay_event_get_queued_msg_count(ws_of(c)->ctx) : 0;
}

void sf_ws_close(sf_conn *c, uint16_t code, const char *reason)
{
    if (c->proto != &sf_ws_proto || !c->session)
        return;
    ws_session *w = ws_of(c);
    wslay_event_queue_close(w->ctx, code, (const uint8_t *)reason, reason ? strlen(reason) : 0);
}

