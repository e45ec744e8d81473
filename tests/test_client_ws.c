/* The C client's WebSocket frame reader (client_c/lib/sfc_session.c) against a
 * scripted server on a loopback ephemeral port: fragmented and split
 * messages, pings answered with pongs, the close handshake and its code,
 * and the protocol errors a client must close for (RFC 6455: 1002 for a
 * masked frame or reserved bits, 1007 for text that is not UTF-8); plus the
 * UTF-8 check itself. */
#include <netinet/in.h>
#include <openssl/evp.h>
#include <openssl/sha.h>
#include <pthread.h>
#include <stdarg.h>
#include <stddef.h>
#include <setjmp.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include <cmocka.h>

#include "sfc_internal.h"
#include "sketchface_client.h"

/* ---- the scripted server ---- */

typedef struct script {
    int lfd, port;
    const unsigned char *bytes; /* sent after the 101, in pieces of `piece` bytes */
    size_t len, piece;
    unsigned char got[512];     /* the client's frames, unmasked, as opcode + payload */
    size_t got_len;
    int got_ops[8], n_ops;
} script;

static void read_head(int fd, char *buf, size_t cap)
{
    size_t n = 0;
    while (n + 1 < cap) {
        ssize_t r = read(fd, buf + n, 1);
        if (r <= 0)
            break;
        n++;
        buf[n] = 0;
        if (n >= 4 && !memcmp(buf + n - 4, "\r\n\r\n", 4))
            break;
    }
}

static int read_full(int fd, unsigned char *p, size_t n)
{
    for (size_t got = 0; got < n;) {
        ssize_t r = read(fd, p + got, n - got);
        if (r <= 0)
            return -1;
        got += (size_t)r;
    }
    return 0;
}

static void *serve(void *arg)
{
    script *sc = arg;
    int fd = accept(sc->lfd, NULL, NULL);
    char head[4096] = "";
    read_head(fd, head, sizeof head);
    char key[64] = "";
    const char *k = strstr(head, "Sec-WebSocket-Key: ");
    if (k)
        sscanf(k + 19, "%63[^\r]", key);
    char joined[128];
    snprintf(joined, sizeof joined, "%s258EAFA5-E914-47DA-95CA-C5AB0DC85B11", key);
    unsigned char digest[SHA_DIGEST_LENGTH];
    SHA1((const unsigned char *)joined, strlen(joined), digest);
    char accept_b64[64];
    EVP_EncodeBlock((unsigned char *)accept_b64, digest, sizeof digest);
    char reply[256];
    int n = snprintf(reply, sizeof reply, "HTTP/1.1 101 Switching Protocols\r\nUpgrade: websocket\r\n"
                     "Connection: Upgrade\r\nSec-WebSocket-Accept: %s\r\n\r\n", accept_b64);
    if (write(fd, reply, (size_t)n) != n)
        goto out;
    for (size_t off = 0; off < sc->len; off += sc->piece) {
        size_t m = sc->len - off < sc->piece ? sc->len - off : sc->piece;
        if (write(fd, sc->bytes + off, m) != (ssize_t)m)
            goto out;
        nanosleep(&(struct timespec){.tv_nsec = 2000000}, NULL); /* separate reads */
    }
    /* The client's frames until it closes (or goes). */
    for (;;) {
        unsigned char h[14];
        if (read_full(fd, h, 2) != 0)
            break;
        size_t len = h[1] & 0x7f;
        if (len == 126) {
            if (read_full(fd, h + 2, 2) != 0)
                break;
            len = (size_t)h[2] << 8 | h[3];
        } else if (len == 127) {
            break; /* not in these scripts */
        }
        unsigned char mask[4], payload[256];
        if (!(h[1] & 0x80) || len > sizeof payload || read_full(fd, mask, 4) != 0 ||
            read_full(fd, payload, len) != 0)
            break;
        for (size_t i = 0; i < len; i++)
            payload[i] ^= mask[i % 4];
        if (sc->n_ops < 8)
            sc->got_ops[sc->n_ops++] = h[0] & 0x0f;
        if (sc->got_len + len <= sizeof sc->got) {
            memcpy(sc->got + sc->got_len, payload, len);
            sc->got_len += len;
        }
        if ((h[0] & 0x0f) == 8)
            break;
    }
out:
    close(fd);
    return NULL;
}

static sfc_session *start(script *sc, pthread_t *t, const void *bytes, size_t len, size_t piece)
{
    sc->lfd = socket(AF_INET, SOCK_STREAM, 0);
    struct sockaddr_in a = {.sin_family = AF_INET, .sin_addr.s_addr = htonl(INADDR_LOOPBACK)};
    socklen_t al = sizeof a;
    assert_int_equal(bind(sc->lfd, (struct sockaddr *)&a, sizeof a), 0);
    assert_int_equal(listen(sc->lfd, 1), 0);
    getsockname(sc->lfd, (struct sockaddr *)&a, &al);
    sc->port = ntohs(a.sin_port);
    sc->bytes = bytes;
    sc->len = len;
    sc->piece = piece;
    assert_int_equal(pthread_create(t, NULL, serve, sc), 0);
    sfc_error err;
    sfc_session_options o = {.timeout_ms = 5000};
    sfc_session *s = sfc_session_join("127.0.0.1", sc->port, "test", &o, &err);
    assert_non_null(s);
    return s;
}

static void finish(script *sc, pthread_t t, sfc_session *s)
{
    sfc_session_close(s);
    pthread_join(t, NULL);
    close(sc->lfd);
}

/* Append a server frame (unmasked). */
static size_t frame(unsigned char *out, unsigned b0, const void *payload, size_t len)
{
    size_t h = 2;
    out[0] = (unsigned char)b0;
    if (len < 126) {
        out[1] = (unsigned char)len;
    } else {
        out[1] = 126;
        out[2] = (unsigned char)(len >> 8);
        out[3] = (unsigned char)len;
        h = 4;
    }
    memcpy(out + h, payload, len);
    return h + len;
}

static void next(sfc_session *s, sfc_event *ev, sfc_code want)
{
    sfc_error err;
    sfc_code rc = sfc_session_next_event(s, 3000, ev, &err);
    if (rc != want)
        fail_msg("next_event: %d (%s), expected %d", rc, rc != SFC_OK ? err.message : "", want);
}

/* ---- the tests ---- */

static void test_messages_fragments_and_ping(void **state)
{
    (void)state;
    static unsigned char big[40000];
    for (size_t i = 0; i < sizeof big; i++)
        big[i] = (unsigned char)(i * 7);
    unsigned char *w = malloc(sizeof big + 512), *p = w;
    /* A text message in three fragments with a ping between them. */
    p += frame(p, 0x01, "{\"type\": \"st", 12);
    p += frame(p, 0x89, "hi", 2);
    p += frame(p, 0x00, "ate\", \"seq\": ", 13);
    p += frame(p, 0x80, "42}", 3);
    /* A 40 KB binary frame that is no pose frame: a protocol error event,
     * the next message still arrives. */
    p[0] = 0x82;
    p[1] = 127;
    for (int i = 0; i < 8; i++)
        p[2 + i] = (unsigned char)((uint64_t)sizeof big >> (56 - 8 * i));
    memcpy(p + 10, big, sizeof big);
    p += 10 + sizeof big;
    p += frame(p, 0x81, "{\"type\":\"ack\",\"seq\":7,\"x\":\"h\xc3\xa9\"}", 32);
    /* Escaped quotes and backslashes before the keys that route it. */
    static const char escaped[] = "{\"s\":\"q\\\\\\\"}\",\"t\":[1,{\"u\":\"\\\\\"}],\"type\":\"error\",\"status\":409}";
    p += frame(p, 0x81, escaped, sizeof escaped - 1);
    p += frame(p, 0x88, "\x03\xe9" "bye", 5); /* 1001 */
    script sc = {0};
    pthread_t t;
    sfc_session *s = start(&sc, &t, w, (size_t)(p - w), 1000);
    sfc_event ev;
    next(s, &ev, SFC_OK);
    assert_int_equal(ev.kind, SFC_EVENT_JSON);
    assert_string_equal(ev.type, "state");
    assert_int_equal(ev.seq, 42);
    assert_int_equal(ev.len, 28);
    assert_memory_equal(ev.data, "{\"type\": \"state\", \"seq\": 42}", 28);
    sfc_event_free(&ev);
    next(s, &ev, SFC_ERR_PROTOCOL); /* the binary message is no SFP pose reply */
    next(s, &ev, SFC_OK);
    assert_string_equal(ev.type, "ack");
    assert_int_equal(ev.seq, 7);
    sfc_event_free(&ev);
    next(s, &ev, SFC_OK);
    assert_string_equal(ev.type, "error");
    assert_int_equal(ev.status, 409);
    sfc_event_free(&ev);
    next(s, &ev, SFC_OK);
    assert_int_equal(ev.kind, SFC_EVENT_CLOSED);
    assert_int_equal(ev.close_code, 1001);
    sfc_event_free(&ev);
    finish(&sc, t, s);
    /* The ping's pong (its payload), then the close echoed with the code. */
    assert_int_equal(sc.n_ops, 2);
    assert_int_equal(sc.got_ops[0], 0xA);
    assert_int_equal(sc.got_ops[1], 0x8);
    assert_int_equal(sc.got_len, 4);
    assert_memory_equal(sc.got, "hi\x03\xe9", 4);
    free(w);
}

/* A protocol error: the call fails, the client closes with code. */
static void expect_broken(const unsigned char *bytes, size_t len, int code)
{
    script sc = {0};
    pthread_t t;
    sfc_session *s = start(&sc, &t, bytes, len, len);
    sfc_event ev;
    next(s, &ev, SFC_ERR_PROTOCOL);
    next(s, &ev, SFC_ERR_PROTOCOL); /* and stays broken */
    finish(&sc, t, s);
    assert_int_equal(sc.n_ops, 1);
    assert_int_equal(sc.got_ops[0], 0x8);
    assert_int_equal(sc.got_len, 2);
    assert_int_equal(sc.got[0] << 8 | sc.got[1], code);
}

static void test_protocol_errors(void **state)
{
    (void)state;
    unsigned char b[64];
    size_t n = frame(b, 0x81, "{\"type\":\"x\",\"s\":\"\xc3\x28\"}", 22); /* invalid UTF-8 */
    expect_broken(b, n, 1007);
    n = frame(b, 0x81, "{}", 2);
    b[1] |= 0x80; /* masked: only clients mask */
    expect_broken(b, n, 1002);
    n = frame(b, 0xC1, "{}", 2); /* RSV1 without an extension */
    expect_broken(b, n, 1002);
    n = frame(b, 0x80, "{}", 2); /* a continuation of nothing */
    expect_broken(b, n, 1002);
    n = frame(b, 0x09, "x", 1); /* a fragmented ping */
    expect_broken(b, n, 1002);
    n = frame(b, 0x01, "{", 1);
    n += frame(b + n, 0x81, "}", 1); /* a new message inside a fragmented one */
    expect_broken(b, n, 1002);
    n = frame(b, 0x88, "\x03", 1); /* a close with a one-byte payload */
    expect_broken(b, n, 1002);
}

static void test_utf8(void **state)
{
    (void)state;
    static const struct {
        const char *s;
        int ok;
    } cases[] = {
        {"plain ASCII, longer than one word", 1},
        {"caf\xc3\xa9 \xe2\x82\xac \xf0\x9f\x98\x80 and more ascii after it", 1},
        {"\xc0\xaf", 0},             /* overlong '/' */
        {"\xe0\x80\xaf", 0},         /* overlong, three bytes */
        {"\xed\xa0\x80", 0},         /* a surrogate */
        {"\xf4\x90\x80\x80", 0},     /* past U+10FFFF */
        {"\xf4\x8f\xbf\xbf", 1},     /* U+10FFFF */
        {"abcdefgh\xe2\x82", 0},     /* truncated at the end */
        {"abcdefg\x80", 0},          /* a lone continuation byte */
        {"\xff", 0},
    };
    for (size_t i = 0; i < sizeof cases / sizeof *cases; i++)
        if (sfc_utf8_valid((const unsigned char *)cases[i].s, strlen(cases[i].s)) != cases[i].ok)
            fail_msg("case %zu", i);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_messages_fragments_and_ping),
        cmocka_unit_test(test_protocol_errors),
        cmocka_unit_test(test_utf8),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
