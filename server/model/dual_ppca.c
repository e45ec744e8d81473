#include "dual_ppca.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "kmeans.h"
#include "linalg.h"

void sf_dual_ppca_free(sf_dual_ppca *m)
{
    sf_ppca_free(&m->fp);
    sf_ppca_free(&m->mesh);
    sf_gmm_free(&m->map);
    sf_gmm_free(&m->marginal);
    free(m->fp_proj);
    free(m->mesh_back);
    free(m->back_cols);
    free(m->regress);
    memset(m, 0, sizeof *m);
}

static sf_code fit_map(sf_dual_ppca *m, const double *Z, int n,
                       const sf_dual_opts *o, sf_error *err)
{
    int dz = m->fp.q + m->mesh.q, k = o->k_map;
    sf_code rc = sf_gmm_alloc(&m->map, k, dz, err);
    if (rc != SF_OK)
        return rc;
    double *resp = calloc((size_t)n * k, sizeof *resp);
    double *centres = malloc(sizeof *centres * (size_t)k * dz);
    int *labels = malloc(sizeof *labels * n);
    if (!resp || !centres || !labels) {
        rc = sf_fail(err, SF_ERR_NOMEM, "dual PPCA: out of memory");
        goto done;
    }
    sf_kmeans_opts ko = {.k = k, .max_iter = 100, .restarts = 10, .seed = o->seed};
    if ((rc = sf_kmeans(Z, n, dz, &ko, centres, labels, NULL, err)) != SF_OK)
        goto done;
    for (int i = 0; i < n; i++)
        resp[(size_t)i * k + labels[i]] = 1.0;
    if ((rc = sf_gmm_mstep(&m->map, Z, n, resp, 0.0, o->map_var_floor, err)) != SF_OK)
        goto done;
    if (k > 1) {
        sf_em_opts eo = {.max_iter = 200, .tol = 1e-8, .var_floor = o->map_var_floor};
        rc = sf_gmm_fit_em(&m->map, Z, n, &eo, NULL, NULL, err);
    }
done:
    free(resp), free(centres), free(labels);
    return rc;
}

sf_code sf_dual_ppca_fit(sf_dual_ppca *m, const double *P, int d_fp,
                         const double *V, int d_mesh, int n,
                         const sf_dual_opts *o, sf_error *err)
{
    memset(m, 0, sizeof *m);
    int qf = o->q_fp, qm = o->q_mesh, dz = qf + qm;
    double *Z = NULL, *zf = NULL, *zm = NULL;
    sf_code rc;
    if ((rc = sf_ppca_alloc(&m->fp, d_fp, qf, err)) != SF_OK ||
        (rc = sf_ppca_alloc(&m->mesh, d_mesh, qm, err)) != SF_OK ||
        (rc = sf_ppca_fit(&m->fp, P, n, NULL, o->fp_var_floor, err)) != SF_OK ||
        (rc = sf_ppca_fit(&m->mesh, V, n, NULL, o->mesh_var_floor, err)) != SF_OK)
        goto done;
    Z = malloc(sizeof *Z * (size_t)n * dz);
    zf = malloc(sizeof *zf * (size_t)n * qf);
    zm = malloc(sizeof *zm * (size_t)n * qm);
    if (!Z || !zf || !zm) {
        rc = sf_fail(err, SF_ERR_NOMEM, "dual PPCA: out of memory");
        goto done;
    }
    if ((rc = sf_ppca_latents(&m->fp, P, n, zf, err)) != SF_OK ||
        (rc = sf_ppca_latents(&m->mesh, V, n, zm, err)) != SF_OK)
        goto done;
    for (int i = 0; i < n; i++) {
        memcpy(Z + (size_t)i * dz, zf + (size_t)i * qf, sizeof *Z * qf);
        memcpy(Z + (size_t)i * dz + qf, zm + (size_t)i * qm, sizeof *Z * qm);
    }
    if ((rc = fit_map(m, Z, n, o, err)) == SF_OK)
        rc = sf_dual_ppca_prepare(m, err);
done:
    free(Z), free(zf), free(zm);
    if (rc != SF_OK)
        sf_dual_ppca_free(m);
    return rc;
}

/* M = WᵀW + σ²I into out (q×q). */
static void m_matrix(const sf_ppca *p, double *out)
{
    la_gemm(1, 0, p->q, p->q, p->d, 1.0, p->W, p->q, p->W, p->q, 0.0, out, p->q);
    for (int j = 0; j < p->q; j++)
        out[j * p->q + j] += p->sigma2;
}

sf_code sf_dual_ppca_prepare(sf_dual_ppca *m, sf_error *err)
{
    int qf = m->fp.q, qm = m->mesh.q, df = m->fp.d, dm = m->mesh.d;
    int k = m->map.k, dz = m->map.d;
    if (dz != qf + qm)
        return sf_fail(err, SF_ERR_INVALID, "dual PPCA: map dimension %d != %d + %d",
                       dz, qf, qm);
    free(m->fp_proj), free(m->mesh_back), free(m->back_cols), free(m->regress);
    m->mesh_back = NULL;
    m->back_cols = NULL;
    sf_gmm_free(&m->marginal);
    m->fp_proj = malloc(sizeof *m->fp_proj * (size_t)qf * df);
    double *back = malloc(sizeof *back * (size_t)dm * qm);
    m->back_cols = malloc(sizeof *m->back_cols * qm);
    m->regress = malloc(sizeof *m->regress * (size_t)k * qm * qf);
    int qmax = qf > qm ? qf : qm;
    double *A = malloc(sizeof *A * (size_t)qmax * qmax);
    double *B = malloc(sizeof *B * (size_t)qmax * qmax);
    double *C = malloc(sizeof *C * (size_t)qf * qm);
    sf_code rc = SF_OK;
    if (!m->fp_proj || !back || !m->back_cols || !m->regress || !A || !B || !C) {
        rc = sf_fail(err, SF_ERR_NOMEM, "dual PPCA: out of memory");
        goto done;
    }
    /* eq. 8: fp_proj = M⁻¹Wᵀ, solving M X = Wᵀ. */
    m_matrix(&m->fp, A);
    for (int a = 0; a < qf; a++)
        for (int j = 0; j < df; j++)
            m->fp_proj[(size_t)a * df + j] = m->fp.W[(size_t)j * qf + a];
    if (la_cholesky(qf, A) != 0 || la_cholesky_solve(qf, A, df, m->fp_proj) != 0) {
        rc = sf_fail(err, SF_ERR_NUMERIC, "dual PPCA: FP-space M is singular");
        goto done;
    }
    /* eq. 9: mesh_back = W (WᵀW)⁻¹ M. With G = WᵀW, (WᵀW)⁻¹M = I + σ²G⁻¹. */
    la_gemm(1, 0, qm, qm, dm, 1.0, m->mesh.W, qm, m->mesh.W, qm, 0.0, A, qm);
    for (int a = 0; a < qm * qm; a++)
        B[a] = 0.0;
    for (int a = 0; a < qm; a++)
        B[a * qm + a] = m->mesh.sigma2;
    for (int a = 0; a < qm; a++)
        if (A[a * qm + a] <= 0.0)
            A[a * qm + a] = 1.0; /* zero column of W: its latent is always 0 */
    if (la_cholesky(qm, A) != 0 || la_cholesky_solve(qm, A, qm, B) != 0) {
        rc = sf_fail(err, SF_ERR_NUMERIC, "dual PPCA: mesh-space WᵀW is singular");
        goto done;
    }
    for (int a = 0; a < qm; a++)
        B[a * qm + a] += 1.0;
    la_gemm(0, 0, dm, qm, qm, 1.0, m->mesh.W, qm, B, qm, 0.0, back, qm);
    m->back_rank = 0;
    for (int j = 0; j < qm; j++) {
        int nonzero = 0;
        for (int a = 0; a < dm && !nonzero; a++)
            nonzero = back[(size_t)a * qm + j] != 0.0;
        if (nonzero)
            m->back_cols[m->back_rank++] = j;
    }
    m->mesh_back = calloc(la_panels_size(dm, m->back_rank) + 1, sizeof *m->mesh_back);
    if (!m->mesh_back) {
        rc = sf_fail(err, SF_ERR_NOMEM, "dual PPCA: out of memory");
        goto done;
    }
    for (int a = 0; a < dm; a++)
        for (int j = 0; j < m->back_rank; j++)
            m->mesh_back[la_panels_index(m->back_rank, a, j)] =
                (float)back[(size_t)a * qm + m->back_cols[j]];

    /* Per component: marginal of x_fp, and the regression Σ_mf Σ_ff⁻¹. */
    if ((rc = sf_gmm_alloc(&m->marginal, k, qf, err)) != SF_OK)
        goto done;
    for (int c = 0; c < k; c++) {
        const double *S = m->map.covs + (size_t)c * dz * dz;
        m->marginal.weights[c] = m->map.weights[c];
        memcpy(m->marginal.means + (size_t)c * qf, m->map.means + (size_t)c * dz,
               sizeof(double) * qf);
        double *Sff = m->marginal.covs + (size_t)c * qf * qf;
        for (int a = 0; a < qf; a++)
            for (int b = 0; b < qf; b++)
                Sff[a * qf + b] = S[a * dz + b];
        /* Solve Σ_ff X = Σ_fm, then regress = Xᵀ (q_mesh × q_fp). */
        for (int a = 0; a < qf; a++)
            for (int b = 0; b < qm; b++)
                C[a * qm + b] = S[a * dz + qf + b];
        memcpy(A, Sff, sizeof *A * qf * qf);
        if (la_cholesky(qf, A) != 0 || la_cholesky_solve(qf, A, qm, C) != 0) {
            rc = sf_fail(err, SF_ERR_NUMERIC,
                         "dual PPCA: map component %d has a singular FP block", c);
            goto done;
        }
        double *R = m->regress + (size_t)c * qm * qf;
        for (int a = 0; a < qm; a++)
            for (int b = 0; b < qf; b++)
                R[a * qf + b] = C[b * qm + a];
    }
    rc = sf_gmm_prepare(&m->marginal, err);
done:
    free(A), free(B), free(C), free(back);
    return rc;
}

sf_code sf_dual_ppca_latent(const sf_dual_ppca *m, const double *t, float *xr,
                            int *component, sf_error *err)
{
    int qf = m->fp.q, qm = m->mesh.q, df = m->fp.d, dz = m->map.d;
    double buf[512];
    double *work = (size_t)df + 2 * qf + qm <= 512 ? buf
                   : malloc(sizeof *work * ((size_t)df + 2 * qf + qm));
    if (!work)
        return sf_fail(err, SF_ERR_NOMEM, "dual PPCA: out of memory");
    double *y = work, *xf = y + df, *dxf = xf + qf, *xm = dxf + qf;
    for (int j = 0; j < df; j++)
        y[j] = t[j] - m->fp.mean[j];
    la_gemv(0, qf, df, 1.0, m->fp_proj, df, y, 0.0, xf);
    int best = 0;
    double best_lp = -INFINITY;
    for (int c = 0; c < m->marginal.k && m->marginal.k > 1; c++) {
        double lp = sf_gmm_log_weighted_density(&m->marginal, c, xf);
        if (lp > best_lp) {
            best_lp = lp;
            best = c;
        }
    }
    const double *mu = m->map.means + (size_t)best * dz;
    for (int a = 0; a < qf; a++)
        dxf[a] = xf[a] - mu[a];
    memcpy(xm, mu + qf, sizeof *xm * qm);
    la_gemv(0, qm, qf, 1.0, m->regress + (size_t)best * qm * qf, qf, dxf, 1.0, xm);
    for (int j = 0; j < m->back_rank; j++)
        xr[j] = (float)xm[m->back_cols[j]];
    if (work != buf)
        free(work);
    if (component)
        *component = best;
    return SF_OK;
}

sf_code sf_dual_ppca_map(const sf_dual_ppca *m, const double *t, double *v,
                         int *component, sf_error *err)
{
    int r = m->back_rank;
    float xr_buf[256], *xr = r <= 256 ? xr_buf : malloc(sizeof *xr * r);
    if (!xr)
        return sf_fail(err, SF_ERR_NOMEM, "dual PPCA: out of memory");
    sf_code rc = sf_dual_ppca_latent(m, t, xr, component, err);
    if (rc == SF_OK)
        la_panels_gemv(m->mesh.d, r, m->mesh_back, xr, m->mesh.mean, v);
    if (xr != xr_buf)
        free(xr);
    return rc;
}
