/* Synthetic strokes for accuracy studies and tests: what an animator would
 * draw over a known pose. Each feature group is split into arcs (an open
 * chain is one arc; a closed loop is cut at its two boundary FPs into two
 * arcs, e.g. upper and lower lip). Where the group has a contour
 * (contours.tsv) a stroke traces it by default: the contour's vertices from
 * the arc's first FP to its last, as the pose has them, in the view, a
 * polyline. Without one, or with fp_polyline, a stroke is a Catmull-Rom
 * curve through the arc's true FPs in the view (the mode of the figures
 * measured before contours). Either is resampled at a fixed spacing, with
 * Gaussian noise. */
#ifndef SF_SYNTHETIC_STROKES_H
#define SF_SYNTHETIC_STROKES_H

#include "model.h"
#include "view.h"

#define SYNTH_MAX_ARC 16

typedef struct synth_stroke {
    int n;
    double *uv;                 /* n×2 */
    int n_fps;
    int fps[SYNTH_MAX_ARC];     /* the FPs it passes, in stroke order */
} synth_stroke;

typedef struct synth_opts {
    double spacing;   /* cm between points (0.15) */
    double noise;     /* σ of point noise, cm (0.05) */
    int mid_feature;  /* start at the arc's middle FP instead of its end */
    int visible_only; /* skip arcs with an FP facing away from the view */
    unsigned seed;    /* also picks each stroke's direction */
    int fp_polyline;  /* 1: through the FPs even where the group has a contour;
                         SF_SYNTH_FP_POLYLINE=1 in the environment does the same
                         for every call (the bench tools, to re-measure figures
                         taken with this mode) */
    /* The pose's mesh (n_vertices×3), whose vertices a traced contour
     * follows. NULL: the neutral's contour moved with the pose's FPs (each
     * contour vertex by the displacements of the FPs on either side of it,
     * blended by arc length), so the stroke still passes every FP exactly. */
    const double *vertices;
} synth_opts;

/* Strokes for the pose whose FP coordinates are fps (3·n_features; with
 * o->vertices, that mesh's FP vertices). Returns the number written to out
 * (at most max). normals: n_features×3 unit normals of the FPs (for
 * visible_only), may be NULL otherwise. Both modes draw directions and
 * noise alike from o->seed's one stream (so which way a stroke runs
 * follows the point counts of the strokes before it). */
int synth_strokes(const sf_model *m, const double *fps, const double *normals,
                  const sf_view *view, const synth_opts *o, synth_stroke *out,
                  int max);

void synth_strokes_free(synth_stroke *s, int n);

/* A standard normal draw from the strokes' generator (an LCG and
 * Box-Muller), advancing *s; the same stream the stroke noise uses. */
double synth_gauss(unsigned *s);

#endif
