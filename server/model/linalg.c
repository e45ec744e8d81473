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

int la_small_cholesky(int n, double *A)
{
    for (int j = 0; j < n; j++) {
        double *rj = A + (size_t)j * n;
        double d = rj[j];
        for (int k = 0; k < j; k++)
            d -= rj[k] * rj[k];
        if (!(d > 0.0))
            return j + 1; /* like dpotrf: the order of the failing minor */
        d = sqrt(d);
        rj[j] = d;
        for (int i = j + 1; i < n; i++) {
            double *ri = A + (size_t)i * n, s = ri[j];
            for (int k = 0; k < j; k++)
                s -= ri[k] * rj[k];
            ri[j] = s / d;
        }
        for (int k = j + 1; k < n; k++)
            rj[k] = 0.0;
    }
    return 0;
}

void la_small_forward(int n, const double *L, double *x)
{
    for (int i = 0; i < n; i++) {
        double s = x[i];
        for (int k = 0; k < i; k++)
            s -= L[(size_t)i * n + k] * x[k];
        x[i] = s / L[(size_t)i * n + i];
    }
}

void la_small_solve(int n, const double *L, double *x)
{
    la_small_forward(n, L, x);
    for (int i = n - 1; i >= 0; i--) {
        double s = x[i];
        for (int k = i + 1; k < n; k++)
            s -= L[(size_t)k * n + i] * x[k];
        x[i] = s / L[(size_t)i * n + i];
    }
}

void la_sgemv_add(int rows, int cols, const float *A, const float *x, float *y)
{
    cblas_sgemv(CblasRowMajor, CblasNoTrans, rows, cols, 1.0f, A, cols, x, 1, 1.0f, y, 1);
}
