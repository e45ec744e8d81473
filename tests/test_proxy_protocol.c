/* The PROXY protocol header parser (server/net/proxy_protocol.h): both
 * versions' addresses, LOCAL and UNKNOWN (the balancer's own health
 * checks), every prefix of a valid header asking for more, and the
 * refusals: no header, a v1 line too long or not CRLF-ended, bad
 * addresses or ports, v2 of another version or command, a v2 address
 * block shorter than its family's, a v2 header past the cap; nothing yet
 * (no buffer) waits. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <arpa/inet.h>
#include <string.h>

#include "proxy_protocol.h"

static int parse(const void *data, size_t n, sf_proxy_header *h)
{
    const char *why;
    int r = sf_proxy_header_parse(data, n, h, &why);
    if (r < 0)
        assert_true(why[0]); /* always a reason */
    return r;
}

/* Every proper prefix of a valid header wants more. */
static void assert_prefixes_wait(const unsigned char *data, size_t n)
{
    sf_proxy_header h;
    for (size_t k = 0; k < n; k++)
        assert_int_equal(parse(data, k, &h), 0);
}

static void test_v1(void **state)
{
    (void)state;
    sf_proxy_header h;
    const char *line = "PROXY TCP4 10.1.2.3 127.0.0.1 40000 8080\r\nGET / HTTP/1.1\r\n";
    size_t head = strlen("PROXY TCP4 10.1.2.3 127.0.0.1 40000 8080\r\n");
    assert_int_equal(parse(line, strlen(line), &h), 1);
    assert_int_equal(h.size, head);
    assert_int_equal(h.local, 0);
    assert_int_equal(h.addr_len, 4);
    assert_memory_equal(h.addr, ((unsigned char[]){10, 1, 2, 3}), 4);
    assert_prefixes_wait((const unsigned char *)line, head);
    /* Nothing read yet, not even a buffer: wait (it passed NULL to memcmp,
     * which UBSan caught under CI's ASan run). */
    assert_int_equal(parse(NULL, 0, &h), 0);
    const char *six = "PROXY TCP6 2001:db8::7 ::1 1 2\r\n";
    assert_int_equal(parse(six, strlen(six), &h), 1);
    unsigned char want[16];
    inet_pton(AF_INET6, "2001:db8::7", want);
    assert_int_equal(h.addr_len, 16);
    assert_memory_equal(h.addr, want, 16);
    assert_int_equal(parse("PROXY UNKNOWN\r\n", 15, &h), 1);
    assert_true(h.local);
    assert_int_equal(h.size, 15);
    const char *unknown = "PROXY UNKNOWN ffff::1 ::1 1 2\r\n";
    assert_int_equal(parse(unknown, strlen(unknown), &h), 1);
    assert_true(h.local);
}

static void test_v1_refused(void **state)
{
    (void)state;
    sf_proxy_header h;
    const char *bad[] = {
        "GET / HTTP/1.1\r\n",                          /* no header */
        "PROXY TCP4 10.1.2.3 127.0.0.1 40000 8080\n",  /* bare LF */
        "PROXY UDP4 10.1.2.3 127.0.0.1 1 2\r\n",       /* not TCP */
        "PROXY TCP4 10.1.2.300 127.0.0.1 1 2\r\n",     /* not an address */
        "PROXY TCP4 ::1 127.0.0.1 1 2\r\n",            /* another family's */
        "PROXY TCP4 10.1.2.3 127.0.0.1 1 70000\r\n",   /* port */
        "PROXY TCP4 10.1.2.3 127.0.0.1 1\r\n",         /* fields missing */
        "PROXY TCP4 10.1.2.3 127.0.0.1 1 2 3\r\n",     /* one too many */
    };
    for (size_t i = 0; i < sizeof bad / sizeof *bad; i++)
        assert_int_equal(parse(bad[i], strlen(bad[i]), &h), -1);
    char longer[200];
    memset(longer, 'x', sizeof longer);
    memcpy(longer, "PROXY TCP4 ", 11);
    assert_int_equal(parse(longer, sizeof longer, &h), -1);
    assert_int_equal(parse(longer, 100, &h), 0); /* not too long yet */
}

static size_t v2(unsigned char *out, int command, int family, const unsigned char *addr,
                 size_t addr_len, size_t extra)
{
    static const unsigned char sig[12] = {0x0d, 0x0a, 0x0d, 0x0a, 0x00, 0x0d,
                                          0x0a, 0x51, 0x55, 0x49, 0x54, 0x0a};
    memcpy(out, sig, 12);
    out[12] = (unsigned char)(0x20 | command);
    out[13] = (unsigned char)(family << 4 | 1);
    size_t len = addr_len + extra;
    out[14] = (unsigned char)(len >> 8);
    out[15] = (unsigned char)len;
    memset(out + 16, 0, len);
    if (addr_len) /* a LOCAL header has none (addr NULL) */
        memcpy(out + 16, addr, addr_len);
    return 16 + len;
}

static void test_v2(void **state)
{
    (void)state;
    unsigned char buf[2048];
    sf_proxy_header h;
    /* TCP4: src, dst, sport, dport; with a TLV (SSL info) after them. */
    unsigned char a4[12] = {192, 168, 7, 9, 127, 0, 0, 1, 0x9c, 0x40, 0x1f, 0x90};
    size_t n = v2(buf, 1, 1, a4, sizeof a4, 20);
    assert_int_equal(parse(buf, n + 5, &h), 1);
    assert_int_equal(h.size, n);
    assert_int_equal(h.local, 0);
    assert_memory_equal(h.addr, a4, 4);
    assert_prefixes_wait(buf, n);
    /* TCP6. */
    unsigned char a6[36] = {0x20, 0x01, 0x0d, 0xb8, [15] = 5, [31] = 1};
    n = v2(buf, 1, 2, a6, sizeof a6, 0);
    assert_int_equal(parse(buf, n, &h), 1);
    assert_int_equal(h.addr_len, 16);
    assert_memory_equal(h.addr, a6, 16);
    /* LOCAL (a health check) and UNSPEC: the proxy's own. */
    n = v2(buf, 0, 1, a4, sizeof a4, 0);
    assert_int_equal(parse(buf, n, &h), 1);
    assert_true(h.local);
    n = v2(buf, 1, 0, NULL, 0, 0);
    assert_int_equal(parse(buf, n, &h), 1);
    assert_true(h.local);
    /* Refused: a short address block, another version or command, past the cap. */
    n = v2(buf, 1, 1, a4, 8, 0);
    assert_int_equal(parse(buf, n, &h), -1);
    n = v2(buf, 1, 1, a4, sizeof a4, 0);
    buf[12] = 0x11;
    assert_int_equal(parse(buf, n, &h), -1);
    buf[12] = 0x22;
    assert_int_equal(parse(buf, n, &h), -1);
    n = v2(buf, 1, 1, a4, sizeof a4, SF_PROXY_MAX_HEADER);
    assert_int_equal(parse(buf, 16, &h), -1); /* told by the length, before the rest */
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_v1),
        cmocka_unit_test(test_v1_refused),
        cmocka_unit_test(test_v2),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
