/* The face in regions, for local edits ("rest": "keep"): each brow, each
 * eye, the mouth with what the examples move with it (jaw, chin, cheeks,
 * nose), and any FP the examples tie to no region of its own side. A
 * region has smooth blend weights on the mesh and the examples'
 * displacements from the neutral as its basis (after Tena, Sánchez &
 * Matthews 2011): an edit of one region changes the mesh by
 * w_r ⊙ (D Δz), D the examples' displacements, and leaves every other
 * region's FPs exactly where they were. Δz is the least change that meets
 * what the request says about the region's FPs (Lewis & Anjyo 2010), with
 * a ridge prior and a small pull toward motions the rest of the face does
 * not share. */
#ifndef SF_REGIONS_H
#define SF_REGIONS_H

#include "character.h"
#include "completion.h"
#include "sf_error.h"
#include "view.h"

struct sf_model;

typedef struct sf_region {
    char name[SF_NAME_LEN];  /* "brow_r", "eye_l", "mouth", or an FP's name */
    int n_fps, *fps;         /* its FPs, table order */
    int n_support, *support; /* the vertices it moves (weight above a cut) */
    float *weight;           /* per support vertex, 1 at its own FPs' vertices */
    double *other_gram;      /* n_ex × n_ex: F_oᵀF_o over the other regions' FP rows */
} sf_region;

typedef struct sf_regions {
    int n, n_ex;             /* regions; examples (the training poses but the neutral) */
    int ld;                  /* n_ex rounded up to 8: the stride of D's rows */
    sf_region *r;
    int *fp_region;          /* per FP: its region */
    float *D;                /* n_vertices × 3 rows of ld (zero past n_ex): the examples'
                                displacements, vertex-major, for 8-wide dot products */
    double *F;               /* 3·n_features × n_ex: the same at the FPs */
    double ridge;            /* λ of the prior on Δz (scaled to ‖F‖²) */
    double *mesh_gram;       /* n_ex × n_ex: DᵀD over the whole mesh (rig weights) */
    int n_vertices;
    int *vertex_start;       /* n_vertices + 1: per vertex, the regions whose supports hold it */
    int *vertex_region;      /* ... as region indices */
    float *vertex_weight;    /* ... and their weights there */
} sf_regions;

/* Regions, weights and bases from m (its training poses, topology and, when
 * the character has them, its contours). Deterministic. */
sf_code sf_regions_build(sf_regions *rs, const struct sf_model *m, sf_error *err);
void sf_regions_free(sf_regions *rs);

/* The weights of the examples (the rig's targets: mesh = neutral +
 * Σ w_i (example_i − neutral)) that best reproduce vertices (n_vertices×3),
 * by bounded least squares, each within its range: range[2i], range[2i+1]
 * (the rig's own, sf_character.target_range from example 1 on), or [0, 1]
 * each where range is NULL. w gets n_ex values, *rms_cm (may be NULL) the
 * vertices' RMS distance to the weights' mesh. */
sf_code sf_regions_rig_weights(const sf_regions *rs, const double *neutral, const double *vertices,
                               int n_vertices, const double *range, double *w, double *rms_cm,
                               sf_error *err);

/* Index of a region by name, or -1. */
int sf_regions_find(const sf_regions *rs, const char *name);

/* Edit region r of a pose's FPs in place: fps (3·n_features) holds the
 * base and receives the edit (the mesh follows from dz: sf_regions_add_mesh).
 * obs says what
 * the request gives for each FP (only region r's are read: SF_OBS_VIEW in
 * view, SF_OBS_FULL); pinned (per FP, may be NULL) marks FPs that must not
 * move. With nothing observed the pose is left as it is. dz (n_ex, may be
 * NULL) receives the edit's coefficients added to what it holds. */
sf_code sf_region_keep(const sf_regions *rs, int r, const sf_view *view, const sf_fp_obs *obs,
                       const unsigned char *pinned, double *fps, double *dz, sf_error *err);

/* A pose's region coefficients: n_ex per region, region after region
 * (sf_regions_n_coeffs of them). A pose edited with "rest": "keep" is its
 * origin's plus, per region r, F_r z_r at r's FPs and w_r ⊙ (D z_r) on the
 * mesh: the representation a session keeps (posing.h, sf_pose_layered). */
size_t sf_regions_n_coeffs(const struct sf_regions *rs);

/* Add region r's part of coefficients z (n_ex) to fps (3·n_features, r's
 * FPs only). */
void sf_region_add_fps(const sf_regions *rs, int r, const double *z, double *fps);

/* Add Σ_r w_r ⊙ (D z_r) to vertices (3·n_vertices), coeffs holding every
 * region's z_r (sf_regions_n_coeffs values; a region of zeros adds
 * nothing). One pass over the mesh: where supports overlap (the mouth's
 * three regions, over most of theirs) each vertex's coefficients are
 * blended first and meet D once. */
sf_code sf_regions_add_mesh(const sf_regions *rs, const double *coeffs, double *vertices,
                            sf_error *err);

#endif
