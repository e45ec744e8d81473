/* Mixture of probabilistic principal component analysers (Tipping & Bishop
 * 1999), fitted by EM from a K-means initialisation. Each M-step refits every
 * component's PPCA in closed form from its responsibility-weighted data, the
 * exact maximiser, so the log-likelihood never decreases. */
#ifndef SF_MPPCA_H
#define SF_MPPCA_H

#include <stdint.h>

#include "gmm.h"
#include "ppca.h"
#include "sf_error.h"

typedef struct sf_mppca {
    int k, d, q;
    double *weights; /* k mixing proportions πk */
    sf_ppca *comp;   /* k components */
} sf_mppca;

typedef struct sf_mppca_opts {
    int k, q;
    int max_iter;
    double tol;       /* stop when the log-likelihood gain per sample < tol */
    sf_var_floor var_floor; /* lower bound on every component's σ² */
    uint64_t seed;    /* K-means seeding */
    sf_em_progress progress;
    void *progress_ctx;
} sf_mppca_opts;

sf_code sf_mppca_alloc(sf_mppca *m, int k, int d, int q, sf_error *err);
void sf_mppca_free(sf_mppca *m);

/* Fit to X (n×d). m must be freshly allocated with opts->k, d, opts->q.
 * log_lik/iterations may be NULL. */
sf_code sf_mppca_fit(sf_mppca *m, const double *X, int n,
                     const sf_mppca_opts *opts, double *log_lik,
                     int *iterations, sf_error *err);

/* Responsibilities p(k | t) into resp; returns log p(t). */
double sf_mppca_responsibilities(const sf_mppca *m, const double *t,
                                 double *resp);

#endif
