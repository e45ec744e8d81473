#include "completion.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "linalg.h"

#define LOG_2PI 1.8378770664093453

/* The observation y = A t + noise, as rows: each row of A combines the three
 * coordinates of one FP with weights a (a unit vector). */
typedef struct obs_rows {
    int n;
    int *fp;        /* FP of each row */
    double *a;      /* n×3 */
    double *y;      /* n */
    double *noise;  /* n, extra variance */
} obs_rows;

static int build_rows(const sf_fp_obs *obs, int n_fp, const sf_view *view,
                      obs_rows *r)
{
    static const double axes[3][3] = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
    int n = 0;
    for (int i = 0; i < n_fp; i++)
        n += obs[i].kind == SF_OBS_FULL ? 3 : obs[i].kind == SF_OBS_VIEW ? 2 : 0;
    r->n = n;
    r->fp = malloc(sizeof *r->fp * (n + 1));
    r->a = malloc(sizeof *r->a * 3 * (n + 1));
    r->y = malloc(sizeof *r->y * (n + 1));
    r->noise = malloc(sizeof *r->noise * (n + 1));
    if (!r->fp || !r->a || !r->y || !r->noise)
        return 0;
    int k = 0;
    for (int i = 0; i < n_fp; i++) {
        int rows = obs[i].kind == SF_OBS_FULL ? 3 : obs[i].kind == SF_OBS_VIEW ? 2 : 0;
        for (int j = 0; j < rows; j++, k++) {
            const double *a = obs[i].kind == SF_OBS_FULL ? axes[j]
                              : j == 0 ? view->right : view->up;
            r->fp[k] = i;
            memcpy(r->a + 3 * k, a, sizeof(double) * 3);
            r->y[k] = obs[i].value[j];
            r->noise[k] = obs[i].noise;
        }
    }
    return 1;
}

static void free_rows(obs_rows *r)
{
    free(r->fp), free(r->a), free(r->y), free(r->noise);
}

/* For one PPCA component: latent posterior mean x (q) given the rows, and
 * log N(y; Aµ, A(WWᵀ + σ²I)Aᵀ + diag(noise)), both through the q×q
 * precision I + BᵀDB with B = AW and D = diag(1/(σ² + noise)). */
static double condition(const sf_ppca *p, const obs_rows *r, double *x,
                        double *work)
{
    int q = p->q, n = r->n;
    double *B = work, *P = B + (size_t)n * q, *res = P + (size_t)q * q, *v = res + n;
    double quad = 0.0, logdet_d = 0.0;
    for (int k = 0; k < n; k++) {
        const double *a = r->a + 3 * k;
        const double *w = p->W + (size_t)3 * r->fp[k] * q;
        for (int c = 0; c < q; c++)
            B[(size_t)k * q + c] = a[0] * w[c] + a[1] * w[q + c] + a[2] * w[2 * q + c];
        const double *mu = p->mean + 3 * r->fp[k];
        res[k] = r->y[k] - (a[0] * mu[0] + a[1] * mu[1] + a[2] * mu[2]);
        double var = p->sigma2 + r->noise[k];
        logdet_d += log(var);
        quad += res[k] * res[k] / var;
    }
    /* P = I + BᵀDB, x = BᵀD res. */
    memset(P, 0, sizeof *P * (size_t)q * q);
    memset(x, 0, sizeof *x * q);
    for (int k = 0; k < n; k++) {
        double dk = 1.0 / (p->sigma2 + r->noise[k]);
        const double *b = B + (size_t)k * q;
        for (int a = 0; a < q; a++) {
            x[a] += b[a] * dk * res[k];
            for (int c = 0; c <= a; c++)
                P[a * q + c] += b[a] * dk * b[c];
        }
    }
    for (int a = 0; a < q; a++) {
        P[a * q + a] += 1.0;
        for (int c = 0; c < a; c++)
            P[c * q + a] = P[a * q + c];
    }
    if (la_cholesky(q, P) != 0)
        return -INFINITY;
    memcpy(v, x, sizeof *v * q);
    la_cholesky_forward(q, P, v);
    double explained = 0.0;
    for (int a = 0; a < q; a++)
        explained += v[a] * v[a];
    la_cholesky_solve(q, P, 1, x);
    return -0.5 * (n * LOG_2PI + logdet_d + la_cholesky_logdet(q, P) + quad - explained);
}

sf_code sf_complete_pose(const sf_mppca *m, const sf_fp_obs *obs,
                         const sf_view *view, const sf_completion_opts *opts,
                         double *fps, int *component, sf_error *err)
{
    int d = m->d, q = m->q, n_fp = d / 3;
    for (int i = 0; i < n_fp; i++) {
        int dims = obs[i].kind == SF_OBS_FULL ? 3 : obs[i].kind == SF_OBS_VIEW ? 2 : 0;
        for (int j = 0; j < dims; j++)
            if (!isfinite(obs[i].value[j]))
                return sf_fail(err, SF_ERR_INVALID, "feature point %d: coordinate is not a finite number", i);
        if (!(obs[i].noise >= 0.0) || !isfinite(obs[i].noise))
            return sf_fail(err, SF_ERR_INVALID, "feature point %d: bad noise variance", i);
    }
    obs_rows r = {0};
    if (!build_rows(obs, n_fp, view, &r)) {
        free_rows(&r);
        return sf_fail(err, SF_ERR_NOMEM, "completion: out of memory");
    }
    double *work = malloc(sizeof *work * ((size_t)r.n * q + (size_t)q * q + r.n + 3 * (size_t)q + 1));
    if (!work) {
        free_rows(&r);
        return sf_fail(err, SF_ERR_NOMEM, "completion: out of memory");
    }
    double *x = work + (size_t)r.n * q + (size_t)q * q + r.n + q, *best_x = x + q;
    int best = -1;
    double best_lp = -INFINITY;
    for (int c = 0; c < m->k; c++) {
        if (!(m->weights[c] > 0.0))
            continue;
        double lp = log(m->weights[c]) + condition(&m->comp[c], &r, x, work);
        if (lp > best_lp || (best < 0 && lp > -INFINITY)) {
            best_lp = lp;
            best = c;
            memcpy(best_x, x, sizeof *x * q);
        }
    }
    if (best < 0) {
        free(work);
        free_rows(&r);
        return sf_fail(err, SF_ERR_NUMERIC, "completion: no mixture component fits");
    }
    const sf_ppca *p = &m->comp[best];
    memcpy(fps, p->mean, sizeof *fps * d);
    la_gemv(0, d, q, 1.0, p->W, q, best_x, 1.0, fps);
    if (opts->keep_observed)
        for (int i = 0; i < n_fp; i++) {
            double *t = fps + 3 * i;
            if (obs[i].kind == SF_OBS_FULL) {
                memcpy(t, obs[i].value, sizeof(double) * 3);
            } else if (obs[i].kind == SF_OBS_VIEW) {
                /* Keep (u, v); the depth is its conditional mean. */
                double depth = t[0] * view->toward[0] + t[1] * view->toward[1] +
                               t[2] * view->toward[2];
                sf_view_unproject(view, obs[i].value, depth, t);
            }
        }
    if (component)
        *component = best;
    free(work);
    free_rows(&r);
    return SF_OK;
}
