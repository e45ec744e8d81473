#include "stroke_sets.h"

#include <stdlib.h>

#include "synthetic_strokes.h"

/* Resample a stroke to exactly n points (by index interpolation). */
static void resample(const synth_stroke *s, int n, double *out)
{
    for (int i = 0; i < n; i++) {
        double t = (double)i * (s->n - 1) / (n - 1);
        int a = (int)t, b = a + 1 < s->n ? a + 1 : a;
        double f = t - a;
        for (int j = 0; j < 2; j++)
            out[2 * i + j] = s->uv[2 * a + j] + f * (s->uv[2 * b + j] - s->uv[2 * a + j]);
    }
}

int stroke_sets_make(const sf_model *m, int points, stroke_sets *out)
{
    const sf_character *c = &m->character;
    const size_t per_set = (size_t)STROKE_SET_STROKES * points * 2;
    out->n_sets = 0;
    out->points = points;
    out->uv = malloc(sizeof *out->uv * per_set * 3 * c->n_poses);
    double *normals = malloc(sizeof *normals * 3 * c->n_features);
    if (!out->uv || !normals) {
        free(out->uv), free(normals);
        return -1;
    }
    sf_model_feature_normals(m, normals);
    sf_view front;
    sf_view_named("front", &front, NULL);
    for (int p = 0; p < c->n_poses; p++)
        for (int seed = 0; seed < 3; seed++) {
            synth_opts so = {.spacing = 0.15, .noise = 0.05, .seed = 7919u * p + seed};
            synth_stroke st[32];
            int ns = synth_strokes(m, m->fp_poses + (size_t)p * 3 * c->n_features, normals,
                                   &front, &so, st, 32);
            /* strokes come in group order: brow_r, brow_l, eye_r (2), eye_l (2), lips (2), ... */
            static const int pick[STROKE_SET_STROKES] = {0, 2, 6, 7};
            if (ns > 7) {
                for (int k = 0; k < STROKE_SET_STROKES; k++)
                    resample(&st[pick[k]], points,
                             out->uv + per_set * out->n_sets + (size_t)k * points * 2);
                out->n_sets++;
            }
            synth_strokes_free(st, ns);
        }
    free(normals);
    return 0;
}

const double *stroke_sets_stroke(const stroke_sets *ss, int s, int k)
{
    return ss->uv + ((size_t)s * STROKE_SET_STROKES + k) * ss->points * 2;
}

void stroke_sets_free(stroke_sets *ss)
{
    free(ss->uv);
    ss->uv = NULL;
}
