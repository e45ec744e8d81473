/* Percent-decoding and query parameters (server/http/http_request.h):
 * escapes of either case, bad and truncated escapes, the encoded NUL, '+'
 * in query strings only, the output's capacity, and sf_http_query_param on
 * hand-made requests (keys that are prefixes of others, empty values, a
 * query that is not NUL-terminated). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <stdlib.h>
#include <string.h>

#include "http_request.h"

/* Decode s (all of it) into a 64-byte buffer. */
static int decode(const char *s, int plus, char out[64])
{
    memset(out, 'X', 64);
    return sf_url_decode(s, strlen(s), out, 64, plus);
}

static void expect(const char *s, int plus, const char *want, size_t want_len)
{
    char out[64];
    int n = decode(s, plus, out);
    if (n != (int)want_len || memcmp(out, want, want_len) != 0 || out[want_len] != 0)
        fail_msg("\"%s\" (plus %d): got %d \"%.*s\", want %zu", s, plus, n, n < 0 ? 0 : n, out,
                 want_len);
}

static void expect_refused(const char *s, int plus)
{
    char out[64];
    int n = decode(s, plus, out);
    if (n != -1)
        fail_msg("\"%s\" (plus %d): got %d \"%.*s\", want -1", s, plus, n, n < 0 ? 0 : n, out);
}

static void test_plain_text_passes(void **state)
{
    (void)state;
    expect("", 0, "", 0);
    expect("abc", 0, "abc", 3);
    expect("/v1/characters/ict-generic", 0, "/v1/characters/ict-generic", 26);
    expect("a~b-c_d.e", 1, "a~b-c_d.e", 9);
    /* Bytes above 0x7f (UTF-8 sent raw) are copied. */
    expect("caf\xc3\xa9", 0, "caf\xc3\xa9", 5);
}

static void test_escapes(void **state)
{
    (void)state;
    expect("%41", 0, "A", 1);
    expect("a%20b", 0, "a b", 3);
    expect("%41%42%43", 0, "ABC", 3);
    /* Hex digits of either case. */
    expect("%4a%4A%4b%4B", 0, "JJKK", 4);
    expect("%c3%A9", 0, "\xc3\xa9", 2);
    expect("%ff%FF%7f", 0, "\xff\xff\x7f", 3);
    expect("%01%0a%0A%10", 0, "\x01\n\n\x10", 4);
    /* Decoded once only: %25 is '%', never the start of another escape. */
    expect("%2541", 0, "%41", 3);
    expect("%25%25", 0, "%%", 2);
    /* Separators and dots come out literally; the callers judge them. */
    expect("%2F%2e%2E%2f", 0, "/../", 4);
    expect("%26%3D%3f%23", 1, "&=?#", 4);
    /* An escape at the very end. */
    expect("ab%21", 0, "ab!", 3);
}

static void test_bad_escapes(void **state)
{
    (void)state;
    expect_refused("%", 0);
    expect_refused("%4", 0);
    expect_refused("a%", 0);
    expect_refused("ab%4", 0);
    expect_refused("%%41", 0);
    expect_refused("%g1", 0);
    expect_refused("%1g", 0);
    expect_refused("%G1", 0);
    expect_refused("% 1", 0);
    expect_refused("%1 ", 0);
    expect_refused("%-1", 0);
    expect_refused("%+1", 1);
    expect_refused("%0x", 0);
    expect_refused("abc%zzdef", 0);
    expect_refused("%41%4", 0);
}

static void test_encoded_nul_refused(void **state)
{
    (void)state;
    expect_refused("%00", 0);
    expect_refused("%00", 1);
    expect_refused("abc%00", 0);
    expect_refused("%00abc", 0);
    expect_refused("a%00.obj", 0);
    /* Escapes next to zero are fine. */
    expect("%01%10", 0, "\x01\x10", 2);
}

static void test_plus(void **state)
{
    (void)state;
    expect("a+b", 1, "a b", 3);
    expect("a+b", 0, "a+b", 3);
    expect("+++", 1, "   ", 3);
    expect("+++", 0, "+++", 3);
    /* An encoded plus is a plus in either mode. */
    expect("a%2Bb", 1, "a+b", 3);
    expect("a%2bb", 0, "a+b", 3);
    expect("%2B+", 1, "+ ", 2);
}

static void test_length_is_honoured(void **state)
{
    (void)state;
    char out[16];
    /* n stops the input, whatever follows. */
    assert_int_equal(sf_url_decode("abcdef", 3, out, sizeof out, 0), 3);
    assert_string_equal(out, "abc");
    assert_int_equal(sf_url_decode("%41%42", 3, out, sizeof out, 0), 1);
    assert_string_equal(out, "A");
    /* An escape cut by n is truncated, not completed from beyond n. */
    assert_int_equal(sf_url_decode("%41", 2, out, sizeof out, 0), -1);
    assert_int_equal(sf_url_decode("%41", 1, out, sizeof out, 0), -1);
    assert_int_equal(sf_url_decode("x%41", 3, out, sizeof out, 0), -1);
    /* Input without a terminating NUL (exactly sized, so ASan sees any
     * read beyond it). */
    char *raw = malloc(3);
    memcpy(raw, "%7e", 3);
    assert_int_equal(sf_url_decode(raw, 3, out, sizeof out, 0), 1);
    assert_string_equal(out, "~");
    memcpy(raw, "ab%", 3);
    assert_int_equal(sf_url_decode(raw, 3, out, sizeof out, 0), -1);
    memcpy(raw, "a%4", 3);
    assert_int_equal(sf_url_decode(raw, 3, out, sizeof out, 0), -1);
    free(raw);
    /* Nothing to decode. */
    assert_int_equal(sf_url_decode("", 0, out, sizeof out, 1), 0);
    assert_string_equal(out, "");
}

/* cap counts the NUL: n decoded bytes need n + 1; no byte is written
 * beyond cap (exactly sized heap buffers, under ASan). */
static void test_capacity(void **state)
{
    (void)state;
    char *out = malloc(4);
    assert_int_equal(sf_url_decode("abc", 3, out, 4, 0), 3);
    assert_string_equal(out, "abc");
    assert_int_equal(sf_url_decode("abcd", 4, out, 4, 0), -1);
    assert_int_equal(sf_url_decode("%41%42%43", 9, out, 4, 0), 3);
    assert_string_equal(out, "ABC");
    assert_int_equal(sf_url_decode("%41%42%43%44", 12, out, 4, 0), -1);
    assert_int_equal(sf_url_decode("+++", 3, out, 4, 1), 3);
    assert_int_equal(sf_url_decode("++++", 4, out, 4, 1), -1);
    free(out);
    char one[1];
    assert_int_equal(sf_url_decode("", 0, one, 1, 0), 0);
    assert_int_equal(one[0], 0);
    assert_int_equal(sf_url_decode("a", 1, one, 1, 0), -1);
    /* A long input into a small buffer. */
    char big[4096], small[32];
    memset(big, 'z', sizeof big);
    assert_int_equal(sf_url_decode(big, sizeof big, small, sizeof small, 0), -1);
    assert_int_equal(sf_url_decode(big, sizeof small - 1, small, sizeof small, 0), 31);
}

/* A request with only a query (len bytes of q; NULL: none). */
static sf_http_request with_query(const char *q, size_t len)
{
    sf_http_request r;
    memset(&r, 0, sizeof r);
    r.query = q;
    r.query_len = len;
    return r;
}

static int param(const char *query, const char *key, char *out, size_t cap)
{
    sf_http_request r = with_query(query, query ? strlen(query) : 0);
    memset(out, 'X', cap);
    return sf_http_query_param(&r, key, out, cap);
}

static void test_query_params(void **state)
{
    (void)state;
    char v[32];
    assert_int_equal(param("fps=30&mesh=stream", "fps", v, sizeof v), 1);
    assert_string_equal(v, "30");
    assert_int_equal(param("fps=30&mesh=stream", "mesh", v, sizeof v), 1);
    assert_string_equal(v, "stream");
    assert_int_equal(param("fps=30&mesh=stream", "pose", v, sizeof v), 0);
    /* No query at all, an empty one. */
    assert_int_equal(param(NULL, "fps", v, sizeof v), 0);
    assert_int_equal(param("", "fps", v, sizeof v), 0);
    /* Values are decoded, '+' as a space. */
    assert_int_equal(param("name=Ada+Lovelace%21", "name", v, sizeof v), 1);
    assert_string_equal(v, "Ada Lovelace!");
    assert_int_equal(param("name=a%2Bb", "name", v, sizeof v), 1);
    assert_string_equal(v, "a+b");
    /* An '=' inside the value belongs to it. */
    assert_int_equal(param("name=a=b", "name", v, sizeof v), 1);
    assert_string_equal(v, "a=b");
    /* An empty value is present; a key without '=' is not. */
    assert_int_equal(param("fps=&mesh=full", "fps", v, sizeof v), 1);
    assert_string_equal(v, "");
    assert_int_equal(param("fps&mesh=full", "fps", v, sizeof v), 0);
    assert_int_equal(param("fps", "fps", v, sizeof v), 0);
    /* The first of repeated keys. */
    assert_int_equal(param("fps=1&fps=2", "fps", v, sizeof v), 1);
    assert_string_equal(v, "1");
    /* Empty pairs are skipped. */
    assert_int_equal(param("&&fps=5&&", "fps", v, sizeof v), 1);
    assert_string_equal(v, "5");
}

static void test_query_keys_match_whole(void **state)
{
    (void)state;
    char v[32];
    /* Neither a key ending in ours nor one starting with it. */
    assert_int_equal(param("xfps=1", "fps", v, sizeof v), 0);
    assert_int_equal(param("fpsx=1", "fps", v, sizeof v), 0);
    assert_int_equal(param("fp=1", "fps", v, sizeof v), 0);
    assert_int_equal(param("fps=1", "fp", v, sizeof v), 0);
    assert_int_equal(param("xfps=1&fps=2", "fps", v, sizeof v), 1);
    assert_string_equal(v, "2");
    /* Keys are compared as sent: case matters, escapes are not decoded. */
    assert_int_equal(param("FPS=1", "fps", v, sizeof v), 0);
    assert_int_equal(param("f%70s=1", "fps", v, sizeof v), 0);
    /* A key inside another pair's value. */
    assert_int_equal(param("name=fps=3", "fps", v, sizeof v), 0);
}

static void test_query_malformed(void **state)
{
    (void)state;
    char v[32];
    assert_int_equal(param("name=%zz", "name", v, sizeof v), -1);
    assert_int_equal(param("name=%00", "name", v, sizeof v), -1);
    assert_int_equal(param("name=abc%2", "name", v, sizeof v), -1);
    /* Only the pair asked for is decoded. */
    assert_int_equal(param("name=%zz&fps=24", "fps", v, sizeof v), 1);
    assert_string_equal(v, "24");
    /* A value too long for out. */
    char small[4];
    assert_int_equal(param("mesh=stream", "mesh", small, sizeof small), -1);
    assert_int_equal(param("mesh=abc", "mesh", small, sizeof small), 1);
    assert_string_equal(small, "abc");
}

/* The query is part of the request target: query_len ends it, not a NUL. */
static void test_query_length_is_honoured(void **state)
{
    (void)state;
    char v[32];
    const char *target = "fps=30&mesh=stream HTTP/1.1";
    sf_http_request r = with_query(target, 18);
    assert_int_equal(sf_http_query_param(&r, "mesh", v, sizeof v), 1);
    assert_string_equal(v, "stream");
    r = with_query(target, 16);
    assert_int_equal(sf_http_query_param(&r, "mesh", v, sizeof v), 1);
    assert_string_equal(v, "stre");
    r = with_query(target, 11);
    assert_int_equal(sf_http_query_param(&r, "mesh", v, sizeof v), 0);
    r = with_query(target, 6);
    assert_int_equal(sf_http_query_param(&r, "fps", v, sizeof v), 1);
    assert_string_equal(v, "30");
    r = with_query(target, 3);
    assert_int_equal(sf_http_query_param(&r, "fps", v, sizeof v), 0);
    /* Exactly sized, without a NUL. */
    char *raw = malloc(8);
    memcpy(raw, "a=1&fps=", 8);
    r = with_query(raw, 8);
    assert_int_equal(sf_http_query_param(&r, "fps", v, sizeof v), 1);
    assert_string_equal(v, "");
    assert_int_equal(sf_http_query_param(&r, "a", v, sizeof v), 1);
    assert_string_equal(v, "1");
    assert_int_equal(sf_http_query_param(&r, "b", v, sizeof v), 0);
    free(raw);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_plain_text_passes),
        cmocka_unit_test(test_escapes),
        cmocka_unit_test(test_bad_escapes),
        cmocka_unit_test(test_encoded_nul_refused),
        cmocka_unit_test(test_plus),
        cmocka_unit_test(test_length_is_honoured),
        cmocka_unit_test(test_capacity),
        cmocka_unit_test(test_query_params),
        cmocka_unit_test(test_query_keys_match_whole),
        cmocka_unit_test(test_query_malformed),
        cmocka_unit_test(test_query_length_is_honoured),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
