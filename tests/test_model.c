/* Training on the bundled characters, exact reconstruction of the training
 * poses, and the model file: round trip and rejection of every kind of
 * damage. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include <zlib.h>

#include "character.h"
#include "model.h"
#include "model_file.h"
#include "test_util.h"

typedef struct fixture {
    sf_character c;
    sf_model m;
} fixture;

static fixture generic; /* ict-generic, trained once for the whole file */

static int setup(void **state)
{
    (void)state;
    sf_error err = {0};
    if (sf_character_load(CHARACTERS_DIR "/ict-generic", &generic.c, &err) != SF_OK) {
        fprintf(stderr, "%s\n", err.message);
        return -1;
    }
    sf_train_opts o;
    sf_train_opts_default(&o);
    if (sf_model_train(&generic.c, &o, &generic.m, &err) != SF_OK) {
        fprintf(stderr, "%s\n", err.message);
        return -1;
    }
    return 0;
}

static int teardown(void **state)
{
    (void)state;
    sf_model_free(&generic.m);
    sf_character_free(&generic.c);
    return 0;
}

static double max_vertex_error(const double *a, const double *b, int nv)
{
    double worst = 0;
    for (int v = 0; v < nv; v++) {
        double e = 0;
        for (int j = 0; j < 3; j++)
            e += (a[3 * v + j] - b[3 * v + j]) * (a[3 * v + j] - b[3 * v + j]);
        if (sqrt(e) > worst)
            worst = sqrt(e);
    }
    return worst;
}

/* Every training pose, given its 46 FPs, comes back within 1e-3 cm. */
static void assert_training_poses_exact(const sf_model *m, const sf_character *c)
{
    int F3 = 3 * c->n_features;
    double *mesh = malloc(sizeof *mesh * 3 * c->n_vertices), worst = 0;
    for (int p = 0; p < c->n_poses; p++) {
        assert_int_equal(sf_model_fps_to_mesh(m, m->fp_poses + (size_t)p * F3, mesh, NULL), SF_OK);
        double e = max_vertex_error(mesh, c->poses + (size_t)p * 3 * c->n_vertices, c->n_vertices);
        if (e > worst)
            worst = e;
    }
    print_message("  %s: worst training-pose vertex error %.2e cm\n", c->name, worst);
    assert_true(worst < 1e-3);
    free(mesh);
}

static void test_train_generic(void **state)
{
    (void)state;
    const sf_model *m = &generic.m;
    assert_int_equal(m->n_sketchable, 32);
    assert_int_equal(m->emission.k, 32);
    assert_int_equal(m->emission.d, 3);
    assert_int_equal(m->fp_model.d, 138);
    assert_int_equal(m->dual.mesh.d, 3 * 9409);
    /* The data have numerical rank 29; the floor finds it in both spaces. */
    assert_int_equal(sf_ppca_rank(&m->dual.fp), 29);
    assert_int_equal(sf_ppca_rank(&m->dual.mesh), 29);
    double sum = 0;
    for (int c = 0; c < m->emission.k; c++)
        sum += m->emission.weights[c];
    assert_float_equal(sum, 1.0, 1e-9);
    assert_training_poses_exact(m, &generic.c);
}

static void test_train_identity_b(void **state)
{
    (void)state;
    sf_character c;
    sf_model m;
    sf_train_opts o;
    sf_train_opts_default(&o);
    assert_int_equal(sf_character_load(CHARACTERS_DIR "/ict-identity-b", &c, NULL), SF_OK);
    assert_int_equal(sf_model_train(&c, &o, &m, NULL), SF_OK);
    assert_training_poses_exact(&m, &c);
    sf_model_free(&m);
    sf_character_free(&c);
}

static void test_train_rejects_bad_options(void **state)
{
    (void)state;
    sf_train_opts o;
    sf_train_opts_default(&o);
    o.fp_k = 40; /* more components than poses */
    sf_model m;
    sf_error err;
    assert_int_equal(sf_model_train(&generic.c, &o, &m, &err), SF_ERR_INVALID);
}

static void test_model_file_round_trip(void **state)
{
    (void)state;
    char path[] = "/tmp/sf-model-XXXXXX";
    int fd = mkstemp(path);
    assert_true(fd >= 0);
    close(fd);
    size_t bytes;
    sf_error err = {0};
    assert_int_equal(sf_model_save(&generic.m, path, &bytes, &err), SF_OK);
    sf_model back;
    assert_int_equal(sf_model_load(path, &back, &err), SF_OK);
    const sf_model *m = &generic.m;
    assert_string_equal(back.character.name, "ict-generic");
    assert_int_equal(back.character.n_faces, 9230);
    assert_memory_equal(back.character.face_vertices, m->character.face_vertices,
                        sizeof(int) * m->character.face_start[m->character.n_faces]);
    assert_string_equal(back.character.features[45].id, "5.3");
    assert_string_equal(back.character.pose_names[35], m->character.pose_names[35]);
    assert_memory_equal(back.dual.mesh.W, m->dual.mesh.W,
                        sizeof(double) * m->dual.mesh.d * m->dual.mesh.q);
    assert_memory_equal(back.emission.covs, m->emission.covs, sizeof(double) * 32 * 9);
    assert_int_equal(back.fp_model.q, m->fp_model.q);
    /* The contours, bit for bit: the 6 sketchable groups', none elsewhere. */
    assert_int_equal(back.character.n_groups, m->character.n_groups);
    for (int g = 0; g < m->character.n_groups; g++) {
        const sf_feature_group *a = &m->character.groups[g], *b = &back.character.groups[g];
        assert_int_equal(b->contour_n, a->contour_n);
        assert_true(g < 6 ? a->contour_n > 0 : a->contour_n == 0);
        if (a->contour_n)
            assert_memory_equal(b->contour, a->contour, sizeof(int) * (size_t)a->contour_n);
        else
            assert_null(b->contour);
    }
    /* The reloaded model reconstructs bit-for-bit like the trained one. */
    int nv = 9409;
    double *a = malloc(sizeof *a * 3 * nv), *b = malloc(sizeof *b * 3 * nv);
    sf_model_fps_to_mesh(m, m->fp_poses + 138 * 9, a, NULL);
    sf_model_fps_to_mesh(&back, back.fp_poses + 138 * 9, b, NULL);
    assert_memory_equal(a, b, sizeof *a * 3 * nv);
    free(a), free(b);
    sf_model_free(&back);
    unlink(path);
}

/* A character without contours.tsv (the test sheet) round-trips without
 * contours; given one, with them. */
static void test_model_file_contours_optional(void **state)
{
    (void)state;
    char *dir = tu_make_character(6, 21);
    for (int with = 0; with < 2; with++) {
        if (with)
            tu_write_file(dir, "contours.tsv",
                          "group\tclosed\tvertices\nbrow_r\t0\t30 31 25 32\n");
        sf_character c;
        sf_model m, back;
        sf_train_opts o;
        sf_train_opts_default(&o);
        assert_int_equal(sf_character_load(dir, &c, NULL), SF_OK);
        assert_int_equal(sf_model_train(&c, &o, &m, NULL), SF_OK);
        assert_int_equal(m.character.groups[0].contour_n, with ? 4 : 0);
        unsigned char *data;
        size_t size;
        assert_int_equal(sf_model_encode(&m, &data, &size, NULL), SF_OK);
        assert_int_equal(sf_model_decode(data, size, &back, NULL), SF_OK);
        for (int g = 0; g < c.n_groups; g++) {
            assert_int_equal(back.character.groups[g].contour_n, c.groups[g].contour_n);
            if (c.groups[g].contour_n)
                assert_memory_equal(back.character.groups[g].contour, c.groups[g].contour,
                                    sizeof(int) * (size_t)c.groups[g].contour_n);
            else
                assert_null(back.character.groups[g].contour);
        }
        free(data);
        sf_model_free(&back);
        sf_model_free(&m);
        sf_character_free(&c);
    }
    tu_remove_dir(dir);
}

static void expect_corrupt(const unsigned char *data, size_t size, const char *needle)
{
    sf_model m;
    sf_error err = {0};
    sf_code rc = sf_model_decode(data, size, &m, &err);
    if (rc != SF_ERR_CORRUPT || (needle && !strstr(err.message, needle)))
        fail_msg("expected corrupt error with '%s', got %s: %s", needle ? needle : "",
                 sf_code_name(rc), err.message);
}

static void put_u32(unsigned char *p, uint32_t v)
{
    for (int i = 0; i < 4; i++)
        p[i] = (unsigned char)(v >> (8 * i));
}

static void edit_drop_sketchable(sf_model *m)
{
    m->n_sketchable--;
    m->emission.k--;
}

static void edit_group_flag(sf_model *m)
{
    m->character.groups[6].sketchable = 1; /* nose, whose FPs are not */
}

static void edit_face_offsets(sf_model *m)
{
    m->character.face_start[1] = INT32_MAX;
    m->character.face_start[2] = INT32_MIN + 2;
    m->character.face_start[3] = -10;
}

static void edit_duplicate_sketchable(sf_model *m)
{
    m->sketchable[1] = m->sketchable[0];
}

static void edit_contour_vertex(sf_model *m)
{
    m->character.groups[4].contour[3] = m->character.n_vertices;
}

static void edit_contour_start(sf_model *m)
{
    m->character.groups[0].contour[0] = m->character.groups[1].contour[0];
}

static void edit_contour_repeat(sf_model *m)
{
    m->character.groups[2].contour[5] = m->character.groups[2].contour[4];
}

static void edit_contour_short(sf_model *m)
{
    m->character.groups[1].contour_n = 1;
}

static void edit_contour_order(sf_model *m)
{
    sf_feature_group *g = &m->character.groups[0]; /* brow_r: its middle FP dropped */
    int mid = m->character.features[g->first + 1].vertex;
    for (int i = 0; i < g->contour_n; i++)
        if (g->contour[i] == mid)
            g->contour[i] = g->contour[i - 1] == 0 ? 1 : 0;
}

static void edit_contour_on_nose(sf_model *m)
{
    sf_feature_group *g = &m->character.groups[6];
    g->contour = malloc(sizeof(int) * 2);
    g->contour[0] = m->character.features[g->first].vertex;
    g->contour[1] = m->character.features[g->first + 1].vertex;
    g->contour_n = 2;
}

/* Where the bytes of group g's stored contour (its count, then its
 * vertices) start in an encoded model. */
static size_t contour_offset(const unsigned char *data, size_t size, const sf_feature_group *g)
{
    size_t n = 4 * (1 + (size_t)g->contour_n);
    unsigned char *want = malloc(n);
    for (int i = -1; i < g->contour_n; i++) {
        uint32_t v = (uint32_t)(i < 0 ? g->contour_n : g->contour[i]);
        for (int b = 0; b < 4; b++)
            want[4 * (i + 1) + b] = (unsigned char)(v >> (8 * b));
    }
    size_t at = 0;
    while (at + n <= size && memcmp(data + at, want, n) != 0)
        at++;
    free(want);
    assert_true(at + n <= size);
    return at;
}

/* The file as an older version wrote it: the last `flags` i32 flags
 * before the neutral (version 4's weight-ranges flag, version 3's texture
 * coordinates flag before it) cut out, version set, length and checksum
 * made to match. data: a file of a character with neither. */
static unsigned char *older_version(const unsigned char *data, size_t size, int flags,
                                    uint32_t version, size_t *out_size)
{
    unsigned char neutral[24];
    for (int j = 0; j < 3; j++) {
        uint64_t u;
        memcpy(&u, &generic.m.neutral[j], 8);
        for (int b = 0; b < 8; b++)
            neutral[8 * j + b] = (unsigned char)(u >> (8 * b));
    }
    size_t at = 24;
    while (at + 24 <= size && memcmp(data + at, neutral, 24) != 0)
        at++;
    assert_true(at + 24 <= size);
    size_t cut = 4 * (size_t)flags, n = size - cut;
    unsigned char *old = malloc(n);
    memcpy(old, data, at - cut);
    memcpy(old + at - cut, data + at, size - at);
    put_u32(old + 8, version);
    uint64_t payload = n - 24 - 4;
    for (int i = 0; i < 8; i++)
        old[16 + i] = (unsigned char)(payload >> (8 * i));
    put_u32(old + n - 4, (uint32_t)crc32_z(0L, old, n - 4));
    *out_size = n;
    return old;
}

/* Texture coordinates (an imported glTF's TEXCOORD_0) and the rig's weight
 * ranges (mesh.extras.targetRanges) go through the file; a version-2 file
 * (before both: no flags) and a version-3 one (no ranges flag) still
 * read, without them. */
static void test_model_file_texture_coordinates_ranges_and_older_versions(void **state)
{
    (void)state;
    sf_character *c = &generic.m.character;
    c->uvs = malloc(sizeof *c->uvs * 2 * (size_t)c->n_vertices);
    for (int i = 0; i < c->n_vertices; i++)
        c->uvs[2 * i] = 0.01f * (float)i, c->uvs[2 * i + 1] = 1.0f - 0.001f * (float)i;
    c->target_range = malloc(sizeof *c->target_range * 2 * (size_t)c->n_poses);
    for (int p = 0; p < c->n_poses; p++)
        c->target_range[2 * p] = p % 2 ? -1.0 : 0.0, c->target_range[2 * p + 1] = 1.0 + p;
    unsigned char *data;
    size_t size;
    assert_int_equal(sf_model_encode(&generic.m, &data, &size, NULL), SF_OK);
    sf_model back;
    sf_error err = {0};
    assert_int_equal(sf_model_decode(data, size, &back, &err), SF_OK);
    assert_non_null(back.character.uvs);
    assert_memory_equal(back.character.uvs, c->uvs, sizeof *c->uvs * 2 * (size_t)c->n_vertices);
    assert_non_null(back.character.target_range);
    assert_memory_equal(back.character.target_range, c->target_range,
                        sizeof *c->target_range * 2 * (size_t)c->n_poses);
    sf_model_free(&back);
    free(data);
    free(c->uvs), free(c->target_range);
    c->uvs = NULL, c->target_range = NULL;

    assert_int_equal(sf_model_encode(&generic.m, &data, &size, NULL), SF_OK);
    for (int flags = 1; flags <= 2; flags++) {
        size_t n;
        unsigned char *old = older_version(data, size, flags, 4u - (uint32_t)flags, &n);
        assert_int_equal(sf_model_decode(old, n, &back, &err), SF_OK);
        assert_null(back.character.uvs);
        assert_null(back.character.target_range);
        assert_memory_equal(back.neutral, generic.m.neutral,
                            sizeof(double) * 3 * (size_t)c->n_vertices);
        sf_model_free(&back);
        free(old);
    }
    free(data);
}

static void test_model_file_rejects_damage(void **state)
{
    (void)state;
    unsigned char *data;
    size_t size;
    assert_int_equal(sf_model_encode(&generic.m, &data, &size, NULL), SF_OK);
    unsigned char *copy = malloc(size);

    /* Truncated anywhere: header, payload, checksum. */
    size_t cuts[] = {0, 7, 23, 24, 1000, size / 2, size - 5, size - 1};
    for (size_t i = 0; i < sizeof cuts / sizeof *cuts; i++)
        expect_corrupt(data, cuts[i], NULL);
    expect_corrupt(data, size - 1, "truncated");
    /* One flipped bit anywhere is caught by the checksum. */
    size_t flips[] = {30, 5000, size / 3, size - 10};
    for (size_t i = 0; i < sizeof flips / sizeof *flips; i++) {
        memcpy(copy, data, size);
        copy[flips[i]] ^= 0x10;
        expect_corrupt(copy, size, "checksum");
    }
    memcpy(copy, data, size);
    copy[0] = 'X';
    expect_corrupt(copy, size, "magic");
    memcpy(copy, data, size);
    put_u32(copy + 8, 99);
    expect_corrupt(copy, size, "version 99");
    memcpy(copy, data, size);
    put_u32(copy + 12, 0x04030201u);
    expect_corrupt(copy, size, "byte-order");
    /* A file of the version before contours: refused, and says so (the
     * server's model cache then retrains and rewrites it). */
    memcpy(copy, data, size);
    put_u32(copy + 8, 1);
    expect_corrupt(copy, size, "format version 1, this build reads versions 2 to 4 (re-train)");

    /* Cut inside the contours, with the length and checksum made to match:
     * the reader runs out there and says where. */
    size_t at = contour_offset(data, size, &generic.m.character.groups[3]) + 4 * 7;
    memcpy(copy, data, at);
    uint64_t payload = at - 24;
    for (int i = 0; i < 8; i++)
        copy[16 + i] = (unsigned char)(payload >> (8 * i));
    put_u32(copy + at, (uint32_t)crc32_z(0L, copy, at));
    expect_corrupt(copy, at + 4, "bad or inconsistent contours");

    /* Structurally bad but correctly checksummed: a face index out of range,
     * with the CRC recomputed, is still refused. */
    sf_model m = generic.m;
    int saved = m.character.face_vertices[10];
    m.character.face_vertices[10] = 1 << 20;
    unsigned char *bad;
    size_t bad_size;
    assert_int_equal(sf_model_encode(&m, &bad, &bad_size, NULL), SF_OK);
    generic.m.character.face_vertices[10] = saved;
    expect_corrupt(bad, bad_size, "face vertex index");
    free(bad);

    /* Edits that a re-computed checksum would hide, each of which once
     * reached out-of-bounds accesses in posing: a sketchable list that
     * disagrees with the table, a group whose flag disagrees with its FPs,
     * face offsets whose differences overflow. */
    struct {
        const char *what;
        void (*edit)(sf_model *);
    } edits[] = {
        {"sketchable count", edit_drop_sketchable},
        {"feature table", edit_group_flag},
        {"face offsets", edit_face_offsets},
        {"sketchable index", edit_duplicate_sketchable},
        {"contours", edit_contour_vertex},
        {"contours", edit_contour_start},
        {"contours", edit_contour_repeat},
        {"contours", edit_contour_short},
        {"contours", edit_contour_order},
        {"contours", edit_contour_on_nose},
    };
    for (size_t i = 0; i < sizeof edits / sizeof *edits; i++) {
        sf_model e;
        assert_int_equal(sf_model_encode(&generic.m, &bad, &bad_size, NULL), SF_OK);
        assert_int_equal(sf_model_decode(bad, bad_size, &e, NULL), SF_OK);
        free(bad);
        edits[i].edit(&e);
        assert_int_equal(sf_model_encode(&e, &bad, &bad_size, NULL), SF_OK);
        expect_corrupt(bad, bad_size, edits[i].what);
        free(bad);
        sf_model_free(&e);
    }

    /* A missing or unreadable file is an I/O error, not a crash. */
    sf_model out;
    sf_error err;
    assert_int_equal(sf_model_load("/nonexistent/model.skm", &out, &err), SF_ERR_IO);
    free(copy);
    free(data);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_train_generic),
        cmocka_unit_test(test_train_identity_b),
        cmocka_unit_test(test_train_rejects_bad_options),
        cmocka_unit_test(test_model_file_round_trip),
        cmocka_unit_test(test_model_file_contours_optional),
        cmocka_unit_test(test_model_file_rejects_damage),
        cmocka_unit_test(test_model_file_texture_coordinates_ranges_and_older_versions),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
