/* Keyframe animation: the cardinal spline as keyframe weights (partition of
 * unity, exact at keyframes, C1 at interior keyframes for non-uniform times,
 * tension, clamping, refusals), frame sampling, and with a trained model the
 * affine FP → mesh map that lets a glTF morph-target animation reproduce
 * every frame; the GLB is parsed back and its weights re-posed. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <jansson.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "animation.h"
#include "character.h"
#include "gltf_animation.h"
#include "model.h"

#define NK 5
static const double times5[NK] = {0.0, 0.3, 1.0, 1.2, 2.5}; /* non-uniform */

static sf_character ch;
static sf_model model;

static int setup(void **state)
{
    (void)state;
    sf_error err = {0};
    sf_train_opts o;
    sf_train_opts_default(&o);
    if (sf_character_load(CHARACTERS_DIR "/ict-generic", &ch, &err) != SF_OK ||
        sf_model_train(&ch, &o, &model, &err) != SF_OK) {
        fprintf(stderr, "%s\n", err.message);
        return -1;
    }
    return 0;
}

static int teardown(void **state)
{
    (void)state;
    sf_model_free(&model);
    sf_character_free(&ch);
    return 0;
}

/* A curve through NK scalar values (or the weight of key `key` if key >= 0). */
static const double vals5[NK] = {1.0, -2.0, 0.5, 3.0, 2.0};

static double curve(const double *times, int n, double c, double t, int key)
{
    double w[SF_ANIM_MAX_KEYFRAMES];
    assert_int_equal(sf_spline_weights(times, n, c, t, w, NULL), SF_OK);
    if (key >= 0)
        return w[key];
    double v;
    sf_spline_blend(w, n, vals5, 1, &v);
    return v;
}

static void test_partition_of_unity(void **state)
{
    (void)state;
    const double tensions[] = {0.0, 0.3, 0.9};
    double w[NK];
    for (int ti = 0; ti < 3; ti++)
        for (int n = 1; n <= NK; n++)
            for (int s = -20; s <= 300; s++) {
                double t = s * 0.01;
                assert_int_equal(sf_spline_weights(times5, n, tensions[ti], t, w, NULL), SF_OK);
                double sum = 0;
                for (int i = 0; i < n; i++)
                    sum += w[i];
                assert_true(fabs(sum - 1.0) < 1e-12);
            }
    /* Catmull-Rom overshoots: some weight is negative inside a segment. */
    assert_int_equal(sf_spline_weights(times5, NK, 0.0, 0.65, w, NULL), SF_OK);
    assert_true(w[0] < 0 || w[3] < 0);
}

static void test_exact_at_keyframes(void **state)
{
    (void)state;
    double w[NK];
    for (int c10 = 0; c10 < 10; c10 += 3)
        for (int i = 0; i < NK; i++) {
            assert_int_equal(sf_spline_weights(times5, NK, c10 / 10.0, times5[i], w, NULL), SF_OK);
            for (int j = 0; j < NK; j++)
                assert_true(w[j] == (i == j ? 1.0 : 0.0));
        }
}

/* Second-order one-sided derivatives at t from the left and the right. */
static void one_sided(const double *times, int n, double c, double t, int key, double *left,
                      double *right)
{
    const double h = 1e-5;
    *left = (3 * curve(times, n, c, t, key) - 4 * curve(times, n, c, t - h, key) +
             curve(times, n, c, t - 2 * h, key)) / (2 * h);
    *right = (-3 * curve(times, n, c, t, key) + 4 * curve(times, n, c, t + h, key) -
              curve(times, n, c, t + 2 * h, key)) / (2 * h);
}

static void test_c1_nonuniform(void **state)
{
    (void)state;
    for (int c10 = 0; c10 < 10; c10 += 4) {
        double c = c10 / 10.0;
        for (int i = 1; i < NK - 1; i++) {
            double l, r;
            one_sided(times5, NK, c, times5[i], -1, &l, &r);
            double want = (1 - c) * (vals5[i + 1] - vals5[i - 1]) / (times5[i + 1] - times5[i - 1]);
            assert_true(fabs(l - r) < 1e-6);
            assert_true(fabs(l - want) < 1e-6);
            for (int k = 0; k < NK; k++) { /* every weight is C1 too */
                one_sided(times5, NK, c, times5[i], k, &l, &r);
                assert_true(fabs(l - r) < 1e-6);
            }
        }
        /* End tangents: one-sided differences (end points duplicated). */
        double l, r;
        one_sided(times5, NK, c, times5[0], -1, &l, &r);
        assert_true(fabs(r - (1 - c) * (vals5[1] - vals5[0]) / (times5[1] - times5[0])) < 1e-6);
        assert_true(fabs(l) < 1e-9); /* constant before the first keyframe */
        one_sided(times5, NK, c, times5[NK - 1], -1, &l, &r);
        assert_true(fabs(l - (1 - c) * (vals5[NK - 1] - vals5[NK - 2]) /
                                 (times5[NK - 1] - times5[NK - 2])) < 1e-6);
        assert_true(fabs(r) < 1e-9);
    }
}

static void test_tension(void **state)
{
    (void)state;
    /* Two keyframes with Catmull-Rom: the straight line. */
    const double t2[2] = {1.0, 3.0};
    double w[2];
    for (int s = 0; s <= 20; s++) {
        double t = 1.0 + s * 0.1;
        assert_int_equal(sf_spline_weights(t2, 2, 0.0, t, w, NULL), SF_OK);
        assert_true(fabs(w[1] - (t - 1.0) / 2.0) < 1e-12);
    }
    /* Tangents scale by 1 − c, so tighter curves stray less from the chords
     * (measured at mid-segment, where the tangent terms weigh most). */
    double prev = INFINITY;
    for (int c10 = 0; c10 < 10; c10 += 3) {
        double c = c10 / 10.0, dev = 0;
        for (int i = 0; i + 1 < NK; i++) {
            double mid = 0.5 * (times5[i] + times5[i + 1]);
            dev += fabs(curve(times5, NK, c, mid, -1) - 0.5 * (vals5[i] + vals5[i + 1]));
        }
        assert_true(dev < prev);
        prev = dev;
    }
    double l0, r0, l5, r5;
    one_sided(times5, NK, 0.0, times5[2], -1, &l0, &r0);
    one_sided(times5, NK, 0.5, times5[2], -1, &l5, &r5);
    assert_true(fabs(l5 - 0.5 * l0) < 1e-6);
}

static void test_clamping(void **state)
{
    (void)state;
    double w[NK];
    const double outside[] = {-1e9, -0.5, 2.5000001, 7.0, 1e300};
    for (int k = 0; k < 5; k++) {
        assert_int_equal(sf_spline_weights(times5, NK, 0.2, outside[k], w, NULL), SF_OK);
        int end = outside[k] < 0 ? 0 : NK - 1;
        for (int j = 0; j < NK; j++)
            assert_true(w[j] == (j == end ? 1.0 : 0.0));
    }
    const double one = 4.0;
    for (double t = -3; t < 10; t += 1.5) {
        assert_int_equal(sf_spline_weights(&one, 1, 0.0, t, w, NULL), SF_OK);
        assert_true(w[0] == 1.0);
    }
}

static void test_invalid(void **state)
{
    (void)state;
    sf_error err = {0};
    double w[SF_ANIM_MAX_KEYFRAMES + 1], big[SF_ANIM_MAX_KEYFRAMES + 1];
    for (int i = 0; i <= SF_ANIM_MAX_KEYFRAMES; i++)
        big[i] = i;
    assert_int_equal(sf_spline_weights(times5, 0, 0.0, 0.0, w, &err), SF_ERR_INVALID);
    assert_int_equal(sf_spline_weights(big, SF_ANIM_MAX_KEYFRAMES + 1, 0.0, 0.0, w, &err),
                     SF_ERR_INVALID);
    assert_int_equal(sf_spline_weights(big, SF_ANIM_MAX_KEYFRAMES, 0.0, 0.0, w, &err), SF_OK);
    const double dup[3] = {0.0, 1.0, 1.0}, back[3] = {0.0, 2.0, 1.0}, nan3[3] = {0.0, NAN, 2.0},
                 inf3[3] = {0.0, 1.0, INFINITY};
    assert_int_equal(sf_spline_weights(dup, 3, 0.0, 0.5, w, &err), SF_ERR_INVALID);
    assert_non_null(strstr(err.message, "increase strictly"));
    assert_int_equal(sf_spline_weights(back, 3, 0.0, 0.5, w, &err), SF_ERR_INVALID);
    assert_int_equal(sf_spline_weights(nan3, 3, 0.0, 0.5, w, &err), SF_ERR_INVALID);
    assert_int_equal(sf_spline_weights(inf3, 3, 0.0, 0.5, w, &err), SF_ERR_INVALID);
    assert_int_equal(sf_spline_weights(times5, NK, 0.0, NAN, w, &err), SF_ERR_INVALID);
    const double bad_c[] = {-0.1, 1.0, 1.5, NAN};
    for (int i = 0; i < 4; i++) {
        assert_int_equal(sf_spline_weights(times5, NK, bad_c[i], 0.5, w, &err), SF_ERR_INVALID);
        assert_non_null(strstr(err.message, "tension"));
    }
    int nf;
    const double bad_fps[] = {0.0, -24.0, 240.5, NAN, INFINITY};
    for (int i = 0; i < 5; i++)
        assert_int_equal(sf_animation_frame_count(0, 1, bad_fps[i], &nf, &err), SF_ERR_INVALID);
    assert_int_equal(sf_animation_frame_count(0, 1, 240.0, &nf, &err), SF_OK);
    assert_int_equal(nf, 241);
    assert_int_equal(sf_animation_frame_count(0, 1000, 24, &nf, &err), SF_ERR_INVALID);
    assert_non_null(strstr(err.message, "10000 frames"));
    assert_int_equal(sf_animation_frame_count(0, 9999 / 24.0, 24, &nf, &err), SF_OK);
    assert_int_equal(nf, SF_ANIM_MAX_FRAMES);
    assert_int_equal(sf_animation_frame_count(0, 10000 / 24.0, 24, &nf, &err), SF_ERR_INVALID);
    assert_int_equal(sf_animation_frame_count(1, 0, 24, &nf, &err), SF_ERR_INVALID);
    sf_anim_frames f;
    assert_int_equal(sf_animation_frames(dup, 3, 0.0, 24, &f, &err), SF_ERR_INVALID);
    assert_null(f.times);

    /* Keyframe sets: sorting refuses duplicates and non-finite values. */
    sf_keyframes k;
    assert_int_equal(sf_keyframes_alloc(&k, 0, 3, &err), SF_ERR_INVALID);
    assert_int_equal(sf_keyframes_alloc(&k, SF_ANIM_MAX_KEYFRAMES + 1, 3, &err), SF_ERR_INVALID);
    assert_int_equal(sf_keyframes_alloc(&k, 3, 2, &err), SF_OK);
    k.times[0] = 2.0, k.times[1] = 1.0, k.times[2] = 2.0;
    assert_int_equal(sf_keyframes_sort(&k, &err), SF_ERR_INVALID);
    assert_non_null(strstr(err.message, "keyframes 0 and 2 are both at 2 s"));
    k.times[2] = 3.0;
    k.values[3] = NAN;
    assert_int_equal(sf_keyframes_sort(&k, &err), SF_ERR_INVALID);
    assert_non_null(strstr(err.message, "keyframe 1: value 1"));
    k.values[3] = 0;
    k.times[1] = INFINITY;
    assert_int_equal(sf_keyframes_sort(&k, &err), SF_ERR_INVALID);
    k.times[1] = 1.0;
    k.tension = 1.0;
    assert_int_equal(sf_keyframes_sort(&k, &err), SF_ERR_INVALID);
    sf_keyframes_free(&k);
}

static void test_sort_and_sample(void **state)
{
    (void)state;
    sf_keyframes k;
    assert_int_equal(sf_keyframes_alloc(&k, 3, 2, NULL), SF_OK);
    const double t[3] = {1.0, -0.5, 0.25};
    for (int i = 0; i < 3; i++) {
        k.times[i] = t[i];
        k.values[2 * i] = i, k.values[2 * i + 1] = 10 * i;
        snprintf(k.labels[i], SF_NAME_LEN, "k%d", i);
    }
    assert_int_equal(sf_keyframes_sort(&k, NULL), SF_OK);
    assert_true(k.times[0] == -0.5 && k.times[1] == 0.25 && k.times[2] == 1.0);
    assert_string_equal(k.labels[0], "k1");
    assert_string_equal(k.labels[2], "k0");
    assert_true(k.values[0] == 1 && k.values[1] == 10 && k.values[4] == 0);
    double out[2];
    assert_int_equal(sf_spline_sample(&k, 0.25, out, NULL), SF_OK);
    assert_true(out[0] == 2 && out[1] == 20);
    assert_int_equal(sf_spline_sample(&k, 5.0, out, NULL), SF_OK);
    assert_true(out[0] == 0 && out[1] == 0);
    sf_keyframes_free(&k);
}

static void test_frames(void **state)
{
    (void)state;
    sf_anim_frames f;
    const double t3[3] = {0.0, 0.5, 1.0};
    assert_int_equal(sf_animation_frames(t3, 3, 0.0, 24, &f, NULL), SF_OK);
    assert_int_equal(f.n_frames, 25);
    assert_int_equal(f.n_keys, 3);
    for (int j = 0; j < 25; j++)
        assert_true(fabs(f.times[j] - j / 24.0) < 1e-15);
    assert_true(f.times[24] == 1.0);
    assert_true(f.weights[12 * 3 + 1] == 1.0); /* frame 12 is keyframe 1 */
    sf_anim_frames_free(&f);

    const double t_odd[2] = {0.0, 1.01}, t_hair[2] = {2.0, 3.0 + 1e-9}, t_tiny[2] = {0.0, 1e-3};
    assert_int_equal(sf_animation_frames(t_odd, 2, 0.0, 24, &f, NULL), SF_OK);
    assert_int_equal(f.n_frames, 26); /* 0 .. 24/24, then 1.01 clamped */
    assert_true(f.times[25] == 1.01 && fabs(f.times[24] - 1.0) < 1e-15);
    sf_anim_frames_free(&f);
    assert_int_equal(sf_animation_frames(t_hair, 2, 0.0, 24, &f, NULL), SF_OK);
    assert_int_equal(f.n_frames, 25); /* no frame 1e-9 s before the last */
    assert_true(f.times[0] == 2.0 && f.times[24] == t_hair[1]);
    for (int j = 1; j < f.n_frames; j++)
        assert_true(f.times[j] > f.times[j - 1]);
    sf_anim_frames_free(&f);
    assert_int_equal(sf_animation_frames(t_tiny, 2, 0.0, 24, &f, NULL), SF_OK);
    assert_int_equal(f.n_frames, 2);
    sf_anim_frames_free(&f);
    const double one = 3.0;
    assert_int_equal(sf_animation_frames(&one, 1, 0.0, 60, &f, NULL), SF_OK);
    assert_int_equal(f.n_frames, 1);
    assert_true(f.times[0] == 3.0 && f.weights[0] == 1.0);
    sf_anim_frames_free(&f);
    assert_int_equal(sf_animation_frames(times5, NK, 0.0, 30, &f, NULL), SF_OK);
    assert_int_equal(f.n_frames, 76);
    sf_anim_frames_free(&f);
}

/* Keyframes from training poses `poses` at times `t`. */
static void keys_from_poses(sf_keyframes *k, const int *poses, const double *t, int n,
                            double tension)
{
    int D = 3 * ch.n_features;
    assert_int_equal(sf_keyframes_alloc(k, n, D, NULL), SF_OK);
    k->tension = tension;
    for (int i = 0; i < n; i++) {
        k->times[i] = t[i];
        memcpy(k->values + (size_t)i * D, model.fp_poses + (size_t)poses[i] * D,
               sizeof(double) * D);
        snprintf(k->labels[i], SF_NAME_LEN, "%s", ch.pose_names[poses[i]]);
    }
    assert_int_equal(sf_keyframes_sort(k, NULL), SF_OK);
}

static double max_dist(const double *a, const double *b, int nv)
{
    double worst = 0;
    for (int v = 0; v < nv; v++) {
        double d = hypot(hypot(a[3 * v] - b[3 * v], a[3 * v + 1] - b[3 * v + 1]),
                         a[3 * v + 2] - b[3 * v + 2]);
        worst = fmax(worst, d);
    }
    return worst;
}

/* mesh(Σ w_i key_i) = Σ w_i mesh(key_i): the map is affine, Σ w_i = 1. */
static void test_affine_blend(void **state)
{
    (void)state;
    assert_int_equal(model.dual.map.k, 1);
    const int poses[4] = {0, 2, 9, 5};
    const double t[4] = {0.0, 0.4, 1.5, 1.75};
    sf_keyframes k;
    keys_from_poses(&k, poses, t, 4, 0.2);
    size_t M = (size_t)3 * ch.n_vertices;
    double *meshes = malloc(sizeof *meshes * M * 4), *blend = malloc(sizeof *blend * M),
           *direct = malloc(sizeof *direct * M), *fps = malloc(sizeof *fps * k.dim);
    for (int i = 0; i < 4; i++)
        assert_int_equal(sf_model_fps_to_mesh(&model, k.values + (size_t)i * k.dim,
                                              meshes + i * M, NULL), SF_OK);
    sf_anim_frames f;
    assert_int_equal(sf_animation_frames(k.times, k.n, k.tension, 24, &f, NULL), SF_OK);
    double worst = 0;
    for (int j = 0; j < f.n_frames; j++) {
        const double *w = f.weights + (size_t)j * k.n;
        sf_spline_blend(w, k.n, k.values, k.dim, fps);
        assert_int_equal(sf_model_fps_to_mesh(&model, fps, direct, NULL), SF_OK);
        sf_spline_blend(w, k.n, meshes, (int)M, blend);
        worst = fmax(worst, max_dist(blend, direct, ch.n_vertices));
    }
    print_message("  %d frames: worst |Σ w mesh(key) − mesh(Σ w key)| = %.2e cm\n", f.n_frames,
                  worst);
    assert_true(worst < 1e-4);
    sf_anim_frames_free(&f);
    free(meshes), free(blend), free(direct), free(fps);
    sf_keyframes_free(&k);
}

static uint32_t get32(const unsigned char *p)
{
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

static float getf(const unsigned char *p)
{
    uint32_t u = get32(p);
    float x;
    memcpy(&x, &u, sizeof x);
    return x;
}

static json_t *item(json_t *root, const char *key, int index)
{
    json_t *v = json_array_get(json_object_get(root, key), (size_t)index);
    assert_non_null(v);
    return v;
}

static int integer(json_t *obj, const char *key)
{
    json_t *v = json_object_get(obj, key);
    assert_true(json_is_integer(v));
    return (int)json_integer_value(v);
}

/* Accessor `a` of the file: its bytes in BIN, checked against its view. */
static const unsigned char *accessor_data(json_t *root, const unsigned char *bin, size_t bin_len,
                                          int a, int component, const char *type, int count)
{
    json_t *acc = item(root, "accessors", a);
    assert_int_equal(integer(acc, "componentType"), component);
    assert_string_equal(json_string_value(json_object_get(acc, "type")), type);
    assert_int_equal(integer(acc, "count"), count);
    json_t *view = item(root, "bufferViews", integer(acc, "bufferView"));
    assert_int_equal(integer(view, "buffer"), 0);
    size_t off = (size_t)integer(view, "byteOffset"), len = (size_t)integer(view, "byteLength");
    int comps = strcmp(type, "VEC3") == 0 ? 3 : 1;
    assert_int_equal(len, (size_t)count * comps * 4);
    assert_true(off % 4 == 0 && off + len <= bin_len);
    return bin + off;
}

/* min/max of an accessor equal its float data exactly. */
static void assert_bounds(json_t *root, int a, const unsigned char *data, int count, int comps)
{
    json_t *acc = item(root, "accessors", a);
    for (int j = 0; j < comps; j++) {
        float lo = INFINITY, hi = -INFINITY;
        for (int i = 0; i < count; i++) {
            lo = fminf(lo, getf(data + 4 * ((size_t)i * comps + j)));
            hi = fmaxf(hi, getf(data + 4 * ((size_t)i * comps + j)));
        }
        assert_true(json_number_value(json_array_get(json_object_get(acc, "min"), j)) == lo);
        assert_true(json_number_value(json_array_get(json_object_get(acc, "max"), j)) == hi);
    }
}

static void test_glb(void **state)
{
    (void)state;
    const int poses[3] = {0, 2, 9};
    const double t[3] = {0.0, 0.5, 1.0};
    sf_keyframes k;
    keys_from_poses(&k, poses, t, 3, 0.0);
    sf_gltf_buf out = {0};
    int nf;
    assert_int_equal(sf_gltf_keyframe_animation(&model, &k, 24, &out, &nf, NULL), SF_OK);
    assert_int_equal(nf, 25);
    print_message("  3 keyframes, 25 frames at 24 fps: GLB %zu bytes\n", out.len);

    const unsigned char *g = out.data;
    assert_true(out.len % 4 == 0);
    assert_memory_equal(g, "glTF", 4);
    assert_int_equal(get32(g + 4), 2);
    assert_int_equal(get32(g + 8), out.len);
    size_t json_len = get32(g + 12);
    assert_int_equal(json_len % 4, 0);
    assert_memory_equal(g + 16, "JSON", 4);
    const unsigned char *binh = g + 20 + json_len;
    size_t bin_len = get32(binh);
    assert_memory_equal(binh + 4, "BIN\0", 4);
    assert_int_equal(20 + json_len + 8 + bin_len, out.len);
    const unsigned char *bin = binh + 8;

    json_error_t jerr;
    json_t *root = json_loadb((const char *)g + 20, json_len, 0, &jerr);
    if (!root)
        fail_msg("JSON: %s at %d", jerr.text, jerr.position);
    assert_string_equal(json_string_value(json_object_get(json_object_get(root, "asset"),
                                                          "version")), "2.0");
    assert_null(json_object_get(root, "extensionsUsed"));
    assert_int_equal(integer(root, "scene"), 0);
    assert_int_equal(json_integer_value(item(item(root, "scenes", 0), "nodes", 0)), 0);
    json_t *node = item(root, "nodes", 0);
    assert_int_equal(integer(node, "mesh"), 0);
    for (int j = 0; j < 3; j++)
        assert_true(json_real_value(json_array_get(json_object_get(node, "scale"), j)) == 0.01);
    assert_int_equal(integer(item(root, "buffers", 0), "byteLength"), bin_len);

    json_t *mesh = item(root, "meshes", 0), *prim = item(mesh, "primitives", 0);
    assert_int_equal(integer(prim, "mode"), 4);
    json_t *targets = json_object_get(prim, "targets");
    assert_int_equal(json_array_size(targets), 3);
    assert_int_equal(json_array_size(json_object_get(mesh, "weights")), 3);
    json_t *names = json_object_get(json_object_get(mesh, "extras"), "targetNames");
    assert_int_equal(json_array_size(names), 3);
    assert_string_equal(json_string_value(json_array_get(names, 1)), "smile_open");
    assert_true(json_number_value(item(mesh, "weights", 0)) == 1.0);
    assert_true(json_number_value(item(mesh, "weights", 1)) == 0.0);

    int nv = ch.n_vertices, n_idx = 0;
    for (int f = 0; f < ch.n_faces; f++)
        n_idx += 3 * (ch.face_start[f + 1] - ch.face_start[f] - 2);
    int pos_a = integer(json_object_get(prim, "attributes"), "POSITION");
    const unsigned char *pos = accessor_data(root, bin, bin_len, pos_a, 5126, "VEC3", nv);
    assert_bounds(root, pos_a, pos, nv, 3);
    const unsigned char *idx = accessor_data(root, bin, bin_len, integer(prim, "indices"), 5125,
                                             "SCALAR", n_idx);
    /* The first polygon, fanned. */
    const int *fv = ch.face_vertices;
    assert_int_equal(get32(idx), fv[0]);
    assert_int_equal(get32(idx + 4), fv[1]);
    assert_int_equal(get32(idx + 8), fv[2]);
    for (int i = 0; i < n_idx; i++)
        assert_true(get32(idx + 4 * (size_t)i) < (uint32_t)nv);
    const unsigned char *tgt[3];
    for (int i = 0; i < 3; i++) {
        int a = integer(json_array_get(targets, i), "POSITION");
        tgt[i] = accessor_data(root, bin, bin_len, a, 5126, "VEC3", nv);
        assert_bounds(root, a, tgt[i], nv, 3);
    }

    json_t *anim = item(root, "animations", 0), *sampler = item(anim, "samplers", 0),
           *channel = item(anim, "channels", 0);
    assert_string_equal(json_string_value(json_object_get(sampler, "interpolation")), "LINEAR");
    assert_int_equal(integer(channel, "sampler"), 0);
    json_t *target = json_object_get(channel, "target");
    assert_int_equal(integer(target, "node"), 0);
    assert_string_equal(json_string_value(json_object_get(target, "path")), "weights");
    int in_a = integer(sampler, "input"), out_a = integer(sampler, "output");
    const unsigned char *times = accessor_data(root, bin, bin_len, in_a, 5126, "SCALAR", nf);
    assert_bounds(root, in_a, times, nf, 1);
    const unsigned char *weights = accessor_data(root, bin, bin_len, out_a, 5126, "SCALAR", 3 * nf);

    /* The file's weights at a frame give that frame's posed mesh. */
    size_t M = (size_t)3 * nv;
    double *fps = malloc(sizeof *fps * k.dim), *direct = malloc(sizeof *direct * M),
           *shown = malloc(sizeof *shown * M);
    double worst = 0;
    for (int j = 0; j < nf; j += 5) {
        assert_true(fabs(getf(times + 4 * j) - j / 24.0) < 1e-7);
        double w[3];
        assert_int_equal(sf_spline_weights(k.times, 3, 0.0, j / 24.0, w, NULL), SF_OK);
        sf_spline_blend(w, 3, k.values, k.dim, fps);
        assert_int_equal(sf_model_fps_to_mesh(&model, fps, direct, NULL), SF_OK);
        for (size_t x = 0; x < M; x++) {
            double v = getf(pos + 4 * x);
            for (int i = 0; i < 3; i++)
                v += getf(weights + 4 * ((size_t)j * 3 + i)) * getf(tgt[i] + 4 * x);
            shown[x] = v;
        }
        worst = fmax(worst, max_dist(shown, direct, nv));
    }
    print_message("  worst vertex error of the file's frames %.2e cm\n", worst);
    assert_true(worst < 1e-3);
    free(fps), free(direct), free(shown);
    json_decref(root);
    free(out.data);
    sf_keyframes_free(&k);
}

static void test_glb_refusals(void **state)
{
    (void)state;
    size_t M = (size_t)3 * ch.n_vertices;
    double times[2] = {0.0, 1.0}, w[4] = {1, 0, 0, 1};
    sf_gltf_morph_animation a = {.character = &ch, .base = ch.poses, .n_targets = 2,
                                 .targets = ch.poses, .n_frames = 2, .times = times,
                                 .weights = w};
    sf_gltf_buf out = {0};
    sf_error err;
    assert_int_equal(sf_gltf_write_morph_animation(&a, &out, &err), SF_OK);
    assert_true(out.len > 3 * M * 4);
    times[0] = -0.5;
    assert_int_equal(sf_gltf_write_morph_animation(&a, &out, &err), SF_ERR_INVALID);
    assert_int_equal(out.len, 0);
    times[0] = 1.0, times[1] = 1.0 + 1e-12; /* equal in float32 */
    assert_int_equal(sf_gltf_write_morph_animation(&a, &out, &err), SF_ERR_INVALID);
    assert_non_null(strstr(err.message, "float32"));
    times[0] = 0.0, times[1] = 1.0;
    w[2] = NAN;
    assert_int_equal(sf_gltf_write_morph_animation(&a, &out, &err), SF_ERR_INVALID);
    w[2] = 1e300; /* not a float */
    assert_int_equal(sf_gltf_write_morph_animation(&a, &out, &err), SF_ERR_INVALID);
    w[2] = 0;
    a.n_targets = 0;
    assert_int_equal(sf_gltf_write_morph_animation(&a, &out, &err), SF_ERR_INVALID);
    a.n_targets = 2;
    a.n_frames = 0;
    assert_int_equal(sf_gltf_write_morph_animation(&a, &out, &err), SF_ERR_INVALID);
    free(out.data);

    /* Keyframes before time 0 have no glTF clip; FP rows must match the model. */
    const int poses[2] = {0, 1};
    const double t[2] = {-1.0, 0.0};
    sf_keyframes k;
    keys_from_poses(&k, poses, t, 2, 0.0);
    sf_gltf_buf o2 = {0};
    assert_int_equal(sf_gltf_keyframe_animation(&model, &k, 24, &o2, NULL, &err), SF_ERR_INVALID);
    assert_non_null(strstr(err.message, ">= 0"));
    k.dim = 3;
    assert_int_equal(sf_gltf_keyframe_animation(&model, &k, 24, &o2, NULL, &err), SF_ERR_INVALID);
    free(o2.data);
    sf_keyframes_free(&k);
}

/* Per-keyframe timing: linear and hold segments, easing; names both ways;
 * a bad timing refused; NULL timing is the spline exactly. */
static void test_timed_weights(void **state)
{
    (void)state;
    const double times[3] = {0, 1, 3};
    sf_key_timing timing[3] = {{SF_INTERP_LINEAR, SF_EASE_NONE}, {SF_INTERP_HOLD, SF_EASE_NONE}, {0, 0}};
    double w[3], v[3];
    assert_int_equal(sf_timed_weights(times, timing, 3, 0.0, 0.25, w, NULL), SF_OK);
    assert_float_equal(w[0], 0.75, 1e-12);
    assert_float_equal(w[1], 0.25, 1e-12);
    assert_float_equal(w[2], 0.0, 0);
    assert_int_equal(sf_timed_weights(times, timing, 3, 0.0, 2.9, w, NULL), SF_OK);
    assert_float_equal(w[1], 1.0, 0); /* held until the next keyframe */
    assert_int_equal(sf_timed_weights(times, timing, 3, 0.0, 3.0, w, NULL), SF_OK);
    assert_float_equal(w[2], 1.0, 0);
    timing[0].ease = SF_EASE_IN_OUT;
    assert_int_equal(sf_timed_weights(times, timing, 3, 0.0, 0.25, w, NULL), SF_OK);
    assert_float_equal(w[1], 0.25 * 0.25 * (3 - 0.5), 1e-12);
    timing[0].ease = SF_EASE_IN;
    assert_int_equal(sf_timed_weights(times, timing, 3, 0.0, 0.5, w, NULL), SF_OK);
    assert_float_equal(w[1], 0.25, 1e-12);
    timing[0].ease = SF_EASE_OUT;
    assert_int_equal(sf_timed_weights(times, timing, 3, 0.0, 0.5, w, NULL), SF_OK);
    assert_float_equal(w[1], 0.75, 1e-12);
    for (double t = 0; t <= 3; t += 0.125) {
        assert_int_equal(sf_timed_weights(times, NULL, 3, 0.3, t, w, NULL), SF_OK);
        assert_int_equal(sf_spline_weights(times, 3, 0.3, t, v, NULL), SF_OK);
        assert_memory_equal(w, v, sizeof w);
    }
    sf_key_timing bad[3] = {{3, 0}, {0, 0}, {0, 0}};
    sf_error err = {0};
    assert_int_equal(sf_timed_weights(times, bad, 3, 0.0, 0.5, w, &err), SF_ERR_INVALID);
    sf_anim_frames f;
    assert_int_equal(sf_animation_frames_timed(times, bad, 3, 0.0, 24, &f, &err), SF_ERR_INVALID);
    for (int i = 0; i < 3; i++)
        assert_int_equal(sf_interp_parse(sf_interp_name(i)), i);
    for (int e = 0; e < 4; e++)
        assert_int_equal(sf_ease_parse(sf_ease_name(e)), e);
    assert_int_equal(sf_interp_parse("bezier"), -1);
    assert_int_equal(sf_ease_parse(NULL), -1);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_timed_weights),
        cmocka_unit_test(test_partition_of_unity),
        cmocka_unit_test(test_exact_at_keyframes),
        cmocka_unit_test(test_c1_nonuniform),
        cmocka_unit_test(test_tension),
        cmocka_unit_test(test_clamping),
        cmocka_unit_test(test_invalid),
        cmocka_unit_test(test_sort_and_sample),
        cmocka_unit_test(test_frames),
        cmocka_unit_test(test_affine_blend),
        cmocka_unit_test(test_glb),
        cmocka_unit_test(test_glb_refusals),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
