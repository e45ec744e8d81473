#include "gmm.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "linalg.h"

#define LOG_2PI 1.8378770664093453

sf_code sf_gmm_alloc(sf_gmm *g, int k, int d, sf_error *err)
{
    memset(g, 0, sizeof *g);
    if (k < 1 || d < 1)
        return sf_fail(err, SF_ERR_INVALID, "GMM needs k >= 1 and d >= 1");
    g->k = k;
    g->d = d;
    size_t dd = (size_t)d * d;
    g->weights = calloc(k, sizeof *g->weights);
    g->means = calloc((size_t)k * d, sizeof *g->means);
    g->covs = calloc(k * dd, sizeof *g->covs);
    g->chol = calloc(k * dd, sizeof *g->chol);
    g->log_norm = calloc(k, sizeof *g->log_norm);
    if (!g->weights || !g->means || !g->covs || !g->chol || !g->log_norm) {
        sf_gmm_free(g);
        return sf_fail(err, SF_ERR_NOMEM, "GMM: out of memory");
    }
    return SF_OK;
}

void sf_gmm_free(sf_gmm *g)
{
    free(g->weights);
    free(g->means);
    free(g->covs);
    free(g->chol);
    free(g->log_norm);
    memset(g, 0, sizeof *g);
}

sf_code sf_gmm_prepare(sf_gmm *g, sf_error *err)
{
    int d = g->d;
    size_t dd = (size_t)d * d;
    for (int c = 0; c < g->k; c++) {
        double *L = g->chol + c * dd;
        memcpy(L, g->covs + c * dd, sizeof *L * dd);
        if (la_cholesky(d, L) != 0)
            return sf_fail(err, SF_ERR_NUMERIC,
                           "GMM component %d: covariance not positive definite",
                           c);
        double lw = g->weights[c] > 0.0 ? log(g->weights[c]) : -INFINITY;
        g->log_norm[c] = lw - 0.5 * (d * LOG_2PI + la_cholesky_logdet(d, L));
    }
    return SF_OK;
}

double sf_gmm_log_weighted_density(const sf_gmm *g, int k, const double *x)
{
    int d = g->d;
    double buf[64];
    double *y = d <= 64 ? buf : malloc(sizeof *y * d);
    if (!y)
        return -INFINITY;
    const double *mu = g->means + (size_t)k * d;
    for (int j = 0; j < d; j++)
        y[j] = x[j] - mu[j];
    la_cholesky_forward(d, g->chol + (size_t)k * d * d, y);
    double m = 0.0;
    for (int j = 0; j < d; j++)
        m += y[j] * y[j];
    if (y != buf)
        free(y);
    return g->log_norm[k] - 0.5 * m;
}

double sf_log_sum_exp(const double *v, int n)
{
    double m = -INFINITY;
    for (int i = 0; i < n; i++)
        if (v[i] > m)
            m = v[i];
    if (m == -INFINITY)
        return m;
    double s = 0.0;
    for (int i = 0; i < n; i++)
        s += exp(v[i] - m);
    return m + log(s);
}

double sf_gmm_responsibilities(const sf_gmm *g, const double *x, double *resp)
{
    for (int c = 0; c < g->k; c++)
        resp[c] = sf_gmm_log_weighted_density(g, c, x);
    double lse = sf_log_sum_exp(resp, g->k);
    for (int c = 0; c < g->k; c++)
        resp[c] = exp(resp[c] - lse);
    return lse;
}

/* Clip the eigenvalues of a symmetric d×d matrix to at least floor: the
 * Gaussian likelihood's maximiser under that constraint, so EM stays
 * monotone while no component can collapse. */
static sf_code clip_eigenvalues(int d, double *S, double floor, sf_error *err)
{
    double *V = malloc(sizeof *V * (size_t)d * d);
    double *w = malloc(sizeof *w * d);
    if (!V || !w) {
        free(V), free(w);
        return sf_fail(err, SF_ERR_NOMEM, "GMM: out of memory");
    }
    memcpy(V, S, sizeof *V * (size_t)d * d);
    if (la_sym_eig_desc(d, V, w) != 0) {
        free(V), free(w);
        return sf_fail(err, SF_ERR_NUMERIC, "GMM: eigen-decomposition failed");
    }
    if (w[d - 1] < floor) {
        for (int a = 0; a < d; a++)
            for (int b = 0; b < d; b++) {
                double s = 0.0;
                for (int j = 0; j < d; j++)
                    s += V[a * d + j] * (w[j] > floor ? w[j] : floor) * V[b * d + j];
                S[a * d + b] = s;
            }
    }
    free(V), free(w);
    return SF_OK;
}

sf_code sf_gmm_mstep(sf_gmm *g, const double *X, int n, const double *resp,
                     double reg_covar, double var_floor, sf_error *err)
{
    int k = g->k, d = g->d;
    size_t dd = (size_t)d * d;
    for (int c = 0; c < k; c++) {
        double nk = 0.0;
        for (int i = 0; i < n; i++)
            nk += resp[(size_t)i * k + c];
        double *mu = g->means + (size_t)c * d;
        double *S = g->covs + c * dd;
        g->weights[c] = nk / n;
        if (nk < 1e-12) /* dead component: keep its shape, weight 0 */
            continue;
        memset(mu, 0, sizeof *mu * d);
        for (int i = 0; i < n; i++)
            for (int j = 0; j < d; j++)
                mu[j] += resp[(size_t)i * k + c] * X[(size_t)i * d + j];
        for (int j = 0; j < d; j++)
            mu[j] /= nk;
        memset(S, 0, sizeof *S * dd);
        for (int i = 0; i < n; i++) {
            double r = resp[(size_t)i * k + c];
            const double *x = X + (size_t)i * d;
            for (int a = 0; a < d; a++)
                for (int b = 0; b <= a; b++)
                    S[a * d + b] += r * (x[a] - mu[a]) * (x[b] - mu[b]);
        }
        for (int a = 0; a < d; a++) {
            for (int b = 0; b <= a; b++) {
                S[a * d + b] /= nk;
                S[b * d + a] = S[a * d + b];
            }
            S[a * d + a] += reg_covar;
        }
        if (var_floor > 0.0) {
            sf_code rc = clip_eigenvalues(d, S, var_floor, err);
            if (rc != SF_OK)
                return rc;
        }
    }
    return sf_gmm_prepare(g, err);
}

sf_code sf_gmm_fit_em(sf_gmm *g, const double *X, int n,
                      const sf_em_opts *opts, double *log_lik, int *iterations,
                      sf_error *err)
{
    int k = g->k;
    double *resp = malloc(sizeof *resp * (size_t)n * k);
    if (!resp)
        return sf_fail(err, SF_ERR_NOMEM, "GMM: out of memory");
    double prev = -INFINITY, ll = -INFINITY;
    int it;
    sf_code rc = SF_OK;
    for (it = 0; it < opts->max_iter; it++) {
        ll = 0.0;
        for (int i = 0; i < n; i++)
            ll += sf_gmm_responsibilities(g, X + (size_t)i * g->d,
                                          resp + (size_t)i * k);
        if (opts->progress)
            opts->progress(opts->progress_ctx, it, ll);
        if (!isfinite(ll)) {
            rc = sf_fail(err, SF_ERR_NUMERIC, "GMM EM: log-likelihood is %g", ll);
            break;
        }
        if (it > 0 && (ll - prev) / n < opts->tol)
            break;
        prev = ll;
        rc = sf_gmm_mstep(g, X, n, resp, opts->reg_covar, opts->var_floor, err);
        if (rc != SF_OK)
            break;
    }
    free(resp);
    if (log_lik)
        *log_lik = ll;
    if (iterations)
        *iterations = it;
    return rc;
}
