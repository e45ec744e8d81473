#include "mppca.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "kmeans.h"

sf_code sf_mppca_alloc(sf_mppca *m, int k, int d, int q, sf_error *err)
{
    memset(m, 0, sizeof *m);
    if (k < 1)
        return sf_fail(err, SF_ERR_INVALID, "MPPCA needs k >= 1");
    m->k = k;
    m->d = d;
    m->q = q;
    m->weights = calloc(k, sizeof *m->weights);
    m->comp = calloc(k, sizeof *m->comp);
    if (!m->weights || !m->comp) {
        sf_mppca_free(m);
        return sf_fail(err, SF_ERR_NOMEM, "MPPCA: out of memory");
    }
    for (int c = 0; c < k; c++) {
        sf_code rc = sf_ppca_alloc(&m->comp[c], d, q, err);
        if (rc != SF_OK) {
            sf_mppca_free(m);
            return rc;
        }
    }
    return SF_OK;
}

void sf_mppca_free(sf_mppca *m)
{
    if (m->comp)
        for (int c = 0; c < m->k; c++)
            sf_ppca_free(&m->comp[c]);
    free(m->comp);
    free(m->weights);
    memset(m, 0, sizeof *m);
}

/* log πk + log N(t; k) for every component into lp; returns log p(t). */
static double log_joint(const sf_mppca *m, const double *t, double *lp)
{
    for (int c = 0; c < m->k; c++)
        lp[c] = m->weights[c] > 0.0
                    ? log(m->weights[c]) + sf_ppca_log_density(&m->comp[c], t)
                    : -INFINITY;
    return sf_log_sum_exp(lp, m->k);
}

double sf_mppca_responsibilities(const sf_mppca *m, const double *t,
                                 double *resp)
{
    double lse = log_joint(m, t, resp);
    for (int c = 0; c < m->k; c++)
        resp[c] = exp(resp[c] - lse);
    return lse;
}

/* M-step: weights and each component's PPCA from column c of resp. */
static sf_code mstep(sf_mppca *m, const double *X, int n, const double *resp,
                     double *w, sf_var_floor var_floor, sf_error *err)
{
    for (int c = 0; c < m->k; c++) {
        double nk = 0.0;
        for (int i = 0; i < n; i++)
            nk += (w[i] = resp[(size_t)i * m->k + c]);
        m->weights[c] = nk / n;
        if (nk < 1e-12)
            continue; /* dead component: weight 0, shape kept */
        sf_code rc = sf_ppca_fit(&m->comp[c], X, n, w, var_floor, err);
        if (rc != SF_OK)
            return rc;
    }
    return SF_OK;
}

sf_code sf_mppca_fit(sf_mppca *m, const double *X, int n,
                     const sf_mppca_opts *opts, double *log_lik,
                     int *iterations, sf_error *err)
{
    int k = m->k, d = m->d;
    if (n < k)
        return sf_fail(err, SF_ERR_INVALID,
                       "MPPCA: %d components need at least as many samples (have %d)",
                       k, n);
    double *resp = calloc((size_t)n * k, sizeof *resp);
    double *w = malloc(sizeof *w * n);
    double *centres = malloc(sizeof *centres * (size_t)k * d);
    int *labels = malloc(sizeof *labels * n);
    sf_code rc = SF_OK;
    if (!resp || !w || !centres || !labels) {
        rc = sf_fail(err, SF_ERR_NOMEM, "MPPCA: out of memory");
        goto done;
    }
    /* The relative floor is taken once, against the whole data's largest
     * eigenvalue: a fixed constraint keeps every M-step an exact maximiser. */
    sf_var_floor floor = {opts->var_floor.abs, 0.0};
    if (opts->var_floor.rel > 0.0) {
        sf_ppca top;
        if ((rc = sf_ppca_alloc(&top, d, 1, err)) != SF_OK)
            goto done;
        sf_var_floor none = {1e-300, 0.0};
        rc = sf_ppca_fit(&top, X, n, NULL, none, err);
        double lam1 = 0.0;
        for (int j = 0; j < d; j++)
            lam1 += top.W[j] * top.W[j];
        lam1 += top.sigma2;
        sf_ppca_free(&top);
        if (rc != SF_OK)
            goto done;
        if (opts->var_floor.rel * lam1 > floor.abs)
            floor.abs = opts->var_floor.rel * lam1;
    }
    sf_kmeans_opts ko = {.k = k, .max_iter = 100, .restarts = 10, .seed = opts->seed};
    if ((rc = sf_kmeans(X, n, d, &ko, centres, labels, NULL, err)) != SF_OK)
        goto done;
    for (int i = 0; i < n; i++)
        resp[(size_t)i * k + labels[i]] = 1.0;
    if ((rc = mstep(m, X, n, resp, w, floor, err)) != SF_OK)
        goto done;

    double prev = -INFINITY, ll = -INFINITY;
    int it;
    for (it = 0; it < opts->max_iter; it++) {
        ll = 0.0;
        for (int i = 0; i < n; i++)
            ll += sf_mppca_responsibilities(m, X + (size_t)i * d,
                                            resp + (size_t)i * k);
        if (opts->progress)
            opts->progress(opts->progress_ctx, it, ll);
        if (!isfinite(ll)) {
            rc = sf_fail(err, SF_ERR_NUMERIC, "MPPCA EM: log-likelihood is %g", ll);
            break;
        }
        if (it > 0 && (ll - prev) / n < opts->tol)
            break;
        prev = ll;
        if ((rc = mstep(m, X, n, resp, w, floor, err)) != SF_OK)
            break;
    }
    if (log_lik)
        *log_lik = ll;
    if (iterations)
        *iterations = it;
done:
    free(resp), free(w), free(centres), free(labels);
    return rc;
}
