/* K-means, the Gaussian mixture, PPCA and the PPCA mixture on synthetic data
 * whose answer is known. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "completion.h"
#include "gmm.h"
#include "kmeans.h"
#include "linalg.h"
#include "mppca.h"
#include "ppca.h"
#include "test_util.h"
#include "view.h"

#define PI 3.14159265358979323846

/* n points around each of k well-separated centres in d dimensions. */
static double *clustered(int k, int per, int d, double spread, unsigned seed,
                         double *centres)
{
    double *X = malloc(sizeof *X * (size_t)k * per * d);
    for (int c = 0; c < k; c++)
        for (int j = 0; j < d; j++)
            centres[c * d + j] = 10.0 * c * (j % 2 ? -1 : 1) + j;
    for (int c = 0; c < k; c++)
        for (int i = 0; i < per; i++)
            for (int j = 0; j < d; j++)
                X[((size_t)c * per + i) * d + j] = centres[c * d + j] + spread * tu_gauss(&seed);
    return X;
}

static void test_kmeans_recovers_clusters(void **state)
{
    (void)state;
    int k = 3, per = 40, d = 4;
    double truth[12], centres[12], inertia;
    double *X = clustered(k, per, d, 0.5, 11, truth);
    int labels[120];
    sf_kmeans_opts o = {.k = k, .max_iter = 100, .restarts = 5, .seed = 3};
    assert_int_equal(sf_kmeans(X, k * per, d, &o, centres, labels, &inertia, NULL), SF_OK);
    /* Points generated together share a label; each found centre is near a
     * true one. */
    for (int c = 0; c < k; c++)
        for (int i = 1; i < per; i++)
            assert_int_equal(labels[c * per + i], labels[c * per]);
    for (int c = 0; c < k; c++) {
        const double *f = centres + labels[c * per] * d;
        for (int j = 0; j < d; j++)
            assert_true(fabs(f[j] - truth[c * d + j]) < 0.3);
    }
    /* Same seed, same answer. */
    double again[12];
    int labels2[120];
    sf_kmeans(X, k * per, d, &o, again, labels2, NULL, NULL);
    assert_memory_equal(centres, again, sizeof again);
    sf_error err;
    assert_int_equal(sf_kmeans(X, 2, d, &(sf_kmeans_opts){.k = 3}, centres, labels, NULL, &err),
                     SF_ERR_INVALID);
    free(X);
}

static void test_kmeans_no_empty_cluster(void **state)
{
    (void)state;
    /* Duplicate points: k-means++ may pick the same location twice. */
    double X[8] = {0, 0, 0, 0, 0, 0, 5, 5};
    double centres[6];
    int labels[4], counts[3] = {0};
    sf_kmeans_opts o = {.k = 3, .max_iter = 20, .restarts = 1, .seed = 1};
    assert_int_equal(sf_kmeans(X, 4, 2, &o, centres, labels, NULL, NULL), SF_OK);
    for (int i = 0; i < 4; i++)
        counts[labels[i]]++;
    for (int c = 0; c < 3; c++)
        assert_true(counts[c] > 0);
}

static void test_gmm_responsibilities_sum_to_one(void **state)
{
    (void)state;
    sf_gmm g;
    assert_int_equal(sf_gmm_alloc(&g, 4, 3, NULL), SF_OK);
    unsigned s = 5;
    for (int c = 0; c < 4; c++) {
        g.weights[c] = 0.25;
        for (int j = 0; j < 3; j++) {
            g.means[c * 3 + j] = tu_gauss(&s);
            g.covs[c * 9 + j * 4] = 0.1 + 0.1 * c;
        }
        g.covs[c * 9 + 1] = g.covs[c * 9 + 3] = 0.02; /* correlated x, y */
    }
    assert_int_equal(sf_gmm_prepare(&g, NULL), SF_OK);
    double resp[4];
    for (int i = 0; i < 200; i++) {
        double x[3] = {3 * tu_gauss(&s), 3 * tu_gauss(&s), 3 * tu_gauss(&s)};
        double lp = sf_gmm_responsibilities(&g, x, resp);
        assert_true(isfinite(lp));
        double sum = 0;
        for (int c = 0; c < 4; c++) {
            assert_true(resp[c] >= 0.0 && resp[c] <= 1.0);
            sum += resp[c];
        }
        assert_float_equal(sum, 1.0, 1e-12);
    }
    /* Far away, one component still takes everything; nothing overflows. */
    double far[3] = {1e6, -1e6, 1e6};
    assert_true(isfinite(sf_gmm_responsibilities(&g, far, resp)));
    /* The density is a normalised Gaussian: N(µ; µ, 0.1 I...) by hand. */
    sf_gmm one;
    sf_gmm_alloc(&one, 1, 2, NULL);
    one.weights[0] = 1.0;
    one.covs[0] = 2.0, one.covs[3] = 0.5;
    sf_gmm_prepare(&one, NULL);
    double z[2] = {0, 0};
    assert_float_equal(sf_gmm_log_weighted_density(&one, 0, z), -log(2 * PI), 1e-12);
    /* A covariance that is not positive definite is refused. */
    one.covs[0] = -1.0;
    assert_int_equal(sf_gmm_prepare(&one, NULL), SF_ERR_NUMERIC);
    sf_gmm_free(&one);
    sf_gmm_free(&g);
}

typedef struct trace {
    int n;
    double ll[1000];
} trace;

static void record(void *ctx, int it, double ll)
{
    trace *t = ctx;
    (void)it;
    if (t->n < 1000)
        t->ll[t->n++] = ll;
}

static void assert_monotone(const trace *t, double slack)
{
    assert_true(t->n >= 2);
    for (int i = 1; i < t->n; i++)
        if (t->ll[i] < t->ll[i - 1] - slack)
            fail_msg("log-likelihood fell at iteration %d: %.12f -> %.12f", i,
                     t->ll[i - 1], t->ll[i]);
}

static void test_gmm_em_monotone_with_floor(void **state)
{
    (void)state;
    int k = 3, per = 50, d = 2;
    double centres[6];
    double *X = clustered(k, per, d, 1.0, 21, centres);
    /* A deliberately poor start: all means near the first cluster, and one
     * duplicated point to tempt a collapse. */
    X[0] = X[2];
    X[1] = X[3];
    sf_gmm g;
    sf_gmm_alloc(&g, k, d, NULL);
    for (int c = 0; c < k; c++) {
        g.weights[c] = 1.0 / k;
        g.means[c * d] = X[0] + c * 0.1;
        g.means[c * d + 1] = X[1];
        g.covs[c * 4] = g.covs[c * 4 + 3] = 1.0;
    }
    sf_gmm_prepare(&g, NULL);
    trace t = {0};
    sf_em_opts o = {.max_iter = 500, .tol = 1e-12, .var_floor = 1e-3,
                    .progress = record, .progress_ctx = &t};
    double ll;
    int iters;
    assert_int_equal(sf_gmm_fit_em(&g, X, k * per, &o, &ll, &iters, NULL), SF_OK);
    assert_monotone(&t, 1e-9 * fabs(ll));
    /* No component collapsed below the floor. */
    for (int c = 0; c < k; c++) {
        double S[4];
        double w[2];
        memcpy(S, g.covs + c * 4, sizeof S);
        la_sym_eig_desc(2, S, w);
        assert_true(w[1] >= 1e-3 * (1 - 1e-9));
    }
    free(X);
    sf_gmm_free(&g);
}

/* Data on a known q-dim subspace of R^d plus isotropic noise. */
static double *subspace_data(int n, int d, int q, double noise, unsigned seed,
                             double *basis, double *mean)
{
    /* Orthonormal basis rows by Gram-Schmidt on random vectors. */
    for (int j = 0; j < q; j++) {
        double *b = basis + (size_t)j * d;
        for (int a = 0; a < d; a++)
            b[a] = tu_gauss(&seed);
        for (int i = 0; i < j; i++) {
            double dot = 0;
            for (int a = 0; a < d; a++)
                dot += b[a] * basis[(size_t)i * d + a];
            for (int a = 0; a < d; a++)
                b[a] -= dot * basis[(size_t)i * d + a];
        }
        double nn = 0;
        for (int a = 0; a < d; a++)
            nn += b[a] * b[a];
        for (int a = 0; a < d; a++)
            b[a] /= sqrt(nn);
    }
    for (int a = 0; a < d; a++)
        mean[a] = a * 0.1;
    double *X = malloc(sizeof *X * (size_t)n * d);
    for (int i = 0; i < n; i++)
        for (int a = 0; a < d; a++)
            X[(size_t)i * d + a] = mean[a] + noise * tu_gauss(&seed);
    /* The structured part: one latent per sample and direction. */
    for (int i = 0; i < n; i++)
        for (int j = 0; j < q; j++) {
            double z = (q - j + 1.0) * tu_gauss(&seed);
            for (int a = 0; a < d; a++)
                X[(size_t)i * d + a] += z * basis[(size_t)j * d + a];
        }
    return X;
}

static void test_ppca_recovers_subspace(void **state)
{
    (void)state;
    int n = 2000, d = 12, q = 3;
    double basis[36], mean[12];
    double noise = 0.1;
    double *X = subspace_data(n, d, q, noise, 9, basis, mean);
    sf_ppca p;
    assert_int_equal(sf_ppca_alloc(&p, d, q, NULL), SF_OK);
    assert_int_equal(sf_ppca_fit(&p, X, n, NULL, (sf_var_floor){0, 0}, NULL), SF_OK);
    /* σ² matches the noise; the mean matches. */
    assert_true(fabs(p.sigma2 - noise * noise) < 0.15 * noise * noise);
    for (int a = 0; a < d; a++)
        assert_true(fabs(p.mean[a] - mean[a]) < 0.15);
    /* Every true basis vector lies in span(W): its residual after projecting
     * onto W's column space is small. */
    double G[9], coef[3];
    la_gemm(1, 0, q, q, d, 1.0, p.W, q, p.W, q, 0.0, G, q);
    la_cholesky(q, G);
    for (int j = 0; j < q; j++) {
        const double *b = basis + (size_t)j * d;
        la_gemv(1, d, q, 1.0, p.W, q, b, 0.0, coef);
        la_cholesky_solve(q, G, 1, coef);
        double res = 0;
        for (int a = 0; a < d; a++) {
            double proj = 0;
            for (int c = 0; c < q; c++)
                proj += p.W[a * q + c] * coef[c];
            res += (b[a] - proj) * (b[a] - proj);
        }
        assert_true(sqrt(res) < 0.02);
    }
    /* Weighted fit with all weights 2 equals the unweighted fit. */
    double *w = malloc(sizeof *w * n);
    for (int i = 0; i < n; i++)
        w[i] = 2.0;
    sf_ppca p2;
    sf_ppca_alloc(&p2, d, q, NULL);
    sf_ppca_fit(&p2, X, n, w, (sf_var_floor){0, 0}, NULL);
    assert_float_equal(p2.sigma2, p.sigma2, 1e-10);
    /* The log-density is that of N(µ, WWᵀ+σ²I) computed directly. */
    double C[144];
    la_gemm(0, 1, d, d, q, 1.0, p.W, q, p.W, q, 0.0, C, d);
    for (int a = 0; a < d; a++)
        C[a * d + a] += p.sigma2;
    la_cholesky(d, C);
    double y[12];
    for (int a = 0; a < d; a++)
        y[a] = X[a] - p.mean[a];
    la_cholesky_forward(d, C, y);
    double m = 0;
    for (int a = 0; a < d; a++)
        m += y[a] * y[a];
    double direct = -0.5 * (d * log(2 * PI) + la_cholesky_logdet(d, C) + m);
    assert_float_equal(sf_ppca_log_density(&p, X), direct, 1e-9);
    free(w);
    free(X);
    sf_ppca_free(&p);
    sf_ppca_free(&p2);
}

static void test_ppca_floor_sets_rank(void **state)
{
    (void)state;
    /* Exactly rank-2 data in 6-D: with q = 4 and a relative floor the extra
     * directions get zero columns, not amplified noise. */
    int n = 30, d = 6, q = 4;
    double basis[12], mean[6];
    double *X = subspace_data(n, d, 2, 0.0, 4, basis, mean);
    sf_ppca p;
    sf_ppca_alloc(&p, d, q, NULL);
    assert_int_equal(sf_ppca_fit(&p, X, n, NULL, (sf_var_floor){1e-12, 1e-9}, NULL), SF_OK);
    assert_int_equal(sf_ppca_rank(&p), 2);
    /* With q = d nothing is left for the noise: without a floor that is an
     * error, not a division by zero later. */
    sf_ppca full;
    sf_error err;
    sf_ppca_alloc(&full, d, d, NULL);
    assert_int_equal(sf_ppca_fit(&full, X, n, NULL, (sf_var_floor){0, 0}, &err), SF_ERR_NUMERIC);
    sf_ppca_free(&full);
    free(X);
    sf_ppca_free(&p);
}

static void test_mppca_em_monotone_and_complete(void **state)
{
    (void)state;
    /* Two clusters, each on its own 2-D subspace of R^9 (three "FPs"). */
    int per = 150, d = 9, q = 2, n = 2 * per;
    double b1[18], b2[18], m1[9], m2[9];
    double *A = subspace_data(per, d, q, 0.05, 1, b1, m1);
    double *B = subspace_data(per, d, q, 0.05, 2, b2, m2);
    double *X = malloc(sizeof *X * (size_t)n * d);
    memcpy(X, A, sizeof *X * (size_t)per * d);
    for (int i = 0; i < per * d; i++)
        X[(size_t)per * d + i] = B[i] + 25.0;
    sf_mppca m;
    trace t = {0};
    sf_mppca_opts o = {.k = 2, .q = q, .max_iter = 300, .tol = 1e-12,
                       .var_floor = {1e-6, 0}, .seed = 5, .progress = record,
                       .progress_ctx = &t};
    assert_int_equal(sf_mppca_alloc(&m, 2, d, q, NULL), SF_OK);
    double ll;
    assert_int_equal(sf_mppca_fit(&m, X, n, &o, &ll, NULL, NULL), SF_OK);
    assert_monotone(&t, 1e-10 * fabs(ll));
    assert_float_equal(m.weights[0], 0.5, 1e-6);
    double resp[2];
    sf_mppca_responsibilities(&m, X, resp);
    assert_float_equal(resp[0] + resp[1], 1.0, 1e-12);
    /* Complete a sample of the second cluster from FP 0 in full and FP 1 in
     * the front view: the right component is chosen, FP 1's depth and FP 2
     * come back close (noise level), the observed as given. */
    const double *x = X + (size_t)(per + 7) * d;
    sf_fp_obs obs[3] = {{.kind = SF_OBS_FULL, .value = {x[0], x[1], x[2]}},
                        {.kind = SF_OBS_VIEW, .value = {x[3], x[4]}},
                        {.kind = SF_OBS_NONE}};
    sf_view front;
    sf_view_named("front", &front, NULL);
    sf_completion_opts co = {.keep_observed = 1};
    double tt[9];
    int comp;
    assert_int_equal(sf_complete_pose(&m, obs, &front, &co, tt, &comp, NULL), SF_OK);
    sf_mppca_responsibilities(&m, x, resp);
    assert_true(resp[comp] > 0.99);
    for (int j = 0; j < 5; j++)
        assert_float_equal(tt[j], x[j], 1e-12);
    for (int j = 5; j < 9; j++)
        assert_true(fabs(tt[j] - x[j]) < 0.3);
    /* Without keep_observed the observed come back as the posterior mean:
     * close to, not equal to, what was given. */
    co.keep_observed = 0;
    assert_int_equal(sf_complete_pose(&m, obs, &front, &co, tt, &comp, NULL), SF_OK);
    assert_true(fabs(tt[0] - x[0]) < 0.3);
    /* Non-finite observations are refused. */
    obs[0].value[1] = NAN;
    sf_error err;
    assert_int_equal(sf_complete_pose(&m, obs, &front, &co, tt, &comp, &err), SF_ERR_INVALID);
    /* More components than samples is refused. */
    sf_mppca big;
    sf_mppca_alloc(&big, 5, d, q, NULL);
    o.k = 5;
    assert_int_equal(sf_mppca_fit(&big, X, 4, &o, NULL, NULL, NULL), SF_ERR_INVALID);
    sf_mppca_free(&big);
    free(A), free(B), free(X);
    sf_mppca_free(&m);
}

/* The small padded Cholesky (posing's solves) against LAPACK's: the same
 * factor, log-determinant and solution for every size from 1 to 40, the
 * padding columns left zero, and a matrix that is not positive definite
 * refused with the order of its failing minor. */
static void test_small_cholesky_matches_lapack(void **state)
{
    (void)state;
    unsigned seed = 11u;
    for (int n = 1; n <= 40; n++) {
        int ld = LA_SMALL_LD(n);
        assert_int_equal(ld % 4, 0);
        assert_true(ld >= n && ld < n + 4);
        double *B = malloc(sizeof *B * n * n), *A = malloc(sizeof *A * n * n);
        double *U = malloc(sizeof *U * n * ld), *x = malloc(sizeof *x * n), *y = malloc(sizeof *y * n);
        for (int i = 0; i < n * n; i++)
            B[i] = tu_gauss(&seed);
        for (int i = 0; i < n; i++) /* A = B Bᵀ + I: positive definite */
            for (int j = 0; j < n; j++) {
                double s = i == j;
                for (int k = 0; k < n; k++)
                    s += B[i * n + k] * B[j * n + k];
                A[i * n + j] = s;
            }
        for (int i = 0; i < n; i++)
            for (int j = 0; j < ld; j++) /* only the upper triangle is read */
                U[i * ld + j] = j >= n ? 0.0 : j >= i ? A[i * n + j] : NAN;
        assert_int_equal(la_small_cholesky(n, ld, U), 0);
        double *L = malloc(sizeof *L * n * n);
        memcpy(L, A, sizeof *L * n * n);
        assert_int_equal(la_cholesky(n, L), 0); /* lower: L = Uᵀ */
        for (int i = 0; i < n; i++) {
            for (int j = i; j < n; j++)
                assert_float_equal(U[i * ld + j], L[j * n + i], 1e-9 * (1.0 + fabs(L[j * n + i])));
            for (int j = n; j < ld; j++)
                assert_true(U[i * ld + j] == 0.0);
        }
        assert_float_equal(la_small_logdet(n, ld, U), la_cholesky_logdet(n, L), 1e-9 * n);
        for (int i = 0; i < n; i++)
            x[i] = y[i] = tu_gauss(&seed);
        la_small_solve(n, ld, U, x);
        for (int i = 0; i < n; i++) { /* A x = y */
            double s = 0.0;
            for (int j = 0; j < n; j++)
                s += A[i * n + j] * x[j];
            assert_float_equal(s, y[i], 1e-8 * (1.0 + fabs(y[i])));
        }
        /* Not positive definite: minor n fails (the last pivot negative). */
        for (int i = 0; i < n; i++)
            for (int j = 0; j < ld; j++)
                U[i * ld + j] = j >= n ? 0.0 : i == j ? (i + 1 < n ? 1.0 : -1.0) : 0.0;
        assert_int_equal(la_small_cholesky(n, ld, U), n);
        free(A), free(B), free(U), free(L), free(x), free(y);
    }
}

/* The packed panels' product: every entry of A lands where la_panels_index
 * says, and y = add + (float)(Σ A x) equals the column-order float sum bit
 * for bit, for row counts around the panel and group sizes. */
static void test_panels_gemv(void **state)
{
    (void)state;
    static const int rows_list[] = {1, 7, 8, 9, 31, 63, 64, 65, 100, 257, 1001};
    static const int cols_list[] = {1, 3, 29};
    unsigned seed = 5u;
    for (size_t a = 0; a < sizeof rows_list / sizeof *rows_list; a++)
        for (size_t b = 0; b < sizeof cols_list / sizeof *cols_list; b++) {
            int rows = rows_list[a], cols = cols_list[b];
            size_t size = la_panels_size(rows, cols);
            assert_true(size >= (size_t)rows * cols && size % LA_PANEL_ROWS == 0);
            float *A = malloc(sizeof *A * rows * cols), *P = calloc(size, sizeof *P), x[29];
            double *add = malloc(sizeof *add * rows), *y = malloc(sizeof *y * rows);
            char *seen = calloc(size, 1);
            for (int i = 0; i < rows; i++)
                for (int j = 0; j < cols; j++) {
                    size_t at = la_panels_index(cols, i, j);
                    assert_true(at < size);
                    assert_int_equal(seen[at], 0);
                    seen[at] = 1;
                    P[at] = A[i * cols + j] = (float)tu_gauss(&seed);
                }
            for (int j = 0; j < cols; j++)
                x[j] = (float)tu_gauss(&seed);
            for (int i = 0; i < rows; i++)
                add[i] = 10.0 * tu_gauss(&seed);
            la_panels_gemv(rows, cols, P, x, add, y);
            for (int i = 0; i < rows; i++) {
                float s = 0.0f;
                for (int j = 0; j < cols; j++)
                    s += x[j] * A[i * cols + j];
                assert_true(y[i] == add[i] + s);
            }
            free(A), free(P), free(add), free(y), free(seen);
        }
}

/* What the labelling adds per hypothesis (a precision built once, rows
 * prepared once, sums of two) equals what the completion adds directly:
 * the right-hand side bit for bit, the precision to rounding. */
static void test_obs_info_parts_add_up(void **state)
{
    (void)state;
    unsigned seed = 3u;
    int d = 3 * 7, q = 5, n = 40;
    double *X = malloc(sizeof *X * n * d);
    for (int i = 0; i < n * d; i++)
        X[i] = tu_gauss(&seed) * (1.0 + i % d);
    sf_ppca p;
    assert_int_equal(sf_ppca_alloc(&p, d, q, NULL), SF_OK);
    assert_int_equal(sf_ppca_fit(&p, X, n, NULL, (sf_var_floor){0}, NULL), SF_OK);
    sf_view v;
    const double right[3] = {0.6, 0.0, 0.8}, up[3] = {0.0, 1.0, 0.0};
    assert_int_equal(sf_view_from_axes(right, up, &v, NULL), SF_OK);
    sf_obs_info direct, parts, prec, sum;
    assert_int_equal(sf_obs_info_init(&direct, q, NULL), SF_OK);
    assert_int_equal(sf_obs_info_init(&parts, q, NULL), SF_OK);
    assert_int_equal(sf_obs_info_init(&sum, q, NULL), SF_OK);
    for (int fp = 0; fp < 7; fp += 2) {
        sf_fp_obs o = {.kind = SF_OBS_VIEW, .noise = 0.01, .value = {tu_gauss(&seed), tu_gauss(&seed)}};
        sf_obs_info_add_fp(&direct, &p, fp, &o, &v);
        sf_view_rows rows;
        assert_int_equal(sf_obs_info_init(&prec, q, NULL), SF_OK);
        assert_int_equal(sf_view_rows_init(&rows, &p, fp, 0.01, &v, NULL), SF_OK);
        sf_obs_info_add_fp_precision(&prec, &p, fp, &o, &v);
        sf_obs_info_add_precision(&parts, &prec);
        sf_obs_info_add_view_rhs(&parts, &rows, o.value);
        sf_obs_info_free(&prec);
        sf_view_rows_free(&rows);
    }
    for (int i = 0; i < q; i++) {
        for (int j = i; j < q; j++) /* summed in another order */
            assert_float_equal(direct.P[i * direct.ld + j], parts.P[i * parts.ld + j],
                               1e-12 * (1.0 + fabs(direct.P[i * direct.ld + j])));
        assert_true(direct.b[i] == parts.b[i]); /* the same arithmetic */
    }
    assert_true(direct.rr == parts.rr && direct.logdet == parts.logdet);
    assert_int_equal(direct.rows, parts.rows);
    sf_obs_info_sum(&sum, &direct, &parts);
    for (size_t i = 0; i < (size_t)q * sum.ld + q; i++) /* P, then b */
        assert_true(sum.P[i] == direct.P[i] + parts.P[i]);
    assert_true(sum.rr == direct.rr + parts.rr && sum.logdet == direct.logdet + parts.logdet &&
                sum.rows == direct.rows + parts.rows);
    double *work = malloc(sizeof *work * sf_obs_info_work(q)), maha, ll;
    assert_int_equal(sf_obs_info_solve(&sum, NULL, &maha, &ll, work), 0);
    assert_true(isfinite(maha) && maha >= 0.0 && isfinite(ll));
    free(work), free(X);
    sf_obs_info_free(&direct), sf_obs_info_free(&parts), sf_obs_info_free(&sum);
    sf_ppca_free(&p);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_kmeans_recovers_clusters),
        cmocka_unit_test(test_kmeans_no_empty_cluster),
        cmocka_unit_test(test_gmm_responsibilities_sum_to_one),
        cmocka_unit_test(test_gmm_em_monotone_with_floor),
        cmocka_unit_test(test_ppca_recovers_subspace),
        cmocka_unit_test(test_ppca_floor_sets_rank),
        cmocka_unit_test(test_mppca_em_monotone_and_complete),
        cmocka_unit_test(test_small_cholesky_matches_lapack),
        cmocka_unit_test(test_panels_gemv),
        cmocka_unit_test(test_obs_info_parts_add_up),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
