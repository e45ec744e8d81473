/* The two baselines posing is measured against (leave-one-out studies and
 * tests): the nearest training pose, and least squares over pose deltas. */
#ifndef SF_BASELINES_H
#define SF_BASELINES_H

#include "character.h"

/* Mesh = neutral + Σ w_i (pose_i − neutral), w the minimum-norm least
 * squares fit of the observed FP coordinates (obs[j] marks coordinate j of
 * target_fps as known; fps: the training FP matrix of sub). */
void baseline_least_squares(const sf_character *sub, const double *fps,
                            const double *target_fps, const unsigned char *obs,
                            double *mesh);

/* Index of the training pose nearest to target in the observed coordinates. */
int baseline_nearest_pose(const double *fps, int n, int F3, const double *target,
                          const unsigned char *obs);

#endif
