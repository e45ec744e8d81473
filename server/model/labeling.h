/* Stroke → feature points (paper §4.3, and a better default).
 *
 * SF_METHOD_PAPER is the paper taken literally: an HMM whose states are the
 * sketchable FPs, emissions the responsibilities of the 32-cluster emission
 * GMM projected onto the view, the initial distribution from the first point
 * (one-hot on a boundary FP), transitions ρ ∝ exp(-½((γ-1)/σs)²) from path
 * lengths γ within a feature group (σs = 0.3, γ = 1000 across groups), solved
 * by Viterbi in log space; of several points on one FP the one with the
 * highest emission is kept.
 *
 * SF_METHOD_DEFAULT treats a stroke as the new shape of one run of
 * consecutive FPs along a feature: every run (group, first FP, last FP,
 * direction) is a hypothesis; its FPs are placed on the stroke (resampled
 * and smoothed) at the arc-length fractions they have along the mean feature
 * in this view, scored by how plausible those positions are for the FPs
 * (per-FP Gaussians of the training poses) and how well the stroke's length
 * matches the run's. The best few per stroke then go into a joint search over
 * all strokes of the request, scored by the FP pose model on all placed FPs
 * together, with no FP claimed by two strokes except a shared end. */
#ifndef SF_LABELING_H
#define SF_LABELING_H

#include "model.h"
#include "sf_error.h"
#include "view.h"

typedef enum sf_method { SF_METHOD_DEFAULT = 0, SF_METHOD_PAPER = 1 } sf_method;

#define SF_STROKE_MAX_POINTS 10000
#define SF_STROKE_FAR_CM 3.0 /* a stroke this far from every FP is refused */
/* The default method matches a stroke only to features it passes within
 * this of (on average over the feature's FPs, beyond where the examples
 * take each FP: labeling_runs.c): never snap to a far feature
 * (sketchfaced --stroke-reach). */
#define SF_STROKE_REACH_CM 1.0

/* A run of FPs along one group, in stroke order (a default-mode hypothesis). */
typedef struct sf_run {
    int group, first, length; /* first: offset into sf_labeler.run_states */
} sf_run;

/* View-independent state, built once per model. */
typedef struct sf_labeler {
    const sf_model *model;
    int n_states;        /* = model->n_sketchable; state s is FP model->sketchable[s] */
    int *state_of_fp;    /* n_features entries, -1 for non-sketchable FPs */
    double *log_trans;   /* n_states² paper transitions, [from][to] */
    double *fp_mean;     /* n_states×3: each FP's mean over the training poses */
    double *fp_cov;      /* n_states×9: and its covariance */
    double *fp_radius;   /* n_states: farthest training position from the mean */
    double *fp_normal;   /* n_states×3: the neutral surface's normal at the FP */
    double *order_up_y;  /* n_states²: vertical-order margins for up = +y */
    /* k × n_states: what a sketched FP adds to a hypothesis in the front
     * view, per FP-model component (labeling_runs.c); other views build
     * theirs per request. */
    struct lab_fp_obs *front_obs;
    int n_runs;
    sf_run *runs;
    int *run_states;
    double reach_cm;     /* SF_STROKE_REACH_CM unless set; 0: no limit */
} sf_labeler;

sf_code sf_labeler_init(sf_labeler *l, const sf_model *m, sf_error *err);
void sf_labeler_free(sf_labeler *l);

/* An FP that a stroke placed: its view-plane position. */
typedef struct sf_placed_fp {
    int feature;  /* index into the FP table */
    double uv[2];
    double weight; /* paper: emission of the chosen point; default: 1 */
    double arc;    /* default: arc length of uv along the stroke's curve */
} sf_placed_fp;

/* A reading of a stroke: the run of a feature group's FPs from first to
 * last (FP table indices) in the group's row order, around the loop for a
 * closed group (lips_outer from 8.4 to 8.3 is the upper lip, from 8.3 to
 * 8.4 the lower); an open group's run is the stretch between the two,
 * either way round. Its direction along the stroke is not part of it. */
typedef struct sf_reading {
    int group, first, last;
} sf_reading;

/* One of a stroke's ranked readings (default method). score: the joint
 * objective of the whole labelling with this stroke read so and every
 * other stroke as chosen, minus the chosen labelling's (0 for the chosen
 * one; higher is worse; the best of the reading's two directions). */
typedef struct sf_alternative {
    sf_reading reading;
    double score;
} sf_alternative;

#define SF_STROKE_ALTERNATIVES 5

typedef struct sf_stroke_labels {
    int n_points;
    int *point_feature; /* per stroke point: FP index it was labelled, or -1 */
    int n_placed;
    sf_placed_fp *placed;
    int group;          /* default mode: the chosen feature group */
    double score;       /* default mode: the chosen hypothesis' score (lower is better) */
    int curve_n;        /* default mode: the resampled, smoothed stroke */
    double *curve;      /* curve_n×2 */
    /* Default mode: the chosen reading first, then the stroke's next best
     * by score (each FP set once); 0 for the paper's method. */
    int n_alternatives;
    sf_alternative alternatives[SF_STROKE_ALTERNATIVES];
} sf_stroke_labels;

/* The point of a stroke's curve nearest to uv among arc lengths [lo, hi]:
 * its position, unit tangent and arc length. */
void sf_stroke_curve_nearest(const sf_stroke_labels *s, const double uv[2],
                             double lo, double hi, double out[2],
                             double tangent[2], double *arc);

/* Unit tangent of the curve at arc length `arc`. */
void sf_stroke_curve_tangent(const sf_stroke_labels *s, double arc, double tangent[2]);

typedef struct sf_stroke {
    int n;            /* points */
    const double *uv; /* n×2 view-plane coordinates */
} sf_stroke;

/* Label the strokes of one request (out: n_strokes entries). The paper
 * labels each stroke on its own; the default decodes them jointly, so two
 * strokes do not claim one feature and their FPs form a plausible face.
 * Errors (naming the stroke): fewer than 2 or more than SF_STROKE_MAX_POINTS
 * points, non-finite coordinates, zero length, far from every FP. */
sf_code sf_label_strokes(const sf_labeler *l, const sf_view *view,
                         const sf_stroke *strokes, int n_strokes, sf_method method,
                         sf_stroke_labels *out, sf_error *err);

/* The same, a reading forced on some strokes (default method only):
 * forced NULL, or n_strokes entries, group < 0 for a free stroke; a forced
 * stroke considers only that run (in either direction along it, beyond the
 * reach and facing away or not). A reading the character lacks (no such
 * sketchable group, an FP not of it, first = last) is refused naming the
 * stroke. With forced NULL or all free, exactly sf_label_strokes.
 * alternatives: 1 to rank each stroke's readings (each replays the joint
 * search: about 40 % more labelling time), 0 to leave them out. */
sf_code sf_label_strokes_forced(const sf_labeler *l, const sf_view *view,
                                const sf_stroke *strokes, int n_strokes, sf_method method,
                                const sf_reading *forced, int alternatives,
                                sf_stroke_labels *out, sf_error *err);

/* The reading of run r (an index into l->runs): first to last runs
 * forward in the group's table order (round the loop in a closed group). */
sf_reading sf_run_reading(const sf_labeler *l, int r);

/* The FPs of such a reading, first to last, into fps (room for the group's
 * count); returns how many. */
int sf_reading_fps(const sf_character *c, const sf_reading *r, int *fps);

/* The reading that FPs of one group make in the order a stroke passes
 * them (first, the one after it or -1 for a single FP, last), as
 * sf_run_reading gives it: forward in the group's table order. */
sf_reading sf_reading_of_sequence(const sf_character *c, int first, int second, int last);

void sf_stroke_labels_free(sf_stroke_labels *s);

const char *sf_method_name(sf_method m);
sf_code sf_method_parse(const char *name, sf_method *m, sf_error *err);

#endif
