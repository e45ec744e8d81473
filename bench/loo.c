/* sketchface-loo: leave-one-out accuracy of the FP pose model's K and q.
 *
 * For every pose p: train on the other poses, give the model pose p's
 * sketchable FPs only, complete the rest with the MPPCA (eq. 6-7), map to a
 * mesh with the dual PPCA (eq. 8-9) and measure the per-vertex distance to
 * the true mesh. The dual PPCA is fitted once per fold; each (K, q) refits
 * only the FP MPPCA. Two baselines use the same folds: the nearest training
 * pose (in the observed FPs) and least squares over pose deltas. The
 * default method's completion (the trained FP model against the
 * interpolating PPCA, by evidence) is reported too. */
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "character.h"
#include "completion.h"
#include "baselines.h"
#include "model.h"

typedef struct stat_acc {
    double sum, max;
    long n;
} stat_acc;

/* Accumulate the per-vertex distances between two meshes. */
static void add_errors(stat_acc *s, const double *a, const double *b, int nv)
{
    double mean, max;
    vertex_errors(a, b, nv, &mean, &max);
    s->sum += mean * nv;
    s->n += nv;
    if (max > s->max)
        s->max = max;
}

int main(int argc, char **argv)
{
    if (argc < 2) {
        fprintf(stderr, "usage: sketchface-loo CHARACTER_DIR [K,q ...]\n");
        return 2;
    }
    static const int default_configs[][2] = {
        {1, 5}, {1, 10}, {1, 15}, {1, 20}, {1, 21}, {1, 22}, {1, 23},
        {1, 24}, {1, 25}, {1, 29}, {2, 10}, {2, 20}, {2, 22}, {2, 29},
        {3, 10}, {3, 20}, {3, 22}};
    int n_cfg = argc > 2 ? argc - 2 : (int)(sizeof default_configs / sizeof *default_configs);
    int (*cfg)[2] = malloc(sizeof *cfg * n_cfg);
    for (int i = 0; i < n_cfg; i++) {
        if (argc > 2) {
            if (sscanf(argv[i + 2], "%d,%d", &cfg[i][0], &cfg[i][1]) != 2) {
                fprintf(stderr, "sketchface-loo: bad K,q '%s'\n", argv[i + 2]);
                return 2;
            }
        } else {
            cfg[i][0] = default_configs[i][0];
            cfg[i][1] = default_configs[i][1];
        }
    }
    sf_error err = {0};
    sf_character c;
    if (sf_character_load(argv[1], &c, &err) != SF_OK) {
        fprintf(stderr, "sketchface-loo: %s\n", err.message);
        return 1;
    }
    int F3 = 3 * c.n_features, nv = c.n_vertices;
    size_t V3 = 3 * (size_t)nv;
    double *all_fps = sf_character_feature_matrix(&c);
    unsigned char *obs = calloc(F3, 1);
    for (int f = 0; f < c.n_features; f++)
        if (c.features[f].sketchable)
            obs[3 * f] = obs[3 * f + 1] = obs[3 * f + 2] = 1;
    stat_acc *acc = calloc(n_cfg, sizeof *acc), *acc_alt = calloc(n_cfg, sizeof *acc_alt), nearest = {0}, lsq = {0}, train = {0}, evidence = {0};
    double *t = malloc(sizeof *t * F3), *mesh = malloc(sizeof *mesh * V3);
    sf_train_opts o;
    sf_train_opts_default(&o);
    o.emission_max_iter = 0;
    sf_fp_obs *fobs = calloc(c.n_features, sizeof *fobs);
    sf_view front;
    sf_view_named("front", &front, NULL);
    for (int p = 0; p < c.n_poses; p++) {
        sf_character sub;
        sf_model m;
        if (!loo_without_pose(&c, p, &sub) || sf_model_train(&sub, &o, &m, &err) != SF_OK) {
            fprintf(stderr, "sketchface-loo: fold %d: %s\n", p, err.message);
            return 1;
        }
        const double *truth = c.poses + V3 * p, *target = all_fps + (size_t)p * F3;
        for (int f = 0; f < c.n_features; f++) {
            fobs[f].kind = c.features[f].sketchable ? SF_OBS_FULL : SF_OBS_NONE;
            memcpy(fobs[f].value, target + 3 * f, sizeof fobs[f].value);
        }
        for (int i = 0; i < n_cfg; i++) {
            sf_mppca_opts mo = {.k = cfg[i][0], .q = cfg[i][1], .max_iter = o.max_iter,
                                .tol = o.tol, .var_floor = o.fp_var_floor, .seed = o.seed};
            sf_mppca fp;
            int comp;
            if (sf_mppca_alloc(&fp, mo.k, F3, mo.q, &err) != SF_OK ||
                sf_mppca_fit(&fp, m.fp_poses, sub.n_poses, &mo, NULL, NULL, &err) != SF_OK) {
                fprintf(stderr, "sketchface-loo: fold %d K=%d q=%d: %s\n", p, mo.k, mo.q,
                        err.message);
                return 1;
            }
            for (int with_alt = 0; with_alt < 2; with_alt++) {
                sf_completion_opts co = {.keep_observed = 1,
                                         .alternative = with_alt ? &m.dual.fp : NULL};
                if (sf_complete_pose(&fp, fobs, &front, &co, t, &comp, &err) != SF_OK ||
                    sf_model_fps_to_mesh(&m, t, mesh, &err) != SF_OK) {
                    fprintf(stderr, "sketchface-loo: %s\n", err.message);
                    return 1;
                }
                add_errors(with_alt ? &acc_alt[i] : &acc[i], mesh, truth, nv);
            }
            sf_mppca_free(&fp);
        }
        /* The default method: the trained FP model (K=1 q=22) against the
         * interpolating PPCA, chosen per request by evidence. */
        sf_completion_opts evid = {.keep_observed = 1, .alternative = &m.dual.fp};
        if (sf_complete_pose(&m.fp_model, fobs, &front, &evid, t, NULL, &err) != SF_OK ||
            sf_model_fps_to_mesh(&m, t, mesh, &err) != SF_OK) {
            fprintf(stderr, "sketchface-loo: %s\n", err.message);
            return 1;
        }
        add_errors(&evidence, mesh, truth, nv);
        int np = baseline_nearest_pose(m.fp_poses, sub.n_poses, F3, target, obs);
        add_errors(&nearest, sub.poses + V3 * np, truth, nv);
        baseline_least_squares(&sub, m.fp_poses, target, obs, mesh);
        add_errors(&lsq, mesh, truth, nv);
        /* Exactness on the fold's own training poses, all FPs given. */
        for (int q = 0; q < sub.n_poses; q++) {
            sf_model_fps_to_mesh(&m, m.fp_poses + (size_t)q * F3, mesh, &err);
            add_errors(&train, mesh, sub.poses + V3 * q, nv);
        }
        sf_model_free(&m);
        free(sub.poses);
    }
    printf("leave-one-out on %s: %d folds, %d sketchable FPs observed, mean/max vertex error (cm)\n\n",
           c.name, c.n_poses, sf_character_sketchable_count(&c));
    printf("| FP model | mean | max | mean, with the interpolating PPCA by evidence | max |\n|---|---|---|---|---|\n");
    for (int i = 0; i < n_cfg; i++)
        printf("| MPPCA K=%d q=%d | %.4f | %.3f | %.4f | %.3f |\n", cfg[i][0], cfg[i][1],
               acc[i].sum / acc[i].n, acc[i].max, acc_alt[i].sum / acc_alt[i].n, acc_alt[i].max);
    printf("| nearest training pose (baseline) | %.4f | %.3f | | |\n", nearest.sum / nearest.n, nearest.max);
    printf("| least squares over pose deltas (baseline) | %.4f | %.3f | | |\n", lsq.sum / lsq.n, lsq.max);
    printf("\ndefault method (the trained K=%d q=%d model with the interpolating PPCA): mean %.4f, max %.3f\n",
           o.fp_k, o.fp_q, evidence.sum / evidence.n, evidence.max);
    printf("\ntraining poses from all FPs (every fold): mean %.2e, max %.2e cm\n",
           train.sum / train.n, train.max);
    free(cfg), free(acc), free(acc_alt), free(t), free(mesh), free(obs), free(fobs), free(all_fps);
    sf_character_free(&c);
    return 0;
}
