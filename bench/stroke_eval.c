/* sketchface-strokes: leave-one-out accuracy of posing from synthetic
 * strokes. For every pose: train on the others, draw strokes over the
 * held-out pose (synthetic_strokes.h), pose from them, and measure
 *  - the fraction of the FPs the strokes pass that the labelling placed
 *    within 0.3 cm (in the view) of the true FP, and
 *  - the mean vertex error of the posed mesh,
 * per view and stroke variant, for the default and the paper method; and, as
 * the reference, the error from the exact 32 sketchable FPs.
 *   sketchface-strokes CHARACTER_DIR [FOLDS]   (FOLDS: first N poses)
 * SF_DEBUG=1 in the environment prints every mislabelled stroke. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "character.h"
#include "completion.h"
#include "posing.h"
#include "synthetic_strokes.h"

typedef struct scenario {
    const char *name;
    double right[3], up[3];
    int mid_feature, visible_only;
} scenario;

typedef struct tally {
    long hit, expected;
    double err_sum;
    long err_n;
    double fp3d_sum, uv_sum;
    long fp3d_n;
} tally;

static double mean_vertex_error(const double *a, const double *b, int nv)
{
    double s = 0;
    for (int v = 0; v < nv; v++)
        s += sqrt((a[3 * v] - b[3 * v]) * (a[3 * v] - b[3 * v]) +
                  (a[3 * v + 1] - b[3 * v + 1]) * (a[3 * v + 1] - b[3 * v + 1]) +
                  (a[3 * v + 2] - b[3 * v + 2]) * (a[3 * v + 2] - b[3 * v + 2]));
    return s / nv;
}

int main(int argc, char **argv)
{
    if (argc < 2) {
        fprintf(stderr, "usage: sketchface-strokes CHARACTER_DIR [FOLDS]\n");
        return 2;
    }
    const double c35 = cos(35 * 3.14159265358979 / 180), s35 = sin(35 * 3.14159265358979 / 180);
    const scenario scen[] = {
        {"front, from a corner", {1, 0, 0}, {0, 1, 0}, 0, 0},
        {"front, from mid-feature", {1, 0, 0}, {0, 1, 0}, 1, 0},
        {"oblique 35°, visible features", {c35, 0, -s35}, {0, 1, 0}, 0, 1},
        {"left side, visible features", {0, 0, -1}, {0, 1, 0}, 0, 1},
    };
    enum { NS = sizeof scen / sizeof *scen };
    sf_error err = {0};
    sf_character c;
    if (sf_character_load(argv[1], &c, &err) != SF_OK) {
        fprintf(stderr, "sketchface-strokes: %s\n", err.message);
        return 1;
    }
    int folds = argc > 2 ? atoi(argv[2]) : c.n_poses;
    if (folds < 1 || folds > c.n_poses)
        folds = c.n_poses;
    int F3 = 3 * c.n_features, nv = c.n_vertices;
    size_t V3 = 3 * (size_t)nv;
    double *all_fps = sf_character_feature_matrix(&c);
    double *normals = malloc(sizeof *normals * F3);
    tally t[NS][2] = {{{0}}}, exact = {0}, exact2d = {0};
    sf_train_opts o;
    sf_train_opts_default(&o);
    for (int p = 0; p < folds; p++) {
        sf_character sub = c;
        sub.n_poses = c.n_poses - 1;
        sub.poses = malloc(sizeof *sub.poses * V3 * sub.n_poses);
        for (int i = 0, k = 0; i < c.n_poses; i++)
            if (i != p)
                memcpy(sub.poses + V3 * k++, c.poses + V3 * i, sizeof *sub.poses * V3);
        sf_model m;
        sf_poser poser;
        if (sf_model_train(&sub, &o, &m, &err) != SF_OK || sf_poser_init(&poser, &m, &err) != SF_OK) {
            fprintf(stderr, "sketchface-strokes: fold %d: %s\n", p, err.message);
            return 1;
        }
        sf_model_feature_normals(&m, normals);
        const double *truth = c.poses + V3 * p, *tfps = all_fps + (size_t)p * F3;

        /* Reference: the exact sketchable FPs. */
        sf_fixed_fp fixed[64];
        int nfix = 0;
        for (int f = 0; f < c.n_features; f++)
            if (c.features[f].sketchable) {
                fixed[nfix].feature = f;
                memcpy(fixed[nfix++].xyz, tfps + 3 * f, sizeof(double) * 3);
            }
        sf_pose_request req = {.n_fixed = nfix, .fixed = fixed, .want_mesh = 1};
        sf_view_named("front", &req.view, NULL);
        sf_pose_result res;
        if (sf_pose(&poser, &req, &res, &err) != SF_OK) {
            fprintf(stderr, "sketchface-strokes: %s\n", err.message);
            return 1;
        }
        exact.err_sum += mean_vertex_error(res.vertices, truth, nv);
        exact.err_n++;
        sf_pose_result_free(&res);
        /* Reference: the exact view-plane positions of the sketchable FPs
         * (front), depth inferred: what perfect labelling could reach. */
        {
            sf_fp_obs *fo = calloc(c.n_features, sizeof *fo);
            sf_view front;
            sf_view_named("front", &front, NULL);
            for (int f = 0; f < c.n_features; f++)
                if (c.features[f].sketchable) {
                    fo[f].kind = SF_OBS_VIEW;
                    sf_view_project(&front, tfps + 3 * f, fo[f].value);
                }
            sf_completion_opts co = {.keep_observed = 1};
            double *fp = malloc(sizeof *fp * F3), *mesh = malloc(sizeof *mesh * V3);
            sf_complete_pose(&m.fp_model, fo, &front, &co, fp, NULL, NULL);
            sf_model_fps_to_mesh(&m, fp, mesh, NULL);
            exact2d.err_sum += mean_vertex_error(mesh, truth, nv);
            exact2d.err_n++;
            free(fo), free(fp), free(mesh);
        }

        for (int s = 0; s < NS; s++) {
            sf_view view;
            sf_view_from_axes(scen[s].right, scen[s].up, &view, NULL);
            synth_opts so = {.spacing = 0.15, .noise = 0.05, .mid_feature = scen[s].mid_feature,
                             .visible_only = scen[s].visible_only, .seed = 1000u * p + s};
            synth_stroke strokes[32];
            int ns = synth_strokes(&m, tfps, normals, &view, &so, strokes, 32);
            sf_stroke in[32];
            for (int k = 0; k < ns; k++)
                in[k] = (sf_stroke){strokes[k].n, strokes[k].uv};
            for (int meth = 0; meth < 2; meth++) {
                sf_pose_request r = {.view = view, .method = meth, .n_strokes = ns,
                                     .strokes = in, .want_mesh = 1};
                tally *ty = &t[s][meth];
                for (int k = 0; k < ns; k++)
                    ty->expected += strokes[k].n_fps;
                if (sf_pose(&poser, &r, &res, &err) != SF_OK) {
                    fprintf(stderr, "  fold %d %s %s: %s\n", p, scen[s].name,
                            sf_method_name(meth), err.message);
                    continue;
                }
                for (int k = 0; k < ns && getenv("SF_DEBUG") && meth == 0; k++) {
                    int same = res.labels[k].n_placed == strokes[k].n_fps;
                    for (int j = 0; same && j < strokes[k].n_fps; j++)
                        same = res.labels[k].placed[j].feature == strokes[k].fps[j];
                    if (same)
                        continue;
                    fprintf(stderr, "fold %d %s: want", p, scen[s].name);
                    for (int j = 0; j < strokes[k].n_fps; j++)
                        fprintf(stderr, " %s", c.features[strokes[k].fps[j]].name);
                    fprintf(stderr, "\n   got");
                    for (int j = 0; j < res.labels[k].n_placed; j++)
                        fprintf(stderr, " %s", c.features[res.labels[k].placed[j].feature].name);
                    fprintf(stderr, " (score %.2f)\n", res.labels[k].score);
                }
                for (int k = 0; k < ns; k++)
                    for (int j = 0; j < strokes[k].n_fps; j++) {
                        int f = strokes[k].fps[j];
                        double tuv[2];
                        sf_view_project(&view, tfps + 3 * f, tuv);
                        for (int q = 0; q < res.labels[k].n_placed; q++)
                            if (res.labels[k].placed[q].feature == f &&
                                hypot(res.labels[k].placed[q].uv[0] - tuv[0],
                                      res.labels[k].placed[q].uv[1] - tuv[1]) < 0.3) {
                                ty->hit++;
                                break;
                            }
                        const double *a = res.fps + 3 * f, *b = tfps + 3 * f;
                        double auv[2];
                        sf_view_project(&view, a, auv);
                        ty->uv_sum += hypot(auv[0] - tuv[0], auv[1] - tuv[1]);
                        ty->fp3d_sum += sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) +
                                             (a[2] - b[2]) * (a[2] - b[2]));
                        ty->fp3d_n++;
                    }
                if (getenv("SF_DEBUG") && s == 0)
                    fprintf(stderr, "fold %d %s mesh error %.4f\n", p, sf_method_name(meth),
                            mean_vertex_error(res.vertices, truth, nv));
                ty->err_sum += mean_vertex_error(res.vertices, truth, nv);
                ty->err_n++;
                sf_pose_result_free(&res);
            }
            synth_strokes_free(strokes, ns);
        }
        sf_poser_free(&poser);
        sf_model_free(&m);
        free(sub.poses);
    }
    printf("posing from synthetic strokes on %s, leave-one-out over %d poses\n"
           "(strokes: Catmull-Rom through the true FPs, 0.15 cm spacing, noise σ = 0.05 cm)\n\n",
           c.name, folds);
    printf("| strokes | method | FPs within 0.3 cm | mean in-view FP error (cm) | mean 3-D FP error (cm) | mean vertex error (cm) |\n");
    printf("|---|---|---|---|---|---|\n");
    for (int s = 0; s < NS; s++)
        for (int meth = 0; meth < 2; meth++) {
            tally *ty = &t[s][meth];
            printf("| %s | %s | %.1f %% | %.3f | %.3f | %.4f |\n", scen[s].name, sf_method_name(meth),
                   100.0 * ty->hit / (ty->expected ? ty->expected : 1),
                   ty->fp3d_n ? ty->uv_sum / ty->fp3d_n : NAN,
                   ty->fp3d_n ? ty->fp3d_sum / ty->fp3d_n : NAN,
                   ty->err_n ? ty->err_sum / ty->err_n : NAN);
        }
    printf("| exact 32 sketchable FPs (reference) | default | - | - | - | %.4f |\n",
           exact.err_sum / exact.err_n);
    printf("| exact front-view (u, v) of the 32, depth inferred (reference) | default | - | - | - | %.4f |\n",
           exact2d.err_sum / exact2d.err_n);
    free(all_fps), free(normals);
    sf_character_free(&c);
    return 0;
}
