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
    return la_small_logdet(n, n, L); /* the diagonal: the same in both triangles */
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
 * the trailing matrix is read and written once per panel. Rows are padded
 * to ld, a multiple of 4, and every loop runs from a multiple of 4 to ld:
 * whole vectors, no remainder loops. That also updates entries left of the
 * diagonal, which only ever hold scratch (the lower triangle is undefined
 * on return); each entry on or right of it gets exactly the arithmetic of
 * the plain algorithm. */
#define PANEL 4
LA_HOT int la_small_cholesky(int n, int ld, double *A)
{
    for (int jb = 0; jb < n; jb += PANEL) {
        int nb = n - jb < PANEL ? n - jb : PANEL, end = jb + nb;
        for (int t = 0; t < nb; t++) {
            int j = jb + t;
            double *rj = A + (size_t)j * ld, d = rj[j];
            if (!(d > 0.0))
                return j + 1; /* like dpotrf: the order of the failing minor */
            d = sqrt(d);
            la_v4 inv = LA_BC4(1.0 / d);
            for (int k = jb; k < ld; k += 4)
                LA_V4(rj + k) *= inv;
            rj[j] = d;
            for (int u = j + 1; u < end; u++) { /* the rest of the panel */
                double *ru = A + (size_t)u * ld;
                la_v4 f = LA_BC4(rj[u]);
                for (int k = jb; k < ld; k += 4)
                    LA_V4(ru + k) -= f * LA_V4(rj + k);
            }
        }
        if (nb == PANEL) {
            const double *r0 = A + (size_t)jb * ld, *r1 = r0 + ld, *r2 = r1 + ld, *r3 = r2 + ld;
            for (int i = end; i < n; i++) {
                double *ri = A + (size_t)i * ld;
                la_v4 l0 = LA_BC4(r0[i]), l1 = LA_BC4(r1[i]), l2 = LA_BC4(r2[i]), l3 = LA_BC4(r3[i]);
                for (int k = end; k < ld; k += 4)
                    LA_V4(ri + k) -= l0 * LA_V4(r0 + k) + l1 * LA_V4(r1 + k) +
                                     l2 * LA_V4(r2 + k) + l3 * LA_V4(r3 + k);
            }
        }
        /* (a last, narrower panel ends the matrix: nothing below it) */
    }
    return 0;
}

/* Uᵀ y = x: along the rows of U, an axpy per row. */
LA_HOT void la_small_forward(int n, int ld, const double *U, double *x)
{
    for (int k = 0; k < n; k++) {
        const double *restrict rk = U + (size_t)k * ld;
        double xk = x[k] /= rk[k];
        for (int i = k + 1; i < n; i++)
            x[i] -= rk[i] * xk;
    }
}

void la_small_solve(int n, int ld, const double *U, double *x)
{
    la_small_forward(n, ld, U, x);
    for (int i = n - 1; i >= 0; i--) {
        const double *ri = U + (size_t)i * ld;
        double s = x[i];
        for (int k = i + 1; k < n; k++)
            s -= ri[k] * x[k];
        x[i] = s / ri[i];
    }
}

double la_small_logdet(int n, int ld, const double *U)
{
    double s = 0.0;
    for (int i = 0; i < n; i++)
        s += log(U[(size_t)i * ld + i]);
    return 2.0 * s;
}

size_t la_panels_size(int rows, int cols)
{
    return (size_t)(rows + LA_PANEL_ROWS - 1) / LA_PANEL_ROWS * LA_PANEL_ROWS * cols;
}

size_t la_panels_index(int cols, int i, int j)
{
    return ((size_t)(i / LA_PANEL_ROWS) * cols + j) * LA_PANEL_ROWS + i % LA_PANEL_ROWS;
}

/* 8 floats: one AVX2 register (two SSE2 ones in the default build). */
typedef float la_v8f __attribute__((vector_size(32), aligned(4), may_alias));
#define LA_V8F(p) (*(la_v8f *)(p))
typedef float la_v4f __attribute__((vector_size(16), aligned(4), may_alias));
#define LA_V4F(p) (*(la_v4f *)(p))
#define LA_BC8F(x) ((la_v8f){(x), (x), (x), (x), (x), (x), (x), (x)})

/* Eight panels at a time: eight independent sums in flight, each a
 * broadcast-multiply-add per column straight from the packed matrix. */
#define LA_GROUP 8
LA_HOT void la_panels_gemv(int rows, int cols, const float *P, const float *x,
                           const double *add, double *y)
{
    enum { R = LA_PANEL_ROWS, G = LA_GROUP };
    int n_panels = (rows + R - 1) / R;
    float out[G * R];
    size_t stride = (size_t)cols * R;
    for (int p = 0; p < n_panels; p += G) {
        int group = n_panels - p < G ? n_panels - p : G;
        const float *a = P + (size_t)p * stride;
        if (group == G) {
            la_v8f s[G];
            for (int g = 0; g < G; g++)
                s[g] = LA_BC8F(0.0f);
            for (int j = 0; j < cols; j++) {
                la_v8f xj = LA_BC8F(x[j]);
                const float *aj = a + (size_t)j * R;
                for (int g = 0; g < G; g++)
                    s[g] += xj * LA_V8F(aj + g * stride);
            }
            for (int g = 0; g < G; g++)
                LA_V8F(out + g * R) = s[g];
        } else {
            for (int g = 0; g < group; g++) {
                la_v8f t = LA_BC8F(0.0f);
                for (int j = 0; j < cols; j++)
                    t += LA_BC8F(x[j]) * LA_V8F(a + g * stride + (size_t)j * R);
                LA_V8F(out + g * R) = t;
            }
        }
        int first = p * R, n = rows - first < group * R ? rows - first : group * R, i = 0;
        for (; i + 4 <= n; i += 4)
            LA_V4(y + first + i) = LA_V4(add + first + i) + __builtin_convertvector(LA_V4F(out + i), la_v4);
        for (; i < n; i++)
            y[first + i] = add[first + i] + out[i];
    }
}
