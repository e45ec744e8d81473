/* The cross-origin policy (server/http/http_cors.h): the --cors-origin list
 * (exact entries only, "*", spaces around entries, empty entries, prefix
 * and suffix tricks such as http://a.com.evil), and sf_http_cors on
 * hand-made requests over a bare connection (no socket, no loop): no
 * Origin, the server's own origin, listed origins and the headers they
 * get, preflights, and the 403 for every other origin - including origins
 * that would inject header lines if echoed. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <http_parser.h>
#include <stdlib.h>
#include <string.h>

#include "http_cors.h"
#include "server.h"

static int listed(const char *list, const char *origin)
{
    return sf_cors_origin_listed(list, origin, strlen(origin));
}

static void test_exact_entries(void **state)
{
    (void)state;
    const char *list = "http://a.com";
    assert_true(listed(list, "http://a.com"));
    /* Prefix and suffix tricks. */
    assert_false(listed(list, "http://a.com.evil"));
    assert_false(listed(list, "http://a.com.evil.org"));
    assert_false(listed(list, "http://a.co"));
    assert_false(listed(list, "http://a.com:8080"));
    assert_false(listed(list, "http://a.com/"));
    assert_false(listed(list, "http://evil.a.com"));
    assert_false(listed(list, "http://evila.com"));
    assert_false(listed(list, "xhttp://a.com"));
    assert_false(listed(list, "https://a.com"));
    assert_false(listed(list, "http://a.com@evil.org"));
    /* The origin as sent, byte for byte. */
    assert_false(listed(list, "HTTP://A.COM"));
    assert_false(listed(list, " http://a.com"));
    assert_false(listed(list, "http://a.com "));
    assert_false(listed(list, ""));
    /* A listed entry longer than the origin. */
    assert_false(listed("http://a.com.evil", "http://a.com"));
    assert_false(listed("http://a.com:8080", "http://a.com"));
}

static void test_lists(void **state)
{
    (void)state;
    const char *list = "http://a.com, https://b.org:8443 ,http://c.net";
    assert_true(listed(list, "http://a.com"));
    assert_true(listed(list, "https://b.org:8443"));
    assert_true(listed(list, "http://c.net"));
    assert_false(listed(list, "https://b.org"));
    assert_false(listed(list, "http://a.com, https://b.org:8443"));
    assert_false(listed(list, "http://a.com,"));
    /* Spaces around entries and empty entries. */
    const char *spaced = "   http://a.com   ,,  , https://b.org  ,";
    assert_true(listed(spaced, "http://a.com"));
    assert_true(listed(spaced, "https://b.org"));
    assert_false(listed(spaced, ""));
    assert_false(listed(spaced, " "));
    /* No list, an empty list, a list of separators. */
    assert_false(listed(NULL, "http://a.com"));
    assert_false(listed("", "http://a.com"));
    assert_false(listed(" , ,, ", "http://a.com"));
    assert_false(listed(" , ,, ", ""));
    /* A long list: the last entry counts. */
    char big[4096];
    size_t n = 0;
    for (int i = 0; i < 100; i++)
        n += (size_t)snprintf(big + n, sizeof big - n, "http://host%d.example, ", i);
    snprintf(big + n, sizeof big - n, "http://last.example");
    assert_true(listed(big, "http://host0.example"));
    assert_true(listed(big, "http://host99.example"));
    assert_true(listed(big, "http://last.example"));
    assert_false(listed(big, "http://host100.example"));
    assert_false(listed(big, "http://host9.example.evil"));
}

static void test_star(void **state)
{
    (void)state;
    assert_true(listed("*", "http://anything.example"));
    assert_true(listed(" * ", "https://x.org:1"));
    assert_true(listed("http://a.com, *", "null"));
    assert_true(listed("*,http://a.com", "http://b.com"));
    /* "*" is a whole entry, never a pattern. */
    assert_false(listed("**", "http://a.com"));
    assert_false(listed("*.a.com", "http://x.a.com"));
    assert_false(listed("http://*.a.com", "http://x.a.com"));
    assert_true(listed("http://*.a.com", "http://*.a.com"));
    assert_false(listed("http://a.com*", "http://a.com.evil"));
}

/* The origin is len bytes, not a C string. */
static void test_length_is_honoured(void **state)
{
    (void)state;
    const char *buf = "http://a.com.evil";
    assert_true(sf_cors_origin_listed("http://a.com", buf, 12));
    assert_false(sf_cors_origin_listed("http://a.com", buf, 11));
    assert_false(sf_cors_origin_listed("http://a.com", buf, 13));
    assert_false(sf_cors_origin_listed("http://a.com", buf, 0));
    char *exact = malloc(12);
    memcpy(exact, "http://a.com", 12);
    assert_true(sf_cors_origin_listed("http://b.com, http://a.com", exact, 12));
    free(exact);
}

/* ---- sf_http_cors on a bare connection ---- */

static sf_server srv; /* zeroed: no access log, no loop, not draining */

static const char *own_list = "http://studio.example, https://tools.example:8443";

typedef struct exchange {
    sf_conn c;
    sf_http_request r;
} exchange;

/* A keep-alive request (method) with headers: name, value, ..., NULL. */
static void request(exchange *x, int method, ...)
{
    memset(x, 0, sizeof *x);
    x->c.srv = &srv;
    x->c.fd = -1;
    x->r.method = method;
    x->r.method_name = http_method_str((enum http_method)method);
    x->r.target = "/v1/characters";
    x->r.target_len = strlen(x->r.target);
    x->r.path = x->r.target;
    x->r.path_len = x->r.target_len;
    x->r.keep_alive = 1;
    va_list ap;
    va_start(ap, method);
    for (const char *name; (name = va_arg(ap, const char *));) {
        x->r.headers[x->r.n_headers].name = name;
        x->r.headers[x->r.n_headers++].value = va_arg(ap, const char *);
    }
    va_end(ap);
}

/* What the connection would send, as a C string ("" for nothing). */
static const char *written(exchange *x)
{
    sfp_put_u8(&x->c.out, 0);
    return (const char *)x->c.out.data;
}

static void done(exchange *x) { sfp_buf_free(&x->c.out); }

/* Not answered: routing goes on, with r->cors as given. */
static void expect_passed(exchange *x, const char *cors)
{
    assert_int_equal(sf_http_cors(&x->c, &x->r), 0);
    assert_string_equal(x->r.cors, cors);
    assert_int_equal(x->c.out.len, 0);
    done(x);
}

static void expect_forbidden(exchange *x)
{
    assert_int_equal(sf_http_cors(&x->c, &x->r), 1);
    const char *out = written(x);
    assert_true(strncmp(out, "HTTP/1.1 403 ", 13) == 0);
    assert_non_null(strstr(out, "origin not allowed"));
    assert_null(strstr(out, "Access-Control-Allow-Origin"));
    assert_string_equal(x->r.cors, "");
    done(x);
}

#define LISTED_CORS(o)                                                                  \
    "Access-Control-Allow-Origin: " o "\r\nVary: Origin\r\n"                            \
    "Access-Control-Expose-Headers: X-Sketchface-Component\r\n"

static void test_no_origin(void **state)
{
    (void)state;
    srv.cfg.cors_origins = own_list;
    exchange x;
    request(&x, HTTP_GET, "host", "localhost:8080", NULL);
    strcpy(x.r.cors, "stale");
    expect_passed(&x, "");
    /* An OPTIONS without an Origin is not a CORS preflight. */
    request(&x, HTTP_OPTIONS, "access-control-request-method", "POST", NULL);
    expect_passed(&x, "");
}

static void test_same_origin(void **state)
{
    (void)state;
    srv.cfg.cors_origins = NULL;
    exchange x;
    request(&x, HTTP_GET, "host", "localhost:8080", "origin", "http://localhost:8080", NULL);
    expect_passed(&x, "");
    request(&x, HTTP_POST, "origin", "https://localhost:8080", "host", "localhost:8080", NULL);
    expect_passed(&x, "");
    /* Host names compare case-insensitively. */
    request(&x, HTTP_GET, "host", "Face.Example", "origin", "http://face.example", NULL);
    expect_passed(&x, "");
    /* Not the same origin: another port, another scheme, a longer or
     * shorter host, no Host at all. */
    request(&x, HTTP_GET, "host", "localhost:8080", "origin", "http://localhost:8081", NULL);
    expect_forbidden(&x);
    request(&x, HTTP_GET, "host", "localhost:8080", "origin", "http://localhost", NULL);
    expect_forbidden(&x);
    request(&x, HTTP_GET, "host", "localhost:8080", "origin", "ftp://localhost:8080", NULL);
    expect_forbidden(&x);
    request(&x, HTTP_GET, "host", "localhost:8080", "origin", "localhost:8080", NULL);
    expect_forbidden(&x);
    request(&x, HTTP_GET, "host", "localhost:8080", "origin", "http://localhost:8080.evil", NULL);
    expect_forbidden(&x);
    request(&x, HTTP_GET, "host", "a.localhost:8080", "origin", "http://localhost:8080", NULL);
    expect_forbidden(&x);
    request(&x, HTTP_GET, "origin", "http://localhost:8080", NULL);
    expect_forbidden(&x);
    request(&x, HTTP_GET, "host", "", "origin", "http://", NULL);
    expect_forbidden(&x);
    request(&x, HTTP_GET, "host", "localhost", "origin", "null", NULL);
    expect_forbidden(&x);
}

static void test_listed_origins(void **state)
{
    (void)state;
    srv.cfg.cors_origins = own_list;
    exchange x;
    request(&x, HTTP_GET, "host", "localhost:8080", "origin", "http://studio.example", NULL);
    expect_passed(&x, LISTED_CORS("http://studio.example"));
    request(&x, HTTP_POST, "host", "localhost:8080", "origin", "https://tools.example:8443", NULL);
    expect_passed(&x, LISTED_CORS("https://tools.example:8443"));
    request(&x, HTTP_GET, "host", "localhost:8080", "origin", "http://studio.example.evil", NULL);
    expect_forbidden(&x);
    request(&x, HTTP_GET, "host", "localhost:8080", "origin", "https://tools.example", NULL);
    expect_forbidden(&x);
    request(&x, HTTP_DELETE, "host", "localhost:8080", "origin", "http://evil.example", NULL);
    expect_forbidden(&x);
    /* A WebSocket upgrade from another site is refused like any request. */
    request(&x, HTTP_GET, "host", "localhost:8080", "origin", "http://evil.example", "upgrade",
            "websocket", "connection", "Upgrade", NULL);
    expect_forbidden(&x);
    /* Listed and the server's own: the listed headers. */
    request(&x, HTTP_GET, "host", "studio.example", "origin", "http://studio.example", NULL);
    expect_passed(&x, LISTED_CORS("http://studio.example"));
}

/* "*" echoes the origin, so only an origin fit to echo is listed: no
 * spaces or control bytes (CR LF would start a header of the sender's
 * choosing), at most 200 bytes. */
static void test_star_and_unechoable_origins(void **state)
{
    (void)state;
    srv.cfg.cors_origins = "*";
    exchange x;
    request(&x, HTTP_GET, "host", "localhost:8080", "origin", "https://anyone.example", NULL);
    expect_passed(&x, LISTED_CORS("https://anyone.example"));
    static const char *const bad[] = {
        "http://a.com\r\nSet-Cookie: session=stolen",
        "http://a.com\nX-Injected: 1",
        "http://a.com\rX: 1",
        "http://a .com",
        "http://a.com\t",
        "http://a.com\x7f",
        "http://a.com\x01",
    };
    for (size_t i = 0; i < sizeof bad / sizeof *bad; i++) {
        request(&x, HTTP_GET, "host", "localhost:8080", "origin", bad[i], NULL);
        assert_int_equal(sf_http_cors(&x.c, &x.r), 1);
        const char *out = written(&x);
        if (strncmp(out, "HTTP/1.1 403 ", 13) != 0 || strstr(out, "Set-Cookie") ||
            strstr(out, "X-Injected") || strstr(out, "Access-Control-Allow-Origin"))
            fail_msg("origin %zu: %s", i, out);
        done(&x);
    }
    /* 200 bytes are fine, 201 are not. */
    char origin[202];
    memcpy(origin, "http://", 7);
    memset(origin + 7, 'a', sizeof origin - 7);
    origin[200] = 0;
    request(&x, HTTP_GET, "host", "localhost:8080", "origin", origin, NULL);
    assert_int_equal(sf_http_cors(&x.c, &x.r), 0);
    assert_non_null(strstr(x.r.cors, origin));
    done(&x);
    origin[200] = 'a';
    origin[201] = 0;
    request(&x, HTTP_GET, "host", "localhost:8080", "origin", origin, NULL);
    expect_forbidden(&x);
    /* Unechoable but the server's own origin: served, nothing echoed. */
    request(&x, HTTP_GET, "host", origin + 7, "origin", origin, NULL);
    expect_passed(&x, "");
    /* A high byte is echoable (not a control byte). */
    request(&x, HTTP_GET, "host", "localhost:8080", "origin", "http://caf\xc3\xa9.example", NULL);
    expect_passed(&x, LISTED_CORS("http://caf\xc3\xa9.example"));
}

static void test_preflights(void **state)
{
    (void)state;
    srv.cfg.cors_origins = own_list;
    exchange x;
    request(&x, HTTP_OPTIONS, "host", "localhost:8080", "origin", "http://studio.example",
            "access-control-request-method", "POST", "access-control-request-headers",
            "content-type", NULL);
    assert_int_equal(sf_http_cors(&x.c, &x.r), 1);
    const char *out = written(&x);
    assert_true(strncmp(out, "HTTP/1.1 204 ", 13) == 0);
    assert_non_null(strstr(out, "\r\nAccess-Control-Allow-Methods: GET, HEAD, POST, PUT, DELETE\r\n"));
    assert_non_null(strstr(out, "\r\nAccess-Control-Allow-Headers: Content-Type, Accept, Authorization\r\n"));
    assert_non_null(strstr(out, "\r\nAccess-Control-Max-Age: 600\r\n"));
    assert_non_null(strstr(out, "\r\nAccess-Control-Allow-Origin: http://studio.example\r\n"));
    assert_non_null(strstr(out, "\r\nContent-Length: 0\r\n"));
    done(&x);
    /* The server's own origin: a 204 without an allow-origin header. */
    request(&x, HTTP_OPTIONS, "host", "localhost:8080", "origin", "http://localhost:8080",
            "access-control-request-method", "DELETE", NULL);
    assert_int_equal(sf_http_cors(&x.c, &x.r), 1);
    out = written(&x);
    assert_true(strncmp(out, "HTTP/1.1 204 ", 13) == 0);
    assert_null(strstr(out, "Access-Control-Allow-Origin"));
    done(&x);
    /* Another origin's preflight is refused. */
    request(&x, HTTP_OPTIONS, "host", "localhost:8080", "origin", "http://evil.example",
            "access-control-request-method", "POST", NULL);
    expect_forbidden(&x);
    /* OPTIONS without Access-Control-Request-Method is routed like any
     * request; so is a GET that carries one. */
    request(&x, HTTP_OPTIONS, "host", "localhost:8080", "origin", "http://studio.example", NULL);
    expect_passed(&x, LISTED_CORS("http://studio.example"));
    request(&x, HTTP_GET, "host", "localhost:8080", "origin", "http://studio.example",
            "access-control-request-method", "POST", NULL);
    expect_passed(&x, LISTED_CORS("http://studio.example"));
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_exact_entries),
        cmocka_unit_test(test_lists),
        cmocka_unit_test(test_star),
        cmocka_unit_test(test_length_is_honoured),
        cmocka_unit_test(test_no_origin),
        cmocka_unit_test(test_same_origin),
        cmocka_unit_test(test_listed_origins),
        cmocka_unit_test(test_star_and_unechoable_origins),
        cmocka_unit_test(test_preflights),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
