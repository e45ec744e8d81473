/* Dual PPCA (Lawrence 2005, as used by Gunnarsson & Maddock): one PPCA for
 * the feature-point space, one for the mesh space, and a Gaussian mixture over
 * their joined latents. Mapping FPs to a mesh is then eq. 8 (FP latent),
 * the conditional mean of the mesh latent given it, and eq. 9
 * (η = W(WᵀW)⁻¹Mx + µ): a few matrix-vector products. */
#ifndef SF_DUAL_PPCA_H
#define SF_DUAL_PPCA_H

#include "gmm.h"
#include "ppca.h"
#include "sf_error.h"

typedef struct sf_dual_ppca {
    sf_ppca fp, mesh;  /* the two spaces */
    sf_gmm map;        /* over [x_fp, x_mesh], dimension q_fp + q_mesh */
    /* Derived by sf_dual_ppca_prepare(); not stored in model files. */
    double *fp_proj;   /* q_fp × d_fp: M⁻¹Wᵀ (eq. 8) */
    /* eq. 9, W(WᵀW)⁻¹M, keeping only its non-zero columns (the rank) and in
     * single precision: the product with it is the cost of every pose, and
     * it is memory-bound. */
    float *mesh_back;  /* d_mesh × back_rank, packed in panels (linalg.h) */
    int *back_cols;    /* back_rank mesh-latent indices */
    int back_rank;
    double *regress;   /* k × q_mesh × q_fp: Σ_mf Σ_ff⁻¹ per component */
    sf_gmm marginal;   /* the map's marginal over x_fp, to pick a component */
} sf_dual_ppca;

typedef struct sf_dual_opts {
    int q_fp, q_mesh, k_map;
    sf_var_floor fp_var_floor, mesh_var_floor;
    double map_var_floor; /* eigenvalue floor of the latent mixture */
    unsigned long long seed;
} sf_dual_opts;

/* Fit to n paired rows: P (n×d_fp) feature points, V (n×d_mesh) meshes. */
sf_code sf_dual_ppca_fit(sf_dual_ppca *m, const double *P, int d_fp,
                         const double *V, int d_mesh, int n,
                         const sf_dual_opts *opts, sf_error *err);

/* Compute the derived matrices; called by fit and after loading a model. */
sf_code sf_dual_ppca_prepare(sf_dual_ppca *m, sf_error *err);

/* FP coordinates t (d_fp) → mesh coordinates v (d_mesh). *component (may
 * be NULL) is the mapping component used. */
sf_code sf_dual_ppca_map(const sf_dual_ppca *m, const double *t, double *v,
                         int *component, sf_error *err);

/* The mesh latent of map: v = mesh.mean + mesh_back · xr, xr the back_rank
 * values (float, as the product uses them) of the conditional mean. */
sf_code sf_dual_ppca_latent(const sf_dual_ppca *m, const double *t, float *xr,
                            int *component, sf_error *err);

void sf_dual_ppca_free(sf_dual_ppca *m);

#endif
