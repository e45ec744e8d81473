/* Leave-one-out support shared by the studies and the tests: the fold's
 * training character, and the two baselines posing is measured against -
 * the nearest training pose, and least squares over pose deltas. */
#ifndef SF_BASELINES_H
#define SF_BASELINES_H

#include "character.h"

/* The character without pose `out`: topology shared with c, poses copied
 * (free sub->poses only). Returns 0 if out of memory. */
int loo_without_pose(const sf_character *c, int out, sf_character *sub);
/* The same without each of the n_out poses out[] (indices into c). */
int loo_without_poses(const sf_character *c, const int *out, int n_out, sf_character *sub);

/* Mean and largest distance between corresponding vertices (nv×3 each). */
void vertex_errors(const double *a, const double *b, int nv, double *mean, double *max);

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
