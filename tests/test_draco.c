/* The Draco shim: a posed face survives encode → decode within the
 * quantisation step, connectivity included; the encoder is reusable; the
 * templated mesh writer gives Draco's encoder's bytes; bad bitstreams and
 * options are refused. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "character.h"
#include "draco_codec.h"
#include "model.h"
#include "posing.h"
#include "stroke_sets.h"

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

/* Largest extent of the bounding box: what the quantisation grid spans. */
static double extent(const double *v, int n)
{
    double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY}, e = 0;
    for (int i = 0; i < n; i++)
        for (int j = 0; j < 3; j++) {
            lo[j] = fmin(lo[j], v[3 * i + j]);
            hi[j] = fmax(hi[j], v[3 * i + j]);
        }
    for (int j = 0; j < 3; j++)
        e = fmax(e, hi[j] - lo[j]);
    return e;
}

static void test_sequential_round_trip(void **state)
{
    (void)state;
    sf_draco_opts o = {.position_bits = 14, .speed = 5, .sequential = 1};
    sf_draco_encoder *e = sf_draco_encoder_new(&ch, &o, NULL);
    assert_non_null(e);
    for (int p = 0; p < 3; p++) { /* the same encoder, pose after pose */
        const double *v = ch.poses + (size_t)p * 3 * ch.n_vertices;
        const unsigned char *data;
        size_t size;
        assert_int_equal(sf_draco_encode(e, v, &data, &size, NULL), SF_OK);
        int nv, nt, *tri;
        float *pos;
        assert_int_equal(sf_draco_decode(data, size, &nv, &pos, &nt, &tri, NULL), SF_OK);
        assert_int_equal(nv, ch.n_vertices);
        assert_int_equal(nt, 2 * ch.n_faces); /* every quad fanned into two */
        double step = extent(v, ch.n_vertices) / ((1 << 14) - 1), worst = 0;
        for (int i = 0; i < 3 * nv; i++)
            worst = fmax(worst, fabs(pos[i] - v[i]));
        if (p == 0)
            print_message("  %d vertices: %zu bytes, worst coordinate error %.5f cm (step %.5f)\n",
                          nv, size, worst, step);
        assert_true(worst <= step);
        /* Sequential encoding keeps the vertex order: the first quad's
         * fan is (873, 11, 870) in 0-based OBJ indices. */
        assert_int_equal(tri[0], ch.face_vertices[0]);
        assert_int_equal(tri[1], ch.face_vertices[1]);
        assert_int_equal(tri[2], ch.face_vertices[2]);
        free(pos), free(tri);
    }
    sf_draco_encoder_free(e);
}

static void test_edgebreaker_is_smaller(void **state)
{
    (void)state;
    size_t sizes[2];
    for (int seq = 0; seq < 2; seq++) {
        sf_draco_opts o = {.position_bits = 14, .speed = 5, .sequential = seq};
        sf_draco_encoder *e = sf_draco_encoder_new(&ch, &o, NULL);
        const unsigned char *data;
        assert_int_equal(sf_draco_encode(e, ch.poses, &data, &sizes[seq], NULL), SF_OK);
        int nv, nt, *tri;
        float *pos;
        assert_int_equal(sf_draco_decode(data, sizes[seq], &nv, &pos, &nt, &tri, NULL), SF_OK);
        assert_int_equal(nt, 2 * ch.n_faces);
        free(pos), free(tri);
        sf_draco_encoder_free(e);
    }
    print_message("  edgebreaker %zu bytes, sequential %zu bytes\n", sizes[0], sizes[1]);
    assert_true(sizes[0] < sizes[1]);
}

/* The facts the pose stream rests on (speeds 0 and 5: the valence and the
 * standard edgebreaker): edgebreaker renumbers the points, but its index
 * buffer is the same for every pose, and decoded point j is the stream
 * order's vertex j; a stream frame (sequential point cloud) keeps its
 * points in that order, within the fixed grid's step. */
static void test_stream_order(void **state)
{
    (void)state;
    for (int speed = 0; speed <= 5; speed += 5) {
        /* Speed 0 without a template (stream_entropy: the raw frames are
         * Draco's entropy-coded ones), speed 5 (the default) with it. */
        sf_draco_opts o = {.position_bits = 14, .speed = speed, .stream_entropy = speed == 0};
        sf_draco_encoder *e = sf_draco_encoder_new(&ch, &o, NULL);
        double blo[3] = {INFINITY, INFINITY, INFINITY}, bhi[3] = {-INFINITY, -INFINITY, -INFINITY};
        sf_draco_box_grow(ch.poses, (size_t)ch.n_poses * ch.n_vertices, blo, bhi);
        sf_draco_stream *s = sf_draco_stream_new(&ch, ch.poses, blo, bhi, &o, NULL);
        assert_non_null(e);
        assert_non_null(s);
        assert_int_equal(sf_draco_stream_templated(s), !o.stream_entropy);
        int n = sf_draco_stream_points(s);
        const int *order = sf_draco_stream_order(s);
        assert_int_equal(n, ch.n_vertices);
        int *first = NULL, identity = 1;
        for (int j = 0; j < n; j++)
            identity &= order[j] == j;
        assert_false(identity); /* edgebreaker did renumber */
        double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
        for (int i = 0; i < ch.n_poses * ch.n_vertices; i++)
            for (int k = 0; k < 3; k++) {
                lo[k] = fmin(lo[k], ch.poses[3 * i + k]);
                hi[k] = fmax(hi[k], ch.poses[3 * i + k]);
            }
        double box = 1.2 * fmax(hi[0] - lo[0], fmax(hi[1] - lo[1], hi[2] - lo[2]));
        double step = box / ((1 << 14) - 1);
        for (int p = 0; p < ch.n_poses; p += 7) {
            const double *v = ch.poses + (size_t)p * 3 * ch.n_vertices;
            const unsigned char *data;
            size_t size;
            int nv, nt, *tri;
            float *pos;
            assert_int_equal(sf_draco_encode(e, v, &data, &size, NULL), SF_OK);
            assert_int_equal(sf_draco_decode(data, size, &nv, &pos, &nt, &tri, NULL), SF_OK);
            assert_int_equal(nv, n);
            if (!first)
                first = tri;
            else
                assert_memory_equal(first, tri, sizeof *tri * 3 * (size_t)nt), free(tri);
            double mesh_step = extent(v, ch.n_vertices) / ((1 << 14) - 1), worst = 0;
            for (int j = 0; j < nv; j++)
                for (int k = 0; k < 3; k++)
                    worst = fmax(worst, fabs(pos[3 * j + k] - v[3 * order[j] + k]));
            assert_true(worst <= mesh_step);
            free(pos);
            /* The compact frame (sessions) and the raw one (stateless
             * requests): the same grid, so the same decoded floats. */
            float *compact;
            int nc;
            assert_int_equal(sf_draco_stream_encode(s, v, &data, &size, NULL), SF_OK);
            assert_int_equal(sf_draco_decode_points(data, size, &nc, &compact, NULL), SF_OK);
            size_t compact_size = size;
            assert_int_equal(sf_draco_stream_encode_raw(s, v, &data, &size, NULL), SF_OK);
            assert_int_equal(sf_draco_decode_points(data, size, &nv, &pos, NULL), SF_OK);
            assert_int_equal(nv, n);
            assert_int_equal(nc, n);
            assert_memory_equal(pos, compact, sizeof *pos * 3 * (size_t)n);
            if (o.stream_entropy)
                assert_int_equal(size, compact_size);
            else
                assert_true(size > compact_size && size < 3 * sizeof(float) * (size_t)n);
            free(compact);
            worst = 0;
            for (int j = 0; j < nv; j++)
                for (int k = 0; k < 3; k++)
                    worst = fmax(worst, fabs(pos[3 * j + k] - v[3 * order[j] + k]));
            if (p == 0)
                print_message("  speed %d: stream frame %zu bytes (compact %zu), worst error %.5f cm "
                              "(step %.5f)\n", speed, size, compact_size, worst, step);
            assert_true(worst <= 0.5 * step + 1e-5);
            free(pos);
        }
        free(first);
        /* A pose beyond the grid falls back to its own box. */
        double *big = malloc(sizeof *big * 3 * (size_t)ch.n_vertices);
        for (int i = 0; i < 3 * ch.n_vertices; i++)
            big[i] = 3 * ch.poses[i];
        const unsigned char *data;
        size_t size;
        int nv;
        float *pos;
        assert_int_equal(sf_draco_stream_encode_raw(s, big, &data, &size, NULL), SF_OK);
        assert_int_equal(sf_draco_decode_points(data, size, &nv, &pos, NULL), SF_OK);
        double worst = 0, own = extent(big, ch.n_vertices) / ((1 << 14) - 1);
        for (int j = 0; j < nv; j++)
            for (int k = 0; k < 3; k++)
                worst = fmax(worst, fabs(pos[3 * j + k] - big[3 * order[j] + k]));
        assert_true(worst <= own);
        free(pos), free(big);
        /* A clone (another thread's encoder) writes the same bytes. */
        sf_draco_stream *twin = sf_draco_stream_clone(s, NULL);
        assert_non_null(twin);
        assert_int_equal(sf_draco_stream_templated(twin), sf_draco_stream_templated(s));
        const unsigned char *a, *b;
        size_t na, nb;
        assert_int_equal(sf_draco_stream_encode_raw(s, ch.poses, &a, &na, NULL), SF_OK);
        assert_int_equal(sf_draco_stream_encode_raw(twin, ch.poses, &b, &nb, NULL), SF_OK);
        assert_int_equal(na, nb);
        assert_memory_equal(a, b, na);
        sf_draco_stream_free(twin);
        sf_draco_stream_free(s);
        sf_draco_encoder_free(e);
    }
}

/* A deterministic uniform number in [0, 1). */
static double uniform(uint64_t *s)
{
    uint64_t z = (*s += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return (double)((z ^ (z >> 31)) >> 11) / 9007199254740992.0;
}

/* The templated mesh writer against Draco's own encoder, byte for byte:
 * `e` writes from the template, `d` (draco_writer) is Draco's encoder. */
static void same_bytes(sf_draco_encoder *e, sf_draco_encoder *d, const double *v, int check_decode)
{
    const unsigned char *a, *b;
    size_t na, nb;
    sf_code ra = sf_draco_encode(e, v, &a, &na, NULL), rb = sf_draco_encode(d, v, &b, &nb, NULL);
    assert_int_equal(ra, rb);
    if (ra != SF_OK)
        return;
    assert_int_equal(na, nb);
    assert_memory_equal(a, b, na);
    if (!check_decode)
        return;
    /* The stock decoder gives the mesh back within the pose's step. */
    int nv, nt, *tri;
    float *pos;
    assert_int_equal(sf_draco_decode(a, na, &nv, &pos, &nt, &tri, NULL), SF_OK);
    assert_int_equal(nv, ch.n_vertices);
    double lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (int j = 0; j < nv; j++)
        for (int k = 0; k < 3; k++) {
            lo[k] = fmin(lo[k], pos[3 * j + k]);
            hi[k] = fmax(hi[k], pos[3 * j + k]);
        }
    double mesh_lo[3] = {INFINITY, INFINITY, INFINITY}, mesh_hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    sf_draco_box_grow(v, (size_t)ch.n_vertices, mesh_lo, mesh_hi);
    double step = extent(v, ch.n_vertices) / ((1 << 14) - 1);
    for (int k = 0; k < 3; k++)
        assert_true(fabs(lo[k] - mesh_lo[k]) <= step && fabs(hi[k] - mesh_hi[k]) <= step);
    free(pos);
    free(tri);
}

static void test_mesh_template(void **state)
{
    (void)state;
    sf_draco_opts o = {.position_bits = 14, .speed = 5};
    sf_draco_opts own = o;
    own.draco_writer = 1;
    sf_draco_encoder *e = sf_draco_encoder_new(&ch, &o, NULL), *d = sf_draco_encoder_new(&ch, &own, NULL);
    assert_non_null(e);
    assert_non_null(d);
    assert_int_equal(sf_draco_templated(e), 1);
    assert_int_equal(sf_draco_templated(d), 0);
    const size_t nv3 = 3 * (size_t)ch.n_vertices;
    /* Every training pose. */
    for (int p = 0; p < ch.n_poses; p++)
        same_bytes(e, d, ch.poses + (size_t)p * nv3, p % 8 == 0);
    /* Poses a model could give: random blends of training poses (weights
     * outside [0, 1] too), with per-vertex noise; and beyond the training
     * box: scaled up and moved. */
    double *v = malloc(sizeof *v * nv3);
    uint64_t seed = 42;
    for (int r = 0; r < 24; r++) {
        int p = (int)(uniform(&seed) * ch.n_poses), q = (int)(uniform(&seed) * ch.n_poses);
        double w = 2.4 * uniform(&seed) - 0.7, noise = r % 3 == 0 ? 0.05 : 0;
        for (size_t i = 0; i < nv3; i++)
            v[i] = (1 - w) * ch.poses[(size_t)p * nv3 + i] + w * ch.poses[(size_t)q * nv3 + i] +
                   noise * (uniform(&seed) - 0.5);
        same_bytes(e, d, v, r % 6 == 0);
    }
    for (size_t i = 0; i < nv3; i++)
        v[i] = 3 * ch.poses[i] + (i % 3 == 1 ? 40 : -7);
    same_bytes(e, d, v, 1);
    /* Every vertex at one point (Draco's range of 1). */
    for (size_t i = 0; i < nv3; i++)
        v[i] = 1.5;
    same_bytes(e, d, v, 0);
    /* A NaN, and an extent beyond float's range (Draco's encoder crashed
     * on it): refused by both, before Draco. */
    for (int k = 0; k < 2; k++) {
        memcpy(v, ch.poses, sizeof *v * nv3);
        if (k == 0)
            v[100] = NAN;
        else
            v[0] = -3e38, v[3] = 3e38;
        const unsigned char *data;
        size_t size;
        sf_error err;
        assert_int_equal(sf_draco_encode(e, v, &data, &size, &err), SF_ERR_INVALID);
        assert_int_equal(sf_draco_encode(d, v, &data, &size, &err), SF_ERR_INVALID);
    }
    /* A clone (another thread's encoder) shares the template: the same
     * bytes; a clone of Draco's encoder stays Draco's. */
    sf_draco_encoder *twin = sf_draco_encoder_clone(e, NULL), *dtwin = sf_draco_encoder_clone(d, NULL);
    assert_non_null(twin);
    assert_non_null(dtwin);
    assert_int_equal(sf_draco_templated(twin), 1);
    assert_int_equal(sf_draco_templated(dtwin), 0);
    assert_int_equal(sf_draco_position_id(twin), sf_draco_position_id(e));
    for (int p = 0; p < ch.n_poses; p += 5) {
        same_bytes(twin, d, ch.poses + (size_t)p * nv3, p == 0);
        same_bytes(dtwin, e, ch.poses + (size_t)p * nv3, 0);
    }
    sf_draco_encoder_free(twin);
    sf_draco_encoder_free(dtwin);
    sf_draco_encoder_free(e);
    sf_draco_encoder_free(d);
    /* Other options: a template where it holds to Draco, Draco's encoder
     * where not (speed 0's multi-parallelogram prediction); the same bytes
     * either way. */
    const sf_draco_opts odd[] = {{.position_bits = 10, .speed = 5},  {.position_bits = 16, .speed = 7},
                                 {.position_bits = 14, .speed = 0},  {.position_bits = 14, .speed = 10},
                                 {.position_bits = 14, .speed = 5, .sequential = 1}};
    for (size_t k = 0; k < sizeof odd / sizeof *odd; k++) {
        own = odd[k];
        own.draco_writer = 1;
        e = sf_draco_encoder_new(&ch, &odd[k], NULL);
        d = sf_draco_encoder_new(&ch, &own, NULL);
        assert_non_null(e);
        assert_non_null(d);
        print_message("  bits %d speed %d%s: %s\n", odd[k].position_bits, odd[k].speed,
                      odd[k].sequential ? " sequential" : "",
                      sf_draco_templated(e) ? "templated" : "Draco's encoder");
        if (odd[k].speed == 0)
            assert_int_equal(sf_draco_templated(e), 0);
        sf_draco_encoder *twin = sf_draco_encoder_clone(e, NULL);
        assert_non_null(twin);
        assert_int_equal(sf_draco_templated(twin), sf_draco_templated(e));
        for (int p = 0; p < ch.n_poses; p += 9) {
            same_bytes(e, d, ch.poses + (size_t)p * nv3, 0);
            same_bytes(twin, d, ch.poses + (size_t)p * nv3, 0);
        }
        sf_draco_encoder_free(twin);
        sf_draco_encoder_free(e);
        sf_draco_encoder_free(d);
    }
    free(v);
}

/* Poses from strokes, as the server makes them: the benchmark's stroke
 * sets, and the same strokes bent at random (each point moved up to 0.3 cm),
 * through the trained model; templated bytes == Draco's bytes. */
static void test_mesh_template_strokes(void **state)
{
    (void)state;
    sf_error err = {0};
    sf_train_opts to;
    sf_train_opts_default(&to);
    sf_model m;
    sf_poser poser;
    stroke_sets ss;
    assert_int_equal(sf_model_train(&ch, &to, &m, &err), SF_OK);
    assert_int_equal(sf_poser_init(&poser, &m, &err), SF_OK);
    assert_int_equal(stroke_sets_make(&m, 50, &ss), 0);
    sf_draco_opts o = {.position_bits = 14, .speed = 5}, own = o;
    own.draco_writer = 1;
    sf_draco_encoder *e = sf_draco_encoder_new(&ch, &o, NULL), *d = sf_draco_encoder_new(&ch, &own, NULL);
    assert_int_equal(sf_draco_templated(e), 1);
    sf_view front;
    sf_view_named("front", &front, NULL);
    uint64_t seed = 7;
    double uv[STROKE_SET_STROKES][50 * 2];
    int posed = 0;
    for (int i = 0; i < 2 * ss.n_sets; i += 3) {
        sf_stroke in[STROKE_SET_STROKES];
        for (int k = 0; k < STROKE_SET_STROKES; k++) {
            memcpy(uv[k], stroke_sets_stroke(&ss, i % ss.n_sets, k), sizeof uv[k]);
            if (i >= ss.n_sets)
                for (int j = 0; j < 100; j++)
                    uv[k][j] += 0.6 * (uniform(&seed) - 0.5);
            in[k] = (sf_stroke){50, uv[k]};
        }
        sf_pose_request req = {.view = front, .n_strokes = STROKE_SET_STROKES, .strokes = in,
                               .want_mesh = 1};
        sf_pose_result r;
        if (sf_pose(&poser, &req, &r, &err) != SF_OK) /* a bent stroke may be refused */
            continue;
        same_bytes(e, d, r.vertices, i % 15 == 0);
        sf_pose_result_free(&r);
        posed++;
    }
    print_message("  %d poses from strokes: the templated bytes are Draco's\n", posed);
    assert_true(posed >= ss.n_sets / 3);
    sf_draco_encoder_free(e);
    sf_draco_encoder_free(d);
    stroke_sets_free(&ss);
    sf_poser_free(&poser);
    sf_model_free(&m);
}

/* A small character of another shape: a 6 × 6 grid of quads with a hole
 * (one quad left out), so boundaries and few vertices (the entry order's
 * grid is not the 1023 of a big mesh). */
static void test_mesh_template_small(void **state)
{
    (void)state;
    enum { N = 6 };
    int face_start[N * N], face_vertices[4 * N * N], nf = 0;
    face_start[0] = 0;
    for (int i = 0; i + 1 < N; i++)
        for (int j = 0; j + 1 < N; j++) {
            if (i == 2 && j == 2)
                continue;
            int *f = face_vertices + 4 * nf;
            f[0] = i * N + j, f[1] = i * N + j + 1, f[2] = (i + 1) * N + j + 1, f[3] = (i + 1) * N + j;
            nf++;
            face_start[nf] = 4 * nf;
        }
    sf_character small = {.n_vertices = N * N, .n_faces = nf, .face_start = face_start,
                          .face_vertices = face_vertices};
    strcpy(small.name, "grid");
    sf_draco_opts o = {.position_bits = 14, .speed = 5}, own = o;
    own.draco_writer = 1;
    sf_draco_encoder *e = sf_draco_encoder_new(&small, &o, NULL), *d = sf_draco_encoder_new(&small, &own, NULL);
    assert_non_null(e);
    assert_non_null(d);
    assert_int_equal(sf_draco_templated(e), 1);
    double v[3 * N * N];
    uint64_t seed = 3;
    for (int r = 0; r < 20; r++) {
        for (int i = 0; i < N * N; i++) {
            v[3 * i] = i % N + 0.3 * (uniform(&seed) - 0.5);
            v[3 * i + 1] = i / N + 0.3 * (uniform(&seed) - 0.5);
            v[3 * i + 2] = r * (uniform(&seed) - 0.5);
        }
        same_bytes(e, d, v, 0);
    }
    sf_draco_encoder_free(e);
    sf_draco_encoder_free(d);
}

static void test_bad_input(void **state)
{
    (void)state;
    sf_draco_opts o = {.position_bits = 40, .speed = 5};
    sf_error err;
    assert_null(sf_draco_encoder_new(&ch, &o, &err));
    assert_int_equal(err.code, SF_ERR_INVALID);
    unsigned char junk[64];
    for (size_t i = 0; i < sizeof junk; i++)
        junk[i] = (unsigned char)(i * 37 + 11);
    int nv, nt, *tri;
    float *pos;
    assert_int_equal(sf_draco_decode(junk, sizeof junk, &nv, &pos, &nt, &tri, &err), SF_ERR_FORMAT);
    assert_null(pos);
    /* A valid stream cut short. */
    o.position_bits = 12;
    sf_draco_encoder *e = sf_draco_encoder_new(&ch, &o, NULL);
    const unsigned char *data;
    size_t size;
    assert_int_equal(sf_draco_encode(e, ch.poses, &data, &size, NULL), SF_OK);
    assert_int_equal(sf_draco_decode(data, size / 2, &nv, &pos, &nt, &tri, &err), SF_ERR_FORMAT);
    assert_int_equal(sf_draco_decode_points(junk, sizeof junk, &nv, &pos, &err), SF_ERR_FORMAT);
    assert_null(pos);
    double lo[3] = {0, 0, 0}, hi[3] = {1, 1, 1};
    assert_null(sf_draco_stream_new(&ch, ch.poses, lo, hi,
                                    &(sf_draco_opts){.position_bits = 0, .speed = 5}, &err));
    o.position_bits = 14;
    assert_null(sf_draco_stream_new(&ch, ch.poses, hi, lo, &o, &err)); /* empty box */
    assert_int_equal(err.code, SF_ERR_INVALID);
    sf_draco_encoder_free(e);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_sequential_round_trip),
        cmocka_unit_test(test_edgebreaker_is_smaller),
        cmocka_unit_test(test_stream_order),
        cmocka_unit_test(test_mesh_template),
        cmocka_unit_test(test_mesh_template_strokes),
        cmocka_unit_test(test_mesh_template_small),
        cmocka_unit_test(test_bad_input),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
