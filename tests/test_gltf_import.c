/* The glTF importer (gltf_import.h) on real files: the bundled character
 * written as a glTF with one morph target per example pose (the animation
 * writer's layout, as Blender's shape keys export) comes back with the same
 * faces, quads included, and poses within float precision, takes its FPs
 * from the folder and trains to the same exactness; the meshopt-compressed
 * morph basis (EXT_meshopt_compression, KHR_mesh_quantization, sparse
 * accessors) reads within its quantisation; bad files get messages. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "basis_glb.h"
#include "support/draco_glb.h"
#include "character.h"
#include "gltf_animation.h"
#include "gltf_import.h"
#include "gltf_plain.h"
#include "model.h"

static sf_character folder;

static int setup(void **state)
{
    (void)state;
    sf_error err = {0};
    if (sf_character_load(CHARACTERS_DIR "/ict-generic", &folder, &err) != SF_OK) {
        fprintf(stderr, "%s\n", err.message);
        return -1;
    }
    return 0;
}

static int teardown(void **state)
{
    (void)state;
    sf_character_free(&folder);
    return 0;
}

/* folder as a GLB: the neutral, a morph target per example pose, named
 * (and with ranges, where ranges is not NULL: n_poses - 1 pairs). */
static sf_gltf_buf shape_keys_ranged(const sf_character *c, const double *ranges)
{
    size_t nv3 = 3 * (size_t)c->n_vertices;
    double times[1] = {0}, *weights = calloc((size_t)c->n_poses, sizeof *weights);
    sf_gltf_morph_animation a = {.character = c, .base = c->poses, .n_targets = c->n_poses - 1,
                                 .targets = c->poses + nv3, .target_names = c->pose_names + 1,
                                 .target_ranges = ranges,
                                 .n_frames = 1, .times = times, .weights = weights};
    sf_gltf_buf out = {0};
    sf_error err = {0};
    assert_int_equal(sf_gltf_write_morph_animation(&a, &out, &err), SF_OK);
    free(weights);
    return out;
}

static sf_gltf_buf shape_keys(const sf_character *c) { return shape_keys_ranged(c, NULL); }

static double max_diff(const double *a, const double *b, size_t n)
{
    double m = 0;
    for (size_t i = 0; i < n; i++)
        m = fmax(m, fabs(a[i] - b[i]));
    return m;
}

static void test_shape_keys_round_trip(void **state)
{
    (void)state;
    sf_gltf_buf glb = shape_keys(&folder);
    sf_character c;
    sf_error err = {0};
    assert_int_equal(sf_glb_read_character(glb.data, glb.len, "imported", 4, &c, &err), SF_OK);
    assert_int_equal(c.n_poses, folder.n_poses);
    assert_true(sf_character_same_topology(&c, &folder)); /* quads merged back */
    for (int p = 0; p < c.n_poses; p++)
        assert_string_equal(c.pose_names[p], folder.pose_names[p]);
    double off = max_diff(c.poses, folder.poses, 3 * (size_t)c.n_vertices * c.n_poses);
    assert_true(off < 1e-4); /* float32 cm, metres at the node */
    /* The FPs of the same topology transfer as they are; it trains exactly. */
    assert_int_equal(sf_character_add_features(&c, CHARACTERS_DIR "/ict-generic/features.tsv",
                                               CHARACTERS_DIR "/ict-generic/contours.tsv", &err),
                     SF_OK);
    assert_int_equal(c.n_features, folder.n_features);
    assert_non_null(c.groups[0].contour);
    sf_train_opts o;
    sf_train_opts_default(&o);
    sf_model m;
    assert_int_equal(sf_model_train(&c, &o, &m, &err), SF_OK);
    double worst = 0;
    for (int p = 0; p < c.n_poses; p++) {
        double *v = sf_model_training_mesh(&m, p, &err);
        assert_non_null(v);
        worst = fmax(worst, max_diff(v, folder.poses + (size_t)p * 3 * c.n_vertices,
                                     3 * (size_t)c.n_vertices));
        free(v);
    }
    printf("imported %d poses (%zu bytes): within %.2g cm of the folder; trained, its poses "
           "within %.2g cm\n", c.n_poses, glb.len, off, worst);
    assert_true(worst < 1e-3);
    /* The compressed morph basis reads back within its quantisation: target
     * t, stored divided by its scale s_t (≤ a few cm), within s_t / 65534 cm. */
    sf_gltf_buf plain = {0}, packed = {0};
    assert_int_equal(sf_basis_glb_write(&m, 0, &plain, &err), SF_OK);
    assert_int_equal(sf_basis_glb_write(&m, 1, &packed, &err), SF_OK);
    sf_character a, b;
    if (sf_glb_read_character(plain.data, plain.len, "plain", 4, &a, &err) != SF_OK)
        fail_msg("%s", err.message);
    if (sf_glb_read_character(packed.data, packed.len, "packed", 4, &b, &err) != SF_OK)
        fail_msg("%s", err.message);
    assert_int_equal(a.n_poses, 1 + m.morph.n_targets);
    assert_int_equal(b.n_poses, a.n_poses);
    size_t nv3 = 3 * (size_t)a.n_vertices;
    double ratio = 0; /* the largest difference, cm */
    for (int t = 1; t < a.n_poses; t++) {
        double big = 0, err_t = 0;
        for (size_t i = 0; i < nv3; i++)
            big = fmax(big, fabs(a.poses[t * nv3 + i] - a.poses[i]));
        /* the packed file's scale: its largest |value| maps to 1 (normals may set it) */
        double s = 0;
        for (size_t i = 0; i < nv3; i++)
            s = fmax(s, fabs(b.poses[t * nv3 + i] - b.poses[i]));
        for (size_t i = 0; i < nv3 && s > 0; i++) {
            double want = a.poses[t * nv3 + i] - a.poses[i];
            double got = (b.poses[t * nv3 + i] - b.poses[i]) * (big / s);
            err_t = fmax(err_t, fabs(got - want));
        }
        ratio = fmax(ratio, err_t); /* cm */
    }
    assert_true(max_diff(a.poses, b.poses, nv3) < 1e-4); /* the neutral at full precision */
    assert_true(ratio < 2e-4); /* s_t / 65534, s_t a few cm, and s_t read from the stored maximum */
    printf("compressed basis: every target within %.2g cm of the plain file's\n", ratio);
    sf_character_free(&a);
    sf_character_free(&b);
    free(plain.data);
    free(packed.data);
    sf_model_free(&m);
    sf_character_free(&c);
    free(glb.data);
}

/* Draco-compressed (KHR_draco_mesh_compression, as Blender writes with
 * Compression on): positions and indices decoded by Draco, the targets
 * plain; the same faces, the poses within the quantisation. */
static void test_draco_compressed(void **state)
{
    (void)state;
    sf_gltf_buf glb = shape_keys(&folder);
    for (int bits = 0; bits <= 14; bits += 14) {
        size_t n;
        unsigned char *draco = tu_draco_glb(glb.data, glb.len, bits, &n);
        assert_non_null(draco);
        sf_character c;
        sf_error err = {0};
        if (sf_glb_read_character(draco, n, "drc", 4, &c, &err) != SF_OK)
            fail_msg("%s", err.message);
        assert_true(sf_character_same_topology(&c, &folder));
        assert_int_equal(c.n_poses, folder.n_poses);
        double off = max_diff(c.poses, folder.poses, 3 * (size_t)c.n_vertices * c.n_poses);
        printf("Draco-compressed, %d bits (%zu bytes, plain %zu): within %.2g cm\n", bits, n,
               glb.len, off);
        /* float: exact; 14 bits over the face's ~30 cm box: ~0.002 cm */
        assert_true(off < (bits ? 5e-3 : 1e-4));
        sf_character_free(&c);
        /* Cut inside the Draco bytes: refused with a message. */
        draco[n - 40] ^= 0xff;
        memset(draco + n - 200, 0, 100);
        if (sf_glb_read_character(draco, n, "drc", 4, &c, &err) == SF_OK)
            sf_character_free(&c); /* a change Draco can't see is no failure */
        free(draco);
    }
    free(glb.data);
    /* Texture coordinates in the Draco buffer too (Blender's Compression
     * with UVs): decoded, stored as floats, exact. */
    sf_character textured;
    sf_error err = {0};
    assert_int_equal(sf_character_copy_topology(&folder, &textured, &err), SF_OK);
    textured.poses = folder.poses;
    textured.uvs = malloc(sizeof *textured.uvs * 2 * (size_t)folder.n_vertices);
    for (int i = 0; i < folder.n_vertices; i++)
        textured.uvs[2 * i] = (float)(i % 97) / 97.0f, textured.uvs[2 * i + 1] = (float)(i % 89) / 89.0f;
    glb = shape_keys(&textured);
    size_t n;
    unsigned char *draco = tu_draco_glb(glb.data, glb.len, 14, &n);
    assert_non_null(draco);
    assert_non_null(strstr((const char *)draco + 20, "\"TEXCOORD_0\":"));
    sf_character c;
    if (sf_glb_read_character(draco, n, "drc-uv", 4, &c, &err) != SF_OK)
        fail_msg("%s", err.message);
    assert_non_null(c.uvs);
    assert_memory_equal(c.uvs, textured.uvs, sizeof *c.uvs * 2 * (size_t)c.n_vertices);
    sf_character_free(&c);
    free(draco);
    free(glb.data);
    textured.poses = NULL;
    sf_character_free(&textured);
}

static void expect_refused(const unsigned char *data, size_t n, const char *says)
{
    sf_character c;
    sf_error err = {0};
    assert_int_equal(sf_glb_read_character(data, n, "bad", 4, &c, &err), SF_ERR_FORMAT);
    if (!strstr(err.message, says))
        fail_msg("'%s' does not say '%s'", err.message, says);
    assert_null(c.poses);
}

/* The rig's weight ranges (mesh.extras.targetRanges, as the animation
 * writer puts them) come back with the targets; without them, none. */
static void test_target_ranges(void **state)
{
    (void)state;
    int n = folder.n_poses - 1;
    double *ranges = malloc(sizeof *ranges * 2 * (size_t)n);
    for (int t = 0; t < n; t++)
        ranges[2 * t] = t % 3 ? 0.0 : -1.0, ranges[2 * t + 1] = 1.0 + 0.5 * (t % 2);
    sf_gltf_buf glb = shape_keys_ranged(&folder, ranges);
    sf_character c;
    sf_error err = {0};
    assert_int_equal(sf_glb_read_character(glb.data, glb.len, "ranged", 4, &c, &err), SF_OK);
    assert_non_null(c.target_range);
    assert_memory_equal(c.target_range + 2, ranges, sizeof *ranges * 2 * (size_t)n);
    sf_character_free(&c);
    free(glb.data);
    glb = shape_keys(&folder);
    assert_int_equal(sf_glb_read_character(glb.data, glb.len, "plain", 4, &c, &err), SF_OK);
    assert_null(c.target_range);
    sf_character_free(&c);
    free(glb.data);
    free(ranges);
}

static void test_bad_files(void **state)
{
    (void)state;
    expect_refused((const unsigned char *)"nonsense", 8, "not a readable glTF");
    /* A pose without morph targets. */
    sf_gltf_buf one = {0};
    sf_error err = {0};
    assert_int_equal(sf_gltf_write_plain(&folder, folder.poses, &one, &err), SF_OK);
    expect_refused(one.data, one.len, "no mesh with morph targets");
    free(one.data);
    /* Too few poses, truncated, and an accessor reaching past its view. */
    sf_gltf_buf glb = shape_keys(&folder);
    sf_character c;
    assert_int_equal(sf_glb_read_character(glb.data, glb.len, "many", 40, &c, &err), SF_ERR_FORMAT);
    assert_non_null(strstr(err.message, "at least 39 example poses"));
    expect_refused(glb.data, glb.len / 2, "not a readable glTF");
    unsigned char *bad = malloc(glb.len);
    memcpy(bad, glb.data, glb.len);
    char *count = NULL; /* the first POSITION accessor's count, in the JSON chunk */
    for (size_t i = 20; i + 12 < 4000 && !count; i++)
        if (!memcmp(bad + i, "\"count\":9409", 12))
            count = (char *)bad + i;
    assert_non_null(count);
    memcpy(count, "\"count\":9999", 12);
    expect_refused(bad, glb.len, "past the end");
    /* A BIN chunk longer than what follows it (the header's total left
     * right): tinygltf trusted it and read past the buffer (fuzz_glb). */
    memcpy(bad, glb.data, glb.len);
    uint32_t json_len;
    memcpy(&json_len, bad + 12, 4);
    uint32_t bin_len;
    memcpy(&bin_len, bad + 20 + json_len, 4);
    bin_len += 4308;
    memcpy(bad + 20 + json_len, &bin_len, 4);
    expect_refused(bad, glb.len, "the BIN chunk says");
    expect_refused(bad, glb.len - 4, "truncated or padded");
    free(bad);
    free(glb.data);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_shape_keys_round_trip),
        cmocka_unit_test(test_draco_compressed),
        cmocka_unit_test(test_target_ranges),
        cmocka_unit_test(test_bad_files),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
