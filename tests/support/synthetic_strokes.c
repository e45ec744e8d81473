#include "synthetic_strokes.h"

#include "reading_contour.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

static double uniform(unsigned *s)
{
    *s = *s * 1664525u + 1013904223u;
    return ((*s >> 8) + 0.5) / 16777216.0;
}

double synth_gauss(unsigned *s)
{
    double u = uniform(s), v = uniform(s);
    return sqrt(-2.0 * log(u)) * cos(6.283185307179586 * v);
}

/* Catmull-Rom point between p1 and p2 at parameter t. */
static void catmull_rom(const double *p0, const double *p1, const double *p2,
                        const double *p3, double t, double *out)
{
    double t2 = t * t, t3 = t2 * t;
    for (int j = 0; j < 2; j++)
        out[j] = 0.5 * (2 * p1[j] + (-p0[j] + p2[j]) * t +
                        (2 * p0[j] - 5 * p1[j] + 4 * p2[j] - p3[j]) * t2 +
                        (-p0[j] + 3 * p1[j] - 3 * p2[j] + p3[j]) * t3);
}

/* Arcs of one group as FP index lists; returns how many (0-2). */
static int group_arcs(const sf_character *c, int g, int arcs[2][SYNTH_MAX_ARC], int *len)
{
    const sf_feature_group *gr = &c->groups[g];
    if (!gr->sketchable || gr->count > SYNTH_MAX_ARC - 1)
        return 0;
    if (!gr->closed) {
        for (int j = 0; j < gr->count; j++)
            arcs[0][j] = gr->first + j;
        len[0] = gr->count;
        return 1;
    }
    int b[2], nb = 0;
    for (int j = 0; j < gr->count && nb < 2; j++)
        if (c->features[gr->first + j].boundary)
            b[nb++] = j;
    if (nb < 2)
        return 0;
    len[0] = b[1] - b[0] + 1;
    for (int j = 0; j < len[0]; j++)
        arcs[0][j] = gr->first + b[0] + j;
    len[1] = gr->count - (b[1] - b[0]) + 1;
    for (int j = 0; j < len[1]; j++)
        arcs[1][j] = gr->first + (b[1] + j) % gr->count;
    return 2;
}

/* Resample the polyline pts (n points, cum: arc length at each) at equal
 * steps of about o->spacing, with o->noise of point noise, into s. */
static void resample(const double *pts, const double *cum, int n, const synth_opts *o,
                     unsigned *seed, synth_stroke *s)
{
    int np = (int)(cum[n - 1] / o->spacing) + 2;
    s->uv = malloc(sizeof *s->uv * 2 * np);
    s->n = np;
    for (int i = 0, k = 0; i < np; i++) {
        double target = cum[n - 1] * i / (np - 1);
        while (k + 1 < n - 1 && cum[k + 1] < target)
            k++;
        double seg = cum[k + 1] - cum[k], t = seg > 0 ? (target - cum[k]) / seg : 0;
        for (int j = 0; j < 2; j++)
            s->uv[2 * i + j] = pts[2 * k + j] + t * (pts[2 * k + 2 + j] - pts[2 * k + j]) +
                               o->noise * synth_gauss(seed);
    }
}

/* The old mode: a Catmull-Rom curve through the stroke's FPs in the view. */
static void fp_polyline_stroke(const double *fps, const sf_view *view, const synth_opts *o,
                               unsigned *seed, synth_stroke *s)
{
    double pts[SYNTH_MAX_ARC][2];
    for (int j = 0; j < s->n_fps; j++)
        sf_view_project(view, fps + 3 * s->fps[j], pts[j]);
    /* Densely sample the spline, then resample by arc length. */
    int dense_n = 200 * (s->n_fps - 1) + 1;
    double *dense = malloc(sizeof *dense * 2 * dense_n), *cum = malloc(sizeof *cum * dense_n);
    for (int k = 0; k < dense_n; k++) {
        int seg = k / 200;
        double t = (k % 200) / 200.0;
        if (seg == s->n_fps - 1) {
            seg--;
            t = 1.0;
        }
        const double *p0 = pts[seg > 0 ? seg - 1 : 0], *p1 = pts[seg], *p2 = pts[seg + 1],
                     *p3 = pts[seg + 2 < s->n_fps ? seg + 2 : s->n_fps - 1];
        catmull_rom(p0, p1, p2, p3, t, dense + 2 * k);
        cum[k] = k ? cum[k - 1] + hypot(dense[2 * k] - dense[2 * k - 2],
                                        dense[2 * k + 1] - dense[2 * k - 1])
                   : 0.0;
    }
    resample(dense, cum, dense_n, o, seed, s);
    free(dense), free(cum);
}

/* A point of group g's contour, chain index k, in the pose: the pose's
 * vertex where given; else the neutral's moved with the FPs
 * (reading_contour.h). */
static void contour_point(const sf_model *m, int g, const int *pos, const double *cum,
                          const double *fps, const double *vertices, int k, double out[3])
{
    if (vertices)
        memcpy(out, vertices + 3 * (size_t)m->character.groups[g].contour[k], sizeof(double) * 3);
    else
        sf_contour_point(m, g, pos, cum, fps, k, out);
}

/* The contour mode: the group's contour from the stroke's first FP to its
 * last (on a loop, the way round that passes the FPs between), its points
 * in the view, resampled as a polyline. pos: the group's FPs' chain
 * indices. */
static void contour_stroke(const sf_model *m, int g, const int *pos, const double *fps,
                           const sf_view *view, const synth_opts *o, int reverse,
                           unsigned *seed, synth_stroke *s)
{
    const sf_feature_group *gr = &m->character.groups[g];
    int cn = gr->contour_n;
    /* The stroke's FPs in path order: its ends, whichever way it is drawn. */
    int first = s->fps[reverse ? s->n_fps - 1 : 0] - gr->first,
        last = s->fps[reverse ? 0 : s->n_fps - 1] - gr->first;
    int from = pos[first], to = pos[last];
    int n = (to - from + cn) % cn + 1;
    double *cum = malloc(sizeof *cum * (cn + 1)), *pts = malloc(sizeof *pts * 2 * n),
           *len = malloc(sizeof *len * n);
    sf_contour_neutral_lengths(m, g, cum);
    for (int i = 0; i < n; i++) {
        int k = (from + (reverse ? n - 1 - i : i)) % cn;
        double xyz[3];
        contour_point(m, g, pos, cum, fps, o->vertices, k, xyz);
        sf_view_project(view, xyz, pts + 2 * i);
        len[i] = i ? len[i - 1] + hypot(pts[2 * i] - pts[2 * i - 2], pts[2 * i + 1] - pts[2 * i - 1])
                   : 0.0;
    }
    resample(pts, len, n, o, seed, s);
    free(cum), free(pts), free(len);
}

int synth_strokes(const sf_model *m, const double *fps, const double *normals,
                  const sf_view *view, const synth_opts *o, synth_stroke *out,
                  int max)
{
    const sf_character *c = &m->character;
    unsigned seed = o->seed * 2654435761u + 1u;
    const char *env = getenv("SF_SYNTH_FP_POLYLINE");
    int polyline = o->fp_polyline || (env && strcmp(env, "1") == 0);
    int n_out = 0;
    for (int g = 0; g < c->n_groups && n_out < max; g++) {
        int arcs[2][SYNTH_MAX_ARC], len[2], pos[SYNTH_MAX_ARC];
        int n_arcs = group_arcs(c, g, arcs, len);
        int traced = n_arcs && !polyline && sf_contour_fp_positions(c, g, pos);
        for (int a = 0; a < n_arcs && n_out < max; a++) {
            int *arc = arcs[a], n = len[a];
            if (o->visible_only) {
                int hidden = 0;
                for (int j = 0; j < n; j++) {
                    const double *nr = normals + 3 * arc[j];
                    hidden |= nr[0] * view->toward[0] + nr[1] * view->toward[1] +
                                  nr[2] * view->toward[2] < 0.0;
                }
                if (hidden)
                    continue;
            }
            int from = o->mid_feature ? n / 2 : 0;
            if (n - from < 2)
                continue;
            int reverse = uniform(&seed) < 0.5;
            synth_stroke *s = &out[n_out];
            s->n_fps = n - from;
            for (int j = 0; j < s->n_fps; j++)
                s->fps[j] = arc[reverse ? n - 1 - j : from + j];
            if (traced)
                contour_stroke(m, g, pos, fps, view, o, reverse, &seed, s);
            else
                fp_polyline_stroke(fps, view, o, &seed, s);
            n_out++;
        }
    }
    return n_out;
}

void synth_strokes_free(synth_stroke *s, int n)
{
    for (int i = 0; i < n; i++)
        free(s[i].uv);
}
