/* The face's left-right symmetry, found from the neutral's FPs: each FP's
 * mirror partner across the plane x = c (c the FPs' mean x), so one side's
 * offsets from the neutral can be copied onto the other ("mirror" edits). */
#ifndef SF_SYMMETRY_H
#define SF_SYMMETRY_H

#include "sf_error.h"

struct sf_model;

/* Within this (cm) an FP's mirror image must land on its partner. */
#define SF_SYMMETRY_TOLERANCE_CM 0.3

/* pair (n_features) receives each FP's partner (itself on the midline);
 * *plane_x the plane's x. SF_ERR_INVALID with the FP at fault named when
 * the character is not symmetric. */
sf_code sf_symmetry_pairs(const struct sf_model *m, int *pair, double *plane_x, sf_error *err);

/* Which side an FP is on: +1 (x above the plane: the subject's left), -1,
 * or 0 on the midline. */
int sf_symmetry_side(const struct sf_model *m, double plane_x, int f);

/* The FPs of side (+1, -1) of fps given the other side's offsets from the
 * neutral, mirrored: out[f] = neutral[f] + M (fps[p] − neutral[p]) for each
 * FP f of that side and its partner p (M negates x). Other FPs: as in fps. */
void sf_symmetry_mirror(const struct sf_model *m, const int *pair, double plane_x, int side,
                        const double *fps, double *out);

#endif
