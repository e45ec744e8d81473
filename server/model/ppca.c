#include "ppca.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "linalg.h"

#define LOG_2PI 1.8378770664093453

sf_code sf_ppca_alloc(sf_ppca *p, int d, int q, sf_error *err)
{
    memset(p, 0, sizeof *p);
    if (d < 1 || q < 1 || q > d)
        return sf_fail(err, SF_ERR_INVALID,
                       "PPCA needs 1 <= q <= d (q=%d, d=%d)", q, d);
    p->d = d;
    p->q = q;
    p->mean = calloc(d, sizeof *p->mean);
    p->W = calloc((size_t)d * q, sizeof *p->W);
    if (!p->mean || !p->W) {
        sf_ppca_free(p);
        return sf_fail(err, SF_ERR_NOMEM, "PPCA: out of memory");
    }
    return SF_OK;
}

void sf_ppca_free(sf_ppca *p)
{
    free(p->mean);
    free(p->W);
    memset(p, 0, sizeof *p);
}

sf_code sf_ppca_fit(sf_ppca *p, const double *X, int n, const double *w,
                    sf_var_floor floor, sf_error *err)
{
    int d = p->d, q = p->q;
    double wsum = 0.0;
    for (int i = 0; i < n; i++)
        wsum += w ? w[i] : 1.0;
    if (n < 1 || !(wsum > 0.0))
        return sf_fail(err, SF_ERR_INVALID, "PPCA: no data (total weight %g)",
                       wsum);
    memset(p->mean, 0, sizeof *p->mean * d);
    for (int i = 0; i < n; i++) {
        double wi = (w ? w[i] : 1.0) / wsum;
        for (int j = 0; j < d; j++)
            p->mean[j] += wi * X[(size_t)i * d + j];
    }
    /* Rows scaled by sqrt(weight): then Aᵀ A is the weighted covariance S,
     * whose eigenvalues are the squared singular values of A. */
    int r = n < d ? n : d;
    double *A = malloc(sizeof *A * (size_t)n * d);
    double *s = malloc(sizeof *s * r);
    double *Vt = malloc(sizeof *Vt * (size_t)r * d);
    if (!A || !s || !Vt) {
        free(A), free(s), free(Vt);
        return sf_fail(err, SF_ERR_NOMEM, "PPCA: out of memory");
    }
    double trace = 0.0;
    for (int i = 0; i < n; i++) {
        double sw = sqrt((w ? w[i] : 1.0) / wsum);
        for (int j = 0; j < d; j++) {
            double v = sw * (X[(size_t)i * d + j] - p->mean[j]);
            A[(size_t)i * d + j] = v;
            trace += v * v;
        }
    }
    if (la_svd_thin(n, d, A, s, NULL, Vt) != 0) {
        free(A), free(s), free(Vt);
        return sf_fail(err, SF_ERR_NUMERIC, "PPCA: SVD did not converge");
    }
    double kept = 0.0;
    for (int j = 0; j < q && j < r; j++)
        kept += s[j] * s[j];
    double sigma2 = q < d ? (trace - kept) / (d - q) : 0.0;
    double lower = floor.rel * s[0] * s[0];
    if (lower < floor.abs)
        lower = floor.abs;
    if (!(sigma2 >= lower))
        sigma2 = lower;
    if (!(sigma2 > 0.0)) {
        free(A), free(s), free(Vt);
        return sf_fail(err, SF_ERR_NUMERIC,
                       "PPCA: zero noise variance (data has no spread; set a floor)");
    }
    p->sigma2 = sigma2;
    memset(p->W, 0, sizeof *p->W * (size_t)d * q);
    for (int j = 0; j < q && j < r; j++) {
        double lam = s[j] * s[j];
        if (lam <= sigma2)
            break;
        double scale = sqrt(lam - sigma2);
        for (int a = 0; a < d; a++)
            p->W[(size_t)a * q + j] = Vt[(size_t)j * d + a] * scale;
    }
    free(A), free(s), free(Vt);
    return SF_OK;
}

/* M = WᵀW + σ²I, Cholesky-factorised into L (q×q). */
static int factor_m(const sf_ppca *p, double *L)
{
    int q = p->q;
    la_gemm(1, 0, q, q, p->d, 1.0, p->W, q, p->W, q, 0.0, L, q);
    for (int j = 0; j < q; j++)
        L[j * q + j] += p->sigma2;
    return la_cholesky(q, L);
}

sf_code sf_ppca_latents(const sf_ppca *p, const double *T, int n, double *X,
                        sf_error *err)
{
    int d = p->d, q = p->q;
    double *L = malloc(sizeof *L * ((size_t)q * q + d));
    if (!L)
        return sf_fail(err, SF_ERR_NOMEM, "PPCA: out of memory");
    double *y = L + (size_t)q * q;
    sf_code rc = SF_OK;
    /* M depends on the model only: factor it once for all rows. */
    if (factor_m(p, L) != 0) {
        rc = sf_fail(err, SF_ERR_NUMERIC, "PPCA: M is singular");
    } else {
        for (int i = 0; i < n; i++) {
            const double *t = T + (size_t)i * d;
            double *x = X + (size_t)i * q;
            for (int j = 0; j < d; j++)
                y[j] = t[j] - p->mean[j];
            la_gemv(1, d, q, 1.0, p->W, q, y, 0.0, x);
            la_cholesky_solve(q, L, 1, x);
        }
    }
    free(L);
    return rc;
}

double sf_ppca_log_density(const sf_ppca *p, const double *t)
{
    int d = p->d, q = p->q;
    double *L = malloc(sizeof *L * ((size_t)q * q + d + 2 * (size_t)q));
    if (!L)
        return -INFINITY;
    double *y = L + (size_t)q * q, *u = y + d, *v = u + q;
    double out = -INFINITY;
    if (factor_m(p, L) == 0) {
        double yy = 0.0;
        for (int j = 0; j < d; j++) {
            y[j] = t[j] - p->mean[j];
            yy += y[j] * y[j];
        }
        /* yᵀC⁻¹y = (yᵀy − uᵀM⁻¹u)/σ² with u = Wᵀy; log|C| = (d−q)logσ² + log|M|. */
        la_gemv(1, d, q, 1.0, p->W, q, y, 0.0, u);
        memcpy(v, u, sizeof *v * q);
        la_cholesky_forward(q, L, v);
        double umu = 0.0;
        for (int j = 0; j < q; j++)
            umu += v[j] * v[j];
        double logdet = (d - q) * log(p->sigma2) + la_cholesky_logdet(q, L);
        out = -0.5 * (d * LOG_2PI + logdet + (yy - umu) / p->sigma2);
    }
    free(L);
    return out;
}

int sf_ppca_rank(const sf_ppca *p)
{
    int r = 0;
    for (int j = 0; j < p->q; j++)
        for (int a = 0; a < p->d; a++)
            if (p->W[(size_t)a * p->q + j] != 0.0) {
                r++;
                break;
            }
    return r;
}
