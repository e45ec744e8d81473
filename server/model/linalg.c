#include "linalg.h"

#include <cblas.h>
#include <lapacke.h>
#include <stdlib.h>
#include <math.h>
#include <string.h>

/* The row-major lower triangle of a symmetric matrix is the column-major
 * upper one: calling the column-major _work routines avoids LAPACKE's
 * transposed copy, which dominates for the small q×q systems of posing. */
int la_cholesky(int n, double *A)
{
    int info = LAPACKE_dpotrf_work(LAPACK_COL_MAJOR, 'U', n, A, n);
    if (info != 0)
        return info;
    for (int i = 0; i < n; i++)
        for (int j = i + 1; j < n; j++)
            A[i * n + j] = 0.0;
    return 0;
}

double la_cholesky_logdet(int n, const double *L)
{
    double s = 0.0;
    for (int i = 0; i < n; i++)
        s += log(L[i * n + i]);
    return 2.0 * s;
}

int la_cholesky_solve(int n, const double *L, int nrhs, double *B)
{
    if (nrhs == 1) /* a vector is the same in both layouts */
        return LAPACKE_dpotrs_work(LAPACK_COL_MAJOR, 'U', n, 1, L, n, B, n);
    return LAPACKE_dpotrs(LAPACK_ROW_MAJOR, 'L', n, nrhs, L, n, B, nrhs);
}

void la_cholesky_forward(int n, const double *L, double *x)
{
    cblas_dtrsv(CblasRowMajor, CblasLower, CblasNoTrans, CblasNonUnit, n, L, n,
                x, 1);
}

int la_sym_eig_desc(int n, double *A, double *w)
{
    int info = LAPACKE_dsyevd(LAPACK_ROW_MAJOR, 'V', 'L', n, A, n, w);
    if (info != 0)
        return info;
    /* LAPACK returns ascending order; reverse columns and values. */
    for (int a = 0, b = n - 1; a < b; a++, b--) {
        double t = w[a];
        w[a] = w[b];
        w[b] = t;
        for (int i = 0; i < n; i++) {
            t = A[i * n + a];
            A[i * n + a] = A[i * n + b];
            A[i * n + b] = t;
        }
    }
    return 0;
}

int la_svd_thin(int m, int n, double *A, double *s, double *U, double *Vt)
{
    int r = m < n ? m : n;
    double *u = U;
    if (!u && !(u = malloc(sizeof *u * (size_t)m * (size_t)r)))
        return -1;
    int info = LAPACKE_dgesdd(LAPACK_ROW_MAJOR, 'S', m, n, A, n, s, u, r, Vt, n);
    if (u != U)
        free(u);
    return info;
}

void la_gemm(int trans_a, int trans_b, int m, int n, int k, double alpha,
             const double *A, int lda, const double *B, int ldb, double beta,
             double *C, int ldc)
{
    cblas_dgemm(CblasRowMajor, trans_a ? CblasTrans : CblasNoTrans,
                trans_b ? CblasTrans : CblasNoTrans, m, n, k, alpha, A, lda, B,
                ldb, beta, C, ldc);
}

void la_gemv(int trans, int rows, int cols, double alpha, const double *A,
             int lda, const double *x, double beta, double *y)
{
    cblas_dgemv(CblasRowMajor, trans ? CblasTrans : CblasNoTrans, rows, cols,
                alpha, A, lda, x, 1, beta, y, 1);
}

/* Blocked right-looking Cholesky on the upper triangle, A = UᵀU: factor a
 * panel of 4 rows, then update the rows below it with all 4 at once. Every
 * inner loop runs along a row - a contiguous axpy that the compiler
 * vectorises (a dot-product reduction it may not reorder) - and each row of
 * the trailing matrix is read and written once per panel. Trailing rows are
 * updated from the panel's end rather than from the diagonal: more
 * arithmetic, but uniform vector loops; the lower triangle is zeroed at the
 * end. */
#define PANEL 4
LA_HOT int la_small_cholesky(int n, double *A)
{
    for (int jb = 0; jb < n; jb += PANEL) {
        int nb = n - jb < PANEL ? n - jb : PANEL, end = jb + nb;
        for (int t = 0; t < nb; t++) {
            int j = jb + t;
            double *restrict rj = A + (size_t)j * n, d = rj[j];
            if (!(d > 0.0))
                return j + 1; /* like dpotrf: the order of the failing minor */
            d = sqrt(d);
            double inv = 1.0 / d;
            rj[j] = d;
            for (int k = j + 1; k < n; k++)
                rj[k] *= inv;
            for (int u = j + 1; u < end; u++) { /* the rest of the panel */
                double *restrict ru = A + (size_t)u * n, f = rj[u];
                for (int k = u; k < n; k++)
                    ru[k] -= f * rj[k];
            }
        }
        if (nb == PANEL) {
            const double *r0 = A + (size_t)jb * n, *r1 = r0 + n, *r2 = r1 + n, *r3 = r2 + n;
            for (int i = end; i < n; i++) {
                double *restrict ri = A + (size_t)i * n;
                double l0 = r0[i], l1 = r1[i], l2 = r2[i], l3 = r3[i];
                for (int k = end; k < n; k++)
                    ri[k] -= l0 * r0[k] + l1 * r1[k] + l2 * r2[k] + l3 * r3[k];
            }
        }
        /* (a last, narrower panel ends the matrix: nothing below it) */
    }
    for (int i = 1; i < n; i++)
        memset(A + (size_t)i * n, 0, sizeof *A * i);
    return 0;
}

/* Uᵀ y = x: along the rows of U, an axpy per row. */
LA_HOT void la_small_forward(int n, const double *U, double *x)
{
    for (int k = 0; k < n; k++) {
        const double *restrict rk = U + (size_t)k * n;
        double xk = x[k] /= rk[k];
        for (int i = k + 1; i < n; i++)
            x[i] -= rk[i] * xk;
    }
}

void la_small_solve(int n, const double *U, double *x)
{
    la_small_forward(n, U, x);
    for (int i = n - 1; i >= 0; i--) {
        const double *ri = U + (size_t)i * n;
        double s = x[i];
        for (int k = i + 1; k < n; k++)
            s -= ri[k] * x[k];
        x[i] = s / ri[i];
    }
}

void la_sgemv_add(int rows, int cols, const float *A, const float *x, float *y)
{
    cblas_sgemv(CblasRowMajor, CblasNoTrans, rows, cols, 1.0f, A, cols, x, 1, 1.0f, y, 1);
}
