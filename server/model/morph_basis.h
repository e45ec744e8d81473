/* Every mesh the model poses as the neutral plus a weighted sum of fixed
 * morph targets, so that a reply can carry the weights alone and the GPU
 * rebuild the mesh (formats/basis_glb.h writes the targets as a glTF).
 *
 * The targets come in blocks:
 *  - "global", the FP → mesh map's own basis (dual_ppca.h): target 0 is
 *    µ − neutral (the mesh PPCA's mean), targets 1..r the columns of
 *    W(WᵀW)⁻¹M (eq. 9) the map multiplies. A pose of the global map weighs
 *    1 on target 0 and its mesh latent on the others: the very floats
 *    sf_dual_ppca_map multiplies. The neutral itself is all zeros.
 *  - one per region (regions.h): w_r ⊙ (D v) for each right singular vector
 *    v of w_r ⊙ D whose singular value is above SF_MORPH_CUT_CM; region r's
 *    part of a kept pose, w_r ⊙ (D z_r), is then Σ_v (vᵀz_r) w_r ⊙ (D v)
 *    within SF_MORPH_CUT_CM ‖z_r‖. (For the bundled face 30 of the 35
 *    directions remain; the others are combinations of the rest.)
 * With more than one mapping component the choice of component is in the
 * weights, never in the targets: every mesh the model poses lies in the
 * basis, so a weights reply is never an approximation of the mesh reply. */
#ifndef SF_MORPH_BASIS_H
#define SF_MORPH_BASIS_H

#include <stdint.h>

#include "character.h"
#include "sf_error.h"

struct sf_model;

/* A region direction this weak moves the mesh by less than this per unit
 * of coefficient (cm, 2-norm over all vertices): dropped. */
#define SF_MORPH_CUT_CM 1e-5

/* What a weights reply can address (u16 counts): a model past them fails
 * to prepare, with a message. */
#define SF_MORPH_MAX_TARGETS 65535
#define SF_MORPH_MAX_BLOCKS 1024

typedef struct sf_morph_block {
    char name[SF_NAME_LEN]; /* "global" or the region's name */
    int region;             /* -1: the global map */
    int first, count;       /* its targets */
} sf_morph_block;

typedef struct sf_morph_basis {
    int n_targets, n_blocks;
    sf_morph_block *blocks;  /* the global block first, then the regions in order */
    double *v;               /* per region target (from blocks[1].first on): its
                                n_ex coefficients on the examples */
    uint32_t tag;            /* CRC-32 of all the targets derive from: names the basis
                                (basis.glb's ETag; weights replies carry it) */
} sf_morph_basis;

/* From m's dual PPCA and regions (both prepared). Deterministic. */
sf_code sf_morph_basis_build(sf_morph_basis *b, const struct sf_model *m, sf_error *err);
void sf_morph_basis_free(sf_morph_basis *b);

/* The block holding target t. */
const sf_morph_block *sf_morph_block_of(const sf_morph_basis *b, int t);

/* w (n_targets floats) of the pose sf_pose_layered gives for origin
 * (3·n_features FPs; NULL: the neutral) and region coefficients (NULL:
 * none). Costs the global map's latent: no mesh is computed. */
sf_code sf_morph_weights(const struct sf_model *m, const double *origin, const double *coeffs,
                         float *w, sf_error *err);

/* Target t's displacement from the neutral, n_vertices×3 floats in cm
 * (zero off a region's support). */
void sf_morph_target(const struct sf_model *m, int t, float *disp);

/* The reference rebuild: vertices = neutral + Σ_t w_t target_t, in double.
 * A check, not a fast path (it derives every target). */
sf_code sf_morph_apply(const struct sf_model *m, const float *w, double *vertices,
                       sf_error *err);

#endif
