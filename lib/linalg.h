/*
 * linalg.h — small dense linear algebra for the geometry code (private, not installed).
 *
 * Everything is double precision, row-major, and works on caller-owned storage: no function
 * allocates, prints or keeps state, so all of them are reentrant. Sizes are small by design
 * (the PnP solver needs at most 12×12); each function states its cap, and the caps are checked.
 *
 * Return convention for the fallible ones: 0 on success, -1 on failure (bad size, singular or
 * not positive definite input, no convergence). Outputs are unspecified after a failure.
 *
 * tests/geometry/test_linalg.cpp checks every function against Eigen on random matrices.
 */
#ifndef CKP_LINALG_H
#define CKP_LINALG_H

#ifdef __cplusplus
extern "C" {
#endif

/* Largest n accepted by the n×n routines below. */
#define CKP__LINALG_MAX_N 16

/* Symmetric eigen-decomposition by the cyclic Jacobi method.
 * `a` (n×n, row-major, symmetric; only its values are read, the strict lower triangle is
 * assumed equal to the upper one) is destroyed. On success `evals` holds the n eigenvalues in
 * ascending order and column k of `evecs` (n×n row-major, evecs[i*n + k]) is a unit eigenvector
 * for evals[k]; the columns are orthonormal. 1 <= n <= CKP__LINALG_MAX_N. */
int ckp__sym_eig(double *a, int n, double *evals, double *evecs);

/* Singular value decomposition of a 3×3 matrix by one-sided (Hestenes) Jacobi:
 * A = U · diag(s) · Vᵀ with s[0] >= s[1] >= s[2] >= 0 and U, V orthogonal (det ±1). For a rank-
 * deficient A the missing columns of U are completed to an orthonormal basis. Never fails. */
void ckp__svd3(const double a[9], double u[9], double s[3], double v[9]);

/* Cholesky solve of A·x = b for symmetric positive definite A (n×n, destroyed: its lower
 * triangle receives L). `b` (n) is overwritten by x. Fails (-1) when a pivot is <= 0 or not
 * finite. 1 <= n <= CKP__LINALG_MAX_N. */
int ckp__cholesky_solve(double *a, int n, double *b);

/* Inverse of a symmetric positive definite A (n×n, not modified) into out (n×n) with one
 * Cholesky factorisation. Fails (-1) as ckp__cholesky_solve does. 1 <= n <= CKP__LINALG_MAX_N. */
int ckp__spd_inverse(const double *a, int n, double *out);

/* Least squares min ||A·x - b|| by Householder QR, A m×n row-major with m >= n (not modified),
 * b (m) not modified, x (n) written. Fails (-1) when A is numerically rank deficient: some
 * |R_kk| <= rcond · max_k |R_kk|, with rcond = 1e-12. 1 <= n <= m <= 2·CKP__LINALG_MAX_N. */
int ckp__lstsq(const double *a, int m, int n, const double *b, double *x);

/* 3×3 determinant. */
double ckp__det3(const double a[9]);

/* 3×3 inverse by the adjugate. Fails (-1) when |det| <= 1e-300 or the result is not finite. */
int ckp__inv3(const double a[9], double out[9]);

/* c = a·b for 3×3 matrices (c may not alias a or b). */
void ckp__mat3_mul(const double a[9], const double b[9], double c[9]);

/* c = a·bᵀ for 3×3 matrices (c may not alias a or b). */
void ckp__mat3_mul_bt(const double a[9], const double b[9], double c[9]);

/* Rodrigues: rotation vector r (axis · angle, radians) -> rotation matrix R (row-major).
 * Uses a Taylor expansion below 1e-6 rad, so tiny vectors stay accurate. */
void ckp__rodrigues_to_mat(const double r[3], double rot[9]);

/* Inverse Rodrigues: rotation matrix -> rotation vector with angle in [0, pi]. Stable near 0
 * and near pi (the axis comes from the symmetric part there). `rot` should be orthonormal. */
void ckp__mat_to_rodrigues(const double rot[9], double r[3]);

/* Rotation by `angle` radians about `axis` (normalised here; must be non-zero). Same matrix as
 * Rodrigues with r = angle·axis/|axis|. */
void ckp__axis_angle_to_mat(const double axis[3], double angle, double rot[9]);

#ifdef __cplusplus
}
#endif

#endif /* CKP_LINALG_H */
