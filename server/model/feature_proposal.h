/* Feature points proposed for a mesh that shares no served character's
 * topology (an artist's own head, issue 19): a reference character's FPs
 * carried over by aligning the two neutrals, with a confidence per FP, and
 * contours derived as shortest edge paths between consecutive FPs. The
 * user confirms or moves them (web/features.html) before training. */
#ifndef SF_FEATURE_PROPOSAL_H
#define SF_FEATURE_PROPOSAL_H

#include "character.h"

typedef struct sf_fp_proposal {
    double *confidence;   /* per FP in [0, 1]: how well its neighbourhood fits (caller frees) */
    double fit_rms_cm;    /* the whole face's residual after the similarity alignment */
    double scale;         /* target cm per reference cm found by the alignment */
} sf_fp_proposal;

/* dst (a mesh read another way, pose 0 its neutral, without FPs) gets ref's
 * FP table with each FP on the dst vertex that corresponds to ref's, and
 * contours derived on dst's edges (sf_features_derive_contours). Both
 * neutrals are taken as glTF has them: Y up, facing +Z, in centimetres
 * (a scale is still fitted). On failure dst keeps no FPs. */
sf_code sf_features_propose(const sf_character *ref, const double *ref_neutral, sf_character *dst,
                            sf_fp_proposal *out, sf_error *err);

/* The same from whichever of n references (refs[i], its neutral at
 * neutrals[i]) fits dst's face best (the lowest fit per unit of scale):
 * dst gets its FPs, *chosen its index. When none aligns, err has the last
 * reference's reason. */
sf_code sf_features_propose_best(const sf_character *const *refs, const double *const *neutrals,
                                 int n, sf_character *dst, sf_fp_proposal *out, int *chosen,
                                 sf_error *err);

/* Each sketchable group's contour as the shortest path along c's edges
 * (lengths in the neutral) through its FPs in row order, a closed group's
 * back to its first; groups whose path fails the contour rules keep none
 * (strokes then follow the FP polyline). Replaces any contours c had. */
sf_code sf_features_derive_contours(sf_character *c, sf_error *err);

void sf_fp_proposal_free(sf_fp_proposal *p);

#endif
