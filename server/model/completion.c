#include "completion.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "linalg.h"

#define LOG_2PI 1.8378770664093453

/* P is q rows of ld = LA_SMALL_LD(q) doubles, zero in columns q..ld-1,
 * followed by b (ld) and three scratch rows (ld each, zero past q). */
sf_code sf_obs_info_alloc(sf_obs_info *info, int q, sf_error *err)
{
    memset(info, 0, sizeof *info);
    int ld = LA_SMALL_LD(q);
    info->q = q;
    info->ld = ld;
    info->P = malloc(sizeof *info->P * ((size_t)q * ld + 4 * (size_t)ld));
    if (!info->P)
        return sf_fail(err, SF_ERR_NOMEM, "completion: out of memory");
    info->b = info->P + (size_t)q * ld;
    info->scratch = info->b + ld;
    memset(info->scratch, 0, sizeof *info->scratch * 3 * ld);
    return SF_OK;
}

sf_code sf_obs_info_init(sf_obs_info *info, int q, sf_error *err)
{
    sf_code rc = sf_obs_info_alloc(info, q, err);
    if (rc == SF_OK)
        sf_obs_info_clear(info);
    return rc;
}

void sf_obs_info_set_precision(sf_obs_info *dst, const sf_obs_info *src)
{
    memcpy(dst->P, src->P, sizeof *dst->P * (size_t)dst->q * dst->ld);
    memset(dst->b, 0, sizeof *dst->b * dst->ld);
    dst->rr = dst->logdet = 0.0;
    dst->rows = 0;
}

void sf_obs_info_clear(sf_obs_info *info)
{
    memset(info->P, 0, sizeof *info->P * ((size_t)info->q * info->ld + info->ld));
    info->rr = info->logdet = 0.0;
    info->rows = 0;
}

void sf_obs_info_free(sf_obs_info *info)
{
    free(info->P);
    memset(info, 0, sizeof *info);
}

/* An FP's observed rows: y_k = a_kᵀ t_fp + noise_k, each a_k a unit vector;
 * `parts` says whether they add to the precision P, to the rest (b, rr,
 * logdet, rows), or both. */
enum { ROW_PRECISION = 1, ROW_RHS = 2 };

/* Row a (a unit vector in model space) of FP fp under the component:
 * Wᵀa (q) into b, and aᵀµ. */
static inline __attribute__((always_inline)) double
project_row(const sf_ppca *p, int fp, const double a[3], double *b)
{
    int q = p->q;
    const double *w = p->W + (size_t)3 * fp * q, *mu = p->mean + 3 * fp;
    for (int c = 0; c < q; c++)
        b[c] = a[0] * w[c] + a[1] * w[q + c] + a[2] * w[2 * q + c];
    return a[0] * mu[0] + a[1] * mu[1] + a[2] * mu[2];
}

/* P += Σ_k b_k b_kᵀ inv_k over the rows' Wᵀa in scratch, in one pass over
 * P, row by row as whole 4-double vectors from a multiple of 4 (entries
 * left of the diagonal are scratch); each entry on or right of it gets the
 * rows' terms one after the other, as separate rank-1 updates would. */
static inline __attribute__((always_inline)) void
add_precision_rows(sf_obs_info *info, int q, const double *inv, int n_rows)
{
    int ld = info->ld;
    const double *b = info->scratch;
    for (int i = 0; i < q; i++) {
        double *row = info->P + (size_t)i * ld;
        double f[3];
        for (int k = 0; k < n_rows; k++)
            f[k] = b[(size_t)k * ld + i] * inv[k];
        for (int j = i & ~3; j < ld; j += 4) {
            la_v4 acc = LA_V4(row + j);
            for (int k = 0; k < n_rows; k++)
                acc = acc + LA_BC4(f[k]) * LA_V4(b + (size_t)k * ld + j);
            LA_V4(row + j) = acc;
        }
    }
}

static LA_HOT void add_rows(sf_obs_info *info, const sf_ppca *p, int fp, int n_rows,
                            const double (*a)[3], const double *y, const double *noise, int parts)
{
    int q = p->q, ld = info->ld;
    double inv[3], a_mu[3];
    for (int k = 0; k < n_rows; k++) {
        a_mu[k] = project_row(p, fp, a[k], info->scratch + (size_t)k * ld);
        inv[k] = 1.0 / (p->sigma2 + noise[k]);
    }
    if (parts & ROW_PRECISION)
        switch (n_rows) { /* constant row counts, so the loop over rows unrolls */
        case 2: add_precision_rows(info, q, inv, 2); break; /* a sketched FP */
        case 3: add_precision_rows(info, q, inv, 3); break; /* a full 3-D FP */
        default: break; /* add_fp gives 2 or 3 rows */
        }
    if (parts & ROW_RHS)
        for (int k = 0; k < n_rows; k++) {
            const double *b = info->scratch + (size_t)k * ld;
            double v = p->sigma2 + noise[k];
            double r = y[k] - a_mu[k], ri = r * inv[k];
            for (int i = 0; i < q; i++)
                info->b[i] += b[i] * ri;
            info->rr += r * ri;
            info->logdet += log(v);
            info->rows++;
        }
}

static void add_fp(sf_obs_info *info, const sf_ppca *p, int fp, const sf_fp_obs *o,
                   const sf_view *view, int parts)
{
    double a[3][3], y[3], noise[3];
    if (o->kind == SF_OBS_FULL) {
        for (int j = 0; j < 3; j++) {
            for (int c = 0; c < 3; c++)
                a[j][c] = j == c;
            y[j] = o->value[j];
            noise[j] = o->noise;
        }
        add_rows(info, p, fp, 3, a, y, noise, parts);
    } else if (o->kind == SF_OBS_VIEW && o->noise_tangent > 0.0) {
        /* Rows across and along the stroke, in model coordinates. */
        double t[2] = {o->tangent[0], o->tangent[1]}, n[2] = {-t[1], t[0]};
        for (int j = 0; j < 3; j++) {
            a[1][j] = t[0] * view->right[j] + t[1] * view->up[j];
            a[0][j] = n[0] * view->right[j] + n[1] * view->up[j];
        }
        y[0] = n[0] * o->value[0] + n[1] * o->value[1];
        y[1] = t[0] * o->value[0] + t[1] * o->value[1];
        noise[0] = o->noise;
        noise[1] = o->noise_tangent;
        add_rows(info, p, fp, 2, a, y, noise, parts);
    } else if (o->kind == SF_OBS_VIEW) {
        memcpy(a[0], view->right, sizeof a[0]);
        memcpy(a[1], view->up, sizeof a[1]);
        y[0] = o->value[0];
        y[1] = o->value[1];
        noise[0] = noise[1] = o->noise;
        add_rows(info, p, fp, 2, a, y, noise, parts);
    }
}

void sf_obs_info_add_fp(sf_obs_info *info, const sf_ppca *p, int fp,
                        const sf_fp_obs *o, const sf_view *view)
{
    add_fp(info, p, fp, o, view, ROW_PRECISION | ROW_RHS);
}

void sf_obs_info_add_fp_precision(sf_obs_info *info, const sf_ppca *p, int fp,
                                  const sf_fp_obs *o, const sf_view *view)
{
    add_fp(info, p, fp, o, view, ROW_PRECISION);
}

sf_code sf_view_rows_init(sf_view_rows *r, const sf_ppca *p, int fp, double noise,
                          const sf_view *view, sf_error *err)
{
    int q = p->q;
    r->q = q;
    if (!(r->b = malloc(sizeof *r->b * 2 * (size_t)q)))
        return sf_fail(err, SF_ERR_NOMEM, "completion: out of memory");
    r->a_mu[0] = project_row(p, fp, view->right, r->b);
    r->a_mu[1] = project_row(p, fp, view->up, r->b + q);
    double v = p->sigma2 + noise;
    r->inv = 1.0 / v;
    r->log_v = log(v);
    return SF_OK;
}

void sf_view_rows_free(sf_view_rows *r)
{
    free(r->b);
    r->b = NULL;
}

void sf_obs_info_add_view_rhs(sf_obs_info *info, const sf_view_rows *r, const double uv[2])
{
    int q = r->q;
    double *restrict bsum = info->b;
    for (int k = 0; k < 2; k++) {
        const double *restrict b = r->b + (size_t)k * q;
        double res = uv[k] - r->a_mu[k], ri = res * r->inv;
        for (int i = 0; i < q; i++)
            bsum[i] += b[i] * ri;
        info->rr += res * ri;
        info->logdet += r->log_v;
        info->rows++;
    }
}

LA_HOT void sf_obs_info_sum(sf_obs_info *dst, const sf_obs_info *a, const sf_obs_info *b)
{
    size_t n = (size_t)dst->q * dst->ld + dst->ld;
    double *restrict d = dst->P;
    const double *restrict x = a->P, *restrict y = b->P;
    for (size_t i = 0; i < n; i++)
        d[i] = x[i] + y[i];
    dst->rr = a->rr + b->rr;
    dst->logdet = a->logdet + b->logdet;
    dst->rows = a->rows + b->rows;
}

LA_HOT void sf_obs_info_add_precision(sf_obs_info *dst, const sf_obs_info *src)
{
    size_t n = (size_t)dst->q * dst->ld;
    double *restrict d = dst->P;
    const double *restrict s = src->P;
    for (size_t i = 0; i < n; i++)
        d[i] += s[i];
}

size_t sf_obs_info_work(int q)
{
    return (size_t)LA_SMALL_LD(q) * q + q;
}

int sf_obs_info_solve(const sf_obs_info *info, double *x, double *maha,
                      double *log_lik, double *work)
{
    int q = info->q, ld = info->ld;
    double *L = work, *v = work + (size_t)ld * q;
    /* Precision of the latent given the rows: I + Σ b bᵀ / v (upper). */
    memcpy(L, info->P, sizeof *L * (size_t)q * ld);
    for (int i = 0; i < q; i++)
        L[(size_t)i * ld + i] += 1.0;
    if (la_small_cholesky(q, ld, L) != 0)
        return -1;
    memcpy(v, info->b, sizeof *v * q);
    la_small_forward(q, ld, L, v);
    double explained = 0.0;
    for (int i = 0; i < q; i++)
        explained += v[i] * v[i];
    double m = info->rr - explained; /* Woodbury: rᵀ(BBᵀ + D⁻¹)⁻¹r */
    if (maha)
        *maha = m;
    if (log_lik)
        *log_lik = -0.5 * (info->rows * LOG_2PI + info->logdet +
                           la_small_logdet(q, ld, L) + m);
    if (x) {
        memcpy(x, info->b, sizeof *x * q);
        la_small_solve(q, ld, L, x);
    }
    return 0;
}

static sf_code check_obs(const sf_fp_obs *obs, int n_fp, sf_error *err)
{
    for (int i = 0; i < n_fp; i++) {
        int dims = obs[i].kind == SF_OBS_FULL ? 3 : obs[i].kind == SF_OBS_VIEW ? 2 : 0;
        for (int j = 0; j < dims; j++)
            if (!isfinite(obs[i].value[j]))
                return sf_fail(err, SF_ERR_INVALID,
                               "feature point %d: coordinate is not a finite number", i);
        if (!(obs[i].noise >= 0.0) || !isfinite(obs[i].noise) ||
            !(obs[i].noise_tangent >= 0.0) || !isfinite(obs[i].noise_tangent))
            return sf_fail(err, SF_ERR_INVALID, "feature point %d: bad noise variance", i);
    }
    return SF_OK;
}

/* The observations' variance is also chosen by evidence, per model: each
 * row's σ² + noise times one of these. Observations the model explains
 * keep the first (a training pose comes back exact); ones outside its span
 * - one brow raised alone, which no example shows - are then fitted
 * loosely instead of exactly by a latent far out in the tails, which threw
 * the lip corners 7 cm (issue 17). */
static const double NOISE_SCALES[] = {1.0, 4.0, 16.0, 64.0, 256.0};
#define N_NOISE_SCALES (int)(sizeof NOISE_SCALES / sizeof *NOISE_SCALES)
/* ... when the latent of the fit as given is this far out: |x|² over q (a
 * plausible latent has about 1). */
#define WILD_LATENT 4.0
/* ... and only with fewer observed coordinates than this times q (with
 * more, a wild latent is the pose's own: the leave-one-out's held-out
 * expressions from 32 FPs keep their 0.0241 cm only without it). */
#define FEW_ROWS 2.0

/* o with every row's variance under p times s. */
static void scale_obs(const sf_fp_obs *o, const sf_ppca *p, double s, sf_fp_obs *out)
{
    *out = *o;
    out->noise = s * (p->sigma2 + o->noise) - p->sigma2;
    out->noise_tangent = s * o->noise_tangent;
}

sf_code sf_complete_pose(const sf_mppca *m, const sf_fp_obs *obs,
                         const sf_view *view, const sf_completion_opts *opts,
                         double *fps, int *component, sf_error *err)
{
    int d = m->d, q = m->q, n_fp = d / 3;
    sf_code rc = check_obs(obs, n_fp, err);
    if (rc != SF_OK)
        return rc;
    sf_obs_info info;
    if ((rc = sf_obs_info_init(&info, q, err)) != SF_OK)
        return rc;
    double *work = malloc(sizeof *work * (sf_obs_info_work(q) + q));
    sf_fp_obs *scaled = malloc(sizeof *scaled * (size_t)n_fp);
    if (!work || !scaled) {
        free(work);
        free(scaled);
        sf_obs_info_free(&info);
        return sf_fail(err, SF_ERR_NOMEM, "completion: out of memory");
    }
    int best = -1, rows = 0;
    double best_lp = -INFINITY;
    const sf_ppca *alt = opts->alternative;
    for (int i = 0; i < n_fp; i++)
        rows += obs[i].kind == SF_OBS_FULL ? 3 : obs[i].kind == SF_OBS_VIEW ? 2 : 0;
    for (int c = 0; c <= m->k; c++) {
        /* Components m->k is the alternative model, if any. */
        const sf_ppca *p = c < m->k ? &m->comp[c] : alt;
        if (!p || (c < m->k && !(m->weights[c] > 0.0)) || p->d != d)
            continue;
        if (p->q != info.q) {
            sf_obs_info_free(&info);
            double *nw = realloc(work, sizeof *work * (sf_obs_info_work(p->q) + p->q));
            if (!nw || (rc = sf_obs_info_init(&info, p->q, err)) != SF_OK) {
                free(nw ? nw : work);
                free(scaled);
                return nw ? rc : sf_fail(err, SF_ERR_NOMEM, "completion: out of memory");
            }
            work = nw;
        }
        double *x = work + sf_obs_info_work(p->q);
        /* Many observations pin the latent down: a wild fit then is the
         * pose's own (the held-out expressions). */
        int n_scales = opts->fixed_noise || rows > FEW_ROWS * p->q ? 1 : N_NOISE_SCALES;
        for (int si = 0; si < n_scales; si++) {
            sf_obs_info_clear(&info);
            for (int i = 0; i < n_fp; i++) {
                const sf_fp_obs *o = &obs[i]; /* the first scale is the observations as given */
                if (si > 0) {
                    scale_obs(&obs[i], p, NOISE_SCALES[si], &scaled[i]);
                    o = &scaled[i];
                }
                sf_obs_info_add_fp(&info, p, i, o, view);
            }
            double ll;
            if (sf_obs_info_solve(&info, x, NULL, &ll, work) != 0)
                continue;
            if (si == 0) { /* the fit as given: looser ones only if it is wild */
                double x2 = 0.0;
                for (int i = 0; i < p->q; i++)
                    x2 += x[i] * x[i];
                if (x2 <= WILD_LATENT * p->q)
                    n_scales = 1;
            }
            double lp = (c < m->k ? log(m->weights[c]) : 0.0) + ll;
            if (best < 0 || lp > best_lp) {
                best_lp = lp;
                best = c;
                /* The winner's pose now: a later candidate may resize work. */
                memcpy(fps, p->mean, sizeof *fps * d);
                la_gemv(0, d, p->q, 1.0, p->W, p->q, x, 1.0, fps);
            }
        }
    }
    sf_obs_info_free(&info);
    free(work);
    free(scaled);
    if (best < 0)
        return sf_fail(err, SF_ERR_NUMERIC, "completion: no mixture component fits");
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
    return SF_OK;
}
