#include "reading_contour.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "character.h"

void sf_contour_neutral_lengths(const sf_model *m, int g, double *cum)
{
    const sf_feature_group *gr = &m->character.groups[g];
    int cn = gr->contour_n;
    cum[0] = 0.0;
    for (int k = 1; k <= cn; k++) {
        const double *a = m->neutral + 3 * (size_t)gr->contour[k - 1],
                     *b = m->neutral + 3 * (size_t)gr->contour[k % cn];
        cum[k] = cum[k - 1] + sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) +
                                   (a[2] - b[2]) * (a[2] - b[2]));
    }
}

void sf_contour_point(const sf_model *m, int g, const int *pos, const double *cum,
                      const double *fps, int k, double out[3])
{
    const sf_character *c = &m->character;
    const sf_feature_group *gr = &c->groups[g];
    int v = gr->contour[k], j = 0;
    while (j + 1 < gr->count && pos[j + 1] <= k)
        j++;
    int next = j + 1 < gr->count ? j + 1 : gr->closed ? 0 : j;
    int end = j + 1 < gr->count ? pos[j + 1] : gr->closed ? gr->contour_n : pos[j];
    double span = cum[end] - cum[pos[j]];
    double t = span > 0 ? (cum[k] - cum[pos[j]]) / span : 0.0;
    const sf_feature *fa = &c->features[gr->first + j], *fb = &c->features[gr->first + next];
    for (int a = 0; a < 3; a++)
        out[a] = m->neutral[3 * (size_t)v + a] +
                 (1 - t) * (fps[3 * (gr->first + j) + a] - m->neutral[3 * (size_t)fa->vertex + a]) +
                 t * (fps[3 * (gr->first + next) + a] - m->neutral[3 * (size_t)fb->vertex + a]);
}

/* Distance from p to the polyline uv (n ≥ 2 points). */
static double to_polyline(const double *p, const double *uv, int n)
{
    double best = INFINITY;
    for (int j = 0; j + 1 < n; j++) {
        const double *a = uv + 2 * j, *b = a + 2;
        double ab[2] = {b[0] - a[0], b[1] - a[1]}, ap[2] = {p[0] - a[0], p[1] - a[1]};
        double l2 = ab[0] * ab[0] + ab[1] * ab[1];
        double t = l2 > 0 ? (ap[0] * ab[0] + ap[1] * ab[1]) / l2 : 0.0;
        t = t < 0 ? 0 : t > 1 ? 1 : t;
        double dx = ap[0] - t * ab[0], dy = ap[1] - t * ab[1], d2 = dx * dx + dy * dy;
        best = d2 < best ? d2 : best;
    }
    return sqrt(best);
}

double sf_mean_distance_to_polyline(const double *pts, int n, const double *poly, int m)
{
    double total = 0.0;
    for (int i = 0; i < n; i++)
        total += m > 1 ? to_polyline(pts + 2 * i, poly, m)
                       : hypot(pts[2 * i] - poly[0], pts[2 * i + 1] - poly[1]);
    return n > 0 ? total / n : 0.0;
}

double sf_reading_contour_distance(const sf_model *m, const sf_reading *r, const double *fps,
                                   const sf_view *view, const sf_stroke *stroke)
{
    const sf_character *c = &m->character;
    const sf_feature_group *gr = &c->groups[r->group];
    int *pos = malloc(sizeof *pos * (size_t)gr->count);
    double *cum = malloc(sizeof *cum * ((size_t)gr->contour_n + 1));
    double *uv = malloc(sizeof *uv * 2 * ((size_t)gr->contour_n + 1));
    double total = -1.0;
    if (!pos || !cum || !uv || !sf_contour_fp_positions(c, r->group, pos) || stroke->n < 1)
        goto done;
    int cn = gr->contour_n, from = pos[r->first - gr->first], to = pos[r->last - gr->first];
    if (!gr->closed && from > to) {
        int t = from;
        from = to, to = t;
    }
    int n = gr->closed ? (to - from + cn) % cn + 1 : to - from + 1;
    sf_contour_neutral_lengths(m, r->group, cum);
    for (int i = 0; i < n; i++) {
        double xyz[3];
        sf_contour_point(m, r->group, pos, cum, fps, (from + i) % cn, xyz);
        sf_view_project(view, xyz, uv + 2 * i);
    }
    total = sf_mean_distance_to_polyline(stroke->uv, stroke->n, uv, n);
done:
    free(pos), free(cum), free(uv);
    return total;
}
