/* Thin wrappers over LAPACKE/CBLAS for the few dense operations training and
 * reconstruction need. Matrices are row-major double arrays. Each returns 0
 * on success and the LAPACK info code otherwise. */
#ifndef SF_LINALG_H
#define SF_LINALG_H

/* In-place Cholesky A = L Lᵀ (lower triangle holds L; upper is zeroed). */
int la_cholesky(int n, double *A);

/* The same three operations as plain loops, for the small (q ≤ ~64)
 * systems solved hundreds of times per posing request: there LAPACK's
 * per-column BLAS calls cost more than the arithmetic. Same layout and
 * results as la_cholesky / la_cholesky_forward / la_cholesky_solve. */
int la_small_cholesky(int n, double *A);
void la_small_forward(int n, const double *L, double *x);
void la_small_solve(int n, const double *L, double *x);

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

/* Single-precision y = A x + y for row-major A (rows×cols). */
void la_sgemv_add(int rows, int cols, const float *A, const float *x, float *y);

#endif
