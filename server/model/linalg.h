/* Thin wrappers over LAPACKE/CBLAS for the few dense operations training and
 * reconstruction need. Matrices are row-major double arrays. Each returns 0
 * on success and the LAPACK info code otherwise. */
#ifndef SF_LINALG_H
#define SF_LINALG_H

#include <stddef.h>

/* Small kernels run hundreds of times per posing request get a second
 * build for AVX2/FMA CPUs, chosen at load time (GCC function clones). */
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && !defined(__SANITIZE_ADDRESS__)
#define LA_HOT __attribute__((target_clones("arch=x86-64-v3", "default")))
#else
#define LA_HOT
#endif

/* In-place Cholesky A = L Lᵀ (lower triangle holds L; upper is zeroed). */
int la_cholesky(int n, double *A);

/* Cholesky for the small (q ≤ ~64) systems solved hundreds of times per
 * posing request, as plain loops: there LAPACK's per-column BLAS calls cost
 * more than the arithmetic. Unlike la_cholesky it factors A = UᵀU into the
 * upper triangle, so that every loop runs along a row. A is n×n with rows
 * ld = LA_SMALL_LD(n) apart (a multiple of 4) and zero in columns n..ld-1;
 * only its upper triangle is read, and its lower triangle is undefined on
 * return. la_small_forward solves Uᵀ y = x, la_small_solve A y = x, in
 * place; la_small_logdet gives log|A| from U. */
#define LA_SMALL_LD(n) (((n) + 3) & ~3)
/* 4 doubles: one AVX2 register (two SSE2 ones in the default build);
 * may_alias and aligned(8) make LA_V4(p) a plain unaligned load or store
 * of the doubles at p. Element-wise, so each entry gets the arithmetic
 * scalar code would give it. */
typedef double la_v4 __attribute__((vector_size(32), aligned(8), may_alias));
#define LA_V4(p) (*(la_v4 *)(p))
#define LA_BC4(x) ((la_v4){(x), (x), (x), (x)})
int la_small_cholesky(int n, int ld, double *A);
void la_small_forward(int n, int ld, const double *U, double *x);
void la_small_solve(int n, int ld, const double *U, double *x);
double la_small_logdet(int n, int ld, const double *U);

/* log|A| from its Cholesky factor L. */
double la_cholesky_logdet(int n, const double *L);

/* Solve A X = B (B is n×nrhs, overwritten by X) given A's Cholesky factor. */
int la_cholesky_solve(int n, const double *L, int nrhs, double *B);

/* y = L⁻¹ x, i.e. forward substitution with a Cholesky factor (in place). */
void la_cholesky_forward(int n, const double *L, double *x);

/* Symmetric eigen-decomposition: A is replaced by eigenvectors (as columns),
 * w by eigenvalues, both in descending order of eigenvalue. */
int la_sym_eig_desc(int n, double *A, double *w);

/* Thin SVD of the m×n matrix A (destroyed): A = U diag(s) Vt with
 * r = min(m, n) singular values in descending order; U is m×r, Vt is r×n.
 * U may be NULL when only s and Vt are wanted. */
int la_svd_thin(int m, int n, double *A, double *s, double *U, double *Vt);

/* C = alpha op(A) op(B) + beta C for row-major A (m×k after op), B (k×n). */
void la_gemm(int trans_a, int trans_b, int m, int n, int k, double alpha,
             const double *A, int lda, const double *B, int ldb, double beta,
             double *C, int ldc);

/* y = alpha op(A) x + beta y for row-major A (rows×cols before op). */
void la_gemv(int trans, int rows, int cols, double alpha, const double *A,
             int lda, const double *x, double beta, double *y);

/* A tall single-precision matrix packed in panels of LA_PANEL_ROWS rows,
 * each panel column by column (LA_PANEL_ROWS consecutive floats per
 * column), rows padded with zeros: the layout in which y = A x reads the
 * matrix once, in order, one vector per column. la_panels_size gives its
 * floats, la_panels_index where entry (i, j) goes; la_panels_gemv computes
 * y[i] = add[i] + (float)(Σ_j A_ij x_j), the sum in float in column order. */
#define LA_PANEL_ROWS 8
size_t la_panels_size(int rows, int cols);
size_t la_panels_index(int cols, int i, int j);
void la_panels_gemv(int rows, int cols, const float *P, const float *x,
                    const double *add, double *y);

#endif
