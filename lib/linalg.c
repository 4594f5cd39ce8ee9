/*
 * linalg.c — small dense linear algebra (see linalg.h for the contracts).
 *
 * Written for the sizes the PnP solver and the metrics need (3×3 … 12×12): simple, allocation-
 * free loops over fixed-size stack buffers, no VLAs. Accuracy, not asymptotic speed, is the
 * point: Jacobi methods are used for both the symmetric eigenproblem and the 3×3 SVD because
 * they compute small eigenvalues/singular values to high relative accuracy, which the EPnP
 * null-space extraction and the Procrustes step rely on.
 */
#include <float.h>
#include <math.h>
#include <string.h>

#include "linalg.h"

#define N_MAX CKP__LINALG_MAX_N

/* ---- symmetric eigen-decomposition (cyclic Jacobi) ------------------------------------------ */

/* The tangent t = tan(phi) of a Jacobi rotation: the smaller root of t² + 2·theta·t − 1 = 0
 * (1 / (2 theta) where theta² would overflow). */
static double jacobi_tangent(double theta)
{
    if (fabs(theta) > 1e150) return 0.5 / theta;
    return (theta >= 0.0 ? 1.0 : -1.0) / (fabs(theta) + sqrt(theta * theta + 1.0));
}

int ckp__sym_eig(double *a, int n, double *evals, double *evecs)
{
    if (!a || !evals || !evecs || n < 1 || n > N_MAX) return -1;
    for (int i = 0; i < n * n; ++i)
        if (!isfinite(a[i])) return -1;

    for (int i = 0; i < n; ++i)
        for (int j = 0; j < n; ++j)
            evecs[i * n + j] = (i == j) ? 1.0 : 0.0;

    /* Off-diagonal elements at or below tol no longer matter: the eigenvectors they would
     * rotate are then accurate to tol/gap, i.e. to working precision relative to ||A||. */
    double fro = 0.0;
    for (int i = 0; i < n * n; ++i)
        fro += a[i] * a[i];
    const double tol = 1e-18 * sqrt(fro);
    int converged = 0;
    for (int sweep = 0; sweep < 64 && !converged; ++sweep) {
        converged = 1;
        for (int p = 0; p < n; ++p) {
            for (int q = p + 1; q < n; ++q) {
                double apq = a[p * n + q];
                if (fabs(apq) <= tol) {
                    a[p * n + q] = a[q * n + p] = 0.0;
                    continue;
                }
                double app = a[p * n + p], aqq = a[q * n + q];
                /* After a few sweeps, drop elements that no longer change either diagonal entry
                 * in floating point: further rotations cannot improve the result. */
                if (sweep > 3 && fabs(app) + 100.0 * fabs(apq) == fabs(app) &&
                    fabs(aqq) + 100.0 * fabs(apq) == fabs(aqq)) {
                    a[p * n + q] = a[q * n + p] = 0.0;
                    continue;
                }
                converged = 0;
                const double t = jacobi_tangent((aqq - app) / (2.0 * apq));
                double c = 1.0 / sqrt(t * t + 1.0);
                double s = t * c;
                double tau = s / (1.0 + c);
                a[p * n + p] = app - t * apq;
                a[q * n + q] = aqq + t * apq;
                a[p * n + q] = a[q * n + p] = 0.0;
                for (int k = 0; k < n; ++k) {
                    if (k == p || k == q) continue;
                    double g = a[k * n + p], h = a[k * n + q];
                    double np = g - s * (h + g * tau);
                    double nq = h + s * (g - h * tau);
                    a[k * n + p] = a[p * n + k] = np;
                    a[k * n + q] = a[q * n + k] = nq;
                }
                for (int k = 0; k < n; ++k) {
                    double g = evecs[k * n + p], h = evecs[k * n + q];
                    evecs[k * n + p] = g - s * (h + g * tau);
                    evecs[k * n + q] = h + s * (g - h * tau);
                }
            }
        }
    }
    if (!converged) return -1;

    for (int i = 0; i < n; ++i)
        evals[i] = a[i * n + i];
    /* Selection sort, ascending, moving eigenvector columns along. */
    for (int i = 0; i < n - 1; ++i) {
        int m = i;
        for (int j = i + 1; j < n; ++j)
            if (evals[j] < evals[m]) m = j;
        if (m != i) {
            double tmp = evals[i];
            evals[i] = evals[m];
            evals[m] = tmp;
            for (int k = 0; k < n; ++k) {
                tmp = evecs[k * n + i];
                evecs[k * n + i] = evecs[k * n + m];
                evecs[k * n + m] = tmp;
            }
        }
    }
    return 0;
}

/* ---- 3×3 SVD (one-sided Jacobi) ---------------------------------------------------------- */

static void cross3(const double a[3], const double b[3], double c[3])
{
    c[0] = a[1] * b[2] - a[2] * b[1];
    c[1] = a[2] * b[0] - a[0] * b[2];
    c[2] = a[0] * b[1] - a[1] * b[0];
}

static double norm3(const double a[3])
{
    return sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
}

void ckp__svd3(const double a[9], double u[9], double s[3], double v[9])
{
    /* w holds the columns of A·V as they are orthogonalised: w[k][i] = (A·V)[i][k]. A is
     * scaled by its largest entry first so that no square or product can overflow/underflow. */
    double amax = 0.0;
    for (int i = 0; i < 9; ++i)
        amax = fmax(amax, fabs(a[i]));
    const double sc = (amax > 0.0 && isfinite(amax)) ? amax : 1.0;
    double w[3][3], vc[3][3];
    for (int k = 0; k < 3; ++k)
        for (int i = 0; i < 3; ++i) {
            w[k][i] = a[i * 3 + k] / sc;
            vc[k][i] = (i == k) ? 1.0 : 0.0;
        }
    static const int pairs[3][2] = {{0, 1}, {0, 2}, {1, 2}};
    for (int sweep = 0; sweep < 40; ++sweep) {
        int rotated = 0;
        for (int pi = 0; pi < 3; ++pi) {
            int p = pairs[pi][0], q = pairs[pi][1];
            double alpha = 0.0, beta = 0.0, gamma = 0.0;
            for (int i = 0; i < 3; ++i) {
                alpha += w[p][i] * w[p][i];
                beta += w[q][i] * w[q][i];
                gamma += w[p][i] * w[q][i];
            }
            if (gamma == 0.0 || fabs(gamma) <= 1e-15 * sqrt(alpha * beta)) continue;
            rotated = 1;
            const double t = jacobi_tangent((beta - alpha) / (2.0 * gamma));
            double c = 1.0 / sqrt(1.0 + t * t), sn = c * t;
            for (int i = 0; i < 3; ++i) {
                double wp = w[p][i], wq = w[q][i];
                w[p][i] = c * wp - sn * wq;
                w[q][i] = sn * wp + c * wq;
                double vp = vc[p][i], vq = vc[q][i];
                vc[p][i] = c * vp - sn * vq;
                vc[q][i] = sn * vp + c * vq;
            }
        }
        if (!rotated) break;
    }
    double sig[3];
    int ord[3] = {0, 1, 2};
    for (int k = 0; k < 3; ++k)
        sig[k] = norm3(w[k]);
    for (int i = 0; i < 2; ++i)
        for (int j = i + 1; j < 3; ++j)
            if (sig[ord[j]] > sig[ord[i]]) {
                int tmp = ord[i];
                ord[i] = ord[j];
                ord[j] = tmp;
            }
    double uc[3][3];
    int rank = 0;
    for (int k = 0; k < 3; ++k) {
        int o = ord[k];
        s[k] = sig[o] * sc;
        for (int i = 0; i < 3; ++i)
            v[i * 3 + k] = vc[o][i];
        if (sig[o] > 0.0 && sig[o] > sig[ord[0]] * 1e-150 && rank == k) {
            for (int i = 0; i < 3; ++i)
                uc[k][i] = w[o][i] / sig[o];
            ++rank;
        }
    }
    /* Complete U for rank-deficient A. */
    if (rank == 0) {
        for (int k = 0; k < 3; ++k)
            for (int i = 0; i < 3; ++i)
                uc[k][i] = (i == k) ? 1.0 : 0.0;
    } else if (rank == 1) {
        int m = 0;
        for (int i = 1; i < 3; ++i)
            if (fabs(uc[0][i]) < fabs(uc[0][m])) m = i;
        double e[3] = {0.0, 0.0, 0.0};
        e[m] = 1.0;
        double d = uc[0][m];
        for (int i = 0; i < 3; ++i)
            e[i] -= d * uc[0][i];
        double ne = norm3(e);
        for (int i = 0; i < 3; ++i)
            uc[1][i] = e[i] / ne;
        cross3(uc[0], uc[1], uc[2]);
    } else if (rank == 2) {
        cross3(uc[0], uc[1], uc[2]);
    }
    for (int k = 0; k < 3; ++k)
        for (int i = 0; i < 3; ++i)
            u[i * 3 + k] = uc[k][i];
}

/* ---- Cholesky ------------------------------------------------------------------------------ */

/* The Cholesky factor L of the SPD matrix a (n x n, row-major) into the lower triangle of l;
 * l may be a itself (each entry of a is read before it is overwritten). The upper triangle of
 * l is not touched. -1 when a pivot is not a finite positive number. */
static int cholesky(const double *a, int n, double *l)
{
    for (int j = 0; j < n; ++j) {
        double d = a[j * n + j];
        for (int k = 0; k < j; ++k)
            d -= l[j * n + k] * l[j * n + k];
        if (!(d > 0.0) || !isfinite(d)) return -1;
        const double ljj = sqrt(d);
        l[j * n + j] = ljj;
        for (int i = j + 1; i < n; ++i) {
            double x = a[i * n + j];
            for (int k = 0; k < j; ++k)
                x -= l[i * n + k] * l[j * n + k];
            l[i * n + j] = x / ljj;
        }
    }
    return 0;
}

/* b <- (L Lᵀ)⁻¹ b with L in the lower triangle of l; -1 when a result is not finite. */
static int cholesky_substitute(const double *l, int n, double *b)
{
    for (int i = 0; i < n; ++i) { /* L·y = b */
        double x = b[i];
        for (int k = 0; k < i; ++k)
            x -= l[i * n + k] * b[k];
        b[i] = x / l[i * n + i];
    }
    for (int i = n - 1; i >= 0; --i) { /* Lᵀ·x = y */
        double x = b[i];
        for (int k = i + 1; k < n; ++k)
            x -= l[k * n + i] * b[k];
        b[i] = x / l[i * n + i];
    }
    for (int i = 0; i < n; ++i)
        if (!isfinite(b[i])) return -1;
    return 0;
}

int ckp__cholesky_solve(double *a, int n, double *b)
{
    if (!a || !b || n < 1 || n > N_MAX) return -1;
    if (cholesky(a, n, a) != 0) return -1;
    return cholesky_substitute(a, n, b);
}

int ckp__spd_inverse(const double *a, int n, double *out)
{
    double l[N_MAX * N_MAX];
    if (!a || !out || n < 1 || n > N_MAX) return -1;
    if (cholesky(a, n, l) != 0) return -1;
    for (int col = 0; col < n; ++col) {
        double y[N_MAX];
        for (int i = 0; i < n; ++i)
            y[i] = i == col ? 1.0 : 0.0;
        if (cholesky_substitute(l, n, y) != 0) return -1;
        for (int i = 0; i < n; ++i)
            out[i * n + col] = y[i];
    }
    return 0;
}

/* ---- Householder QR least squares ----------------------------------------------------------- */

int ckp__lstsq(const double *a, int m, int n, const double *b, double *x)
{
    enum { M_MAX = 2 * N_MAX };
    double r[M_MAX * N_MAX];
    double y[M_MAX];
    if (!a || !b || !x || n < 1 || m < n || m > M_MAX || n > N_MAX) return -1;
    memcpy(r, a, sizeof(double) * (size_t)(m * n));
    memcpy(y, b, sizeof(double) * (size_t)m);
    double rmax = 0.0;
    for (int k = 0; k < n; ++k) {
        double nrm = 0.0;
        for (int i = k; i < m; ++i)
            nrm += r[i * n + k] * r[i * n + k];
        nrm = sqrt(nrm);
        if (!isfinite(nrm)) return -1;
        if (nrm == 0.0) return -1;
        double alpha = (r[k * n + k] > 0.0) ? -nrm : nrm;
        /* v = x − alpha·e1, stored in place of column k (below and on the diagonal). */
        double vk = r[k * n + k] - alpha;
        double vtv = vk * vk;
        for (int i = k + 1; i < m; ++i)
            vtv += r[i * n + k] * r[i * n + k];
        r[k * n + k] = vk;
        if (vtv > 0.0) {
            for (int j = k + 1; j < n; ++j) {
                double dot = 0.0;
                for (int i = k; i < m; ++i)
                    dot += r[i * n + k] * r[i * n + j];
                double f = 2.0 * dot / vtv;
                for (int i = k; i < m; ++i)
                    r[i * n + j] -= f * r[i * n + k];
            }
            double dot = 0.0;
            for (int i = k; i < m; ++i)
                dot += r[i * n + k] * y[i];
            double f = 2.0 * dot / vtv;
            for (int i = k; i < m; ++i)
                y[i] -= f * r[i * n + k];
        }
        r[k * n + k] = alpha; /* R_kk; the rest of column k is no longer needed */
        if (fabs(alpha) > rmax) rmax = fabs(alpha);
    }
    for (int k = 0; k < n; ++k)
        if (fabs(r[k * n + k]) <= 1e-12 * rmax) return -1;
    for (int i = n - 1; i >= 0; --i) {
        double s = y[i];
        for (int j = i + 1; j < n; ++j)
            s -= r[i * n + j] * x[j];
        x[i] = s / r[i * n + i];
        if (!isfinite(x[i])) return -1;
    }
    return 0;
}

/* ---- 3×3 helpers ---------------------------------------------------------------------------- */

double ckp__det3(const double a[9])
{
    return a[0] * (a[4] * a[8] - a[5] * a[7]) - a[1] * (a[3] * a[8] - a[5] * a[6]) +
           a[2] * (a[3] * a[7] - a[4] * a[6]);
}

int ckp__inv3(const double a[9], double out[9])
{
    double c[9];
    c[0] = a[4] * a[8] - a[5] * a[7];
    c[1] = a[2] * a[7] - a[1] * a[8];
    c[2] = a[1] * a[5] - a[2] * a[4];
    c[3] = a[5] * a[6] - a[3] * a[8];
    c[4] = a[0] * a[8] - a[2] * a[6];
    c[5] = a[2] * a[3] - a[0] * a[5];
    c[6] = a[3] * a[7] - a[4] * a[6];
    c[7] = a[1] * a[6] - a[0] * a[7];
    c[8] = a[0] * a[4] - a[1] * a[3];
    double det = a[0] * c[0] + a[1] * c[3] + a[2] * c[6];
    if (!(fabs(det) > 1e-300)) return -1;
    double id = 1.0 / det;
    for (int i = 0; i < 9; ++i) {
        out[i] = c[i] * id;
        if (!isfinite(out[i])) return -1;
    }
    return 0;
}

void ckp__mat3_mul(const double a[9], const double b[9], double c[9])
{
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j)
            c[i * 3 + j] = a[i * 3 + 0] * b[0 * 3 + j] + a[i * 3 + 1] * b[1 * 3 + j] +
                           a[i * 3 + 2] * b[2 * 3 + j];
}

void ckp__mat3_mul_bt(const double a[9], const double b[9], double c[9])
{
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j)
            c[i * 3 + j] = a[i * 3 + 0] * b[j * 3 + 0] + a[i * 3 + 1] * b[j * 3 + 1] +
                           a[i * 3 + 2] * b[j * 3 + 2];
}

/* ---- rotations ------------------------------------------------------------------------------- */

void ckp__rodrigues_to_mat(const double r[3], double rot[9])
{
    double th2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2];
    double th = sqrt(th2);
    double A, B; /* R = I + A·[r]x + B·[r]x² */
    if (th < 1e-6) {
        A = 1.0 - th2 / 6.0;
        B = 0.5 - th2 / 24.0;
    } else {
        A = sin(th) / th;
        B = (1.0 - cos(th)) / th2;
    }
    double x = r[0], y = r[1], z = r[2];
    /* [r]x² = r rᵀ − th²·I */
    rot[0] = 1.0 + B * (x * x - th2);
    rot[1] = -A * z + B * x * y;
    rot[2] = A * y + B * x * z;
    rot[3] = A * z + B * x * y;
    rot[4] = 1.0 + B * (y * y - th2);
    rot[5] = -A * x + B * y * z;
    rot[6] = -A * y + B * x * z;
    rot[7] = A * x + B * y * z;
    rot[8] = 1.0 + B * (z * z - th2);
}

void ckp__mat_to_rodrigues(const double rot[9], double r[3])
{
    /* w = vee(R − Rᵀ)/2 = sin(theta)·axis, c = cos(theta). */
    double w[3] = {0.5 * (rot[7] - rot[5]), 0.5 * (rot[2] - rot[6]), 0.5 * (rot[3] - rot[1])};
    double c = 0.5 * (rot[0] + rot[4] + rot[8] - 1.0);
    if (c > 1.0) c = 1.0;
    if (c < -1.0) c = -1.0;
    double sn = norm3(w);
    double th = atan2(sn, c);
    if (c > -0.9) {
        /* theta/sin(theta) is well conditioned away from pi. */
        double f = (sn < 1e-12) ? 1.0 + sn * sn / 6.0 : th / sn;
        r[0] = f * w[0];
        r[1] = f * w[1];
        r[2] = f * w[2];
        return;
    }
    /* Near pi: (R + Rᵀ)/2 − c·I = (1 − c)·a·aᵀ. Take the best-conditioned column. */
    double b[9];
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j)
            b[i * 3 + j] = 0.5 * (rot[i * 3 + j] + rot[j * 3 + i]) - (i == j ? c : 0.0);
    int m = 0;
    for (int i = 1; i < 3; ++i)
        if (b[i * 3 + i] > b[m * 3 + m]) m = i;
    double ax[3] = {b[0 * 3 + m], b[1 * 3 + m], b[2 * 3 + m]};
    double na = norm3(ax);
    if (!(na > 0.0)) {
        r[0] = r[1] = r[2] = 0.0;
        return;
    }
    for (int i = 0; i < 3; ++i)
        ax[i] /= na;
    if (ax[0] * w[0] + ax[1] * w[1] + ax[2] * w[2] < 0.0)
        for (int i = 0; i < 3; ++i)
            ax[i] = -ax[i];
    r[0] = th * ax[0];
    r[1] = th * ax[1];
    r[2] = th * ax[2];
}

void ckp__axis_angle_to_mat(const double axis[3], double angle, double rot[9])
{
    double n = norm3(axis);
    double d[3] = {axis[0] / n, axis[1] / n, axis[2] / n};
    double c = cos(angle), s = sin(angle), omc = 1.0 - c;
    /* R = cos·I + (1 − cos)·d·dᵀ + sin·[d]x */
    rot[0] = c + omc * d[0] * d[0];
    rot[1] = omc * d[0] * d[1] - s * d[2];
    rot[2] = omc * d[0] * d[2] + s * d[1];
    rot[3] = omc * d[1] * d[0] + s * d[2];
    rot[4] = c + omc * d[1] * d[1];
    rot[5] = omc * d[1] * d[2] - s * d[0];
    rot[6] = omc * d[2] * d[0] - s * d[1];
    rot[7] = omc * d[2] * d[1] + s * d[0];
    rot[8] = c + omc * d[2] * d[2];
}
