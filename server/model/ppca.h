/* Probabilistic PCA (Tipping & Bishop 1999): t = W x + µ + ε, x ~ N(0, I),
 * ε ~ N(0, σ²I). Fitted in closed form from a (weighted) thin SVD, so it
 * works unchanged for 138-dim feature points and 28 227-dim meshes without
 * ever forming a d×d covariance. */
#ifndef SF_PPCA_H
#define SF_PPCA_H

#include "sf_error.h"

typedef struct sf_ppca {
    int d, q;
    double *mean;  /* d */
    double *W;     /* d×q, columns orthogonal, ordered by variance */
    double sigma2; /* isotropic noise variance, >= the fit's floor */
} sf_ppca;

sf_code sf_ppca_alloc(sf_ppca *p, int d, int q, sf_error *err);
void sf_ppca_free(sf_ppca *p);

/* Lower bound on σ²: max(abs, rel × the largest eigenvalue). The relative
 * part sets the numerical rank: directions with eigenvalue below the bound
 * (rounding noise) get a zero column instead of an amplifying one. */
typedef struct sf_var_floor {
    double abs, rel;
} sf_var_floor;

/* Maximum-likelihood fit to n rows of X (n×d) weighted by w (n weights,
 * NULL = all 1): µ is the weighted mean, W = U_q (Λ_q − σ²I)^½ and σ² the
 * mean discarded eigenvalue, raised to the floor if lower (the constrained
 * maximiser). Directions whose eigenvalue is not above σ² get a zero column.
 * p must be allocated (d, q). */
sf_code sf_ppca_fit(sf_ppca *p, const double *X, int n, const double *w,
                    sf_var_floor floor, sf_error *err);

/* Number of non-zero columns of W: the rank the model actually uses. */
int sf_ppca_rank(const sf_ppca *p);

/* Posterior means of the latents of n rows T (n×d) into X (n×q), paper
 * eq. 8: x = M⁻¹ Wᵀ (t − µ), M = WᵀW + σ²I. */
sf_code sf_ppca_latents(const sf_ppca *p, const double *T, int n, double *X,
                        sf_error *err);

/* log N(t; µ, WWᵀ + σ²I), by the Woodbury identity (O(dq) per point). */
double sf_ppca_log_density(const sf_ppca *p, const double *t);

#endif
