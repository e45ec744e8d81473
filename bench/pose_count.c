/* sketchface-pose-count: how posing accuracy follows the number of example
 * poses (issue 19: a character with fewer poses than the bundled 36).
 * For each size k and each held-out pose p of the character: train on the
 * neutral and the first k − 1 other poses (file order, p left out), give
 * the model p's FPs and measure the mesh against p's own: from the
 * sketchable FPs only (what strokes give: the rest completed), and from all
 * of them (the FP → mesh map alone). Mean per-vertex distance, cm.
 *   sketchface-pose-count CHARACTER_DIR [K ...]     (default 6 12 18 24 30 36) */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "baselines.h"
#include "character.h"
#include "posing.h"

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

/* The mean vertex error of posing p's FPs (sketchable only, or all). */
static double pose_error(const sf_poser *poser, const sf_character *c, int p, int sketchable_only,
                         sf_error *err)
{
    sf_fixed_fp fx[256];
    int n = 0, nv = c->n_vertices;
    const double *truth = c->poses + (size_t)p * 3 * nv;
    for (int f = 0; f < c->n_features; f++)
        if (!sketchable_only || c->features[f].sketchable) {
            fx[n].feature = f;
            memcpy(fx[n++].xyz, truth + 3 * c->features[f].vertex, sizeof fx->xyz);
        }
    sf_pose_request req = {.n_fixed = n, .fixed = fx, .want_mesh = 1, .rest = SF_REST_INFER};
    sf_view_named("front", &req.view, NULL);
    sf_pose_result r;
    if (sf_pose(poser, &req, &r, err) != SF_OK)
        return NAN;
    double mean, max;
    vertex_errors(r.vertices, truth, nv, &mean, &max);
    sf_pose_result_free(&r);
    return mean;
}

int main(int argc, char **argv)
{
    if (argc < 2) {
        fprintf(stderr, "usage: sketchface-pose-count CHARACTER_DIR [K ...]\n");
        return 2;
    }
    sf_character c;
    sf_error err = {0};
    if (sf_character_load(argv[1], &c, &err) != SF_OK) {
        fprintf(stderr, "sketchface-pose-count: %s\n", err.message);
        return 1;
    }
    int sizes[16] = {6, 12, 18, 24, 30, 36}, n_sizes = 6;
    if (argc > 2)
        for (n_sizes = 0; n_sizes < 16 && n_sizes + 2 < argc; n_sizes++)
            sizes[n_sizes] = atoi(argv[n_sizes + 2]);
    size_t V3 = 3 * (size_t)c.n_vertices;
    printf("%s: %d poses; leave-one-out over every pose, trained on the neutral and k - 1 others\n",
           c.name, c.n_poses);
    printf("%4s  %22s  %18s  %8s\n", "k", "sketchable FPs (cm)", "all FPs (cm)", "train s");
    for (int s = 0; s < n_sizes; s++) {
        int k = sizes[s] < c.n_poses ? sizes[s] : c.n_poses - 1;
        if (k < 4)
            continue;
        double sum_s = 0, sum_a = 0, train = 0;
        int folds = 0;
        for (int p = 1; p < c.n_poses; p++) {
            sf_character sub = c;
            sub.n_poses = k;
            if (!(sub.poses = malloc(sizeof *sub.poses * V3 * k)))
                return 1;
            memcpy(sub.poses, c.poses, sizeof *sub.poses * V3); /* the neutral */
            for (int q = 1, i = 1; i < k; q++)
                if (q != p)
                    memcpy(sub.poses + V3 * i++, c.poses + V3 * q, sizeof *sub.poses * V3);
            sf_train_opts o;
            sf_train_opts_default(&o);
            sf_model m;
            sf_poser poser;
            double t0 = now();
            if (sf_model_train(&sub, &o, &m, &err) != SF_OK ||
                sf_poser_init(&poser, &m, &err) != SF_OK) {
                fprintf(stderr, "sketchface-pose-count: k=%d fold %d: %s\n", k, p, err.message);
                return 1;
            }
            train += now() - t0;
            sum_s += pose_error(&poser, &c, p, 1, &err);
            sum_a += pose_error(&poser, &c, p, 0, &err);
            folds++;
            sf_poser_free(&poser);
            sf_model_free(&m);
            free(sub.poses);
        }
        printf("%4d  %22.4f  %18.4f  %8.2f\n", k, sum_s / folds, sum_a / folds, train / folds);
        fflush(stdout);
    }
    sf_character_free(&c);
    return 0;
}
