/* The GLB writer: a posed face wrapped as glTF 2.0 binary with
 * KHR_draco_mesh_compression has a well-formed container, JSON that says
 * what a decoder of its BIN chunk gets (counts, exact position bounds), and
 * the predicted bounds match the decoded mesh for every pose and encoding. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <jansson.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "character.h"
#include "draco_codec.h"
#include "gltf_export.h"

static sf_character ch;

static int setup(void **state)
{
    (void)state;
    return sf_character_load(CHARACTERS_DIR "/ict-generic", &ch, NULL) == SF_OK ? 0 : -1;
}

static int teardown(void **state)
{
    (void)state;
    sf_character_free(&ch);
    return 0;
}

static uint32_t get32(const unsigned char *p)
{
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

static const double *pose(int p)
{
    return ch.poses + (size_t)p * 3 * ch.n_vertices;
}

/* Per-axis bounds of n decoded points. */
static void bounds(const float *pos, int n, float lo[3], float hi[3])
{
    for (int j = 0; j < 3; j++)
        lo[j] = INFINITY, hi[j] = -INFINITY;
    for (int i = 0; i < n; i++)
        for (int j = 0; j < 3; j++) {
            lo[j] = fminf(lo[j], pos[3 * i + j]);
            hi[j] = fmaxf(hi[j], pos[3 * i + j]);
        }
}

static json_t *path(json_t *root, const char *key, int index)
{
    json_t *a = json_object_get(root, key);
    assert_true(json_is_array(a));
    json_t *v = json_array_get(a, (size_t)index);
    assert_non_null(v);
    return v;
}

static int integer(json_t *obj, const char *key)
{
    json_t *v = json_object_get(obj, key);
    assert_true(json_is_integer(v));
    return (int)json_integer_value(v);
}

static void test_glb(void **state)
{
    (void)state;
    sf_draco_opts o = {.position_bits = 14, .speed = 5, .sequential = 0};
    sf_draco_encoder *e = sf_draco_encoder_new(&ch, &o, NULL);
    assert_non_null(e);
    sf_gltf_draco_layout l;
    assert_int_equal(sf_gltf_draco_layout_init(&l, e, ch.poses, NULL), SF_OK);
    sf_gltf_buf out = {0};
    assert_int_equal(sf_gltf_encode_glb(e, &l, ch.poses, &out, NULL), SF_OK);
    const unsigned char *raw;
    size_t raw_size;
    assert_int_equal(sf_draco_encode(e, ch.poses, &raw, &raw_size, NULL), SF_OK);

    /* Container: header, JSON chunk, BIN chunk, all 4-byte aligned. */
    const unsigned char *g = out.data;
    assert_true(out.len % 4 == 0 && out.len >= 28);
    assert_memory_equal(g, "glTF", 4);
    assert_int_equal(get32(g + 4), 2);
    assert_int_equal(get32(g + 8), out.len);
    size_t json_len = get32(g + 12);
    assert_int_equal(json_len % 4, 0);
    assert_memory_equal(g + 16, "JSON", 4);
    const unsigned char *bin = g + 20 + json_len;
    assert_true(20 + json_len + 8 <= out.len);
    size_t bin_len = get32(bin);
    assert_int_equal(bin_len % 4, 0);
    assert_memory_equal(bin + 4, "BIN\0", 4);
    assert_int_equal(20 + json_len + 8 + bin_len, out.len);
    print_message("  %d points, %d triangles: Draco %zu bytes, GLB %zu bytes (+%zu)\n",
                  l.n_points, l.n_triangles, raw_size, out.len, out.len - raw_size);

    /* JSON: parses, padded with spaces, and says what the spec requires. */
    json_error_t jerr;
    json_t *root = json_loadb((const char *)g + 20, json_len, 0, &jerr);
    if (!root)
        fail_msg("JSON: %s at %d", jerr.text, jerr.position);
    assert_true(g[20 + json_len - 1] == '}' || g[20 + json_len - 1] == ' ');
    json_t *asset = json_object_get(root, "asset");
    assert_string_equal(json_string_value(json_object_get(asset, "version")), "2.0");
    assert_string_equal(json_string_value(json_object_get(asset, "generator")), "sketchface");
    assert_string_equal(json_string_value(path(root, "extensionsUsed", 0)),
                        "KHR_draco_mesh_compression");
    assert_string_equal(json_string_value(path(root, "extensionsRequired", 0)),
                        "KHR_draco_mesh_compression");
    assert_int_equal(json_array_size(json_object_get(root, "extensionsRequired")), 1);
    assert_int_equal(integer(root, "scene"), 0);
    assert_int_equal(json_integer_value(path(path(root, "scenes", 0), "nodes", 0)), 0);
    assert_int_equal(integer(path(root, "nodes", 0), "mesh"), 0);
    /* cm accessors, a node scaled to metres: life size in a glTF reader. */
    json_t *scale = json_object_get(path(root, "nodes", 0), "scale");
    for (int k = 0; k < 3; k++)
        assert_true(json_number_value(json_array_get(scale, (size_t)k)) == 0.01);

    json_t *prim = path(path(root, "meshes", 0), "primitives", 0);
    assert_int_equal(integer(prim, "mode"), 4);
    int pos_acc = integer(json_object_get(prim, "attributes"), "POSITION");
    int idx_acc = integer(prim, "indices");
    json_t *draco = json_object_get(json_object_get(prim, "extensions"),
                                    "KHR_draco_mesh_compression");
    assert_non_null(draco);
    assert_int_equal(integer(json_object_get(draco, "attributes"), "POSITION"),
                     sf_draco_position_id(e));
    json_t *view = path(root, "bufferViews", integer(draco, "bufferView"));
    assert_int_equal(integer(view, "buffer"), 0);
    assert_int_equal(json_integer_value(json_object_get(view, "byteOffset")), 0);
    size_t view_len = (size_t)integer(view, "byteLength");
    assert_int_equal(view_len, raw_size);
    assert_int_equal(integer(path(root, "buffers", 0), "byteLength"), raw_size);
    assert_true(view_len <= bin_len && bin_len - view_len < 4);
    assert_memory_equal(bin + 8, raw, raw_size);
    for (size_t i = view_len; i < bin_len; i++)
        assert_int_equal(bin[8 + i], 0);

    json_t *pa = path(root, "accessors", pos_acc), *ia = path(root, "accessors", idx_acc);
    assert_int_equal(integer(pa, "componentType"), 5126);
    assert_string_equal(json_string_value(json_object_get(pa, "type")), "VEC3");
    assert_null(json_object_get(pa, "bufferView"));
    assert_int_equal(integer(ia, "componentType"), 5125);
    assert_string_equal(json_string_value(json_object_get(ia, "type")), "SCALAR");
    assert_null(json_object_get(ia, "bufferView"));

    /* The BIN chunk decodes to what the accessors say. */
    int nv, nt, *tri;
    float *pos;
    assert_int_equal(sf_draco_decode(bin + 8, view_len, &nv, &pos, &nt, &tri, NULL), SF_OK);
    assert_int_equal(integer(pa, "count"), nv);
    assert_int_equal(integer(ia, "count"), 3 * nt);
    float lo[3], hi[3];
    bounds(pos, nv, lo, hi);
    for (int j = 0; j < 3; j++) {
        /* JSON readers parse doubles: the bounds must read back exactly. */
        double mn = json_number_value(json_array_get(json_object_get(pa, "min"), j));
        double mx = json_number_value(json_array_get(json_object_get(pa, "max"), j));
        assert_true(mn == (double)lo[j] && mx == (double)hi[j]);
    }
    for (int i = 0; i < 3 * nt; i++)
        assert_true(tri[i] >= 0 && tri[i] < nv);

    /* The buffer serves the next pose too. */
    assert_int_equal(sf_gltf_encode_glb(e, &l, pose(1), &out, NULL), SF_OK);
    assert_memory_equal(out.data, "glTF", 4);
    assert_int_equal(get32(out.data + 8), out.len);
    json_decref(root);
    free(pos), free(tri), free(out.data);
    sf_draco_encoder_free(e);
}

/* sf_draco_decoded_bounds predicts the decoder bit for bit, and the decoded
 * counts are the same for every pose of a character. */
static void test_exact_bounds(void **state)
{
    (void)state;
    for (int seq = 0; seq < 2; seq++)
        for (int bits = 8; bits <= 16; bits += 4) {
            sf_draco_opts o = {.position_bits = bits, .speed = 5, .sequential = seq};
            sf_draco_encoder *e = sf_draco_encoder_new(&ch, &o, NULL);
            assert_non_null(e);
            sf_gltf_draco_layout l;
            assert_int_equal(sf_gltf_draco_layout_init(&l, e, ch.poses, NULL), SF_OK);
            for (int p = 0; p < ch.n_poses; p += 7) {
                const unsigned char *data;
                size_t size;
                assert_int_equal(sf_draco_encode(e, pose(p), &data, &size, NULL), SF_OK);
                float pmin[3], pmax[3], lo[3], hi[3];
                assert_int_equal(sf_draco_decoded_bounds(e, pmin, pmax, NULL), SF_OK);
                int nv, nt, *tri;
                float *pos;
                assert_int_equal(sf_draco_decode(data, size, &nv, &pos, &nt, &tri, NULL), SF_OK);
                assert_int_equal(nv, l.n_points);
                assert_int_equal(nt, l.n_triangles);
                bounds(pos, nv, lo, hi);
                assert_memory_equal(pmin, lo, sizeof lo);
                assert_memory_equal(pmax, hi, sizeof hi);
                free(pos), free(tri);
            }
            sf_draco_encoder_free(e);
        }
}

static void test_bad_input(void **state)
{
    (void)state;
    sf_draco_opts o = {.position_bits = 14, .speed = 5};
    sf_draco_encoder *e = sf_draco_encoder_new(&ch, &o, NULL);
    sf_error err;
    float lo[3] = {0, 0, 0}, hi[3] = {1, 1, 1};
    assert_int_equal(sf_draco_decoded_bounds(e, lo, hi, &err), SF_ERR_INVALID);
    sf_gltf_draco_layout l = {.n_points = 3, .n_triangles = 1, .position_id = 0};
    sf_gltf_buf out = {0};
    const unsigned char junk[5] = {1, 2, 3, 4, 5};
    hi[1] = NAN;
    assert_int_equal(sf_gltf_write_glb(&l, junk, sizeof junk, lo, hi, &out, &err), SF_ERR_INVALID);
    assert_int_equal(out.len, 0);
    hi[1] = -1; /* max below min */
    assert_int_equal(sf_gltf_write_glb(&l, junk, sizeof junk, lo, hi, &out, &err), SF_ERR_INVALID);
    hi[1] = 1;
    assert_int_equal(sf_gltf_write_glb(&l, junk, 0, lo, hi, &out, &err), SF_ERR_INVALID);
    /* The container alone does not look inside the bitstream: 5 bytes pad to 8. */
    assert_int_equal(sf_gltf_write_glb(&l, junk, sizeof junk, lo, hi, &out, &err), SF_OK);
    assert_int_equal(get32(out.data + 20 + get32(out.data + 12)), 8);
    free(out.data);
    sf_draco_encoder_free(e);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_glb),
        cmocka_unit_test(test_exact_bounds),
        cmocka_unit_test(test_bad_input),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
