/* sketchface-strokes: leave-one-out accuracy of posing from synthetic
 * strokes. For every pose: train on the others, draw strokes over the
 * held-out pose (stroke_study.h), pose from them, and measure
 *  - the fraction of the FPs the strokes pass that the labelling placed
 *    within 0.3 cm (in the view) of the true FP, and
 *  - the mean vertex error of the posed mesh,
 * per view and stroke variant, for the default and the paper method; and, as
 * references, the error from the exact 32 sketchable FPs and from their exact
 * front-view (u, v) with the depth inferred.
 *   sketchface-strokes CHARACTER_DIR [FOLDS [SEED_SET]]
 * FOLDS: the first N poses (0: all). SEED_SET picks the strokes' noise and
 * directions: 0 (the default) gives the figures in README.md; tune on
 * others (1, 2, ...) and check on 0, so that no figure is fitted to its own
 * noise.
 * SF_STROKE_NOISE=σ sets the strokes' point noise (cm; 0.05 unless given).
 * SF_DEBUG=1 in the environment prints every mislabelled stroke (and how
 * far apart the drawn and the labelled FPs truly are); SF_FOLD=N runs fold N
 * only, SF_ONLY=S scenario S (default method) only. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "character.h"
#include "completion.h"
#include "baselines.h"
#include "stroke_study.h"
#include "synthetic_strokes.h"

#ifndef SKETCHFACE_VERSION
#define SKETCHFACE_VERSION "unknown"
#endif

static int has_contours(const sf_character *c)
{
    for (int g = 0; g < c->n_groups; g++)
        if (c->groups[g].contour)
            return 1;
    return 0;
}

int main(int argc, char **argv)
{
    static const char usage[] = "usage: sketchface-strokes CHARACTER_DIR [FOLDS [SEED_SET]]\n";
    if (argc == 2 && (strcmp(argv[1], "-h") == 0 || strcmp(argv[1], "--help") == 0))
        return fputs(usage, stdout), 0;
    if (argc == 2 && strcmp(argv[1], "--version") == 0)
        return printf("sketchface-strokes %s\n", SKETCHFACE_VERSION), 0;
    if (argc < 2) {
        fputs(usage, stderr);
        return 2;
    }
    sf_error err = {0};
    sf_character c;
    if (sf_character_load(argv[1], &c, &err) != SF_OK) {
        fprintf(stderr, "sketchface-strokes: %s\n", err.message);
        return 1;
    }
    int folds = argc > 2 ? atoi(argv[2]) : c.n_poses;
    if (folds < 1 || folds > c.n_poses)
        folds = c.n_poses;
    unsigned seed_set = argc > 3 ? (unsigned)strtoul(argv[3], NULL, 10) : 0u;
    double noise = STROKE_STUDY_NOISE;
    const char *noise_env = getenv("SF_STROKE_NOISE");
    if (noise_env) {
        char *end;
        noise = strtod(noise_env, &end);
        if (end == noise_env || *end || !(noise >= 0.0 && noise <= 1.0)) {
            fprintf(stderr, "sketchface-strokes: SF_STROKE_NOISE must be a σ in cm, 0 to 1\n");
            return 2;
        }
    }
    int F3 = 3 * c.n_features, nv = c.n_vertices;
    size_t V3 = 3 * (size_t)nv;
    double *all_fps = sf_character_feature_matrix(&c);
    double *normals = malloc(sizeof *normals * F3), *fp = malloc(sizeof *fp * F3),
           *mesh = malloc(sizeof *mesh * V3);
    sf_fp_obs *fo = calloc(c.n_features, sizeof *fo);
    stroke_tally t[8][2] = {{{0}}};
    double exact = 0, exact2d = 0;
    enum { N_DEPTH = 11 };
    double depth_err[N_DEPTH] = {0};
    int depth_study = getenv("SF_DEPTH_STUDY") != NULL;
    FILE *debug = getenv("SF_DEBUG") ? stderr : NULL;
    sf_train_opts o;
    sf_train_opts_default(&o);
    for (int p = 0; p < folds; p++) {
        if (getenv("SF_FOLD") && p != atoi(getenv("SF_FOLD")))
            continue;
        if (debug)
            fprintf(debug, "fold %d\n", p);
        sf_character sub;
        sf_model m;
        sf_poser poser;
        if (!loo_without_pose(&c, p, &sub) || sf_model_train(&sub, &o, &m, &err) != SF_OK || sf_poser_init(&poser, &m, &err) != SF_OK) {
            fprintf(stderr, "sketchface-strokes: fold %d: %s\n", p, err.message);
            return 1;
        }
        sf_model_feature_normals(&m, normals);
        const double *truth = c.poses + V3 * p, *tfps = all_fps + (size_t)p * F3;

        /* References, with the default completion: the exact 3-D
         * sketchable FPs, and their exact front-view (u, v) with the depth
         * inferred (what perfect labelling and placement would give). */
        sf_view front;
        sf_view_named("front", &front, NULL);
        memset(fo, 0, sizeof *fo * c.n_features);
        for (int f = 0; f < c.n_features; f++)
            if (c.features[f].sketchable) {
                fo[f].kind = SF_OBS_FULL;
                memcpy(fo[f].value, tfps + 3 * f, sizeof fo[f].value);
            }
        sf_completion_opts co = {.keep_observed = 1, .alternative = &m.dual.fp};
        sf_complete_pose(&m.fp_model, fo, &front, &co, fp, NULL, NULL);
        sf_model_fps_to_mesh(&m, fp, mesh, NULL);
        exact += mean_vertex_error(mesh, truth, nv);
        for (int f = 0; f < c.n_features; f++)
            if (c.features[f].sketchable) {
                fo[f].kind = SF_OBS_VIEW;
                sf_view_project(&front, tfps + 3 * f, fo[f].value);
            }
        sf_complete_pose(&m.fp_model, fo, &front, &co, fp, NULL, NULL);
        sf_model_fps_to_mesh(&m, fp, mesh, NULL);
        exact2d += mean_vertex_error(mesh, truth, nv);
        if (depth_study) {
            /* Variants of the depth inference from the exact (u, v). */
            sf_mppca none = m.fp_model;
            none.k = 0;
            for (int v = 0; v < N_DEPTH; v++) {
                sf_completion_opts cv = co;
                const sf_mppca *fm = &m.fp_model;
                double noise = 0.0, jitter = 0.0;
                switch (v) {
                case 0: cv.alternative = NULL; break;          /* MPPCA only */
                case 1: fm = &none; break;                     /* interpolating PPCA only */
                case 2: cv.keep_observed = 0; break;
                case 3: noise = 0.001; break;
                case 4: noise = 0.005; break;
                case 5: noise = 0.02; break;
                case 6: jitter = 0.05; break;                  /* σ = 0.05 cm on (u, v) */
                case 7: jitter = 0.05; noise = 0.0025; break;  /* and told so */
                case 8: case 9: case 10: cv.alternative = NULL; break;
                }
                if (v == 9 || v == 10)
                    jitter = 0.05, noise = 0.0025;
                unsigned js = 777u + (unsigned)p;
                for (int f = 0; f < c.n_features; f++)
                    if (c.features[f].sketchable) {
                        sf_view_project(&front, tfps + 3 * f, fo[f].value);
                        fo[f].noise = noise;
                        for (int j = 0; jitter > 0 && j < 2; j++)
                            fo[f].value[j] += jitter * synth_gauss(&js);
                    }
                sf_complete_pose(fm, fo, &front, &cv, fp, NULL, NULL);
                if (v >= 8) {
                    /* The average of the two models' completions (v 10: 1/4 MPPCA). */
                    double *fp2 = malloc(sizeof *fp2 * F3), a = v == 10 ? 0.25 : 0.5;
                    sf_complete_pose(&none, fo, &front, &co, fp2, NULL, NULL);
                    for (int i = 0; i < F3; i++)
                        fp[i] = a * fp[i] + (1 - a) * fp2[i];
                    free(fp2);
                }
                sf_model_fps_to_mesh(&m, fp, mesh, NULL);
                depth_err[v] += mean_vertex_error(mesh, truth, nv);
            }
            for (int f = 0; f < c.n_features; f++)
                fo[f].noise = 0.0;
        }

        for (int s = 0; s < n_stroke_scenarios; s++)
            for (int meth = 0; meth < 2; meth++)
                if (!getenv("SF_ONLY") || (meth == 0 && s == atoi(getenv("SF_ONLY"))))
                if (stroke_study_run(&poser, tfps, truth, normals, &stroke_scenarios[s], meth,
                                     1000u * p + s + 100000u * seed_set, noise, &t[s][meth],
                                     meth == 0 ? debug : NULL,
                                     &err) != SF_OK)
                    fprintf(stderr, "  fold %d %s %s: %s\n", p, stroke_scenarios[s].name,
                            sf_method_name(meth), err.message);
        sf_poser_free(&poser);
        sf_model_free(&m);
        free(sub.poses);
    }
    printf("posing from synthetic strokes on %s, leave-one-out over %d poses\n"
           "(strokes: %s, 0.15 cm spacing, noise σ = %g cm; seed set %u)\n\n",
           c.name, folds,
           getenv("SF_SYNTH_FP_POLYLINE") || !has_contours(&c) ? "Catmull-Rom through the true FPs"
               : "along the features' contours on the true mesh",
           noise, seed_set);
    printf("| strokes | method | FPs within 0.3 cm | by their own stroke | posed FP within 0.3 cm | mean in-view FP error (cm) | mean 3-D FP error (cm) | mean vertex error (cm) |\n");
    printf("|---|---|---|---|---|---|---|---|\n");
    for (int s = 0; s < n_stroke_scenarios; s++)
        for (int meth = 0; meth < 2; meth++) {
            const stroke_tally *ty = &t[s][meth];
            printf("| %s | %s | %.1f %% | %.1f %% | %.1f %% | %.3f | %.3f | %.4f |\n", stroke_scenarios[s].name,
                   sf_method_name(meth), 100.0 * ty->hit_any / (ty->expected_any ? ty->expected_any : 1),
                   100.0 * ty->hit / (ty->expected ? ty->expected : 1),
                   100.0 * ty->posed_hit / (ty->expected_any ? ty->expected_any : 1),
                   ty->fp_n ? ty->uv_sum / ty->fp_n : NAN, ty->fp_n ? ty->fp3d_sum / ty->fp_n : NAN,
                   ty->mesh_n ? ty->mesh_sum / ty->mesh_n : NAN);
        }
    printf("| exact 32 sketchable FPs (reference) | default | - | - | - | - | - | %.4f |\n", exact / folds);
    printf("| exact front-view (u, v) of the 32, depth inferred (reference) | - | - | - | - | - | - | %.4f |\n",
           exact2d / folds);
    static const char *depth_names[N_DEPTH] = {
        "MPPCA only", "interpolating PPCA only", "observed not kept", "noise 0.001 cm²",
        "noise 0.005 cm²", "noise 0.02 cm²", "(u, v) jittered σ 0.05 cm", "jittered, noise 0.0025 cm²",
        "mean of the two models", "jittered, told, mean of the two", "jittered, told, 1/4 MPPCA + 3/4 PPCA"};
    for (int v = 0; depth_study && v < N_DEPTH; v++)
        printf("| exact front-view (u, v), %s | - | - | - | - | - | %.4f |\n", depth_names[v],
               depth_err[v] / folds);
    free(all_fps), free(normals), free(fp), free(mesh), free(fo);
    sf_character_free(&c);
    return 0;
}
