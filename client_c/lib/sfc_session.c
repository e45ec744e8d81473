/* The WebSocket transport and the shared-session calls: the RFC 6455
 * handshake (a random Sec-WebSocket-Key, the server's Accept checked with
 * SHA-1 + base64), sending by libwslay (client side: every frame masked with
 * a fresh key from getrandom), the server's frames read here (below: one
 * copy from the receive buffer into the message, text checked as UTF-8 a
 * word at a time), and the session's messages as events.
 * All socket I/O goes through sfc_socket.c, bounded by the same deadlines. */
#include <ctype.h>
#include <errno.h>
#include <jansson.h>
#include <openssl/evp.h>
#include <openssl/sha.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/random.h>
#include <sys/socket.h>
#include <wslay/wslay.h>

#include "sfc_internal.h"

#define HANDSHAKE_MAX (16u << 10)
#define RECV_CHUNK (64u << 10)

/* A received message waiting to become an event. */
typedef struct queued_msg {
    struct queued_msg *next;
    int binary;
    size_t len;
    unsigned char data[];
} queued_msg;

struct sfc_session {
    sfc_client sock;               /* the socket, address and timeout */
    wslay_event_context_ptr ctx;
    unsigned char *in;             /* received bytes wslay has not taken yet */
    size_t in_len, in_off;
    queued_msg *head, *tail;
    int failed;                    /* out of memory for a message */
    int eof;                       /* the server closed the TCP connection */
    int close_seen;                /* the server's close frame arrived */
    int close_code;                /* its code (1005: it gave none) */
    int broken;                    /* the server broke the protocol: closed with an error */
    /* the frame reader */
    queued_msg *msg;               /* a data message being assembled */
    size_t msg_cap;
    uint64_t frame_left;           /* payload bytes of the current data frame still to come */
    int frame_fin;
    int64_t deadline;              /* of the call in progress (for sends) */
    sfc_error *err;                /* of the call in progress */
    sfc_code send_rc;
};

/* ---- wslay callbacks ---- */

static ssize_t on_send(wslay_event_context_ptr ctx, const uint8_t *data, size_t len, int flags,
                       void *user)
{
    (void)flags;
    sfc_session *s = user;
    if (s->eof) {
        wslay_event_set_error(ctx, WSLAY_ERR_CALLBACK_FAILURE);
        return -1;
    }
    sfc_code rc = sfc_sock_send(&s->sock, data, len, s->deadline, s->err);
    if (rc != SFC_OK) {
        s->send_rc = rc;
        wslay_event_set_error(ctx, WSLAY_ERR_CALLBACK_FAILURE);
        return -1;
    }
    return (ssize_t)len;
}

static int on_genmask(wslay_event_context_ptr ctx, uint8_t *buf, size_t len, void *user)
{
    (void)user;
    if (getrandom(buf, len, 0) != (ssize_t)len) {
        wslay_event_set_error(ctx, WSLAY_ERR_CALLBACK_FAILURE);
        return -1;
    }
    return 0;
}

static const struct wslay_event_callbacks callbacks = {
    .send_callback = on_send,
    .genmask_callback = on_genmask,
};

/* ---- the handshake ---- */

static void base64(const unsigned char *in, size_t n, char *out)
{
    EVP_EncodeBlock((unsigned char *)out, in, (int)n);
}

/* The value of header name in the header block (NUL-terminated), copied
 * into out with surrounding blanks trimmed; 0 if absent. */
static int header_value(const char *head, const char *name, char *out, size_t cap)
{
    size_t n = strlen(name);
    for (const char *line = strstr(head, "\r\n"); line && line[2]; line = strstr(line + 2, "\r\n")) {
        const char *p = line + 2;
        if (strncasecmp(p, name, n) != 0 || p[n] != ':')
            continue;
        p += n + 1;
        while (*p == ' ' || *p == '\t')
            p++;
        const char *end = strstr(p, "\r\n");
        size_t len = (size_t)(end - p);
        while (len > 0 && (p[len - 1] == ' ' || p[len - 1] == '\t'))
            len--;
        if (len >= cap)
            len = cap - 1;
        memcpy(out, p, len);
        out[len] = 0;
        return 1;
    }
    return 0;
}

/* A refused upgrade: read its body (Content-Length) and report it. */
static sfc_code refused_upgrade(sfc_session *s, int status, const char *head, size_t head_len,
                                size_t have, int64_t deadline, sfc_error *err)
{
    char value[96] = "";
    sfc_http_response r = {.status = status};
    size_t body_len = 0;
    if (header_value(head, "Content-Length", value, sizeof value))
        body_len = strtoul(value, NULL, 10);
    if (body_len > HANDSHAKE_MAX)
        body_len = HANDSHAKE_MAX;
    if (header_value(head, "Content-Type", value, sizeof value)) {
        size_t i = 0;
        for (; value[i] && value[i] != ';' && i + 1 < sizeof r.content_type; i++)
            r.content_type[i] = (char)tolower((unsigned char)value[i]);
        r.content_type[i] = 0;
    }
    unsigned char *body = calloc(1, body_len + 1);
    if (!body)
        return sfc_fail(err, SFC_ERR_NOMEM, "out of memory");
    size_t got = have - head_len < body_len ? have - head_len : body_len;
    memcpy(body, s->in + head_len, got);
    while (got < body_len) {
        size_t n;
        if (sfc_sock_recv(&s->sock, body + got, body_len - got, &n, deadline, err) != SFC_OK || !n)
            break;
        got += n;
    }
    r.body = body;
    r.body_len = got;
    sfc_code rc = sfc_http_error(&r, err);
    free(body);
    return rc;
}

static sfc_code handshake(sfc_session *s, const char *session_id, const char *name, const char *mesh,
                          int64_t deadline, sfc_error *err)
{
    unsigned char nonce[16];
    char key[32], expect[32];
    if (getrandom(nonce, sizeof nonce, 0) != (ssize_t)sizeof nonce)
        return sfc_fail(err, SFC_ERR_IO, "getrandom: %s", strerror(errno));
    base64(nonce, sizeof nonce, key);
    /* Sec-WebSocket-Accept = base64(SHA-1(key + the RFC's GUID)). */
    char joined[96];
    snprintf(joined, sizeof joined, "%s258EAFA5-E914-47DA-95CA-C5AB0DC85B11", key);
    unsigned char digest[SHA_DIGEST_LENGTH];
    SHA1((const unsigned char *)joined, strlen(joined), digest);
    base64(digest, sizeof digest, expect);

    sfp_buf b = {0};
    sfp_put_bytes(&b, "GET /v1/sessions/", 17);
    sfc_http_put_escaped(&b, session_id);
    sfp_put_bytes(&b, "/ws", 3);
    const char *sep = "?";
    if (name && *name) {
        sfp_put_bytes(&b, "?name=", 6);
        sfc_http_put_escaped(&b, name);
        sep = "&";
    }
    if (mesh) {
        sfp_put_bytes(&b, sep, 1);
        sfp_put_bytes(&b, "mesh=", 5);
        sfp_put_bytes(&b, mesh, strlen(mesh));
    }
    char rest[512];
    int n = snprintf(rest, sizeof rest,
                     " HTTP/1.1\r\nHost: %s\r\nUser-Agent: sketchface-client/0.1\r\n"
                     "Upgrade: websocket\r\nConnection: Upgrade\r\nSec-WebSocket-Key: %s\r\n"
                     "Sec-WebSocket-Version: 13\r\n\r\n", s->sock.host, key);
    sfp_put_bytes(&b, rest, (size_t)n);
    sfc_code rc = b.failed ? sfc_fail(err, SFC_ERR_NOMEM, "out of memory")
                           : sfc_sock_send(&s->sock, b.data, b.len, deadline, err);
    sfp_buf_free(&b);
    if (rc != SFC_OK)
        return rc;

    /* The response head; bytes after it are already WebSocket frames. */
    size_t have = 0;
    char *end = NULL;
    while (!end) {
        if (have == HANDSHAKE_MAX)
            return sfc_fail(err, SFC_ERR_PROTOCOL, "upgrade response head over %u bytes",
                            HANDSHAKE_MAX);
        size_t got;
        if ((rc = sfc_sock_recv(&s->sock, s->in + have, HANDSHAKE_MAX - have, &got, deadline,
                                err)) != SFC_OK)
            return rc;
        if (got == 0)
            return sfc_fail(err, SFC_ERR_IO, "%s closed the connection during the upgrade",
                            s->sock.host);
        have += got;
        s->in[have] = 0;
        end = strstr((char *)s->in, "\r\n\r\n");
    }
    size_t head_len = (size_t)(end + 4 - (char *)s->in);
    char head[HANDSHAKE_MAX + 1];
    memcpy(head, s->in, head_len - 2);
    head[head_len - 2] = 0; /* keeps the last header's CRLF */
    int major, minor, status;
    if (sscanf(head, "HTTP/%d.%d %d", &major, &minor, &status) != 3)
        return sfc_fail(err, SFC_ERR_PROTOCOL, "%s did not answer in HTTP", s->sock.host);
    if (status != 101)
        return refused_upgrade(s, status, head, head_len, have, deadline, err);
    char upgrade[32] = "", accept[64] = "";
    header_value(head, "Upgrade", upgrade, sizeof upgrade);
    if (strcasecmp(upgrade, "websocket") != 0)
        return sfc_fail(err, SFC_ERR_PROTOCOL, "101 reply without Upgrade: websocket");
    if (!header_value(head, "Sec-WebSocket-Accept", accept, sizeof accept) ||
        strcmp(accept, expect) != 0)
        return sfc_fail(err, SFC_ERR_PROTOCOL,
                        "Sec-WebSocket-Accept is '%s', expected '%s'", accept, expect);
    s->in_off = head_len;
    s->in_len = have;
    return SFC_OK;
}

/* ---- public calls ---- */

sfc_session *sfc_session_join(const char *addr, int port, const char *session_id,
                              const sfc_session_options *opt, sfc_error *err)
{
    static const sfc_session_options none = {0};
    if (!opt)
        opt = &none;
    if (!session_id || !*session_id || strlen(session_id) >= SFC_SESSION_ID_SIZE) {
        sfc_fail(err, SFC_ERR_INVALID, "a session id (1-95 characters) is needed");
        return NULL;
    }
    sfc_session *s = calloc(1, sizeof *s);
    unsigned char *in = malloc(HANDSHAKE_MAX > RECV_CHUNK ? HANDSHAKE_MAX + 1 : RECV_CHUNK + 1);
    if (!s || !in) {
        free(s);
        free(in);
        sfc_fail(err, SFC_ERR_NOMEM, "out of memory");
        return NULL;
    }
    s->in = in;
    s->sock.fd = -1;
    s->sock.transport = SFC_HTTP;
    sfc_set_timeout(&s->sock, opt->timeout_ms);
    int64_t deadline = sfc_now_ms() + s->sock.timeout_ms;
    sfc_code rc = sfc_parse_address(addr, port, &s->sock.addr, &s->sock.addr_len, s->sock.host,
                                    err);
    if (rc == SFC_OK)
        rc = sfc_sock_connect(&s->sock, deadline, err);
    /* After connect the window is negotiated already; a small receive buffer
     * still bounds what the kernel holds for a client that stops reading. */
    if (rc == SFC_OK && opt->rcvbuf > 0)
        setsockopt(s->sock.fd, SOL_SOCKET, SO_RCVBUF, &opt->rcvbuf, sizeof opt->rcvbuf);
    if (rc == SFC_OK)
        rc = handshake(s, session_id, opt->name,
                       opt->weights ? "weights" : opt->pose_stream ? "stream" : NULL, deadline, err);
    if (rc == SFC_OK && wslay_event_context_client_init(&s->ctx, &callbacks, s) != 0)
        rc = sfc_fail(err, SFC_ERR_NOMEM, "out of memory");
    if (rc != SFC_OK) {
        sfc_sock_close(&s->sock);
        free(s->in);
        free(s);
        return NULL;
    }
    return s;
}

int sfc_session_fd(const sfc_session *s) { return s->sock.fd; }

/* Hand what wslay queued to the socket. */
static sfc_code flush(sfc_session *s, int64_t deadline, sfc_error *err)
{
    s->deadline = deadline;
    s->err = err;
    s->send_rc = SFC_OK;
    if (wslay_event_want_write(s->ctx) && wslay_event_send(s->ctx) != 0)
        return s->send_rc != SFC_OK ? s->send_rc
                                    : sfc_fail(err, SFC_ERR_IO, "WebSocket send failed");
    return SFC_OK;
}

sfc_code sfc_session_send(sfc_session *s, int binary, const void *data, size_t len,
                          sfc_error *err)
{
    if (s->eof || s->close_seen || !wslay_event_get_write_enabled(s->ctx))
        return sfc_fail(err, SFC_ERR_IO, "the session's connection is closed");
    struct wslay_event_msg m = {.opcode = binary ? WSLAY_BINARY_FRAME : WSLAY_TEXT_FRAME,
                                .msg = data, .msg_length = len};
    if (wslay_event_queue_msg(s->ctx, &m) != 0)
        return sfc_fail(err, SFC_ERR_NOMEM, "out of memory");
    return flush(s, sfc_now_ms() + s->sock.timeout_ms, err);
}

sfc_code sfc_session_send_json(sfc_session *s, const char *text, sfc_error *err)
{
    return sfc_session_send(s, 0, text, strlen(text), err);
}

sfc_code sfc_session_send_pose(sfc_session *s, const sfp_pose_request *req, uint32_t id,
                               sfc_error *err)
{
    sfp_buf b = {0};
    sfp_encode_pose_request(&b, id, req);
    sfc_code rc = b.failed ? sfc_fail(err, SFC_ERR_NOMEM, "out of memory")
                           : sfc_session_send(s, 1, b.data, b.len, err);
    sfp_buf_free(&b);
    return rc;
}

sfc_code sfc_session_send_raw(sfc_session *s, const void *bytes, size_t n, sfc_error *err)
{
    return sfc_sock_send(&s->sock, bytes, n, sfc_now_ms() + s->sock.timeout_ms, err);
}

/* ---- reading the server's frames ----
 * wslay_event_recv would copy each frame twice more and check text with a
 * byte-at-a-time automaton; a participant of a busy session receives
 * kilobytes of JSON state per edit, so the frames are parsed here: a data
 * frame's payload goes straight from the receive buffer into its message,
 * control frames are answered through wslay's send queue. */

/* A close code (1000-4999) that may travel in a close frame. */
static int close_code_sendable(unsigned code)
{
    return code >= 1000 && code < 5000 && code != 1004 && code != 1005 && code != 1006 &&
           code != 1015;
}

/* The server broke the protocol: close with code (best effort) and fail;
 * every later call fails the same way. */
static sfc_code broken(sfc_session *s, uint16_t code, const char *why, sfc_error *err)
{
    if (wslay_event_get_write_enabled(s->ctx) && !wslay_event_get_close_sent(s->ctx))
        wslay_event_queue_close(s->ctx, code, NULL, 0);
    s->broken = 1;
    sfc_error ignored;
    flush(s, sfc_now_ms() + 1000, &ignored);
    return sfc_fail(err, SFC_ERR_PROTOCOL, "the server's WebSocket stream is broken: %s", why);
}

/* The message being assembled is complete: check it and queue it. */
static int finish_msg(sfc_session *s, uint16_t *code, const char **why)
{
    queued_msg *m = s->msg;
    if (!m->binary && !sfc_utf8_valid(m->data, m->len)) {
        *code = 1007;
        *why = "a text message that is not UTF-8";
        return -1;
    }
    m->data[m->len] = 0; /* text events are NUL-terminated */
    s->msg = NULL;
    s->msg_cap = 0;
    if (s->tail)
        s->tail->next = m;
    else
        s->head = m;
    s->tail = m;
    return 0;
}

/* A ping, pong or close frame with its payload. */
static int control_frame(sfc_session *s, unsigned op, const unsigned char *p, size_t len,
                         uint16_t *code, const char **why)
{
    if (op == WSLAY_PING) {
        struct wslay_event_msg pong = {.opcode = WSLAY_PONG, .msg = p, .msg_length = len};
        if (wslay_event_get_write_enabled(s->ctx) && !wslay_event_get_close_sent(s->ctx) &&
            wslay_event_queue_msg(s->ctx, &pong) == WSLAY_ERR_NOMEM)
            s->failed = 1;
        return 0;
    }
    if (op != WSLAY_CONNECTION_CLOSE)
        return 0; /* an unsolicited pong */
    unsigned c = len >= 2 ? (unsigned)p[0] << 8 | p[1] : 1005;
    if (len == 1 || (len >= 2 && !close_code_sendable(c))) {
        *code = 1002;
        *why = "a malformed close frame";
        return -1;
    }
    if (len > 2 && !sfc_utf8_valid(p + 2, len - 2)) {
        *code = 1007;
        *why = "a close reason that is not UTF-8";
        return -1;
    }
    s->close_seen = 1;
    s->close_code = (int)c;
    /* Echo it (RFC 6455 §5.5.1), unless our own close went first. */
    if (wslay_event_get_write_enabled(s->ctx) && !wslay_event_get_close_sent(s->ctx))
        wslay_event_queue_close(s->ctx, c == 1005 ? 0 : (uint16_t)c, NULL, 0);
    return 0;
}

/* Turn the bytes in s->in into queued messages and control replies, up to
 * the first incomplete frame header (or control frame), which is moved to
 * the buffer's start. 0, or -1 with *code and *why for a protocol error. */
static int read_frames(sfc_session *s, uint16_t *code, const char **why)
{
    *code = 1002;
    while (s->in_off < s->in_len && !s->close_seen && !s->failed) {
        unsigned char *p = s->in + s->in_off;
        size_t avail = s->in_len - s->in_off;
        if (s->frame_left) { /* inside a data frame's payload */
            size_t n = s->frame_left < avail ? (size_t)s->frame_left : avail;
            memcpy(s->msg->data + s->msg->len, p, n);
            s->msg->len += n;
            s->in_off += n;
            if ((s->frame_left -= n) == 0) {
                if (s->frame_fin && finish_msg(s, code, why) != 0)
                    return -1;
            }
            continue;
        }
        if (avail < 2)
            break;
        size_t head = 2;
        uint64_t len = p[1] & 0x7fu;
        if (len == 126)
            head = 4;
        else if (len == 127)
            head = 10;
        if (avail < head)
            break;
        if (len == 126) {
            len = (uint64_t)p[2] << 8 | p[3];
        } else if (len == 127) {
            len = 0;
            for (int i = 0; i < 8; i++)
                len = len << 8 | p[2 + i];
        }
        unsigned op = p[0] & 0x0fu;
        int fin = (p[0] & 0x80u) != 0;
        if (p[0] & 0x70u)
            return *why = "a frame with reserved bits set", -1;
        if (p[1] & 0x80u)
            return *why = "a masked frame from the server", -1;
        if (op >= 8) {
            if (op > WSLAY_PONG)
                return *why = "an unknown control opcode", -1;
            if (!fin || len > 125)
                return *why = "a fragmented or long control frame", -1;
            if (avail < head + len)
                break;
            if (control_frame(s, op, p + head, (size_t)len, code, why) != 0)
                return -1;
            s->in_off += head + (size_t)len;
            continue;
        }
        if (op > WSLAY_BINARY_FRAME)
            return *why = "an unknown data opcode", -1;
        if (op == WSLAY_CONTINUATION_FRAME && !s->msg)
            return *why = "a continuation frame outside a message", -1;
        if (op != WSLAY_CONTINUATION_FRAME && s->msg)
            return *why = "a new message inside a fragmented one", -1;
        size_t have = s->msg ? s->msg->len : 0;
        if (len > SFC_MAX_REPLY - have) {
            *code = 1009;
            return *why = "a message over the client's limit", -1;
        }
        size_t need = have + (size_t)len + 1;
        if (need > s->msg_cap) {
            queued_msg *m = realloc(s->msg, sizeof *m + need);
            if (!m) {
                s->failed = 1;
                break;
            }
            if (!s->msg) {
                m->next = NULL;
                m->binary = op == WSLAY_BINARY_FRAME;
                m->len = 0;
            }
            s->msg = m;
            s->msg_cap = need;
        }
        s->in_off += head;
        s->frame_left = len;
        s->frame_fin = fin;
        if (len == 0 && fin && finish_msg(s, code, why) != 0)
            return -1;
    }
    if (s->in_off == s->in_len) {
        s->in_off = s->in_len = 0;
    } else if (s->in_off > 0) {
        memmove(s->in, s->in + s->in_off, s->in_len - s->in_off);
        s->in_len -= s->in_off;
        s->in_off = 0;
    }
    return 0;
}

/* ---- the top level of a JSON message ----
 * Only "type", "seq" and "status" are needed to route a message, and a state
 * message is 4 KB of pose: a scan of the top-level keys costs a fraction of
 * a full parse (the caller has the whole text for anything else). */

static const char *skip_ws(const char *p, const char *end)
{
    while (p < end && (*p == ' ' || *p == '\t' || *p == '\n' || *p == '\r'))
        p++;
    return p;
}

/* Past the string starting at p (a '"'); NULL if unterminated. */
static const char *skip_string(const char *p, const char *end)
{
    for (p++; p < end; p++) {
        if (*p == '\\')
            p++;
        else if (*p == '"')
            return p + 1;
    }
    return NULL;
}

/* The bytes that end a number or a literal. */
static const unsigned char ends_bare[256] = {
    [','] = 1, ['}'] = 1, [']'] = 1, [' '] = 1, ['\n'] = 1, ['\r'] = 1,
    ['\t'] = 1, [':'] = 1, ['"'] = 1, ['{'] = 1, ['['] = 1,
};

/* Inside an object or array only strings and brackets matter. */
enum { J_STRING = 1, J_OPEN, J_CLOSE };
static const unsigned char nested[256] = {
    ['"'] = J_STRING, ['{'] = J_OPEN, ['['] = J_OPEN, ['}'] = J_CLOSE, [']'] = J_CLOSE,
};

/* Past one value (object, array, string, number or literal); NULL if broken.
 * An object or array is skipped by its brackets (one table look-up a byte:
 * the scan runs over every state message of every participant). */
static const char *skip_value(const char *p, const char *end)
{
    p = skip_ws(p, end);
    if (p >= end)
        return NULL;
    if (*p == '"')
        return skip_string(p, end);
    if (*p != '{' && *p != '[') {
        const char *q = p;
        while (p < end && !ends_bare[(unsigned char)*p])
            p++;
        return p == q ? NULL : p;
    }
    int depth = 0;
    while (p < end) {
        switch (nested[(unsigned char)*p]) {
        case J_STRING:
            if (!(p = skip_string(p, end)))
                return NULL;
            continue;
        case J_OPEN:
            depth++;
            break;
        case J_CLOSE:
            if (--depth == 0)
                return p + 1;
            break;
        }
        p++;
    }
    return NULL;
}

static int scan_top_level(const char *p, size_t n, sfc_event *ev)
{
    const char *end = p + n;
    p = skip_ws(p, end);
    if (p >= end || *p++ != '{')
        return -1;
    for (;;) {
        p = skip_ws(p, end);
        if (p < end && *p == '}')
            return skip_ws(p + 1, end) == end ? 0 : -1;
        if (p >= end || *p != '"')
            return -1;
        const char *key = p + 1, *key_end = skip_string(p, end);
        if (!key_end)
            return -1;
        size_t key_len = (size_t)(key_end - 1 - key);
        p = skip_ws(key_end, end);
        if (p >= end || *p++ != ':')
            return -1;
        p = skip_ws(p, end);
        const char *v = p;
        if (!(p = skip_value(p, end)))
            return -1;
        if (key_len == 4 && !memcmp(key, "type", 4) && *v == '"') {
            size_t len = (size_t)(p - v - 2);
            if (len < sizeof ev->type && !memchr(v + 1, '\\', len)) {
                memcpy(ev->type, v + 1, len);
                ev->type[len] = 0;
            }
        } else if ((key_len == 3 && !memcmp(key, "seq", 3)) ||
                   (key_len == 6 && !memcmp(key, "status", 6))) {
            char num[24];
            size_t len = (size_t)(p - v);
            char *e;
            if (len < sizeof num) {
                memcpy(num, v, len);
                num[len] = 0;
                long long x = strtoll(num, &e, 10);
                if (*e == 0 && len > 0) {
                    if (key_len == 3)
                        ev->seq = x;
                    else
                        ev->status = (int)x;
                }
            }
        }
        p = skip_ws(p, end);
        if (p < end && *p == ',')
            p++;
        else if (p >= end || *p != '}')
            return -1;
    }
}

/* Fill ev from m (which ev then owns). */
static sfc_code make_event(queued_msg *m, sfc_event *ev, sfc_error *err)
{
    ev->storage_ = m;
    ev->seq = -1;
    if (m->binary) {
        ev->kind = SFC_EVENT_POSE;
        ev->data = m->data;
        ev->len = m->len;
        sfp_header h;
        sfp_status st = sfp_header_decode(m->data, m->len, SFC_MAX_REPLY, &h);
        if (st == SFP_OK && (h.type != SFP_POSE_REPLY || h.length != m->len - SFP_HEADER_SIZE))
            st = h.type != SFP_POSE_REPLY ? SFP_UNKNOWN_TYPE : SFP_TRUNCATED;
        if (st == SFP_OK)
            st = sfp_decode_pose_reply(m->data + SFP_HEADER_SIZE, h.length, &ev->pose);
        if (st != SFP_OK) {
            memset(&ev->pose, 0, sizeof ev->pose);
            return sfc_fail(err, SFC_ERR_PROTOCOL, "pose frame from the session: %s",
                            sfp_status_message(st));
        }
        ev->seq = h.request_id;
        return SFC_OK;
    }
    ev->kind = SFC_EVENT_JSON;
    ev->data = m->data;
    ev->len = m->len;
    if (scan_top_level((const char *)m->data, m->len, ev) != 0 || !ev->type[0])
        return sfc_fail(err, SFC_ERR_PROTOCOL, "a session message that is not a JSON object "
                        "with a \"type\"");
    return SFC_OK;
}

static void closed_event(sfc_session *s, sfc_event *ev)
{
    ev->kind = SFC_EVENT_CLOSED;
    ev->close_code = s->close_seen ? s->close_code : 0;
    snprintf(ev->type, sizeof ev->type, "closed");
}

sfc_code sfc_session_next_event(sfc_session *s, int timeout_ms, sfc_event *ev, sfc_error *err)
{
    memset(ev, 0, sizeof *ev);
    ev->seq = -1;
    int64_t deadline = sfc_now_ms() + (timeout_ms < 0 ? s->sock.timeout_ms : timeout_ms);
    for (;;) {
        if (s->head) {
            queued_msg *m = s->head;
            if (!(s->head = m->next))
                s->tail = NULL;
            sfc_code rc = make_event(m, ev, err);
            if (rc != SFC_OK)
                sfc_event_free(ev);
            return rc;
        }
        if (s->failed)
            return sfc_fail(err, SFC_ERR_NOMEM, "out of memory for a message");
        if (s->broken)
            return sfc_fail(err, SFC_ERR_PROTOCOL, "the server's WebSocket stream is broken");
        if (s->eof || (s->close_seen && !wslay_event_want_write(s->ctx))) {
            closed_event(s, ev);
            return SFC_OK;
        }
        /* Frames from bytes already here, then wait for more. */
        if (s->in_off < s->in_len && !s->close_seen) {
            uint16_t code = 0;
            const char *why = NULL;
            if (read_frames(s, &code, &why) != 0)
                return broken(s, code, why, err);
            sfc_code rc = flush(s, deadline, err); /* pongs, the close reply */
            if (rc != SFC_OK && !s->close_seen)
                return rc;
            if (s->head || s->failed || s->close_seen)
                continue;
        }
        if (s->in_off == s->in_len)
            s->in_off = s->in_len = 0;
        size_t got;
        sfc_code rc = sfc_sock_recv(&s->sock, s->in + s->in_len, RECV_CHUNK - s->in_len, &got,
                                    deadline, err);
        if (rc != SFC_OK)
            return rc;
        if (got == 0)
            s->eof = 1;
        s->in_len += got;
    }
}

void sfc_event_free(sfc_event *ev)
{
    if (ev->kind == SFC_EVENT_POSE)
        sfp_pose_reply_free(&ev->pose);
    free(ev->storage_);
    memset(ev, 0, sizeof *ev);
}

void sfc_session_close(sfc_session *s)
{
    if (!s)
        return;
    if (s->sock.fd >= 0 && !s->eof && wslay_event_get_write_enabled(s->ctx) &&
        !wslay_event_get_close_sent(s->ctx)) {
        wslay_event_queue_close(s->ctx, WSLAY_CODE_NORMAL_CLOSURE, NULL, 0);
        sfc_error ignored;
        flush(s, sfc_now_ms() + 1000, &ignored);
    }
    for (queued_msg *m = s->head, *next; m; m = next) {
        next = m->next;
        free(m);
    }
    free(s->msg);
    if (s->ctx)
        wslay_event_context_free(s->ctx);
    sfc_sock_close(&s->sock);
    free(s->in);
    free(s);
}

/* ---- HTTP side ---- */

sfc_code sfc_session_create(sfc_client *c, const char *character, char id[SFC_SESSION_ID_SIZE],
                            sfc_error *err)
{
    id[0] = 0;
    if (sfc_client_transport(c) != SFC_HTTP)
        return sfc_fail(err, SFC_ERR_INVALID, "sessions are created over HTTP");
    json_t *req = json_pack("{s:s}", "character", character ? character : "");
    char *body = req ? json_dumps(req, JSON_COMPACT) : NULL;
    json_decref(req);
    if (!body)
        return sfc_fail(err, SFC_ERR_NOMEM, "out of memory");
    sfp_buf b = {0};
    sfc_http_write_request(&b, "POST", "/v1/sessions", c->host, "application/json",
                           "application/json", body, strlen(body));
    free(body);
    sfc_http_response r = {0};
    int64_t deadline = sfc_now_ms() + c->timeout_ms;
    sfc_code rc = b.failed ? sfc_fail(err, SFC_ERR_NOMEM, "out of memory") : SFC_OK;
    if (rc == SFC_OK && c->fd < 0)
        rc = sfc_sock_connect(c, deadline, err);
    if (rc == SFC_OK)
        rc = sfc_http_call(c, &b, &r, deadline, err);
    sfp_buf_free(&b);
    if (rc != SFC_OK)
        return rc;
    if (r.status != 201) {
        rc = sfc_http_error(&r, err);
    } else {
        json_t *doc = json_loadb((const char *)r.body, r.body_len, 0, NULL);
        const char *sid = json_string_value(json_object_get(doc, "id"));
        if (!sid || strlen(sid) >= SFC_SESSION_ID_SIZE)
            rc = sfc_fail(err, SFC_ERR_PROTOCOL, "the 201 reply names no session id");
        else
            snprintf(id, SFC_SESSION_ID_SIZE, "%s", sid);
        json_decref(doc);
    }
    sfc_http_response_free(&r);
    return rc;
}
