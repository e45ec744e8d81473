#include "stroke_study.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "baselines.h"
#include "synthetic_strokes.h"

const stroke_scenario stroke_scenarios[] = {
    {"front, from a corner", {1, 0, 0}, {0, 1, 0}, 0, 0},
    {"front, from mid-feature", {1, 0, 0}, {0, 1, 0}, 1, 0},
    {"oblique 35°, visible features", {0.8191520443, 0, -0.5735764364}, {0, 1, 0}, 0, 1},
    {"left side, visible features", {0, 0, -1}, {0, 1, 0}, 0, 1},
};
const int n_stroke_scenarios = sizeof stroke_scenarios / sizeof *stroke_scenarios;

double mean_vertex_error(const double *a, const double *b, int nv)
{
    double mean, max;
    vertex_errors(a, b, nv, &mean, &max);
    return mean;
}

static void report_mislabel(FILE *debug, const sf_character *c, const stroke_scenario *sc,
                            const synth_stroke *st, const sf_stroke_labels *l,
                            const sf_view *view, const double *tfps)
{
    int same = l->n_placed == st->n_fps;
    for (int j = 0; same && j < st->n_fps; j++)
        same = l->placed[j].feature == st->fps[j];
    if (same)
        return;
    fprintf(debug, "%s: drawn", sc->name);
    for (int j = 0; j < st->n_fps; j++)
        fprintf(debug, " %s", c->features[st->fps[j]].name);
    fprintf(debug, "\n   labelled");
    for (int j = 0; j < l->n_placed; j++)
        fprintf(debug, " %s", c->features[l->placed[j].feature].name);
    /* How far apart the drawn and the labelled FPs truly are in the view:
     * under 0.3 cm the stroke alone cannot tell them apart. */
    double far = 0.0;
    for (int j = 0; j < st->n_fps && j < l->n_placed; j++) {
        double a[2], b[2];
        sf_view_project(view, tfps + 3 * st->fps[j], a);
        sf_view_project(view, tfps + 3 * l->placed[j].feature, b);
        far = fmax(far, hypot(a[0] - b[0], a[1] - b[1]));
    }
    fprintf(debug, "\n   truly apart by up to %.3f cm\n", far);
}

sf_code stroke_study_run(const sf_poser *ps, const double *tfps, const double *truth,
                         const double *normals, const stroke_scenario *sc,
                         sf_method method, unsigned seed, double noise, stroke_tally *t,
                         FILE *debug, sf_error *err)
{
    const sf_model *m = ps->model;
    sf_view view;
    sf_code rc = sf_view_from_axes(sc->right, sc->up, &view, err);
    if (rc != SF_OK)
        return rc;
    synth_opts so = {.spacing = 0.15, .noise = noise, .mid_feature = sc->mid_feature,
                     .visible_only = sc->visible_only, .seed = seed,
                     .vertices = truth}; /* contours as the true mesh has them */
    synth_stroke st[32];
    int ns = synth_strokes(m, tfps, normals, &view, &so, st, 32);
    sf_stroke in[32];
    for (int k = 0; k < ns; k++) {
        in[k] = (sf_stroke){st[k].n, st[k].uv};
        t->expected += st[k].n_fps;
    }
    sf_pose_request req = {.view = view, .method = method, .n_strokes = ns, .strokes = in,
                           .want_mesh = 1};
    sf_pose_result r;
    if ((rc = sf_pose(ps, &req, &r, err)) == SF_OK) {
        for (int k = 0; k < ns; k++) {
            if (debug)
                report_mislabel(debug, &m->character, sc, &st[k], &r.labels[k], &view, tfps);
            for (int j = 0; j < st[k].n_fps; j++) {
                int f = st[k].fps[j];
                double tuv[2], auv[2];
                sf_view_project(&view, tfps + 3 * f, tuv);
                for (int q = 0; q < r.labels[k].n_placed; q++) {
                    const sf_placed_fp *pf = &r.labels[k].placed[q];
                    if (pf->feature == f && hypot(pf->uv[0] - tuv[0], pf->uv[1] - tuv[1]) < 0.3) {
                        t->hit++;
                        break;
                    }
                }
                const double *a = r.fps + 3 * f, *b = tfps + 3 * f;
                sf_view_project(&view, a, auv);
                t->uv_sum += hypot(auv[0] - tuv[0], auv[1] - tuv[1]);
                t->fp3d_sum += sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) +
                                    (a[2] - b[2]) * (a[2] - b[2]));
                t->fp_n++;
            }
        }
        /* Each FP the strokes pass, once: placed within 0.3 cm by any stroke. */
        unsigned char *drawn = calloc((size_t)m->character.n_features, 1);
        if (!drawn)
            rc = sf_fail(err, SF_ERR_NOMEM, "out of memory");
        for (int k = 0; drawn && k < ns; k++)
            for (int j = 0; j < st[k].n_fps; j++)
                drawn[st[k].fps[j]] = 1;
        for (int f = 0; drawn && f < m->character.n_features; f++) {
            if (!drawn[f])
                continue;
            t->expected_any++;
            double tuv[2];
            sf_view_project(&view, tfps + 3 * f, tuv);
            int hit = 0;
            for (int k = 0; k < ns && !hit; k++)
                for (int q = 0; q < r.labels[k].n_placed && !hit; q++) {
                    const sf_placed_fp *pf = &r.labels[k].placed[q];
                    hit = pf->feature == f && hypot(pf->uv[0] - tuv[0], pf->uv[1] - tuv[1]) < 0.3;
                }
            t->hit_any += hit;
            double puv[2];
            sf_view_project(&view, r.fps + 3 * f, puv);
            t->posed_hit += hypot(puv[0] - tuv[0], puv[1] - tuv[1]) < 0.3;
        }
        free(drawn);
        t->mesh_sum += mean_vertex_error(r.vertices, truth, m->character.n_vertices);
        t->mesh_n++;
        sf_pose_result_free(&r);
    }
    synth_strokes_free(st, ns);
    return rc;
}
