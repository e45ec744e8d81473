/* Pose completion (paper eq. 6-7, generalised): from what a request says
 * about some FPs - full 3-D positions, or the two view-plane coordinates of a
 * sketched FP - the conditional Gaussian of the FP pose model gives every
 * other coordinate: the missing FPs and the depth of the sketched ones. */
#ifndef SF_COMPLETION_H
#define SF_COMPLETION_H

#include "mppca.h"
#include "sf_error.h"
#include "view.h"

typedef enum sf_obs_kind {
    SF_OBS_NONE = 0,
    SF_OBS_VIEW = 1, /* value[0..1] = (u, v) in the request's view */
    SF_OBS_FULL = 2  /* value[0..2] = x, y, z */
} sf_obs_kind;

typedef struct sf_fp_obs {
    sf_obs_kind kind;
    double value[3];
    double noise; /* variance (cm²) of each observed coordinate; 0: exact */
} sf_fp_obs;

typedef struct sf_completion_opts {
    /* 1: observed coordinates come back exactly as given (the paper); 0:
     * every FP is the model's posterior mean, so noisy sketched FPs are
     * pulled toward a plausible face. */
    int keep_observed;
} sf_completion_opts;

/* obs has one entry per FP (table order); view is used by SF_OBS_VIEW
 * entries. fps (3·n_features) receives the completed pose; *component (may be
 * NULL) the mixture component with the largest πk p(observed | k). */
sf_code sf_complete_pose(const sf_mppca *m, const sf_fp_obs *obs,
                         const sf_view *view, const sf_completion_opts *opts,
                         double *fps, int *component, sf_error *err);

#endif
