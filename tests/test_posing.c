/* Online reconstruction on the bundled character: exactness on the training
 * poses, a bound on the error for a few held-out poses (from exact FPs and
 * from synthetic strokes; the leave-one-out study over all poses, with the
 * baselines, is bench/loo.c and bench/stroke_eval.c), labelling, and every
 * kind of bad input. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "character.h"
#include "model.h"
#include "pose_json.h"
#include "posing.h"
#include "symmetry.h"
#include "synthetic_strokes.h"

static sf_character ch;
static sf_model full;
static sf_poser poser;

static int setup(void **state)
{
    (void)state;
    sf_error err = {0};
    sf_train_opts o;
    sf_train_opts_default(&o);
    if (sf_character_load(CHARACTERS_DIR "/ict-generic", &ch, &err) != SF_OK ||
        sf_model_train(&ch, &o, &full, &err) != SF_OK || sf_poser_init(&poser, &full, &err) != SF_OK) {
        fprintf(stderr, "%s\n", err.message);
        return -1;
    }
    return 0;
}

static int teardown(void **state)
{
    (void)state;
    sf_poser_free(&poser);
    sf_model_free(&full);
    sf_character_free(&ch);
    return 0;
}

/* Mean and largest distance between corresponding vertices (nv×3 each). */
static void mesh_errors(const double *a, const double *b, int nv, double *mean, double *max)
{
    double sum = 0, mx = 0;
    for (int v = 0; v < nv; v++) {
        double d = 0;
        for (int j = 0; j < 3; j++)
            d += (a[3 * v + j] - b[3 * v + j]) * (a[3 * v + j] - b[3 * v + j]);
        sum += sqrt(d);
        mx = fmax(mx, sqrt(d));
    }
    *mean = sum / nv;
    *max = mx;
}

static int fixed_fps(const sf_character *c, const double *fps, int sketchable_only, sf_fixed_fp *out)
{
    int n = 0;
    for (int f = 0; f < c->n_features; f++)
        if (!sketchable_only || c->features[f].sketchable) {
            out[n].feature = f;
            memcpy(out[n++].xyz, fps + 3 * f, sizeof(double) * 3);
        }
    return n;
}

static void test_training_poses_exact(void **state)
{
    (void)state;
    sf_fixed_fp fx[64];
    double worst = 0;
    for (int p = 0; p < ch.n_poses; p++) {
        sf_pose_request req = {.n_fixed = fixed_fps(&ch, full.fp_poses + (size_t)p * 3 * ch.n_features, 0, fx),
                               .fixed = fx, .want_mesh = 1};
        sf_view_named("front", &req.view, NULL);
        sf_pose_result r;
        assert_int_equal(sf_pose(&poser, &req, &r, NULL), SF_OK);
        double mean, max;
        mesh_errors(r.vertices, ch.poses + (size_t)p * 3 * ch.n_vertices, ch.n_vertices, &mean, &max);
        worst = max > worst ? max : worst;
        /* The observed FPs come back as given. */
        assert_memory_equal(r.fps, full.fp_poses + (size_t)p * 3 * ch.n_features,
                            sizeof(double) * 3 * ch.n_features);
        sf_pose_result_free(&r);
    }
    print_message("  training poses from all 46 FPs: worst vertex error %.2e cm\n", worst);
    assert_true(worst < 1e-3);
}

/* Held-out poses: posing must generalise beyond the poses it was trained
 * on. For a few poses, the model trained without the pose (default options)
 * poses it from its 32 sketchable FPs, and from synthetic strokes drawn over
 * it in the front view (default method, the study's 0.15 cm spacing and
 * σ = 0.05 cm), within a bound on the mean vertex error: about 1.5 times
 * what was measured for the three poses with a blendshape no other pose
 * has; from its FPs, eyes_wide, a blend of others (surprise - brows_up -
 * 0.6 jaw_open in the blendshape weights), comes back exactly. A check,
 * not the study: bench/loo.c and bench/stroke_eval.c (bench/run.sh) run all
 * 36 folds, every method and the baselines, and measure the level. */
static const struct {
    int pose;
    const char *name;
    double fp_cm, stroke_cm;
} held_out[] = {
    /* Measured with strokes along the contours (the default since the
     * characters have contours.tsv; the bounds did not move): from FPs, from
     * strokes, then in brackets from the strokes through the FPs
     * (fp_polyline) measured before. */
    {5, "sad", 0.08, 0.15},           /* measured 0.047 cm from FPs, 0.050 cm from strokes (0.053) */
    {13, "brow_up_left", 0.08, 0.15}, /* 0.055, 0.064 (0.065) */
    {20, "jaw_left", 0.08, 0.15},     /* 0.039, 0.090 (0.094) */
    {17, "eyes_wide", 1e-3, 0.15},    /* < 5e-5, 0.037 (0.038) */
};

static void test_held_out_poses(void **state)
{
    (void)state;
    int F3 = 3 * ch.n_features;
    size_t V3 = 3 * (size_t)ch.n_vertices;
    for (size_t i = 0; i < sizeof held_out / sizeof *held_out; i++) {
        int p = held_out[i].pose;
        assert_string_equal(ch.pose_names[p], held_out[i].name);
        /* The character without pose p (topology shared). */
        sf_character sub = ch;
        sub.n_poses = ch.n_poses - 1;
        sub.poses = malloc(sizeof *sub.poses * V3 * (size_t)sub.n_poses);
        memcpy(sub.poses, ch.poses, sizeof *sub.poses * V3 * (size_t)p);
        memcpy(sub.poses + V3 * p, ch.poses + V3 * (p + 1),
               sizeof *sub.poses * V3 * (size_t)(sub.n_poses - p));
        sf_train_opts o;
        sf_train_opts_default(&o);
        sf_model m;
        sf_poser ps;
        assert_int_equal(sf_model_train(&sub, &o, &m, NULL), SF_OK);
        assert_int_equal(sf_poser_init(&ps, &m, NULL), SF_OK);
        const double *truth = ch.poses + V3 * p, *fps = full.fp_poses + (size_t)p * F3;
        sf_view front;
        sf_view_named("front", &front, NULL);
        /* From the exact sketchable FPs. */
        sf_fixed_fp fx[64];
        sf_pose_request req = {.view = front, .n_fixed = fixed_fps(&ch, fps, 1, fx), .fixed = fx,
                               .want_mesh = 1};
        sf_pose_result r;
        double fp_mean, stroke_mean, max;
        assert_int_equal(sf_pose(&ps, &req, &r, NULL), SF_OK);
        mesh_errors(r.vertices, truth, ch.n_vertices, &fp_mean, &max);
        sf_pose_result_free(&r);
        /* From strokes over them. */
        double normals[3 * 64];
        sf_model_feature_normals(&m, normals);
        synth_opts so = {.spacing = 0.15, .noise = 0.05, .seed = 1000u * (unsigned)p,
                          .vertices = truth};
        synth_stroke st[32];
        int ns = synth_strokes(&m, fps, normals, &front, &so, st, 32);
        assert_true(ns > 0);
        sf_stroke in[32];
        for (int k = 0; k < ns; k++)
            in[k] = (sf_stroke){st[k].n, st[k].uv};
        sf_pose_request sreq = {.view = front, .n_strokes = ns, .strokes = in, .want_mesh = 1};
        assert_int_equal(sf_pose(&ps, &sreq, &r, NULL), SF_OK);
        mesh_errors(r.vertices, truth, ch.n_vertices, &stroke_mean, &max);
        sf_pose_result_free(&r);
        synth_strokes_free(st, ns);
        print_message("  held-out pose %d (%s): mean vertex error %.4f cm from its FPs, "
                      "%.4f cm from %d strokes\n", p, ch.pose_names[p], fp_mean, stroke_mean, ns);
        assert_true(fp_mean < held_out[i].fp_cm);
        assert_true(stroke_mean < held_out[i].stroke_cm);
        sf_poser_free(&ps);
        sf_model_free(&m);
        free(sub.poses);
    }
}

/* Strokes along the contours (the default for a character with
 * contours.tsv): without noise, each starts and ends on its end FPs as the
 * view shows them and passes within half a spacing of every FP between;
 * without the pose's mesh (the neutral's contour moved with the FPs) too;
 * they differ from the strokes through the FPs (fp_polyline), which a
 * character without contours draws bit for bit. */
static void test_contour_strokes(void **state)
{
    (void)state;
    sf_view front;
    sf_view_named("front", &front, NULL);
    double normals[3 * 64];
    sf_model_feature_normals(&full, normals);
    int p = 1; /* smile */
    const double *fps = full.fp_poses + (size_t)p * 3 * ch.n_features;
    for (int with_mesh = 0; with_mesh < 2; with_mesh++) {
        synth_opts so = {.spacing = 0.15, .seed = 5u,
                         .vertices = with_mesh ? ch.poses + (size_t)p * 3 * ch.n_vertices : NULL};
        synth_opts old = so;
        old.fp_polyline = 1;
        synth_stroke st[32], po[32];
        int ns = synth_strokes(&full, fps, normals, &front, &so, st, 32);
        assert_int_equal(ns, 10);
        assert_int_equal(synth_strokes(&full, fps, normals, &front, &old, po, 32), ns);
        double apart = 0.0; /* the largest gap between the two modes' midpoints */
        for (int k = 0; k < ns; k++) {
            /* The same arcs (drawn either way: the draws follow the point counts). */
            int n = st[k].n_fps, fwd = 1, back = 1;
            assert_int_equal(n, po[k].n_fps);
            for (int j = 0; j < n; j++)
                fwd &= st[k].fps[j] == po[k].fps[j], back &= st[k].fps[j] == po[k].fps[n - 1 - j];
            assert_true(fwd || back);
            double a[2], b[2];
            sf_view_project(&front, fps + 3 * st[k].fps[0], a);
            sf_view_project(&front, fps + 3 * st[k].fps[st[k].n_fps - 1], b);
            assert_float_equal(st[k].uv[0], a[0], 1e-9);
            assert_float_equal(st[k].uv[1], a[1], 1e-9);
            assert_float_equal(st[k].uv[2 * st[k].n - 2], b[0], 1e-9);
            assert_float_equal(st[k].uv[2 * st[k].n - 1], b[1], 1e-9);
            for (int j = 1; j + 1 < st[k].n_fps; j++) {
                double f[2], best = INFINITY;
                sf_view_project(&front, fps + 3 * st[k].fps[j], f);
                for (int i = 0; i < st[k].n; i++)
                    best = fmin(best, hypot(st[k].uv[2 * i] - f[0], st[k].uv[2 * i + 1] - f[1]));
                assert_true(best < 0.5 * so.spacing + 1e-9);
            }
            /* Midway, the contour is not the spline through the FPs. */
            int i = st[k].n / 2, q = po[k].n / 2;
            apart = fmax(apart, hypot(st[k].uv[2 * i] - po[k].uv[2 * q],
                                      st[k].uv[2 * i + 1] - po[k].uv[2 * q + 1]));
        }
        print_message("  contour strokes (%s): up to %.3f cm from the FP polylines' midpoints\n",
                      with_mesh ? "the pose's mesh" : "the neutral's contour moved with the FPs",
                      apart);
        assert_true(apart > 0.01);
        synth_strokes_free(st, ns);
        synth_strokes_free(po, ns);
    }
    /* The same model without contours: the default is the FP mode. */
    sf_model plain = full;
    sf_feature_group groups[16];
    assert_true(ch.n_groups <= 16);
    memcpy(groups, full.character.groups, sizeof *groups * (size_t)ch.n_groups);
    for (int g = 0; g < ch.n_groups; g++)
        groups[g].contour = NULL, groups[g].contour_n = 0;
    plain.character.groups = groups;
    synth_opts so = {.spacing = 0.15, .noise = 0.05, .seed = 9u}, old = so;
    old.fp_polyline = 1;
    synth_stroke a[32], b[32];
    int na = synth_strokes(&plain, fps, normals, &front, &so, a, 32);
    assert_int_equal(synth_strokes(&full, fps, normals, &front, &old, b, 32), na);
    for (int k = 0; k < na; k++) {
        assert_int_equal(a[k].n, b[k].n);
        assert_memory_equal(a[k].uv, b[k].uv, sizeof(double) * 2 * (size_t)a[k].n);
    }
    synth_strokes_free(a, na);
    synth_strokes_free(b, na);
}

/* Pose with one stroke and expect a clean SF_ERR_INVALID naming it. */
static void expect_stroke_error(const double *uv, int n, const char *needle)
{
    sf_stroke st = {n, uv};
    sf_pose_request req = {.n_strokes = 1, .strokes = &st, .want_mesh = 1};
    sf_view_named("front", &req.view, NULL);
    for (int method = 0; method < 2; method++) {
        req.method = method;
        sf_pose_result r;
        sf_error err = {0};
        sf_code rc = sf_pose(&poser, &req, &r, &err);
        if (rc != SF_ERR_INVALID || !strstr(err.message, needle))
            fail_msg("expected invalid '%s', got %s: %s", needle, sf_code_name(rc), err.message);
    }
}

static void test_bad_input(void **state)
{
    (void)state;
    double one[2] = {0, -2.5};
    expect_stroke_error(one, 0, "at least 2 points");
    expect_stroke_error(one, 1, "at least 2 points");
    double same[4] = {0, -2.5, 0, -2.5};
    expect_stroke_error(same, 2, "zero length");
    double bad[4] = {0, -2.5, NAN, -2.5};
    expect_stroke_error(bad, 2, "not a finite number");
    bad[2] = INFINITY;
    expect_stroke_error(bad, 2, "not a finite number");
    double huge[8] = {-2, -2.5, 0, -2.5, 1e200, 0, 2, -2.5};
    expect_stroke_error(huge, 4, "beyond");
    double far[4] = {40, 40, 41, 41};
    expect_stroke_error(far, 2, "from every sketchable feature");
    /* Given, dragged and base FPs beyond SF_MAX_COORD_CM are refused: 1e39
     * once made an infinite mesh a session could not leave. */
    sf_fixed_fp huge_fp = {.feature = 0, .xyz = {1e39, 0, 0}};
    sf_dragged_fp dr = {.feature = 0, .uv = {0, -2e3}};
    double base[3 * 64];
    memcpy(base, full.fp_poses, sizeof(double) * 3 * (size_t)ch.n_features);
    base[5] = 3e38;
    for (int k = 0; k < 3; k++) {
        sf_pose_request req = {.n_fixed = k == 0, .fixed = &huge_fp, .n_dragged = k == 1,
                               .dragged = &dr, .base = k == 2 ? base : NULL,
                               .rest = SF_REST_KEEP};
        if (k == 2)
            req.n_fixed = 1, huge_fp.xyz[0] = 1;
        sf_view_named("front", &req.view, NULL);
        sf_pose_result r;
        sf_error err = {0};
        assert_int_equal(sf_pose(&poser, &req, &r, &err), SF_ERR_INVALID);
        assert_non_null(strstr(err.message, "1000 cm"));
    }
    int big = 100000;
    double *many = malloc(sizeof *many * 2 * big);
    for (int i = 0; i < big; i++)
        many[2 * i] = -3 + 6.0 * i / big, many[2 * i + 1] = -2.5;
    expect_stroke_error(many, big, "at most 10000 points");
    /* The most a stroke may have is fine. */
    sf_stroke st = {SF_STROKE_MAX_POINTS, many};
    for (int i = 0; i < SF_STROKE_MAX_POINTS; i++)
        many[2 * i] = -3 + 6.0 * i / SF_STROKE_MAX_POINTS;
    sf_pose_request req = {.n_strokes = 1, .strokes = &st};
    sf_view_named("front", &req.view, NULL);
    sf_pose_result r;
    assert_int_equal(sf_pose(&poser, &req, &r, NULL), SF_OK);
    sf_pose_result_free(&r);
    free(many);
    /* Nothing to pose from; a fixed FP out of range or not finite. */
    sf_pose_request empty = {0};
    sf_view_named("front", &empty.view, NULL);
    sf_error err;
    assert_int_equal(sf_pose(&poser, &empty, &r, &err), SF_ERR_INVALID);
    empty.n_fixed = -1;
    assert_int_equal(sf_pose(&poser, &empty, &r, &err), SF_ERR_INVALID);
    sf_fixed_fp fx = {.feature = 46};
    empty.n_fixed = 1;
    empty.fixed = &fx;
    assert_int_equal(sf_pose(&poser, &empty, &r, &err), SF_ERR_INVALID);
    fx.feature = 3;
    fx.xyz[1] = NAN;
    assert_int_equal(sf_pose(&poser, &empty, &r, &err), SF_ERR_INVALID);
    /* Degenerate and unknown views. */
    sf_view v;
    double a[3] = {1, 0, 0}, b[3] = {0.7, 0.7, 0}, c[3] = {0, 2, 0}, z[3] = {0, 0, 0};
    assert_int_equal(sf_view_from_axes(a, b, &v, &err), SF_ERR_INVALID);
    assert_int_equal(sf_view_from_axes(a, c, &v, &err), SF_ERR_INVALID);
    assert_int_equal(sf_view_from_axes(a, z, &v, &err), SF_ERR_INVALID);
    assert_int_equal(sf_view_named("bottom", &v, &err), SF_ERR_INVALID);
}

static void expect_json_error(const char *text, const char *needle)
{
    sf_pose_json pj;
    sf_error err = {0};
    sf_code rc = sf_pose_json_parse(text, strlen(text), &full, &pj, &err);
    if (rc != SF_ERR_INVALID || !strstr(err.message, needle))
        fail_msg("%s: expected invalid '%s', got %s: %s", text, needle, sf_code_name(rc), err.message);
}

static void test_json_requests(void **state)
{
    (void)state;
    const char *ok = "{\"view\": {\"right\": [0, 0, -1], \"up\": [0, 1, 0]}, \"method\": \"paper\","
                     " \"strokes\": [[[0, -2], [0.5, -2.1]], [[1, 1], [2, 1], [3, 1.2]]],"
                     " \"feature_points\": {\"8.3\": [3.2, -2.4, 11.0]}}";
    sf_pose_json pj;
    assert_int_equal(sf_pose_json_parse(ok, strlen(ok), &full, &pj, NULL), SF_OK);
    assert_int_equal(pj.req.method, SF_METHOD_PAPER);
    assert_int_equal(pj.req.n_strokes, 2);
    assert_int_equal(pj.req.strokes[1].n, 3);
    assert_float_equal(pj.req.strokes[1].uv[5], 1.2, 1e-12);
    assert_int_equal(pj.req.n_fixed, 1);
    assert_string_equal(full.character.features[pj.req.fixed[0].feature].id, "8.3");
    assert_float_equal(pj.req.view.toward[0], 1.0, 1e-12);
    sf_pose_json_free(&pj);
    expect_json_error("{\"strokes\": [[[0,0],[1,1]]", "bad JSON");
    expect_json_error("[1, 2]", "must be a JSON object");
    expect_json_error("{}", "needs \"strokes\", \"feature_points\" or \"drag\"");
    expect_json_error("{\"feature_points\": {\"99.9\": [0,0,0]}}", "unknown feature point id \"99.9\"");
    expect_json_error("{\"feature_points\": {\"8.3\": [0,0]}}", "must be [x, y, z]");
    expect_json_error("{\"strokes\": [[[0,0],[1]]]}", "stroke 0 point 1");
    expect_json_error("{\"strokes\": [[[0,0],[1e999,1]]]}", "bad JSON");
    expect_json_error("{\"strokes\": 3}", "\"strokes\" must be an array");
    expect_json_error("{\"view\": \"under\", \"strokes\": [[[0,0],[1,1]]]}", "unknown view");
    expect_json_error("{\"view\": {\"right\": [1,0,0], \"up\": [1,0,0]}, \"strokes\": [[[0,0],[1,1]]]}", "orthogonal");
    expect_json_error("{\"method\": \"magic\", \"strokes\": [[[0,0],[1,1]]]}", "unknown method");
    expect_json_error("{\"colour\": 1}", "unknown key");
    expect_json_error("{\"strokes\": [], \"strokes\": []}", "bad JSON");
}

static void test_views(void **state)
{
    (void)state;
    const char *names[] = {"front", "left", "right", "top"};
    const double toward[4][3] = {{0, 0, 1}, {1, 0, 0}, {-1, 0, 0}, {0, 1, 0}};
    for (int i = 0; i < 4; i++) {
        sf_view v;
        assert_int_equal(sf_view_named(names[i], &v, NULL), SF_OK);
        for (int j = 0; j < 3; j++)
            assert_float_equal(v.toward[j], toward[i][j], 1e-12);
        double p[3] = {1.5, -2, 7}, uv[2], back[3];
        sf_view_project(&v, p, uv);
        double depth = p[0] * v.toward[0] + p[1] * v.toward[1] + p[2] * v.toward[2];
        sf_view_unproject(&v, uv, depth, back);
        for (int j = 0; j < 3; j++)
            assert_float_equal(back[j], p[j], 1e-12);
    }
}

/* The vertical-order prior is precomputed for views whose up is +y and
 * computed per request for any other: a view off +y by 1e-9 takes the
 * second path and must label strokes as the front view does. */
static void test_order_prior_any_view(void **state)
{
    (void)state;
    sf_view front, tilted;
    sf_view_named("front", &front, NULL);
    const double right[3] = {1, 0, 0}, up[3] = {0, 1, 1e-9};
    assert_int_equal(sf_view_from_axes(right, up, &tilted, NULL), SF_OK);
    double normals[3 * 64];
    sf_model_feature_normals(&full, normals);
    for (int p = 0; p < 4; p++) {
        synth_opts so = {.spacing = 0.15, .noise = 0.05, .seed = 77u + p,
                          .vertices = ch.poses + (size_t)p * 3 * ch.n_vertices};
        synth_stroke st[32];
        int ns = synth_strokes(&full, full.fp_poses + (size_t)p * 3 * ch.n_features, normals,
                               &front, &so, st, 32);
        sf_stroke in[32];
        for (int k = 0; k < ns; k++)
            in[k] = (sf_stroke){st[k].n, st[k].uv};
        sf_pose_request a = {.view = front, .n_strokes = ns, .strokes = in}, b = a;
        b.view = tilted;
        sf_pose_result ra, rb;
        assert_int_equal(sf_pose(&poser, &a, &ra, NULL), SF_OK);
        assert_int_equal(sf_pose(&poser, &b, &rb, NULL), SF_OK);
        for (int k = 0; k < ns; k++) {
            assert_int_equal(ra.labels[k].n_placed, rb.labels[k].n_placed);
            for (int j = 0; j < ra.labels[k].n_placed; j++)
                assert_int_equal(ra.labels[k].placed[j].feature, rb.labels[k].placed[j].feature);
        }
        sf_pose_result_free(&ra);
        sf_pose_result_free(&rb);
        synth_strokes_free(st, ns);
    }
}

/* The front view's per-FP precisions, built at load, label exactly as the
 * ones a request builds for itself (a labeler without them), bit for bit:
 * the same runs, positions and scores. */
static void test_front_precomputed_as_per_request(void **state)
{
    (void)state;
    sf_view front;
    sf_view_named("front", &front, NULL);
    double normals[3 * 64];
    sf_model_feature_normals(&full, normals);
    sf_labeler own = poser.labeler; /* shares everything but front_obs; not freed */
    assert_non_null(own.front_obs);
    own.front_obs = NULL;
    for (int p = 0; p < 6; p++) {
        synth_opts so = {.spacing = 0.15, .noise = 0.05, .seed = 300u + p, .mid_feature = p % 2,
                          .vertices = ch.poses + (size_t)(5 * p) * 3 * ch.n_vertices};
        synth_stroke st[32];
        int ns = synth_strokes(&full, full.fp_poses + (size_t)(5 * p) * 3 * ch.n_features, normals,
                               &front, &so, st, 32);
        sf_stroke in[32];
        for (int k = 0; k < ns; k++)
            in[k] = (sf_stroke){st[k].n, st[k].uv};
        sf_stroke_labels a[32], b[32];
        assert_int_equal(sf_label_strokes(&poser.labeler, &front, in, ns, SF_METHOD_DEFAULT, a, NULL), SF_OK);
        assert_int_equal(sf_label_strokes(&own, &front, in, ns, SF_METHOD_DEFAULT, b, NULL), SF_OK);
        for (int k = 0; k < ns; k++) {
            assert_int_equal(a[k].n_placed, b[k].n_placed);
            assert_true(a[k].score == b[k].score);
            for (int j = 0; j < a[k].n_placed; j++) {
                assert_int_equal(a[k].placed[j].feature, b[k].placed[j].feature);
                assert_memory_equal(a[k].placed[j].uv, b[k].placed[j].uv, sizeof a[k].placed[j].uv);
            }
            sf_stroke_labels_free(&a[k]);
            sf_stroke_labels_free(&b[k]);
        }
        synth_strokes_free(st, ns);
    }
}

/* A clean stroke along a training pose's upper lip, in stroke order, is
 * labelled as exactly those FPs, with point labels in path order. */
/* A clean stroke along the smile's upper lip, corner 8.3 to corner 8.4
 * (uv: room for 61 points); returns its point count. */
static int upper_lip_stroke(double *uv)
{
    const char *ids[] = {"8.3", "8.5", "8.9", "8.1", "8.10", "8.6", "8.4"};
    const double *fps = full.fp_poses + (size_t)1 * 3 * ch.n_features; /* smile */
    sf_view front;
    sf_view_named("front", &front, NULL);
    int n = 0;
    for (int k = 0; k + 1 < 7; k++) {
        double a[2], b[2];
        sf_view_project(&front, fps + 3 * sf_model_feature_index(&full, ids[k]), a);
        sf_view_project(&front, fps + 3 * sf_model_feature_index(&full, ids[k + 1]), b);
        for (int t = 0; t < 10; t++, n++)
            for (int j = 0; j < 2; j++)
                uv[2 * n + j] = a[j] + (b[j] - a[j]) * t / 10.0;
    }
    sf_view_project(&front, fps + 3 * sf_model_feature_index(&full, "8.4"), uv + 2 * n);
    return n + 1;
}

static void test_labels_follow_the_stroke(void **state)
{
    (void)state;
    const char *ids[] = {"8.3", "8.5", "8.9", "8.1", "8.10", "8.6", "8.4"}; /* as drawn */
    double uv[2 * 61];
    int n = upper_lip_stroke(uv);
    sf_stroke st = {n, uv};
    sf_view front;
    sf_view_named("front", &front, NULL);
    /* Strokes and explicit FPs together: the explicit FP wins where both
     * give one, every stroke FP keeps its (u, v). */
    sf_fixed_fp corner = {.feature = sf_model_feature_index(&full, "8.4"), .xyz = {-3.5, -2.0, 9.0}};
    sf_pose_request both = {.view = front, .n_strokes = 1, .strokes = &st, .n_fixed = 1,
                            .fixed = &corner, .want_mesh = 1};
    sf_pose_result r;
    assert_int_equal(sf_pose(&poser, &both, &r, NULL), SF_OK);
    assert_memory_equal(r.fps + 3 * corner.feature, corner.xyz, sizeof corner.xyz);
    for (int j = 0; j < r.labels[0].n_placed; j++) {
        const sf_placed_fp *pf = &r.labels[0].placed[j];
        if (pf->feature == corner.feature)
            continue;
        double got[2];
        sf_view_project(&front, r.fps + 3 * pf->feature, got);
        assert_float_equal(got[0], pf->uv[0], 1e-9);
        assert_float_equal(got[1], pf->uv[1], 1e-9);
    }
    sf_pose_result_free(&r);
    sf_stroke_labels out;
    assert_int_equal(sf_label_strokes(&poser.labeler, &front, &st, 1, SF_METHOD_DEFAULT, &out, NULL), SF_OK);
    assert_int_equal(out.n_placed, 7);
    for (int k = 0; k < 7; k++)
        assert_string_equal(full.character.features[out.placed[k].feature].id, ids[k]);
    assert_string_equal(full.character.features[out.point_feature[0]].id, "8.3");
    assert_string_equal(full.character.features[out.point_feature[n - 1]].id, "8.4");
    sf_stroke_labels_free(&out);
}

/* A stroke near no feature is refused, naming the nearest and how far it
 * is (issue 17: one 2 cm below the right eye was taken for the inner lips);
 * one on a feature is taken. */
static void test_stroke_reach(void **state)
{
    (void)state;
    int eye = sf_model_feature_index(&full, "3.4"); /* eye_lower_r */
    const double *at = full.fp_poses + 3 * eye;
    double below[8] = {at[0] - 1.0, at[1] - 2.0, at[0] - 0.3, at[1] - 2.05,
                       at[0] + 0.3, at[1] - 2.05, at[0] + 1.0, at[1] - 2.0};
    sf_stroke st = {.n = 4, .uv = below};
    sf_pose_request req = {.n_strokes = 1, .strokes = &st};
    sf_view_named("front", &req.view, NULL);
    sf_pose_result r;
    sf_error err = {0};
    assert_int_equal(sf_pose(&poser, &req, &r, &err), SF_ERR_INVALID);
    if (!strstr(err.message, "stroke 0: near no feature: the nearest, eye_r, is 2.0 cm") ||
        !strstr(err.message, "within 1.0 cm"))
        fail_msg("unexpected message: %s", err.message);
    /* The same stroke on the lower lid is taken. */
    for (int i = 0; i < 4; i++)
        below[2 * i + 1] += 2.0;
    assert_int_equal(sf_pose(&poser, &req, &r, &err), SF_OK);
    assert_string_equal(ch.groups[ch.features[r.labels[0].placed[0].feature].group].name, "eye_r");
    sf_pose_result_free(&r);
}

/* ---- a stroke's alternative readings, and forcing one (issue 17) ---- */


static int same_reading(const sf_reading *a, const sf_reading *b)
{
    return a->group == b->group && a->first == b->first && a->last == b->last;
}

/* The FPs a reading covers, in group order from first to last (around a
 * closed group; an open group's from the lower). */
static int reading_fps(const sf_reading *r, int *out)
{
    const sf_feature_group *g = &ch.groups[r->group];
    int a = r->first - g->first, b = r->last - g->first, n = 0;
    if (!g->closed && a > b) {
        int t = a;
        a = b, b = t;
    }
    for (int o = a;; o = (o + 1) % g->count) {
        out[n++] = g->first + o;
        if (o == b)
            break;
    }
    return n;
}

/* Every stroke's readings, ranked: the chosen first with score 0, then
 * distinct ones with scores rising; forcing the second gives that
 * labelling (and lists the first among its own); forcing nothing, or
 * null for every stroke, changes nothing. */
static void test_alternatives(void **state)
{
    (void)state;
    double uv[2 * 64];
    sf_stroke st = {upper_lip_stroke(uv), uv};
    sf_pose_request req = {.n_strokes = 1, .strokes = &st, .want_alternatives = 1};
    sf_view_named("front", &req.view, NULL);
    sf_pose_result r, again, forced;
    assert_int_equal(sf_pose(&poser, &req, &r, NULL), SF_OK);
    const sf_stroke_labels *l = &r.labels[0];
    assert_true(l->n_alternatives >= 2 && l->n_alternatives <= SF_STROKE_ALTERNATIVES);
    const sf_reading *chosen = &l->alternatives[0].reading;
    assert_int_equal(chosen->group, l->group);
    assert_string_equal(ch.groups[chosen->group].name, "lips_outer");
    assert_string_equal(ch.features[chosen->first].id, "8.4"); /* the group's order: the upper lip */
    assert_string_equal(ch.features[chosen->last].id, "8.3");
    assert_true(l->alternatives[0].score == 0.0);
    for (int a = 1; a < l->n_alternatives; a++) {
        assert_true(l->alternatives[a].score >= l->alternatives[a - 1].score);
        for (int b = 0; b < a; b++)
            assert_false(same_reading(&l->alternatives[a].reading, &l->alternatives[b].reading));
    }
    /* All strokes free: bit for bit as without labels. */
    sf_reading free_one = {.group = -1};
    req.labels = &free_one;
    assert_int_equal(sf_pose(&poser, &req, &again, NULL), SF_OK);
    assert_memory_equal(again.fps, r.fps, sizeof *r.fps * 3 * (size_t)ch.n_features);
    assert_true(again.labels[0].score == l->score);
    assert_int_equal(again.labels[0].n_alternatives, l->n_alternatives);
    sf_pose_result_free(&again);
    /* The second reading forced: its FPs are the ones placed. */
    sf_reading second = l->alternatives[1].reading;
    req.labels = &second;
    assert_int_equal(sf_pose(&poser, &req, &forced, NULL), SF_OK);
    const sf_stroke_labels *fl = &forced.labels[0];
    assert_true(same_reading(&fl->alternatives[0].reading, &second));
    assert_int_equal(fl->group, second.group);
    int want[64], nw = reading_fps(&second, want);
    assert_int_equal(fl->n_placed, nw);
    for (int j = 0; j < nw; j++) {
        int found = 0;
        for (int k = 0; k < fl->n_placed; k++)
            found |= fl->placed[k].feature == want[j];
        assert_true(found);
    }
    int lists_first = 0;
    for (int a = 1; a < fl->n_alternatives; a++)
        lists_first |= same_reading(&fl->alternatives[a].reading, chosen);
    assert_true(lists_first);
    sf_pose_result_free(&forced);
    /* Forcing the chosen reading gives the same labelling. */
    sf_reading first = *chosen;
    req.labels = &first;
    assert_int_equal(sf_pose(&poser, &req, &forced, NULL), SF_OK);
    assert_int_equal(forced.labels[0].n_placed, l->n_placed);
    for (int j = 0; j < l->n_placed; j++)
        assert_int_equal(forced.labels[0].placed[j].feature, l->placed[j].feature);
    sf_pose_result_free(&forced);
    /* The paper's method lists none. */
    req.labels = NULL;
    req.method = SF_METHOD_PAPER;
    assert_int_equal(sf_pose(&poser, &req, &again, NULL), SF_OK);
    assert_int_equal(again.labels[0].n_alternatives, 0);
    sf_pose_result_free(&again);
    sf_pose_result_free(&r);
}

/* A forced reading the character lacks is refused, naming the stroke. */
static void expect_forced_error(sf_reading second, sf_method method, const char *needle)
{
    double uv[2 * 64];
    sf_stroke st[2] = {{upper_lip_stroke(uv), uv}, {upper_lip_stroke(uv), uv}};
    sf_reading labels[2] = {{.group = -1}, second};
    sf_pose_request req = {.n_strokes = 2, .strokes = st, .labels = labels, .method = method,
                           .want_alternatives = 1};
    sf_view_named("front", &req.view, NULL);
    sf_pose_result r;
    sf_error err = {0};
    sf_code rc = sf_pose(&poser, &req, &r, &err);
    if (rc != SF_ERR_INVALID || !strstr(err.message, needle))
        fail_msg("expected invalid '%s', got %s: %s", needle, sf_code_name(rc), err.message);
}

static int group_index(const char *name)
{
    for (int g = 0; g < ch.n_groups; g++)
        if (!strcmp(ch.groups[g].name, name))
            return g;
    fail_msg("no group %s", name);
    return -1;
}

/* Only a request that asks ranks the readings: they cost labelling time,
 * and only JSON replies list them. */
static void test_alternatives_on_request(void **state)
{
    (void)state;
    int up = sf_model_feature_index(&full, "8.1");
    const double *at = full.fp_poses + 3 * up;
    double uv[6] = {at[0] - 1.5, at[1] - 0.2, at[0], at[1], at[0] + 1.5, at[1] - 0.2};
    sf_stroke st = {.n = 3, .uv = uv};
    sf_pose_request req = {.n_strokes = 1, .strokes = &st};
    sf_view_named("front", &req.view, NULL);
    sf_pose_result r;
    sf_error err = {0};
    assert_int_equal(sf_pose(&poser, &req, &r, &err), SF_OK);
    assert_int_equal(r.labels[0].n_alternatives, 0);
    double fps[3 * 64];
    memcpy(fps, r.fps, sizeof(double) * 3 * (size_t)ch.n_features);
    sf_pose_result_free(&r);
    req.want_alternatives = 1;
    assert_int_equal(sf_pose(&poser, &req, &r, &err), SF_OK);
    assert_true(r.labels[0].n_alternatives >= 1);
    assert_memory_equal(r.fps, fps, sizeof(double) * 3 * (size_t)ch.n_features); /* the same pose */
    sf_pose_result_free(&r);
}

static void test_forced_refused(void **state)
{
    (void)state;
    int lips = group_index("lips_outer"), c3 = sf_model_feature_index(&full, "8.3"),
        c4 = sf_model_feature_index(&full, "8.4"), brow = sf_model_feature_index(&full, "4.1");
    expect_forced_error((sf_reading){lips, brow, c3}, SF_METHOD_DEFAULT,
                        "stroke 1: forced reading: FP 4.1 is not of group lips_outer (its FPs: 8.4 to 8.8)");
    expect_forced_error((sf_reading){lips, c4, brow}, SF_METHOD_DEFAULT, "stroke 1: forced reading: FP 4.1");
    expect_forced_error((sf_reading){lips, c3, c3}, SF_METHOD_DEFAULT,
                        "stroke 1: forced reading: a run of lips_outer needs two FPs");
    expect_forced_error((sf_reading){group_index("nose"), c3, c4}, SF_METHOD_DEFAULT,
                        "stroke 1: forced reading: group nose cannot be sketched");
    expect_forced_error((sf_reading){ch.n_groups, c3, c4}, SF_METHOD_DEFAULT, "stroke 1: forced reading: no feature group");
    expect_forced_error((sf_reading){lips, -3, c4}, SF_METHOD_DEFAULT, "stroke 1: forced reading: FP index -3");
    expect_forced_error((sf_reading){lips, c4, c3}, SF_METHOD_PAPER, "stroke 1: a forced reading needs the default method");
    /* An open group's run either way round is one reading. */
    int b1 = sf_model_feature_index(&full, "4.1"), b5 = sf_model_feature_index(&full, "4.5");
    double uv[2 * 64];
    sf_stroke st = {upper_lip_stroke(uv), uv};
    sf_reading fw = {group_index("brow_l"), b1, b5}, bw = {fw.group, b5, b1};
    sf_pose_request req = {.n_strokes = 1, .strokes = &st, .labels = &fw, .want_alternatives = 1};
    sf_view_named("front", &req.view, NULL);
    sf_pose_result a, b;
    assert_int_equal(sf_pose(&poser, &req, &a, NULL), SF_OK);
    req.labels = &bw;
    assert_int_equal(sf_pose(&poser, &req, &b, NULL), SF_OK);
    assert_int_equal(a.labels[0].n_placed, 3);
    assert_true(same_reading(&a.labels[0].alternatives[0].reading, &fw));
    assert_memory_equal(a.fps, b.fps, sizeof *a.fps * 3 * (size_t)ch.n_features);
    sf_pose_result_free(&a);
    sf_pose_result_free(&b);
}

static void test_labels_json(void **state)
{
    (void)state;
    sf_pose_json pj;
    const char *ok = "{\"strokes\": [[[0, -2], [0.5, -2.1]], [[1, 1], [2, 1]]],"
                     " \"labels\": [null, {\"group\": \"lips_outer\", \"first\": \"8.4\", \"last\": \"8.3\"}]}";
    assert_int_equal(sf_pose_json_parse(ok, strlen(ok), &full, &pj, NULL), SF_OK);
    assert_non_null(pj.req.labels);
    assert_int_equal(pj.req.labels[0].group, -1);
    assert_string_equal(ch.groups[pj.req.labels[1].group].name, "lips_outer");
    assert_string_equal(ch.features[pj.req.labels[1].first].id, "8.4");
    assert_string_equal(ch.features[pj.req.labels[1].last].id, "8.3");
    sf_pose_json_free(&pj);
    const char *two = "{\"strokes\": [[[0,0],[1,1]], [[0,0],[1,1]]], \"labels\": ";
    char text[512];
#define LABELS_ERROR(labels, needle)                                   \
    do {                                                               \
        snprintf(text, sizeof text, "%s%s}", two, labels);             \
        expect_json_error(text, needle);                               \
    } while (0)
    LABELS_ERROR("[null]", "\"labels\" has 1 entries for 2 strokes");
    LABELS_ERROR("{}", "\"labels\" must be an array");
    LABELS_ERROR("[null, 3]", "\"labels\" entry 1 must be null or {");
    LABELS_ERROR("[null, {\"group\": \"lips_outer\", \"first\": \"8.4\"}]", "\"labels\" entry 1 must be null or {");
    LABELS_ERROR("[{\"group\": \"lips\", \"first\": \"8.4\", \"last\": \"8.3\"}, null]",
                 "\"labels\" entry 0: unknown group \"lips\"");
    LABELS_ERROR("[null, {\"group\": \"lips_outer\", \"first\": \"8.4\", \"last\": \"99.9\"}]",
                 "\"labels\" entry 1: unknown feature point id \"99.9\"");
    LABELS_ERROR("[null, {\"group\": \"lips_outer\", \"first\": \"8.4\", \"last\": \"8.3\", \"dir\": 1}]",
                 "\"labels\" entry 1: unknown key \"dir\"");
#undef LABELS_ERROR
}

/* One stroke drawn down onto the lower lid closes the eye: read as the
 * lower lid it would change nothing, so it is read as the upper lid. */
static void test_one_stroke_closes_the_eye(void **state)
{
    (void)state;
    static const char *const lower[] = {"3.12", "3.4", "3.8"}; /* inner, lower, outer (right) */
    double uv[6];
    for (int k = 0; k < 3; k++) {
        int f = sf_model_feature_index(&full, lower[k]);
        uv[2 * k] = full.fp_poses[3 * f];
        uv[2 * k + 1] = full.fp_poses[3 * f + 1];
    }
    int up = sf_model_feature_index(&full, "3.2"), lo = sf_model_feature_index(&full, "3.4");
    for (int rest = SF_REST_INFER; rest <= SF_REST_KEEP; rest++) {
        sf_stroke st = {.n = 3, .uv = uv};
        sf_pose_request req = {.n_strokes = 1, .strokes = &st, .rest = (sf_rest)rest};
        sf_view_named("front", &req.view, NULL);
        sf_pose_result r;
        sf_error err = {0};
        assert_int_equal(sf_pose(&poser, &req, &r, &err), SF_OK);
        int upper_placed = 0;
        for (int j = 0; j < r.labels[0].n_placed; j++)
            upper_placed |= r.labels[0].placed[j].feature == up;
        assert_true(upper_placed);
        /* The lids meet: the upper comes down within 0.3 cm of the lower. */
        assert_true(fabs(r.fps[3 * up + 1] - r.fps[3 * lo + 1]) < 0.3);
        assert_true(full.fp_poses[3 * up + 1] - r.fps[3 * up + 1] > 0.7);
        sf_pose_result_free(&r);
    }
}

/* ---- local control: "rest", "base", "pins" (issue 17) ---- */

static int pose_index(const char *name)
{
    for (int p = 0; p < ch.n_poses; p++)
        if (!strcmp(ch.pose_names[p], name))
            return p;
    fail_msg("no pose %s", name);
    return -1;
}

/* The FPs of one group of pose `from` as exact points. */
static int group_fps(const char *group, int from, sf_fixed_fp *out)
{
    int n = 0, nf = ch.n_features;
    for (int f = 0; f < nf; f++)
        if (!strcmp(ch.groups[ch.features[f].group].name, group)) {
            out[n].feature = f;
            memcpy(out[n++].xyz, full.fp_poses + (size_t)from * 3 * nf + 3 * f, sizeof out->xyz);
        }
    return n;
}

/* Keep: the right brow raised as in brows_up; every FP of every other
 * region, and their vertices, exactly as in the neutral; infer moves them. */
static void test_keep_moves_only_its_region(void **state)
{
    (void)state;
    int nf = ch.n_features, nv = ch.n_vertices;
    sf_fixed_fp fx[8];
    int n = group_fps("brow_r", pose_index("brows_up"), fx);
    const sf_regions *rs = &full.regions;
    int brow = rs->fp_region[fx[0].feature];
    assert_string_equal(rs->r[brow].name, "brow_r");
    for (int mode = 0; mode < 2; mode++) {
        sf_pose_request req = {.n_fixed = n, .fixed = fx, .want_mesh = 1,
                               .rest = mode ? SF_REST_INFER : SF_REST_KEEP};
        sf_view_named("front", &req.view, NULL);
        sf_pose_result r;
        sf_error err = {0};
        assert_int_equal(sf_pose(&poser, &req, &r, &err), SF_OK);
        double moved = 0.0, raised = 0.0;
        for (int f = 0; f < nf; f++) {
            double d = 0.0;
            for (int c = 0; c < 3; c++)
                d += fabs(r.fps[3 * f + c] - full.fp_poses[3 * f + c]);
            if (rs->fp_region[f] == brow)
                raised = d > raised ? d : raised;
            else
                moved = d > moved ? d : moved;
        }
        assert_true(raised > 0.3); /* brows_up lifts it by about a centimetre */
        if (mode == 0) {
            assert_true(moved == 0.0); /* exactly: not one bit */
            for (int f = 0; f < nf; f++) {
                int v = ch.features[f].vertex;
                if (rs->fp_region[f] != brow)
                    assert_memory_equal(r.vertices + 3 * v, full.neutral + 3 * v, 3 * sizeof(double));
            }
            for (int i = 0; i < n; i++) /* the given FPs, within the prior's pull */
                for (int c = 0; c < 3; c++)
                    assert_true(fabs(r.fps[3 * fx[i].feature + c] - fx[i].xyz[c]) < 0.05);
        } else {
            assert_true(moved > 0.1); /* the whole expression: the other brow too */
        }
        (void)nv;
        sf_pose_result_free(&r);
    }
}

/* A keep edit's mesh is its coefficients' (sf_pose_layered, as a session
 * re-poses it) bit for bit, and the one-pass blend over overlapping
 * supports is the sum of each region's w_r ⊙ (D z_r): the outer lips of
 * smile_left given on the neutral edit the mouth's three regions. Vertices
 * under no edited region are the neutral's exactly. */
static void test_keep_mesh_is_its_coefficients(void **state)
{
    (void)state;
    int nv = ch.n_vertices;
    sf_fixed_fp fx[16];
    int n = group_fps("lips_outer", pose_index("smile_left"), fx);
    sf_pose_request req = {.n_fixed = n, .fixed = fx, .want_mesh = 1, .rest = SF_REST_KEEP};
    sf_view_named("front", &req.view, NULL);
    sf_pose_result r;
    sf_error err = {0};
    assert_int_equal(sf_pose(&poser, &req, &r, &err), SF_OK);
    const sf_regions *rs = &full.regions;
    double *layered = malloc(sizeof *layered * 3 * (size_t)nv);
    double *sum = malloc(sizeof *sum * 3 * (size_t)nv);
    unsigned char *under = calloc((size_t)nv, 1);
    assert_non_null(layered), assert_non_null(sum), assert_non_null(under);
    assert_int_equal(sf_pose_layered(&full, NULL, r.coeffs, NULL, layered, &err), SF_OK);
    assert_memory_equal(layered, r.vertices, sizeof *layered * 3 * (size_t)nv);
    memcpy(sum, full.neutral, sizeof *sum * 3 * (size_t)nv);
    int edited = 0;
    for (int k = 0; k < rs->n; k++) {
        const double *z = r.coeffs + (size_t)k * rs->n_ex;
        int any = 0;
        for (int j = 0; j < rs->n_ex; j++)
            any |= z[j] != 0.0;
        if (!any)
            continue;
        edited++;
        const sf_region *g = &rs->r[k];
        for (int i = 0; i < g->n_support; i++) {
            int v = g->support[i];
            under[v] = 1;
            for (int c = 0; c < 3; c++) {
                const float *row = rs->D + (size_t)(3 * v + c) * rs->ld;
                double d = 0.0;
                for (int j = 0; j < rs->n_ex; j++)
                    d += (double)row[j] * z[j];
                sum[3 * v + c] += g->weight[i] * d;
            }
        }
    }
    assert_true(edited >= 3); /* mouth, mouth_l, mouth_r */
    double worst = 0.0;
    for (int v = 0; v < nv; v++)
        for (int c = 0; c < 3; c++) {
            double d = fabs(r.vertices[3 * v + c] - sum[3 * v + c]);
            worst = d > worst ? d : worst;
            if (!under[v])
                assert_true(r.vertices[3 * v + c] == full.neutral[3 * v + c]);
        }
    print_message("  one pass against the sum of regions: within %.1e cm\n", worst);
    assert_true(worst < 1e-4); /* float arithmetic on cm-sized motions */
    free(layered), free(sum), free(under);
    sf_pose_result_free(&r);
}

/* One-sided poses from strokes: the lip strokes of smile_left (each from
 * corner to corner, noise 0.05 cm) drawn on the neutral with keep lift the
 * left corner and leave the face's right half exactly as it was: its
 * halves of the strokes pass where it already is. */
static void test_one_sided_smile_from_strokes(void **state)
{
    (void)state;
    sf_view front;
    sf_view_named("front", &front, NULL);
    int p = pose_index("smile_left"), nf = ch.n_features;
    const double *fps = full.fp_poses + (size_t)p * 3 * nf;
    synth_opts so = {.spacing = 0.15, .noise = 0.05, .seed = 11u};
    synth_stroke st[32];
    int ns = synth_strokes(&full, fps, NULL, &front, &so, st, 32);
    sf_stroke lips[8];
    int n = 0;
    for (int k = 0; k < ns && n < 8; k++) {
        const char *g = ch.groups[ch.features[st[k].fps[0]].group].name;
        if (!strncmp(g, "lips_", 5))
            lips[n++] = (sf_stroke){.n = st[k].n, .uv = st[k].uv};
    }
    assert_true(n >= 2);
    sf_pose_request req = {.view = front, .n_strokes = n, .strokes = lips, .rest = SF_REST_KEEP};
    sf_pose_result r;
    sf_error err = {0};
    assert_int_equal(sf_pose(&poser, &req, &r, &err), SF_OK);
    int corner = sf_model_feature_index(&full, "8.3"), other = sf_model_feature_index(&full, "8.4");
    double lifted = r.fps[3 * corner + 1] - full.fp_poses[3 * corner + 1];
    print_message("  smile_left's lips drawn: the left corner up %.2f cm\n", lifted);
    assert_true(lifted > 0.2);
    const sf_regions *rs = &full.regions;
    int right = sf_regions_find(rs, "mouth_r");
    assert_true(right >= 0 && rs->fp_region[other] == right);
    for (int f = 0; f < nf; f++)
        if (rs->fp_region[f] == right)
            assert_memory_equal(r.fps + 3 * f, full.fp_poses + 3 * f, 3 * sizeof(double));
    sf_pose_result_free(&r);
    synth_strokes_free(st, ns);
}

/* The face's symmetry: lip corners and brows pair up, the chin is its own
 * partner; a mirror copies one side's offsets; a lopsided neutral is
 * refused naming an FP. */
static void test_symmetry(void **state)
{
    (void)state;
    int nf = ch.n_features, pair[64];
    double plane;
    assert_int_equal(sf_symmetry_pairs(&full, pair, &plane, NULL), SF_OK);
    int l = sf_model_feature_index(&full, "8.3"), r = sf_model_feature_index(&full, "8.4");
    int chin = sf_model_feature_index(&full, "2.1");
    assert_int_equal(pair[l], r);
    assert_int_equal(pair[sf_model_feature_index(&full, "4.6")], sf_model_feature_index(&full, "4.5"));
    assert_int_equal(pair[chin], chin);
    assert_int_equal(sf_symmetry_side(&full, plane, l), 1);
    assert_int_equal(sf_symmetry_side(&full, plane, chin), 0);
    const double *smile_left = full.fp_poses + (size_t)pose_index("smile_left") * 3 * nf;
    double out[3 * 64];
    sf_symmetry_mirror(&full, pair, plane, -1, smile_left, out);
    for (int c = 0; c < 3; c++) {
        double moved = smile_left[3 * l + c] - full.fp_poses[3 * l + c];
        double got = out[3 * r + c] - full.fp_poses[3 * r + c];
        assert_float_equal(got, c == 0 ? -moved : moved, 1e-12);
    }
    assert_memory_equal(out + 3 * l, smile_left + 3 * l, 3 * sizeof(double));
    double lopsided[3 * 64];
    memcpy(lopsided, full.fp_poses, sizeof(double) * 3 * (size_t)nf);
    lopsided[3 * l + 1] += 1.0;
    sf_model copy = full;
    copy.fp_poses = lopsided;
    sf_error err = {0};
    assert_int_equal(sf_symmetry_pairs(&copy, pair, &plane, &err), SF_ERR_INVALID);
    assert_non_null(strstr(err.message, "not symmetric"));
    assert_true(strstr(err.message, "8.3") || strstr(err.message, "8.4"));
}

/* A base: the rest of the face stays as in it; pins hold FPs of the
 * region edited where the base has them. */
static void test_keep_base_and_pins(void **state)
{
    (void)state;
    int nf = ch.n_features;
    int smile = pose_index("smile");
    const double *base = full.fp_poses + (size_t)smile * 3 * nf;
    sf_fixed_fp fx[8];
    int n = group_fps("brow_l", pose_index("brow_up_left"), fx);
    unsigned char pinned[256] = {0};
    int pin = fx[0].feature; /* the inner end stays */
    pinned[pin] = 1;
    sf_pose_request req = {.n_fixed = n - 1, .fixed = fx + 1, .want_mesh = 1, .base = base,
                           .pinned = pinned};
    sf_view_named("front", &req.view, NULL);
    assert_int_equal(sf_pose_rest(&req), SF_REST_KEEP); /* the default with a base */
    sf_pose_result r;
    sf_error err = {0};
    assert_int_equal(sf_pose(&poser, &req, &r, &err), SF_OK);
    const sf_regions *rs = &full.regions;
    for (int f = 0; f < nf; f++)
        if (rs->fp_region[f] != rs->fp_region[pin])
            assert_memory_equal(r.fps + 3 * f, base + 3 * f, 3 * sizeof(double));
    for (int c = 0; c < 3; c++)
        assert_true(fabs(r.fps[3 * pin + c] - base[3 * pin + c]) < 0.01);
    sf_pose_result_free(&r);
    req.base = NULL;
    req.pinned = NULL;
    assert_int_equal(sf_pose_rest(&req), SF_REST_INFER); /* without a base */
}

/* Weights replies (morph_basis.h): every kind of pose, rebuilt from the
 * neutral and the basis's targets, is the mesh the pose gives, within
 * 1e-3 cm at every vertex; a weights-only request gets the same weights. */
static void check_weights(const sf_pose_request *base_req, double *worst)
{
    sf_pose_request req = *base_req;
    req.want_mesh = 1;
    req.want_weights = 1;
    sf_pose_result r, w;
    sf_error err = {0};
    assert_int_equal(sf_pose(&poser, &req, &r, &err), SF_OK);
    assert_non_null(r.weights);
    double *rebuilt = malloc(sizeof *rebuilt * 3 * ch.n_vertices), mean, max;
    assert_int_equal(sf_morph_apply(&full, r.weights, rebuilt, &err), SF_OK);
    mesh_errors(rebuilt, r.vertices, ch.n_vertices, &mean, &max);
    assert_true(max < 1e-3);
    *worst = fmax(*worst, max);
    req.want_mesh = 0;
    assert_int_equal(sf_pose(&poser, &req, &w, &err), SF_OK);
    assert_null(w.vertices);
    assert_memory_equal(w.weights, r.weights, sizeof(float) * full.morph.n_targets);
    free(rebuilt);
    sf_pose_result_free(&w);
    sf_pose_result_free(&r);
}

static void test_morph_weights(void **state)
{
    (void)state;
    int nf = ch.n_features;
    const sf_morph_basis *b = &full.morph;
    assert_int_equal(b->blocks[0].count, 1 + full.dual.back_rank);
    assert_int_equal(b->n_blocks, 1 + full.regions.n);
    assert_true(b->n_targets > b->blocks[0].count && b->n_targets < 1 + 36 * b->n_blocks);
    double worst = 0.0;
    sf_fixed_fp fx[16], all[256];
    int n = group_fps("brow_r", pose_index("brows_up"), fx);
    sf_pose_request req = {.n_fixed = n, .fixed = fx, .rest = SF_REST_INFER};
    sf_view_named("front", &req.view, NULL);
    check_weights(&req, &worst); /* the whole expression */
    req.rest = SF_REST_KEEP;
    check_weights(&req, &worst); /* one region of the neutral */
    const double *smile = full.fp_poses + (size_t)pose_index("smile") * 3 * nf;
    req.base = smile;
    check_weights(&req, &worst); /* one region of another origin */
    /* A layered base: the smile with the brow's coefficients, edited again. */
    sf_pose_result first;
    sf_error err = {0};
    assert_int_equal(sf_pose(&poser, &req, &first, &err), SF_OK);
    n = group_fps("lips_outer", pose_index("jaw_open"), fx);
    sf_pose_request again = {.n_fixed = n, .fixed = fx, .base = smile,
                             .base_coeffs = first.coeffs, .rest = SF_REST_KEEP};
    sf_view_named("front", &again.view, NULL);
    check_weights(&again, &worst);
    sf_pose_result_free(&first);
    /* A training pose exactly, and the neutral as all zeros. */
    int jaw = pose_index("jaw_open");
    sf_pose_request whole = {.n_fixed = fixed_fps(&ch, full.fp_poses + (size_t)jaw * 3 * nf, 0, all),
                             .fixed = all, .rest = SF_REST_INFER};
    sf_view_named("front", &whole.view, NULL);
    check_weights(&whole, &worst);
    float *w = calloc(b->n_targets, sizeof *w);
    assert_int_equal(sf_morph_weights(&full, full.fp_poses, NULL, w, &err), SF_OK);
    for (int t = 0; t < b->n_targets; t++)
        assert_true(w[t] == 0.0f);
    free(w);
    printf("morph basis: %d targets in %d blocks; rebuilt within %.2g cm\n", b->n_targets,
           b->n_blocks, worst);
}

/* With two mapping components (k_map = 2) the map picks a component per
 * pose, and the weights still rebuild its mesh: the choice is in the
 * weights, the targets are the same (morph_basis.h). */
static void test_morph_weights_two_components(void **state)
{
    (void)state;
    sf_train_opts o;
    sf_train_opts_default(&o);
    o.dual.k_map = 2;
    sf_model two;
    sf_poser p2;
    sf_error err = {0};
    assert_int_equal(sf_model_train(&ch, &o, &two, &err), SF_OK);
    assert_int_equal(sf_poser_init(&p2, &two, &err), SF_OK);
    assert_int_equal(two.dual.map.k, 2);
    int nf = ch.n_features, seen[2] = {0, 0};
    double *rebuilt = malloc(sizeof *rebuilt * 3 * ch.n_vertices), worst = 0.0;
    for (int pose = 1; pose < ch.n_poses; pose++) {
        sf_fixed_fp fx[256];
        int n = fixed_fps(&ch, two.fp_poses + (size_t)pose * 3 * nf, 0, fx);
        sf_pose_request req = {.n_fixed = n, .fixed = fx, .rest = SF_REST_INFER, .want_mesh = 1,
                               .want_weights = 1};
        sf_view_named("front", &req.view, NULL);
        sf_pose_result r;
        assert_int_equal(sf_pose(&p2, &req, &r, &err), SF_OK);
        int component;
        assert_int_equal(sf_dual_ppca_map(&two.dual, r.fps, rebuilt, &component, &err), SF_OK);
        seen[component] = 1;
        double mean, max;
        assert_int_equal(sf_morph_apply(&two, r.weights, rebuilt, &err), SF_OK);
        mesh_errors(rebuilt, r.vertices, ch.n_vertices, &mean, &max);
        worst = fmax(worst, max);
        sf_pose_result_free(&r);
    }
    assert_true(worst < 1e-3);
    assert_true(seen[0] && seen[1]); /* both components posed some */
    printf("two mapping components (used: %d, %d): rebuilt within %.2g cm\n", seen[0], seen[1],
           worst);
    (void)nf;
    free(rebuilt);
    sf_poser_free(&p2);
    sf_model_free(&two);
}

static void test_local_control_json(void **state)
{
    (void)state;
    sf_pose_json pj;
    sf_error err = {0};
    const char *ok = "{\"rest\": \"keep\", \"base\": \"smile\", \"pins\": [\"4.1\", \"mouth\"],"
                     " \"feature_points\": {\"4.2\": [3, 4, 10]}}";
    assert_int_equal(sf_pose_json_parse(ok, strlen(ok), &full, &pj, &err), SF_OK);
    assert_int_equal(pj.req.rest, SF_REST_KEEP);
    assert_memory_equal(pj.req.base, full.fp_poses + (size_t)pose_index("smile") * 3 * ch.n_features,
                        3 * sizeof(double) * (size_t)ch.n_features);
    int mouth = sf_regions_find(&full.regions, "mouth");
    assert_true(mouth >= 0);
    assert_true(pj.req.pinned[sf_model_feature_index(&full, "4.1")]);
    assert_true(pj.req.pinned[full.regions.r[mouth].fps[0]]);
    sf_pose_json_free(&pj);
    expect_json_error("{\"rest\": \"freeze\", \"feature_points\": {\"4.2\": [0,0,0]}}",
                      "\"rest\" must be \"keep\" or \"infer\"");
    expect_json_error("{\"base\": \"grin\", \"feature_points\": {\"4.2\": [0,0,0]}}",
                      "no pose named \"grin\"");
    expect_json_error("{\"base\": 3, \"feature_points\": {\"4.2\": [0,0,0]}}", "\"base\" must be");
    expect_json_error("{\"base\": {\"4.2\": [0,0,0]}, \"feature_points\": {\"4.2\": [0,0,0]}}",
                      "\"base\" lacks feature point");
    expect_json_error("{\"base\": {\"99.9\": [0,0,0]}, \"feature_points\": {\"4.2\": [0,0,0]}}",
                      "\"base\": unknown feature point id");
    expect_json_error("{\"rest\": \"keep\", \"pins\": [\"99.9\"], \"feature_points\": {\"4.2\": [0,0,0]}}",
                      "neither an FP id nor a region");
    expect_json_error("{\"rest\": \"keep\", \"pins\": [\"jaw\"], \"feature_points\": {\"4.2\": [0,0,0]}}",
                      "brow_r, brow_l");
    expect_json_error("{\"rest\": \"keep\", \"pins\": \"4.1\", \"feature_points\": {\"4.2\": [0,0,0]}}",
                      "\"pins\" must be an array");
    expect_json_error("{\"pins\": [\"4.1\"], \"feature_points\": {\"4.2\": [0,0,0]}}",
                      "need \"rest\": \"keep\"");
    expect_json_error("{\"rest\": \"infer\", \"base\": \"smile\", \"pins\": [\"4.1\"], "
                      "\"feature_points\": {\"4.2\": [0,0,0]}}", "need \"rest\": \"keep\"");
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_views),
        cmocka_unit_test(test_training_poses_exact),
        cmocka_unit_test(test_labels_follow_the_stroke),
        cmocka_unit_test(test_order_prior_any_view),
        cmocka_unit_test(test_front_precomputed_as_per_request),
        cmocka_unit_test(test_bad_input),
        cmocka_unit_test(test_json_requests),
        cmocka_unit_test(test_keep_moves_only_its_region),
        cmocka_unit_test(test_keep_mesh_is_its_coefficients),
        cmocka_unit_test(test_keep_base_and_pins),
        cmocka_unit_test(test_one_sided_smile_from_strokes),
        cmocka_unit_test(test_symmetry),
        cmocka_unit_test(test_local_control_json),
        cmocka_unit_test(test_morph_weights),
        cmocka_unit_test(test_morph_weights_two_components),
        cmocka_unit_test(test_stroke_reach),
        cmocka_unit_test(test_one_stroke_closes_the_eye),
        cmocka_unit_test(test_alternatives_on_request),
        cmocka_unit_test(test_alternatives),
        cmocka_unit_test(test_forced_refused),
        cmocka_unit_test(test_labels_json),
        cmocka_unit_test(test_contour_strokes),
        cmocka_unit_test(test_held_out_poses),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
