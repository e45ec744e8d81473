/* Full-covariance Gaussian mixture: densities, responsibilities and EM.
 * Used for the 32-component emission model (3-D) and the dual-PPCA latent
 * mapping. */
#ifndef SF_GMM_H
#define SF_GMM_H

#include "sf_error.h"

typedef struct sf_gmm {
    int k, d;
    double *weights; /* k */
    double *means;   /* k×d */
    double *covs;    /* k×d×d */
    /* Derived by sf_gmm_prepare(): Cholesky factors and log normalisers. */
    double *chol;     /* k×d×d, lower */
    double *log_norm; /* k: log πk − ½(d log 2π + log|Σk|) */
} sf_gmm;

/* Progress of an EM run: called once per iteration with the total
 * log-likelihood; may be NULL. */
typedef void (*sf_em_progress)(void *ctx, int iteration, double log_lik);

typedef struct sf_em_opts {
    int max_iter;
    double tol;         /* stop when the log-likelihood gain per sample < tol */
    double reg_covar;   /* added to covariance diagonals (as scikit-learn) */
    double var_floor;   /* covariance eigenvalues clipped to at least this */
    sf_em_progress progress;
    void *progress_ctx;
} sf_em_opts;

sf_code sf_gmm_alloc(sf_gmm *g, int k, int d, sf_error *err);
void sf_gmm_free(sf_gmm *g);

/* Factorise the covariances; call after changing weights/means/covs. */
sf_code sf_gmm_prepare(sf_gmm *g, sf_error *err);

/* log(πk N(x; µk, Σk)) for one component. */
double sf_gmm_log_weighted_density(const sf_gmm *g, int k, const double *x);

/* Responsibilities p(k | x) into resp (k values summing to 1); returns
 * log p(x). */
double sf_gmm_responsibilities(const sf_gmm *g, const double *x, double *resp);

/* M-step from soft assignments resp (n×k): weights, means, covariances. */
sf_code sf_gmm_mstep(sf_gmm *g, const double *X, int n, const double *resp,
                     double reg_covar, double var_floor, sf_error *err);

/* EM from the current parameters (which must be prepared). The final
 * log-likelihood and iteration count are returned through the pointers
 * (either may be NULL). */
sf_code sf_gmm_fit_em(sf_gmm *g, const double *X, int n,
                      const sf_em_opts *opts, double *log_lik, int *iterations,
                      sf_error *err);

/* Log-sum-exp of n values (shared with the PPCA mixture). */
double sf_log_sum_exp(const double *v, int n);

#endif
