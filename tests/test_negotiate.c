/* Content negotiation (server/http/http_negotiate.h): which offered media
 * type an Accept header picks - q-values, wildcards and their specificity,
 * q=0, ties, whitespace and case, and malformed headers - and the
 * Content-Type check. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "http_negotiate.h"

/* The mesh routes' offers, in the server's order of preference. */
static const char *const mesh_offers[] = {"model/gltf-binary", "model/obj", "application/x-draco",
                                          "application/octet-stream"};
#define N_MESH 4

static int pick(const char *accept) { return sf_http_negotiate(accept, mesh_offers, N_MESH); }

static void test_no_header_is_the_default(void **state)
{
    (void)state;
    assert_int_equal(pick(NULL), 0);
    assert_int_equal(pick(""), 0);
    assert_int_equal(pick("   "), 0);
    assert_int_equal(pick(" \t "), 0);
}

static void test_exact_types(void **state)
{
    (void)state;
    assert_int_equal(pick("model/gltf-binary"), 0);
    assert_int_equal(pick("model/obj"), 1);
    assert_int_equal(pick("application/x-draco"), 2);
    assert_int_equal(pick("application/octet-stream"), 3);
    /* Media types compare case-insensitively. */
    assert_int_equal(pick("MODEL/OBJ"), 1);
    assert_int_equal(pick("Application/X-Draco"), 2);
    /* Nothing offered: 406. */
    assert_int_equal(pick("text/html"), -1);
    assert_int_equal(pick("application/json"), -1);
}

static void test_prefixes_and_suffixes_do_not_match(void **state)
{
    (void)state;
    assert_int_equal(pick("model/ob"), -1);
    assert_int_equal(pick("model/objx"), -1);
    assert_int_equal(pick("model/obj+xml"), -1);
    assert_int_equal(pick("xmodel/obj"), -1);
    assert_int_equal(pick("model"), -1);
    assert_int_equal(pick("model/"), -1);
    /* A '*' is a wildcard only as a whole subtype or as "* / *". */
    assert_int_equal(pick("model/o*"), -1);
    assert_int_equal(pick("mod*/*"), -1);
    assert_int_equal(pick("*/obj"), -1);
    assert_int_equal(pick("*"), -1);
    assert_int_equal(pick("**/**"), -1);
}

static void test_wildcards(void **state)
{
    (void)state;
    /* Any type: the first offer. */
    assert_int_equal(pick("*/*"), 0);
    /* A subtype range: the first offer of that type. */
    assert_int_equal(pick("model/*"), 0);
    assert_int_equal(pick("application/*"), 2);
    assert_int_equal(pick("APPLICATION/*"), 2);
    assert_int_equal(pick("text/*"), -1);
    /* What browsers send for a navigation: the catch-all at q=0.8. */
    assert_int_equal(pick("text/html,application/xhtml+xml,application/xml;q=0.9,*/*;q=0.8"), 0);
    /* Java's default, with a bare "*" (not a range) and a q without its 0. */
    assert_int_equal(pick("text/html, image/gif, image/jpeg, *; q=.2, */*; q=.2"), 0);
}

static void test_q_values(void **state)
{
    (void)state;
    assert_int_equal(pick("model/gltf-binary;q=0.5, model/obj"), 1);
    assert_int_equal(pick("model/gltf-binary;q=0.5, model/obj;q=0.6"), 1);
    assert_int_equal(pick("model/gltf-binary;q=0.7, model/obj;q=0.6"), 0);
    assert_int_equal(pick("model/obj;q=0.001, application/x-draco;q=0.002"), 2);
    assert_int_equal(pick("model/obj;q=1.0"), 1);
    assert_int_equal(pick("model/obj;Q=0.5, application/x-draco;q=0.4"), 1);
    /* Other parameters before and after q. */
    assert_int_equal(pick("model/obj;level=1;q=0.3, application/x-draco;q=0.4"), 2);
    assert_int_equal(pick("model/obj;q=0.5;level=1, application/x-draco;q=0.4"), 1);
    /* A parameter whose name merely ends in q is not q. */
    assert_int_equal(pick("model/obj;aq=0.1, application/x-draco;q=0.5"), 1);
    /* Out of range: clamped to [0, 1], so 7 ties with 1 (the earlier offer wins). */
    assert_int_equal(pick("model/obj;q=7, model/gltf-binary;q=1"), 0);
    assert_int_equal(pick("model/obj;q=-1"), -1);
}

static void test_q_zero_refuses(void **state)
{
    (void)state;
    assert_int_equal(pick("model/obj;q=0"), -1);
    assert_int_equal(pick("model/obj;q=0.000"), -1);
    assert_int_equal(pick("*/*;q=0"), -1);
    /* q=0 on the specific type beats the wildcard's q for that type only. */
    assert_int_equal(pick("*/*;q=0.1, model/gltf-binary;q=0"), 1);
    assert_int_equal(pick("model/*;q=0.9, model/gltf-binary;q=0, model/obj;q=0"), -1);
    /* ... and the catch-all still reaches the application/ offers. */
    assert_int_equal(pick("model/*;q=0.9, model/gltf-binary;q=0, model/obj;q=0, */*;q=0.1"), 2);
    /* Everything refused. */
    assert_int_equal(pick("model/*;q=0, application/*;q=0"), -1);
}

static void test_most_specific_range_decides(void **state)
{
    (void)state;
    /* Whatever the order in the header, the full type beats "type / *",
     * which beats "* / *". */
    assert_int_equal(pick("model/gltf-binary;q=0.2, model/*;q=0.9"), 1);
    assert_int_equal(pick("model/*;q=0.9, model/gltf-binary;q=0.2"), 1);
    /* (The model/ offers get 0.3, not the catch-all's 0.9.) */
    assert_int_equal(pick("*/*;q=0.9, model/*;q=0.3, application/x-draco;q=0.5"), 3);
    assert_int_equal(pick("application/x-draco;q=0.5, model/*;q=0.3, */*;q=0.9"), 3);
    assert_int_equal(pick("*/*;q=0.9, model/*;q=0.3, application/*;q=0.5"), 2);
    assert_int_equal(pick("*/*;q=0.9, application/*;q=0.2"), 0);
    /* The same range twice: the first occurrence counts. */
    assert_int_equal(pick("model/gltf-binary;q=0, model/gltf-binary;q=1, model/obj;q=0.5"), 1);
}

static void test_ties_go_to_the_earlier_offer(void **state)
{
    (void)state;
    /* The offers' order breaks ties, not the header's. */
    assert_int_equal(pick("model/obj, model/gltf-binary"), 0);
    assert_int_equal(pick("application/x-draco, model/obj"), 1);
    assert_int_equal(pick("application/octet-stream;q=0.5, application/x-draco;q=0.5"), 2);
    assert_int_equal(pick("model/*;q=0.5, application/*;q=0.5"), 0);
    const char *const reversed[] = {"application/octet-stream", "application/x-draco", "model/obj",
                                    "model/gltf-binary"};
    assert_int_equal(sf_http_negotiate("model/obj, model/gltf-binary", reversed, 4), 2);
    assert_int_equal(sf_http_negotiate("*/*", reversed, 4), 0);
}

static void test_whitespace(void **state)
{
    (void)state;
    assert_int_equal(pick("  model/obj ; q=0.5 ,\tapplication/x-draco ;q=0.6"), 2);
    assert_int_equal(pick("model/obj\t;\tq=0.9,application/x-draco;q=0.6"), 1);
    assert_int_equal(pick("model/obj  "), 1);
    assert_int_equal(pick("model/obj ,"), 1);
}

/* Malformed headers never crash or pick outside the offers; where the
 * outcome is defined, it is checked. */
static void test_malformed(void **state)
{
    (void)state;
    assert_int_equal(pick(","), -1);
    assert_int_equal(pick(",,,"), -1);
    assert_int_equal(pick(";q=0.5"), -1);
    assert_int_equal(pick(";;;"), -1);
    assert_int_equal(pick("/"), -1);
    assert_int_equal(pick("*/"), -1);
    assert_int_equal(pick("/*"), -1);
    /* Empty elements between valid ones are skipped. */
    assert_int_equal(pick(",,model/obj;q=0.5,,application/x-draco;q=0.6,,"), 2);
    /* Doubled separators in the parameters. */
    assert_int_equal(pick("model/obj;;q=0.4, application/x-draco;q=0.3"), 1);
    /* A q without a value (parameter "q"): not a q, so 1. */
    assert_int_equal(pick("model/obj;q, model/gltf-binary;q=0.5"), 1);
    /* A q that is not a number reads as 0: refused, never preferred. */
    assert_int_equal(pick("model/obj;q="), -1);
    assert_int_equal(pick("model/obj;q=abc"), -1);
    assert_int_equal(pick("model/obj;q=nan"), -1);
    assert_int_equal(pick("model/obj;q=abc, application/x-draco;q=0.1"), 2);
    static const char *const junk[] = {
        "\x01\x02\x03", "model/obj;q=0.5;q=", "model/obj;q=1e999", "model/obj;q=-inf",
        "model/obj;q=0x1p-1", "model/obj;\"q=0.5\"", "model/obj;q=0.5\"", "=;=,=;q=",
        "model//obj", "model/obj/obj", "\xff\xfe/\xfd", "*/*;q=0.5;q=0.1;;;,,,;",
    };
    for (size_t i = 0; i < sizeof junk / sizeof *junk; i++) {
        int got = pick(junk[i]);
        if (got < -1 || got >= N_MESH)
            fail_msg("Accept \"%s\": picked %d", junk[i], got);
    }
}

/* A long header (many elements) is read to its end. */
static void test_long_header(void **state)
{
    (void)state;
    size_t cap = 64 * 1024;
    char *h = malloc(cap);
    size_t n = 0;
    for (int i = 0; i < 2000; i++)
        n += (size_t)snprintf(h + n, cap - n, "text/x-%d;q=0.9, ", i);
    snprintf(h + n, cap - n, "model/obj;q=0.1");
    assert_int_equal(pick(h), 1);
    free(h);
}

static void test_no_offers(void **state)
{
    (void)state;
    assert_int_equal(sf_http_negotiate("*/*", mesh_offers, 0), -1);
}

static void test_media_is(void **state)
{
    (void)state;
    assert_true(sf_http_media_is("application/json", "application/json"));
    assert_true(sf_http_media_is("Application/JSON", "application/json"));
    assert_true(sf_http_media_is("application/json; charset=utf-8", "application/json"));
    assert_true(sf_http_media_is("application/json;charset=utf-8", "application/json"));
    assert_true(sf_http_media_is("  application/json  ", "application/json"));
    assert_true(sf_http_media_is("\tapplication/json\t;x=1", "application/json"));
    assert_false(sf_http_media_is(NULL, "application/json"));
    assert_false(sf_http_media_is("", "application/json"));
    assert_false(sf_http_media_is("application/jso", "application/json"));
    assert_false(sf_http_media_is("application/jsonx", "application/json"));
    assert_false(sf_http_media_is("application/json5", "application/json"));
    assert_false(sf_http_media_is("application/json x", "application/json"));
    assert_false(sf_http_media_is("application/json,text/plain", "application/json"));
    assert_false(sf_http_media_is("text/application/json", "application/json"));
    assert_false(sf_http_media_is("application/*", "application/json"));
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_no_header_is_the_default),
        cmocka_unit_test(test_exact_types),
        cmocka_unit_test(test_prefixes_and_suffixes_do_not_match),
        cmocka_unit_test(test_wildcards),
        cmocka_unit_test(test_q_values),
        cmocka_unit_test(test_q_zero_refuses),
        cmocka_unit_test(test_most_specific_range_decides),
        cmocka_unit_test(test_ties_go_to_the_earlier_offer),
        cmocka_unit_test(test_whitespace),
        cmocka_unit_test(test_malformed),
        cmocka_unit_test(test_long_header),
        cmocka_unit_test(test_no_offers),
        cmocka_unit_test(test_media_is),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
