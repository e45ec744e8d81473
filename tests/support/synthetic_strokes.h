/* Synthetic strokes for accuracy studies and tests: what an animator would
 * draw over a known pose. Each feature group is split into arcs (an open
 * chain is one arc; a closed loop is cut at its two boundary FPs into two
 * arcs, e.g. upper and lower lip); a stroke is a Catmull-Rom curve through
 * the arc's true FPs in the view, resampled at a fixed spacing, with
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
} synth_opts;

/* Strokes for the pose whose FP coordinates are fps (3·n_features). Returns
 * the number written to out (at most max). normals: n_features×3 unit
 * normals of the FPs (for visible_only), may be NULL otherwise. */
int synth_strokes(const sf_model *m, const double *fps, const double *normals,
                  const sf_view *view, const synth_opts *o, synth_stroke *out,
                  int max);

void synth_strokes_free(synth_stroke *s, int n);

/* A standard normal draw from the strokes' generator (an LCG and
 * Box-Muller), advancing *s; the same stream the stroke noise uses. */
double synth_gauss(unsigned *s);

#endif
