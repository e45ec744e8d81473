/* sketchface-locality: does one stroke change what it touches and nothing
 * else (issue 17)? Leave-one-out: for every pose p, train on the others and
 * draw p's features over the neutral, front view, σ = 0.05 cm noise:
 *  - one stroke at a time ("rest": "keep", and "infer" for reference): how
 *    far the FPs of the other regions move (regions.h), and how far the
 *    stroke's points are from the posed feature curve;
 *  - the one-sided examples (*_left), every moving feature of the pose in
 *    one request: how far the other side moves;
 *  - every feature at once: the mean vertex error against the true mesh;
 *  - the cost of a one-stroke keep request.
 *   sketchface-locality CHARACTER_DIR [FOLDS [SEED]]
 * FOLDS: the first N poses after the neutral (0: all). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "baselines.h"
#include "character.h"
#include "posing.h"
#include "reading_contour.h"
#include "synthetic_strokes.h"

#ifndef SKETCHFACE_VERSION
#define SKETCHFACE_VERSION "unknown"
#endif

#define MAX_STROKES 32
#define MOVES_CM 0.02 /* a feature this still in a pose is not drawn */
#define MIDLINE_CM 0.3

typedef struct stat {
    double sum, max;
    long n;
} stat;

static void add(stat *s, double v)
{
    s->sum += v;
    s->n++;
    if (v > s->max)
        s->max = v;
}

static double mean(const stat *s) { return s->n ? s->sum / s->n : 0.0; }

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static double dist3(const double *a, const double *b)
{
    return sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) +
                (a[2] - b[2]) * (a[2] - b[2]));
}

/* Mean distance (in the view) from the points of s to the polyline c. */
static double to_curve(const synth_stroke *s, const synth_stroke *c)
{
    return sf_mean_distance_to_polyline(s->uv, s->n, c->uv, c->n);
}

/* The same arc (its FPs in either direction)? */
static int same_arc(const synth_stroke *a, const synth_stroke *b)
{
    if (a->n_fps != b->n_fps)
        return 0;
    int fwd = 1, back = 1;
    for (int i = 0; i < a->n_fps; i++) {
        fwd &= a->fps[i] == b->fps[i];
        back &= a->fps[i] == b->fps[a->n_fps - 1 - i];
    }
    return fwd || back;
}

/* Does stroke s pass an FP that moves in the pose? */
static int moves(const sf_model *m, const double *fps, const synth_stroke *s)
{
    for (int i = 0; i < s->n_fps; i++)
        if (dist3(fps + 3 * s->fps[i], m->fp_poses + 3 * s->fps[i]) > MOVES_CM)
            return 1;
    return 0;
}

typedef struct fold_stats {
    stat unrelated_keep, unrelated_infer, unrelated_keep_max, unrelated_infer_max;
    stat curve_keep, curve_infer, noise_floor;
    stat whole_keep, whole_infer;
    double *seconds;
    int n_seconds, cap_seconds;
    double label_seconds, edit_seconds; /* keep requests' stages, summed */
} fold_stats;

/* SF_EXACT=1: the strokes' FPs as exact 3-D points instead (what the
 * labelling and placement cost, by difference); SF_EXACT=view: as exact
 * points of the view, their depth from the model (dragged FPs: what one
 * view's missing depth costs). */
static const double *exact_fps;
static int exact_in_view;
/* SF_EXACT_NOISE=σ (cm) with SF_EXACT=view: those points with Gaussian
 * noise: how much the depth inferred from one view depends on where the
 * FPs are in it. */
static double exact_noise;
static unsigned exact_seed = 7;
/* SF_MESH_CONTOURS=1: strokes traced along the held-out pose's mesh and
 * measured against the posed mesh's contour, instead of the neutral's
 * contour moved with the FPs (synthetic_strokes.h) for both. */
static int mesh_contours;

/* SF_TRUE_READINGS=1: each stroke's reading forced to the feature it was
 * traced from ("labels"): what the strokes give once the user has picked
 * the right reading from the alternatives. */
static int true_readings;

static int pose_one(const sf_poser *ps, const sf_view *view, sf_rest rest, const synth_stroke *s,
                    int n, int want_mesh, sf_pose_result *r)
{
    sf_stroke st[MAX_STROKES];
    sf_fixed_fp fx[64];
    sf_dragged_fp dr[64];
    int n_fx = 0, n_dr = 0;
    unsigned char seen[256] = {0};
    for (int i = 0; i < n; i++) {
        st[i] = (sf_stroke){.n = s[i].n, .uv = s[i].uv};
        for (int j = 0; exact_fps && j < s[i].n_fps && n_fx < 64; j++) {
            int f = s[i].fps[j];
            if (seen[f]++)
                continue; /* a corner ends two strokes */
            if (exact_in_view) {
                dr[n_dr].feature = f;
                sf_view_project(view, exact_fps + 3 * f, dr[n_dr].uv);
                for (int c = 0; c < 2; c++)
                    dr[n_dr].uv[c] += exact_noise * synth_gauss(&exact_seed);
                n_dr++;
                continue;
            }
            fx[n_fx].feature = f;
            memcpy(fx[n_fx++].xyz, exact_fps + 3 * f, sizeof fx->xyz);
        }
    }
    sf_reading truth[MAX_STROKES];
    for (int i = 0; i < n && true_readings; i++)
        truth[i] = sf_reading_of_sequence(&ps->model->character, s[i].fps[0],
                                          s[i].n_fps > 1 ? s[i].fps[1] : -1,
                                          s[i].fps[s[i].n_fps - 1]);
    sf_pose_request req = {.view = *view, .method = SF_METHOD_DEFAULT, .n_strokes = exact_fps ? 0 : n,
                           .labels = true_readings ? truth : NULL,
                           .strokes = st, .want_mesh = want_mesh, .rest = rest,
                           .n_fixed = n_fx, .fixed = fx, .n_dragged = n_dr, .dragged = dr};
    sf_error err = {0};
    if (sf_pose(ps, &req, r, &err) != SF_OK) {
        fprintf(stderr, "sketchface-locality: %s\n", err.message);
        return -1;
    }
    return 0;
}

/* The FPs of regions other than those the stroke passes. */
static void unrelated_motion(const sf_model *m, const synth_stroke *s, const double *fps,
                             double *mean_out, double *max_out)
{
    const sf_regions *rs = &m->regions;
    unsigned char touched[64] = {0};
    for (int i = 0; i < s->n_fps; i++)
        touched[rs->fp_region[s->fps[i]]] = 1;
    double sum = 0.0, max = 0.0;
    int n = 0;
    for (int f = 0; f < m->character.n_features; f++) {
        if (touched[rs->fp_region[f]])
            continue;
        double d = dist3(fps + 3 * f, m->fp_poses + 3 * f);
        sum += d, n++;
        max = d > max ? d : max;
    }
    *mean_out = n ? sum / n : 0.0;
    *max_out = max;
}

static void record_seconds(fold_stats *st, double s)
{
    if (st->n_seconds == st->cap_seconds) {
        st->cap_seconds = st->cap_seconds ? 2 * st->cap_seconds : 256;
        st->seconds = realloc(st->seconds, sizeof *st->seconds * st->cap_seconds);
    }
    st->seconds[st->n_seconds++] = s;
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

int main(int argc, char **argv)
{
    static const char usage[] = "usage: sketchface-locality CHARACTER_DIR [FOLDS [SEED]]\n";
    if (argc == 2 && (!strcmp(argv[1], "-h") || !strcmp(argv[1], "--help")))
        return fputs(usage, stdout), 0;
    if (argc == 2 && !strcmp(argv[1], "--version"))
        return printf("sketchface-locality %s\n", SKETCHFACE_VERSION), 0;
    if (argc < 2 || argc > 4)
        return fputs(usage, stderr), 2;
    int folds = argc > 2 ? atoi(argv[2]) : 0;
    mesh_contours = getenv("SF_MESH_CONTOURS") && !strcmp(getenv("SF_MESH_CONTOURS"), "1");
    exact_noise = getenv("SF_EXACT_NOISE") ? atof(getenv("SF_EXACT_NOISE")) : 0.0;
    true_readings = getenv("SF_TRUE_READINGS") && !strcmp(getenv("SF_TRUE_READINGS"), "1");
    unsigned seed = argc > 3 ? (unsigned)atoi(argv[3]) : 1;
    sf_character c;
    sf_error err = {0};
    if (sf_character_load(argv[1], &c, &err) != SF_OK) {
        fprintf(stderr, "sketchface-locality: %s\n", err.message);
        return 1;
    }
    sf_view front;
    sf_view_named("front", &front, &err);
    sf_train_opts o;
    sf_train_opts_default(&o);
    fold_stats st = {0};
    int last = folds > 0 && folds < c.n_poses - 1 ? folds : c.n_poses - 1;
    int nf = c.n_features, nv = c.n_vertices;
    printf("one-sided example         other side moved, mean / max (cm): keep | infer\n");
    for (int p = 1; p <= last; p++) {
        sf_character sub;
        sf_model m;
        sf_poser ps;
        if (!loo_without_pose(&c, p, &sub) || sf_model_train(&sub, &o, &m, &err) != SF_OK ||
            sf_poser_init(&ps, &m, &err) != SF_OK) {
            fprintf(stderr, "sketchface-locality: fold %d: %s\n", p, err.message);
            return 1;
        }
        if (getenv("SF_STROKE_REACH")) /* cm; 0: no limit */
            ps.labeler.reach_cm = atof(getenv("SF_STROKE_REACH"));
        double *truth = sf_character_feature_matrix(&c) + 0; /* all poses' FPs */
        const double *fps = truth + (size_t)p * 3 * nf;
        if (getenv("SF_EXACT"))
            exact_fps = fps, exact_in_view = !strcmp(getenv("SF_EXACT"), "view");
        synth_opts so = {.spacing = 0.15, .noise = 0.05, .seed = seed * 1000u + (unsigned)p};
        synth_opts exact = {.spacing = 0.02, .noise = 0.0, .seed = so.seed};
        if (mesh_contours)
            so.vertices = exact.vertices = c.poses + (size_t)p * 3 * nv;
        synth_stroke s[MAX_STROKES], drawn[MAX_STROKES];
        int n = synth_strokes(&m, fps, NULL, &front, &so, s, MAX_STROKES);
        int n_moving = 0;
        for (int i = 0; i < n; i++) {
            if (!moves(&m, fps, &s[i]))
                continue;
            drawn[n_moving++] = s[i];
            for (int mode = 0; mode < 2; mode++) {
                sf_pose_result r;
                double t0 = now();
                if (pose_one(&ps, &front, mode ? SF_REST_INFER : SF_REST_KEEP, &s[i], 1, 1, &r) != 0)
                    return 1;
                if (!mode) {
                    record_seconds(&st, now() - t0);
                    st.label_seconds += r.stage_seconds[0];
                    st.edit_seconds += r.stage_seconds[1];
                }
                double um, ux;
                unrelated_motion(&m, &s[i], r.fps, &um, &ux);
                add(mode ? &st.unrelated_infer : &st.unrelated_keep, um);
                add(mode ? &st.unrelated_infer_max : &st.unrelated_keep_max, ux);
                /* The stroke against the posed feature: the same arc through
                 * the posed FPs, without noise. */
                synth_stroke posed[MAX_STROKES];
                synth_opts on_pose = exact;
                if (mesh_contours)
                    on_pose.vertices = r.vertices;
                int np = synth_strokes(&m, r.fps, NULL, &front, &on_pose, posed, MAX_STROKES);
                for (int k = 0; k < np; k++)
                    if (same_arc(&posed[k], &s[i])) {
                        double d = to_curve(&s[i], &posed[k]);
                        add(mode ? &st.curve_infer : &st.curve_keep, d);
                        if (getenv("SF_DEBUG"))
                            fprintf(stderr, "pose %-16s %s %-12s %.3f labels:%s\n", c.pose_names[p],
                                    mode ? "infer" : "keep ", m.character.groups[m.character.features[s[i].fps[0]].group].name, d,
                                    r.labels[0].n_placed ? m.character.groups[m.character.features[r.labels[0].placed[0].feature].group].name : "-");
                    }
                synth_strokes_free(posed, np);
                sf_pose_result_free(&r);
            }
            /* What the noise alone gives: the stroke against its true curve. */
            synth_stroke true_curve[MAX_STROKES];
            int nt = synth_strokes(&m, fps, NULL, &front, &exact, true_curve, MAX_STROKES);
            for (int k = 0; k < nt; k++)
                if (same_arc(&true_curve[k], &s[i]))
                    add(&st.noise_floor, to_curve(&s[i], &true_curve[k]));
            synth_strokes_free(true_curve, nt);
        }
        /* Every feature at once, and the one-sided examples' other side. */
        double *true_mesh = c.poses + (size_t)p * 3 * nv;
        const char *name = c.pose_names[p];
        int one_sided = strstr(name, "_left") != NULL;
        double side_mean[2] = {0, 0}, side_max[2] = {0, 0};
        for (int mode = 0; mode < 2; mode++) {
            sf_pose_result r;
            /* The one-sided examples: what moves; the whole face: all of it. */
            if (pose_one(&ps, &front, mode ? SF_REST_INFER : SF_REST_KEEP, one_sided ? drawn : s,
                         one_sided ? n_moving : n, 1, &r) != 0)
                return 1;
            double me, mx;
            vertex_errors(r.vertices, true_mesh, nv, &me, &mx);
            if (getenv("SF_DEBUG") && !one_sided) {
                int wrong = 0;
                for (int k = 0; k < r.n_strokes; k++)
                    wrong += r.labels[k].n_placed &&
                             m.character.features[r.labels[k].placed[0].feature].group !=
                                 m.character.features[s[k].fps[0]].group;
                fprintf(stderr, "whole %-16s %s %.3f, %d of %d strokes read as another feature\n",
                        name, mode ? "infer" : "keep ", me, wrong, r.n_strokes);
            }
            if (!one_sided)
                add(mode ? &st.whole_infer : &st.whole_keep, me);
            int k = 0;
            for (int f = 0; f < nf; f++)
                if (m.fp_poses[3 * f] < -MIDLINE_CM) {
                    double d = dist3(r.fps + 3 * f, m.fp_poses + 3 * f);
                    side_mean[mode] += d, k++;
                    side_max[mode] = d > side_max[mode] ? d : side_max[mode];
                }
            side_mean[mode] /= k ? k : 1;
            sf_pose_result_free(&r);
        }
        if (one_sided)
            printf("  %-22s  %.4f / %.4f | %.4f / %.4f\n", name, side_mean[0], side_max[0],
                   side_mean[1], side_max[1]);
        synth_strokes_free(s, n);
        free(truth);
        sf_poser_free(&ps);
        sf_model_free(&m);
        free(sub.poses);
    }
    qsort(st.seconds, st.n_seconds, sizeof *st.seconds, cmp_double);
    printf("\n%s, folds 1-%d, front view, strokes with sigma 0.05 cm (seed %u)\n", c.name, last,
           seed);
    printf("one stroke on the neutral          keep              infer\n");
    printf("  other regions' FPs moved, mean   %.4f            %.4f\n", mean(&st.unrelated_keep),
           mean(&st.unrelated_infer));
    printf("  ... worst case's mean            %.4f            %.4f\n",
           st.unrelated_keep.max, st.unrelated_infer.max);
    printf("  ... largest single FP            %.4f            %.4f\n",
           st.unrelated_keep_max.max, st.unrelated_infer_max.max);
    printf("  stroke to posed curve, mean      %.4f            %.4f   (the noise alone: %.4f; "
           "target <= %.4f)\n", mean(&st.curve_keep), mean(&st.curve_infer),
           mean(&st.noise_floor), 1.2 * mean(&st.noise_floor));
    printf("every feature drawn, vertex error  %.4f            %.4f\n", mean(&st.whole_keep),
           mean(&st.whole_infer));
    if (st.n_seconds)
        printf("one-stroke keep request: p50 %.3f ms, p99 %.3f ms (%d requests, one core)\n",
               1e3 * st.seconds[st.n_seconds / 2],
               1e3 * st.seconds[(int)(0.99 * (st.n_seconds - 1))], st.n_seconds);
    if (st.n_seconds)
        printf("  of which labelling %.3f ms, the edit and its mesh %.3f ms (means)\n",
               1e3 * st.label_seconds / st.n_seconds, 1e3 * st.edit_seconds / st.n_seconds);
    free(st.seconds);
    sf_character_free(&c);
    return 0;
}
