/* What the labelling methods share (labeling.c, labeling_hmm.c,
 * labeling_runs.c, labeling_precision.c); not part of the library's
 * interface. */
#ifndef SF_LABELING_INTERNAL_H
#define SF_LABELING_INTERNAL_H

#include <math.h>

#include "completion.h"
#include "labeling.h"

#define LOG_2PI 1.8378770664093453
#define STROKE_NOISE 0.01    /* cm²: sketched position noise in the joint search */
#define HIDDEN_COS -0.2      /* FP normal·view direction below this: facing away */

/* hypot() guards against overflow, which stroke coordinates (refused beyond
 * ±1e6 cm) cannot reach, and is slow. */
static inline double dist2d(double dx, double dy)
{
    return sqrt(dx * dx + dy * dy);
}

/* A 3-D Gaussian seen in the view: mean (u, v) and the inverse of its 2×2
 * covariance, plus log of the normaliser. */
typedef struct gauss2 {
    double mu[2], inv[3]; /* inv: [a b; b c] as a, b, c */
    double log_norm;
} gauss2;

/* Project N(mu3, S3) onto the view, widened by `extra` (cm²) per axis. */
void lab_project_gauss(const sf_view *v, const double *mu3, const double *S3,
                       double extra, gauss2 *g);

/* Mahalanobis² of a view-plane point. */
static inline double lab_maha2(const gauss2 *g, const double *p)
{
    double dx = p[0] - g->mu[0], dy = p[1] - g->mu[1];
    return g->inv[0] * dx * dx + 2.0 * g->inv[1] * dx * dy + g->inv[2] * dy * dy;
}

/* Allocate a stroke's labels for n_points points and n_placed FPs. */
sf_code lab_alloc_labels(sf_stroke_labels *out, int n_points, int n_placed, sf_error *err);

/* up[a·n + b]: the smallest height of FP a over FP b along up_axis over
 * the training poses (n = l->n_states; the default mode's order prior). */
void lab_order_margins(const sf_labeler *l, const double up_axis[3], double *up);

/* What one sketched FP adds to a hypothesis under one FP-model component
 * in one view (noise STROKE_NOISE): the precision, the same wherever it is
 * placed, and its rows prepared for the placed (u, v). */
typedef struct lab_fp_obs {
    sf_obs_info prec;
    sf_view_rows rows;
} lab_fp_obs;

sf_code lab_fp_obs_init(const sf_labeler *l, const sf_view *view, int comp, int state,
                        lab_fp_obs *o, sf_error *err);
void lab_fp_obs_free(lab_fp_obs *o);
/* l->front_obs (sf_labeler_init), and its release. */
sf_code lab_front_obs_build(sf_labeler *l, sf_error *err);
void lab_front_obs_free(sf_labeler *l);

/* What each sketched FP adds under each component in a request's view, the
 * same for every hypothesis placing it: the labeler's for the front view,
 * else built the first time a candidate needs it (labeling_precision.c).
 * k × n_states entries, [comp·n_states + state]. */
typedef struct lab_fp_precisions {
    lab_fp_obs *obs;
    unsigned char *ready; /* NULL: all ready (the labeler's) */
    int own;
} lab_fp_precisions;

/* fpp zeroed first; 0 out of memory (free it all the same). */
int lab_fp_precisions_init(const sf_labeler *l, const sf_view *view, lab_fp_precisions *fpp);
void lab_fp_precisions_free(const sf_labeler *l, lab_fp_precisions *fpp);
/* Entry (comp, state), built now if not yet; NULL out of memory. */
const lab_fp_obs *lab_fp_precision(const sf_labeler *l, const sf_view *view,
                                   lab_fp_precisions *fpp, int comp, int state);

/* The two methods, on strokes already checked (labeling.c). g: the per-FP
 * Gaussians of the training poses in this view, one per state; forced:
 * NULL, or per stroke a checked reading (group < 0: free). */
sf_code lab_label_paper(const sf_labeler *l, const sf_view *view, const double *uv,
                        int n, sf_stroke_labels *out, sf_error *err);
sf_code lab_label_runs(const sf_labeler *l, const sf_view *view, const sf_stroke *strokes,
                       int n_strokes, const gauss2 *g, const sf_reading *forced, int alternatives,
                       sf_stroke_labels *out, sf_error *err);

#endif
