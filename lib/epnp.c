/*
 * epnp.c — the EPnP solver (Lepetit, Moreno-Noguer, Fua, IJCV 2009) on a subset of the PnP
 * working set, for the RANSAC hypotheses and the final fits of ransac.c: ckp__epnp_solve() and
 * its steps, the Gauss-Newton refinement of the betas and the Procrustes pose. It allocates
 * nothing. As implemented here:
 *
 *   - control points: the centroid c0 of the points used plus c0 + k_j·v_j along the principal
 *     axes v_j (k_j = RMS extent along v_j), so the barycentric coordinates are simply
 *     a_j = (p − c0)·v_j / k_j and a_0 = 1 − Σ a_j, well conditioned for any cloud shape;
 *   - planar clouds (σ3/σ1 < 1e-3) use three control points (9 unknowns), others four (12);
 *   - the camera-frame control points lie in the null space of M (2 rows per point). "Full"
 *     mode takes the eigenvectors of the (3nc)×(3nc) MᵀM with the smallest eigenvalues.
 *     "Reduced" mode, used for the 5-point RANSAC hypotheses, eliminates the x and y
 *     coordinates of the control points exactly (they are linear least-squares functions of
 *     the z coordinates), leaving an nc×nc eigenproblem: identical null space for exact data
 *     and for minimal samples, about 20× cheaper;
 *   - β-solutions N = 1 … 4 (planar: 1 … 3) from the linearised distance constraints, each
 *     refined by Gauss-Newton on all betas (N = 1 is skipped for 5-point samples, whose null
 *     space is 2-D); the control points in the camera frame then give R, t by Procrustes
 *     (Horn's quaternion solution, SVD as the fallback). Because the control points are
 *     centred on the points' centroid and aligned with their principal axes, the Procrustes
 *     problem over all points reduces exactly to one over the control points (see epnp_pose());
 *   - the candidate with the lowest pixel reprojection error over the points used wins.
 */
#include <math.h>
#include <string.h>

#include "linalg.h"
#include "pnp_internal.h"

#define PLANAR_RATIO 1e-3 /* σ3/σ1 below this: planar EPnP */
#define GN_ITERS 5

/* ============================================================================================
 * EPnP building blocks
 * ========================================================================================== */

typedef struct epnp_sys {
    int nc;            /* control points: 4, or 3 for a planar subset                       */
    int npairs;        /* 6 or 3                                                            */
    double cw[4][3];   /* control points, normalised model frame                            */
    double kv[4][12];  /* null-space basis, ascending eigenvalue; entry 3j+d = coord d of c_j */
    double rho[6];     /* squared control-point distances                                   */
    double D[6][4][4]; /* per pair: dot products of the kernel-vector differences          */
} epnp_sys;

static const int k_pairs4[6][2] = {{0, 1}, {0, 2}, {0, 3}, {1, 2}, {1, 3}, {2, 3}};
static const int k_pairs3[3][2] = {{0, 1}, {0, 2}, {1, 2}};

/* 4×4 SPD solve by LDLᵀ, written out (a is row-major, only the lower triangle is read):
 * four divisions, no square roots. Returns 0, or -1 when a pivot is not positive. */
static int solve_spd4(const double a[16], double b[4])
{
    double d0 = a[0];
    if (!(d0 > 0.0)) return -1;
    double i0 = 1.0 / d0;
    double l10 = a[4] * i0, l20 = a[8] * i0, l30 = a[12] * i0;
    double d1 = a[5] - l10 * l10 * d0;
    if (!(d1 > 0.0)) return -1;
    double i1 = 1.0 / d1;
    double l21 = (a[9] - l20 * l10 * d0) * i1, l31 = (a[13] - l30 * l10 * d0) * i1;
    double d2 = a[10] - l20 * l20 * d0 - l21 * l21 * d1;
    if (!(d2 > 0.0)) return -1;
    double i2 = 1.0 / d2;
    double l32 = (a[14] - l30 * l20 * d0 - l31 * l21 * d1) * i2;
    double d3 = a[15] - l30 * l30 * d0 - l31 * l31 * d1 - l32 * l32 * d2;
    if (!(d3 > 0.0)) return -1;
    double i3 = 1.0 / d3;
    double y0 = b[0];
    double y1 = b[1] - l10 * y0;
    double y2 = b[2] - l20 * y0 - l21 * y1;
    double y3 = b[3] - l30 * y0 - l31 * y1 - l32 * y2;
    b[3] = y3 * i3;
    b[2] = y2 * i2 - l32 * b[3];
    b[1] = y1 * i1 - l21 * b[2] - l31 * b[3];
    b[0] = y0 * i0 - l10 * b[1] - l20 * b[2] - l30 * b[3];
    return (isfinite(b[0]) && isfinite(b[1]) && isfinite(b[2]) && isfinite(b[3])) ? 0 : -1;
}

/* Gauss-Newton on the betas: minimise Σ_p (βᵀ D_p β − ρ_p)². Always 4 betas: for a planar
 * system the 4th row/column of every D_p is zero, its Jacobian column vanishes and the small
 * diagonal loading keeps the 4th step exactly 0. */
static void epnp_gauss_newton(const epnp_sys *s, double beta[4])
{
    for (int it = 0; it < GN_ITERS; ++it) {
        /* Straight-line accumulation of the 10 distinct entries of Σ db·dbᵀ and of Σ db·r. */
        double a00 = 0, a01 = 0, a02 = 0, a03 = 0, a11 = 0, a12 = 0, a13 = 0, a22 = 0, a23 = 0,
               a33 = 0, g0 = 0, g1 = 0, g2 = 0, g3 = 0;
        const double b0 = beta[0], b1 = beta[1], b2 = beta[2], b3 = beta[3];
        for (int p = 0; p < s->npairs; ++p) {
            const double(*D)[4] = s->D[p];
            double d0 = D[0][0] * b0 + D[0][1] * b1 + D[0][2] * b2 + D[0][3] * b3;
            double d1 = D[1][0] * b0 + D[1][1] * b1 + D[1][2] * b2 + D[1][3] * b3;
            double d2 = D[2][0] * b0 + D[2][1] * b1 + D[2][2] * b2 + D[2][3] * b3;
            double d3 = D[3][0] * b0 + D[3][1] * b1 + D[3][2] * b2 + D[3][3] * b3;
            double r = b0 * d0 + b1 * d1 + b2 * d2 + b3 * d3 - s->rho[p];
            a00 += d0 * d0;
            a01 += d0 * d1;
            a02 += d0 * d2;
            a03 += d0 * d3;
            a11 += d1 * d1;
            a12 += d1 * d2;
            a13 += d1 * d3;
            a22 += d2 * d2;
            a23 += d2 * d3;
            a33 += d3 * d3;
            g0 += d0 * r;
            g1 += d1 * r;
            g2 += d2 * r;
            g3 += d3 * r;
        }
        /* J = 2·db: JᵀJ = 4·Σ db dbᵀ, Jᵀr = 2·Σ db r, so δ solves (Σ db dbᵀ)·δ = −½ Σ db r. */
        double tr = a00 + a11 + a22 + a33;
        if (!(tr > 0.0) || !isfinite(tr)) return;
        double eps = 1e-12 * tr;
        double jtj[16] = {a00 + eps, a01, a02,       a03, a01, a11 + eps, a12, a13,
                          a02,       a12, a22 + eps, a23, a03, a13,       a23, a33 + eps};
        double jtr[4] = {-0.5 * g0, -0.5 * g1, -0.5 * g2, -0.5 * g3};
        if (solve_spd4(jtj, jtr) != 0) return;
        double step = 0.0, bn = 0.0;
        for (int q = 0; q < 4; ++q) {
            beta[q] += jtr[q];
            step += jtr[q] * jtr[q];
            bn += beta[q] * beta[q];
        }
        if (step <= 1e-16 * bn) return; /* 1e-8 relative: far below any pixel effect */
    }
}

/* Rotation maximising tr(Rᵀ·H) (orthogonal Procrustes, det R = +1).
 *
 * Fast path (Horn's unit quaternions): the optimal rotation is the quaternion eigenvector of the
 * largest eigenvalue of a traceless symmetric 4×4 matrix N built from H. That eigenvalue is the
 * largest root of det(N − λI) = λ⁴ + c2·λ² + c1·λ + c0 and is found by Newton's method started
 * above it (λ <= √3·||H||_F; the quartic is convex there, so the iteration decreases
 * monotonically onto the root). The eigenvector is the largest column of adj(N − λI).
 * When that column is tiny (the top eigenvalue is nearly repeated: H of rank <= 1, or a
 * reflection-like H) the SVD solution R = U·diag(1, 1, ±1)·Vᵀ is used instead. */
static double det3_rows(const double *r0, const double *r1, const double *r2)
{
    return r0[0] * (r1[1] * r2[2] - r1[2] * r2[1]) - r0[1] * (r1[0] * r2[2] - r1[2] * r2[0]) +
           r0[2] * (r1[0] * r2[1] - r1[1] * r2[0]);
}

/* Declared in pnp_internal.h (also the polar factor of ransac.c's LM updates). */
void ckp__pnp_svd_rotation(const double H[9], double R[9])
{
    double U[9], S[3], V[9];
    ckp__svd3(H, U, S, V);
    ckp__mat3_mul_bt(U, V, R);
    if (ckp__det3(R) < 0.0) {
        for (int r = 0; r < 3; ++r)
            U[r * 3 + 2] = -U[r * 3 + 2];
        ckp__mat3_mul_bt(U, V, R);
    }
}

static void procrustes_rotation(const double H[9], double R[9])
{
    /* S[x][y] = H[y][x]: Horn's sums Σ b_x·a_y (b: model side, a: camera side). */
    const double sxx = H[0], sxy = H[3], sxz = H[6], syx = H[1], syy = H[4], syz = H[7], szx = H[2],
                 szy = H[5], szz = H[8];
    double N[4][4] = {
        {sxx + syy + szz, syz - szy, szx - sxz, sxy - syx},
        {syz - szy, sxx - syy - szz, sxy + syx, szx + sxz},
        {szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy},
        {sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz},
    };
    double f2 = 0.0;
    for (int i = 0; i < 9; ++i)
        f2 += H[i] * H[i];
    if (!(f2 > 0.0)) {
        ckp__pnp_svd_rotation(H, R);
        return;
    }
    /* Characteristic polynomial of the traceless N: c2 = −2·||H||², c1 = −8·det(H), c0 = det(N). */
    const double c2 = -2.0 * f2, c1 = -8.0 * ckp__det3(H);
    double m01 = N[2][0] * N[3][1] - N[2][1] * N[3][0], m02 = N[2][0] * N[3][2] - N[2][2] * N[3][0],
           m03 = N[2][0] * N[3][3] - N[2][3] * N[3][0], m12 = N[2][1] * N[3][2] - N[2][2] * N[3][1],
           m13 = N[2][1] * N[3][3] - N[2][3] * N[3][1], m23 = N[2][2] * N[3][3] - N[2][3] * N[3][2];
    const double c0 = N[0][0] * (N[1][1] * m23 - N[1][2] * m13 + N[1][3] * m12) -
                      N[0][1] * (N[1][0] * m23 - N[1][2] * m03 + N[1][3] * m02) +
                      N[0][2] * (N[1][0] * m13 - N[1][1] * m03 + N[1][3] * m01) -
                      N[0][3] * (N[1][0] * m12 - N[1][1] * m02 + N[1][2] * m01);
    double lam = sqrt(3.0 * f2);
    for (int it = 0; it < 50; ++it) {
        double l2 = lam * lam;
        double pv = (l2 + c2) * l2 + c1 * lam + c0;
        double dp = 4.0 * l2 * lam + 2.0 * c2 * lam + c1;
        if (!(dp > 0.0)) break;
        double step = pv / dp;
        lam -= step;
        if (fabs(step) <= 1e-15 * fabs(lam)) break;
    }
    for (int i = 0; i < 4; ++i)
        N[i][i] -= lam;
    /* Columns of adj(N − λI): column j, entry i = (−1)^(i+j)·minor(j, i). Keep the largest. */
    double q[4] = {0, 0, 0, 0}, best = 0.0;
    for (int j = 0; j < 4; ++j) {
        int rows[3], rr = 0;
        for (int r = 0; r < 4; ++r)
            if (r != j) rows[rr++] = r;
        double col[4], nrm = 0.0;
        for (int i = 0; i < 4; ++i) {
            double sub[3][3];
            for (int r = 0; r < 3; ++r) {
                int cc = 0;
                for (int c = 0; c < 4; ++c)
                    if (c != i) sub[r][cc++] = N[rows[r]][c];
            }
            double mnr = det3_rows(sub[0], sub[1], sub[2]);
            col[i] = ((i + j) % 2 ? -mnr : mnr);
            nrm += col[i] * col[i];
        }
        if (nrm > best) {
            best = nrm;
            memcpy(q, col, sizeof q);
        }
    }
    /* The adjugate of a rank-3 matrix has entries of order λ-gap·||H||²; below that scale the
     * top eigenvalue is (nearly) repeated and the quaternion is ill-defined. */
    if (!(best > 1e-20 * f2 * f2 * f2) || !isfinite(best)) {
        ckp__pnp_svd_rotation(H, R);
        return;
    }
    double in = 1.0 / sqrt(best);
    double w = q[0] * in, x = q[1] * in, y = q[2] * in, z = q[3] * in;
    R[0] = w * w + x * x - y * y - z * z;
    R[1] = 2.0 * (x * y - w * z);
    R[2] = 2.0 * (x * z + w * y);
    R[3] = 2.0 * (x * y + w * z);
    R[4] = w * w - x * x + y * y - z * z;
    R[5] = 2.0 * (y * z - w * x);
    R[6] = 2.0 * (x * z - w * y);
    R[7] = 2.0 * (y * z + w * x);
    R[8] = w * w - x * x - y * y + z * z;
}

/* Pose from betas: camera-frame control points c_j = Σ β_k kv_k[j], then Procrustes.
 * With the control points centred on the points' centroid (a_0 mean 1, a_j mean 0) and
 * Σ_i a_ij (p_i − c0) = n·(cw_j − c0), the point-wise cross-covariance equals
 * n·Σ_j (cc_j − cc_0)(cw_j − cw_0)ᵀ, so only the control points are needed. */
static int epnp_pose(const epnp_sys *s, const double beta[4], double R[9], double t[3])
{
    double cc[4][3];
    for (int j = 0; j < s->nc; ++j)
        for (int d = 0; d < 3; ++d) {
            double v = 0.0;
            for (int k = 0; k < s->nc; ++k)
                v += beta[k] * s->kv[k][3 * j + d];
            cc[j][d] = v;
        }
    if (cc[0][2] < 0.0) /* the centroid must be in front of the camera */
        for (int j = 0; j < s->nc; ++j)
            for (int d = 0; d < 3; ++d)
                cc[j][d] = -cc[j][d];
    double H[9] = {0};
    for (int j = 1; j < s->nc; ++j) {
        double a[3], b[3];
        for (int d = 0; d < 3; ++d) {
            a[d] = cc[j][d] - cc[0][d];
            b[d] = s->cw[j][d] - s->cw[0][d];
        }
        for (int r = 0; r < 3; ++r)
            for (int q = 0; q < 3; ++q)
                H[r * 3 + q] += a[r] * b[q];
    }
    double hn = 0.0;
    for (int i = 0; i < 9; ++i) {
        if (!isfinite(H[i])) return -1;
        hn += H[i] * H[i];
    }
    if (!(hn > 0.0)) return -1;
    procrustes_rotation(H, R);
    for (int d = 0; d < 3; ++d)
        t[d] = cc[0][d] - (R[d * 3 + 0] * s->cw[0][0] + R[d * 3 + 1] * s->cw[0][1] +
                           R[d * 3 + 2] * s->cw[0][2]);
    for (int i = 0; i < 9; ++i)
        if (!isfinite(R[i])) return -1;
    return (isfinite(t[0]) && isfinite(t[1]) && isfinite(t[2])) ? 0 : -1;
}

/* Eigenvectors (columns of ev, ascending eigenvalue) of a 4×4 PSD matrix of rank <= 2 — the
 * eliminated EPnP system of a 5-point non-planar sample, whose null space is exactly 2-D (M is
 * 10×12). The range is spanned by two pivoted Gram-Schmidt columns of Q; its 2×2 projection is
 * diagonalised by one Jacobi rotation; the null space is the orthogonal complement. Returns -1
 * (use the general solver) when the range is not clearly 2-D. */
static int rank2_eig4(const double Q[16], double ev[16])
{
    double cn[4];
    int j1 = 0;
    for (int j = 0; j < 4; ++j) {
        cn[j] = Q[j] * Q[j] + Q[4 + j] * Q[4 + j] + Q[8 + j] * Q[8 + j] + Q[12 + j] * Q[12 + j];
        if (cn[j] > cn[j1]) j1 = j;
    }
    if (!(cn[j1] > 0.0) || !isfinite(cn[j1])) return -1;
    double u1[4], u2[4], in1 = 1.0 / sqrt(cn[j1]);
    for (int i = 0; i < 4; ++i)
        u1[i] = Q[i * 4 + j1] * in1;
    double best = -1.0;
    for (int j = 0; j < 4; ++j) {
        if (j == j1) continue;
        double c[4], d = 0.0, nrm = 0.0;
        for (int i = 0; i < 4; ++i)
            d += u1[i] * Q[i * 4 + j];
        for (int i = 0; i < 4; ++i) {
            c[i] = Q[i * 4 + j] - d * u1[i];
            nrm += c[i] * c[i];
        }
        if (nrm > best) {
            best = nrm;
            memcpy(u2, c, sizeof c);
        }
    }
    if (!(best > 1e-16 * cn[j1])) return -1; /* second direction lost in rounding */
    double in2 = 1.0 / sqrt(best);
    for (int i = 0; i < 4; ++i)
        u2[i] *= in2;
    /* B = [u1 u2]ᵀ·Q·[u1 u2] */
    double qu1[4], qu2[4];
    for (int i = 0; i < 4; ++i) {
        qu1[i] =
            Q[i * 4] * u1[0] + Q[i * 4 + 1] * u1[1] + Q[i * 4 + 2] * u1[2] + Q[i * 4 + 3] * u1[3];
        qu2[i] =
            Q[i * 4] * u2[0] + Q[i * 4 + 1] * u2[1] + Q[i * 4 + 2] * u2[2] + Q[i * 4 + 3] * u2[3];
    }
    double b11 = 0, b12 = 0, b22 = 0;
    for (int i = 0; i < 4; ++i) {
        b11 += u1[i] * qu1[i];
        b12 += u1[i] * qu2[i];
        b22 += u2[i] * qu2[i];
    }
    /* One Jacobi rotation diagonalises B: (c, s) with t = tan φ the smaller root. */
    double c = 1.0, sn = 0.0;
    if (b12 != 0.0) {
        double theta = (b22 - b11) / (2.0 * b12);
        double t = (theta >= 0.0 ? 1.0 : -1.0) / (fabs(theta) + sqrt(theta * theta + 1.0));
        c = 1.0 / sqrt(t * t + 1.0);
        sn = t * c;
    }
    double l1 = b11 - (b12 != 0.0 ? (sn / c) * b12 : 0.0),
           l2 = b22 + (b12 != 0.0 ? (sn / c) * b12 : 0.0);
    double e_a[4], e_b[4]; /* eigenvectors for l1 and l2 */
    for (int i = 0; i < 4; ++i) {
        e_a[i] = c * u1[i] - sn * u2[i];
        e_b[i] = sn * u1[i] + c * u2[i];
    }
    const double *small = (l1 <= l2) ? e_a : e_b, *large = (l1 <= l2) ? e_b : e_a;
    /* Null space: the two standard basis vectors with the largest residual against the range,
     * orthonormalised. */
    double nul[2][4];
    int have = 0;
    double res[4];
    for (int e = 0; e < 4; ++e)
        res[e] = 1.0 - u1[e] * u1[e] - u2[e] * u2[e];
    for (int pick = 0; pick < 2; ++pick) {
        int be = -1;
        double bn = 0.0, bv[4] = {0, 0, 0, 0};
        for (int e = 0; e < 4; ++e) {
            if (res[e] <= bn) continue;
            double v[4] = {0, 0, 0, 0};
            v[e] = 1.0;
            const double *basis[3] = {u1, u2, have ? nul[0] : NULL};
            for (int q = 0; q < 2 + have; ++q) {
                double d = v[0] * basis[q][0] + v[1] * basis[q][1] + v[2] * basis[q][2] +
                           v[3] * basis[q][3];
                for (int i = 0; i < 4; ++i)
                    v[i] -= d * basis[q][i];
            }
            double nn = v[0] * v[0] + v[1] * v[1] + v[2] * v[2] + v[3] * v[3];
            if (nn > bn) {
                bn = nn;
                be = e;
                memcpy(bv, v, sizeof v);
            }
        }
        if (be < 0 || !(bn > 1e-6)) return -1;
        double inn = 1.0 / sqrt(bn);
        for (int i = 0; i < 4; ++i)
            nul[have][i] = bv[i] * inn;
        res[be] = 0.0;
        ++have;
    }
    for (int i = 0; i < 4; ++i) {
        ev[i * 4 + 0] = nul[0][i];
        ev[i * 4 + 1] = nul[1][i];
        ev[i * 4 + 2] = small[i];
        ev[i * 4 + 3] = large[i];
    }
    return 0;
}

/* Least squares L·x ≈ rho (m×nu, m <= 6, nu <= 6) through the normal equations: these systems
 * only seed Gauss-Newton, so the squared condition number is harmless; a rank-deficient L
 * fails the Cholesky factorisation and the candidate is skipped. */
static int beta_lsq(const double *L, int m, int nu, const double *rho, double *x)
{
    double a[36], b[6];
    for (int i = 0; i < nu; ++i) {
        double v = 0.0;
        for (int p = 0; p < m; ++p)
            v += L[p * nu + i] * rho[p];
        b[i] = v;
        for (int j = i; j < nu; ++j) {
            double w = 0.0;
            for (int p = 0; p < m; ++p)
                w += L[p * nu + i] * L[p * nu + j];
            a[i * nu + j] = a[j * nu + i] = w;
        }
    }
    double tr = 0.0;
    for (int i = 0; i < nu; ++i)
        tr += a[i * nu + i];
    for (int i = 0; i < nu; ++i)
        a[i * nu + i] += 1e-14 * tr;
    if (ckp__cholesky_solve(a, nu, b) != 0) return -1;
    memcpy(x, b, sizeof(double) * (size_t)nu);
    return 0;
}

/* ============================================================================================
 * The solver, one function per step
 * ========================================================================================== */

/* The subset's centroid and principal axes (unit vectors, largest extent first) with the RMS
 * extent along each: the frame of the control points and of the barycentric coordinates. */
typedef struct epnp_frame {
    double c0[3];
    double axis[3][3];
    double ext[3];
} epnp_frame;

/* The four nc×nc moment matrices of the barycentric coordinates a (the blocks of MᵀM):
 * S = Σ a aᵀ, Bx = Σ x·a aᵀ, By = Σ y·a aᵀ, W = Σ (x² + y²)·a aᵀ. */
typedef struct epnp_moments {
    double S[16], Bx[16], By[16], W[16];
} epnp_moments;

/* 1. Control points: centroid and principal axes of the subset; planar (3 control points) when
 *    σ3/σ1 < PLANAR_RATIO. Sets s->nc, s->npairs, s->cw. Returns -1 for a subset of rank <= 1
 *    or a failed eigen-decomposition. */
static int epnp_control_points(const ckp__pnp_ctx *c, const int32_t *sel, int32_t k, epnp_sys *s,
                               epnp_frame *f)
{
    double *c0 = f->c0;
    c0[0] = c0[1] = c0[2] = 0.0;
    for (int32_t j = 0; j < k; ++j) {
        int32_t i = sel ? sel[j] : j;
        c0[0] += c->X[i];
        c0[1] += c->Y[i];
        c0[2] += c->Z[i];
    }
    for (int d = 0; d < 3; ++d)
        c0[d] /= k;
    double cov[9] = {0};
    for (int32_t j = 0; j < k; ++j) {
        int32_t i = sel ? sel[j] : j;
        double dx = c->X[i] - c0[0], dy = c->Y[i] - c0[1], dz = c->Z[i] - c0[2];
        ckp__cov3_add(cov, dx, dy, dz);
    }
    ckp__cov3_symmetrize(cov);
    double ev[3], evec[9];
    if (ckp__sym_eig(cov, 3, ev, evec) != 0) return -1;
    double l1 = fmax(ev[2], 0.0), l2 = fmax(ev[1], 0.0), l3 = fmax(ev[0], 0.0);
    if (!(l1 > 0.0) || !(l2 > CKP__PNP_DEGENERATE_RATIO * CKP__PNP_DEGENERATE_RATIO * l1))
        return -1;
    const int nc = (l3 < PLANAR_RATIO * PLANAR_RATIO * l1) ? 3 : 4;
    s->nc = nc;
    s->npairs = (nc == 4) ? 6 : 3;
    const double lam[3] = {l1, l2, l3};
    for (int a = 0; a < 3; ++a) {
        for (int d = 0; d < 3; ++d)
            f->axis[a][d] = evec[d * 3 + (2 - a)];
        f->ext[a] = sqrt(lam[a] / k);
    }
    for (int d = 0; d < 3; ++d)
        s->cw[0][d] = c0[d];
    for (int a = 0; a < nc - 1; ++a)
        for (int d = 0; d < 3; ++d)
            s->cw[a + 1][d] = c0[d] + f->ext[a] * f->axis[a][d];
    return 0;
}

/* 2. Barycentric coordinates of the subset's points, into c->alpha (4 per point):
 *    a_j = (p − c0)·v_j / k_j, a_0 = 1 − Σ a_j. */
static void epnp_barycentric(const ckp__pnp_ctx *c, const int32_t *sel, int32_t k, int nc,
                             const epnp_frame *f)
{
    for (int32_t j = 0; j < k; ++j) {
        int32_t i = sel ? sel[j] : j;
        double dx = c->X[i] - f->c0[0], dy = c->Y[i] - f->c0[1], dz = c->Z[i] - f->c0[2];
        double *al = c->alpha + 4 * (size_t)j;
        double sum = 0.0;
        for (int a = 0; a < nc - 1; ++a) {
            double v = (dx * f->axis[a][0] + dy * f->axis[a][1] + dz * f->axis[a][2]) / f->ext[a];
            al[a + 1] = v;
            sum += v;
        }
        al[0] = 1.0 - sum;
    }
}

/* 3. The M matrix, as the moment matrices that make up MᵀM (from c->alpha). */
static void epnp_moments_sum(const ckp__pnp_ctx *c, const int32_t *sel, int32_t k, int nc,
                             epnp_moments *mo)
{
    memset(mo, 0, sizeof *mo);
    for (int32_t j = 0; j < k; ++j) {
        int32_t i = sel ? sel[j] : j;
        const double *al = c->alpha + 4 * (size_t)j;
        double x = c->xn[i], y = c->yn[i], w = x * x + y * y;
        for (int a = 0; a < nc; ++a)
            for (int b = a; b < nc; ++b) {
                double p = al[a] * al[b];
                mo->S[a * nc + b] += p;
                mo->Bx[a * nc + b] += p * x;
                mo->By[a * nc + b] += p * y;
                mo->W[a * nc + b] += p * w;
            }
    }
    for (int a = 0; a < nc; ++a)
        for (int b = 0; b < a; ++b) {
            mo->S[a * nc + b] = mo->S[b * nc + a];
            mo->Bx[a * nc + b] = mo->Bx[b * nc + a];
            mo->By[a * nc + b] = mo->By[b * nc + a];
            mo->W[a * nc + b] = mo->W[b * nc + a];
        }
}

/* 4. Null-space basis, full mode. Unknowns per control point j: (X_j, Y_j, Z_j); the two rows of
 *    point i are Σ_j a_ij (X_j − x_i Z_j) = 0 and Σ_j a_ij (Y_j − y_i Z_j) = 0, so the
 *    (j, l) 3×3 block of MᵀM is [[S, 0, −Bx], [0, S, −By], [−Bx, −By, W]]_jl. Sets s->kv. */
static int epnp_null_space_full(const epnp_moments *mo, epnp_sys *s)
{
    const int nc = s->nc, n3 = 3 * nc;
    double mtm[144], evals[12], evecs[144];
    for (int a = 0; a < nc; ++a)
        for (int b = 0; b < nc; ++b) {
            double sv = mo->S[a * nc + b], bx = mo->Bx[a * nc + b], by = mo->By[a * nc + b],
                   wv = mo->W[a * nc + b];
            double blk[9] = {sv, 0.0, -bx, 0.0, sv, -by, -bx, -by, wv};
            for (int r = 0; r < 3; ++r)
                for (int q = 0; q < 3; ++q)
                    mtm[(3 * a + r) * n3 + 3 * b + q] = blk[r * 3 + q];
        }
    if (ckp__sym_eig(mtm, n3, evals, evecs) != 0) return -1;
    for (int kk = 0; kk < nc; ++kk)
        for (int e = 0; e < n3; ++e)
            s->kv[kk][e] = evecs[e * n3 + kk];
    return 0;
}

/* 4. Null-space basis, reduced mode. Eliminate X, Y: for fixed Z, X = G·Bx·Z and Y = G·By·Z
 *    (G = S⁻¹) minimise the residual, which leaves Zᵀ(W − Bx·G·Bx − By·G·By)Z. Sets s->kv. */
static int epnp_null_space_reduced(const epnp_moments *mo, int32_t k, epnp_sys *s)
{
    const int nc = s->nc;
    const double *Bx = mo->Bx, *By = mo->By;
    double G[16];
    if (ckp__spd_inverse(mo->S, nc, G) != 0) return -1;
    double GBx[16], GBy[16], Q[16];
    for (int r = 0; r < nc; ++r)
        for (int q = 0; q < nc; ++q) {
            double vx = 0.0, vy = 0.0;
            for (int l = 0; l < nc; ++l) {
                vx += G[r * nc + l] * Bx[l * nc + q];
                vy += G[r * nc + l] * By[l * nc + q];
            }
            GBx[r * nc + q] = vx;
            GBy[r * nc + q] = vy;
        }
    for (int r = 0; r < nc; ++r)
        for (int q = 0; q < nc; ++q) {
            double v = mo->W[r * nc + q];
            for (int l = 0; l < nc; ++l)
                v -= Bx[r * nc + l] * GBx[l * nc + q] + By[r * nc + l] * GBy[l * nc + q];
            Q[r * nc + q] = v;
        }
    for (int r = 0; r < nc; ++r) /* symmetrise against rounding */
        for (int q = 0; q < r; ++q)
            Q[r * nc + q] = Q[q * nc + r] = 0.5 * (Q[r * nc + q] + Q[q * nc + r]);
    double evals[4], evecs[16];
    if (!(k == CKP__PNP_SAMPLE_SIZE && nc == 4 && rank2_eig4(Q, evecs) == 0))
        if (ckp__sym_eig(Q, nc, evals, evecs) != 0) return -1;
    for (int kk = 0; kk < nc; ++kk) {
        double zc[4];
        for (int j = 0; j < nc; ++j)
            zc[j] = evecs[j * nc + kk];
        double nrm = 0.0;
        for (int j = 0; j < nc; ++j) {
            double xv = 0.0, yv = 0.0;
            for (int l = 0; l < nc; ++l) {
                xv += GBx[j * nc + l] * zc[l];
                yv += GBy[j * nc + l] * zc[l];
            }
            s->kv[kk][3 * j + 0] = xv;
            s->kv[kk][3 * j + 1] = yv;
            s->kv[kk][3 * j + 2] = zc[j];
            nrm += xv * xv + yv * yv + zc[j] * zc[j];
        }
        nrm = sqrt(nrm);
        if (!(nrm > 0.0) || !isfinite(nrm)) return -1;
        for (int e = 0; e < 3 * nc; ++e)
            s->kv[kk][e] /= nrm;
    }
    return 0;
}

/* 5. Distance constraints: s->rho (squared control-point distances) and s->D. */
static void epnp_distance_constraints(epnp_sys *s)
{
    const int nc = s->nc;
    const int(*pairs)[2] = (nc == 4) ? k_pairs4 : k_pairs3;
    for (int p = 0; p < s->npairs; ++p) {
        int i0 = pairs[p][0], i1 = pairs[p][1];
        double dv[4][3] = {{0}};
        double r = 0.0;
        for (int d = 0; d < 3; ++d) {
            double w = s->cw[i0][d] - s->cw[i1][d];
            r += w * w;
            for (int kk = 0; kk < nc; ++kk)
                dv[kk][d] = s->kv[kk][3 * i0 + d] - s->kv[kk][3 * i1 + d];
        }
        s->rho[p] = r;
        for (int a = 0; a < 4; ++a)
            for (int b = 0; b < 4; ++b)
                s->D[p][a][b] = (a < nc && b < nc) ? dv[a][0] * dv[b][0] + dv[a][1] * dv[b][1] +
                                                         dv[a][2] * dv[b][2]
                                                   : 0.0;
    }
}

/* 6. Candidate betas from the linearised distance constraints, one function per N. Each returns
 *    1 and the betas (beta[] zero on entry), or 0 when the linear system gives no start. */

/* N = 1: β1² from the first kernel vector alone. */
static int epnp_beta_n1(const epnp_sys *s, double beta[4])
{
    double num = 0.0, den = 0.0;
    for (int p = 0; p < s->npairs; ++p) {
        num += s->rho[p] * s->D[p][0][0];
        den += s->D[p][0][0] * s->D[p][0][0];
    }
    if (!(den > 0.0)) return 0;
    beta[0] = sqrt(fabs(num / den));
    return 1;
}

/* N = 2: [β11, β12, β22]. */
static int epnp_beta_n2(const epnp_sys *s, double beta[4])
{
    const int nu = 3; /* unknowns of the linearised system */
    double L[6 * 6], sol[6];
    for (int p = 0; p < s->npairs; ++p) {
        L[p * nu + 0] = s->D[p][0][0];
        L[p * nu + 1] = 2.0 * s->D[p][0][1];
        L[p * nu + 2] = s->D[p][1][1];
    }
    if (beta_lsq(L, s->npairs, nu, s->rho, sol) != 0) return 0;
    beta[0] = sqrt(fabs(sol[0]));
    beta[1] = (sol[1] >= 0.0 ? 1.0 : -1.0) * sqrt(fabs(sol[2]));
    return 1;
}

/* N = 3 (non-planar): [β11, β12, β22, β13, β23, β33]. */
static int epnp_beta_n3(const epnp_sys *s, double beta[4])
{
    const int nu = 6;
    double L[6 * 6], sol[6];
    for (int p = 0; p < 6; ++p) {
        L[p * nu + 0] = s->D[p][0][0];
        L[p * nu + 1] = 2.0 * s->D[p][0][1];
        L[p * nu + 2] = s->D[p][1][1];
        L[p * nu + 3] = 2.0 * s->D[p][0][2];
        L[p * nu + 4] = 2.0 * s->D[p][1][2];
        L[p * nu + 5] = s->D[p][2][2];
    }
    if (beta_lsq(L, 6, nu, s->rho, sol) != 0) return 0;
    beta[0] = sqrt(fabs(sol[0]));
    if (!(beta[0] > 0.0)) return 0;
    beta[1] = sol[1] / beta[0];
    beta[2] = sol[3] / beta[0];
    return 1;
}

/* N = 4 (planar: N = 3) approximation: [β11, β12, β13 (, β14)]. */
static int epnp_beta_approx(const epnp_sys *s, double beta[4])
{
    const int nc = s->nc, nu = nc;
    double L[6 * 6], sol[6];
    for (int p = 0; p < s->npairs; ++p) {
        L[p * nu + 0] = s->D[p][0][0];
        for (int kk = 1; kk < nc; ++kk)
            L[p * nu + kk] = 2.0 * s->D[p][0][kk];
    }
    if (beta_lsq(L, s->npairs, nu, s->rho, sol) != 0) return 0;
    beta[0] = sqrt(fabs(sol[0]));
    if (!(beta[0] > 0.0)) return 0;
    for (int kk = 1; kk < nc; ++kk)
        beta[kk] = sol[kk] / beta[0];
    return 1;
}

/* Whether beta, or −beta (the same pose: the sign is fixed by the depth), is one of the n_seen
 * betas already evaluated. Different initialisations often converge to the same betas. */
static int epnp_beta_seen(double seen[][4], int n_seen, const double beta[4])
{
    int dup = 0;
    for (int q = 0; q < n_seen && !dup; ++q) {
        double dm = 0.0, dp = 0.0, bb = 0.0;
        for (int a = 0; a < 4; ++a) {
            dm += (beta[a] - seen[q][a]) * (beta[a] - seen[q][a]);
            dp += (beta[a] + seen[q][a]) * (beta[a] + seen[q][a]);
            bb += beta[a] * beta[a];
        }
        dup = fmin(dm, dp) <= 1e-16 * bb;
    }
    return dup;
}

/* 6.–7. Each candidate's betas, refined by Gauss-Newton, give a pose (epnp_pose); the one with
 *    the lowest reprojection error over the subset wins. Returns 0, or -1 when none is usable.
 *
 * For a 5-point sample M is 10×(3·nc): its null space is exactly 2-D (non-planar), so the
 * N = 1 solution (one kernel vector) cannot be right even for exact data, and N = 3 mixes
 * in a vector outside the null space; both are skipped there (measured: same RANSAC pass
 * rates and no wrong pose in test_pnp's OpenCV comparison, 15 % + 20 % less time; dropping
 * the N = 4 approximation as well let one wrong pose through at 2 px / 50 % outliers).
 * Larger subsets try all. */
static int epnp_best_candidate(const ckp__pnp_ctx *c, const int32_t *sel, int32_t k,
                               const epnp_sys *s, double R[9], double t[3])
{
    double best_err = INFINITY;
    int found = 0;
    double seen[4][4];
    int n_seen = 0;
    const int nc = s->nc;
    const int ncand = (nc == 4) ? 4 : 3;
    const int five = (k == CKP__PNP_SAMPLE_SIZE && nc == 4);
    for (int cand = five ? 1 : 0; cand < ncand; ++cand) {
        if (five && cand == 2) continue;
        double beta[4] = {0.0, 0.0, 0.0, 0.0};
        int ok;
        if (cand == 0)
            ok = epnp_beta_n1(s, beta);
        else if (cand == 1)
            ok = epnp_beta_n2(s, beta);
        else if (cand == 2 && nc == 4)
            ok = epnp_beta_n3(s, beta);
        else
            ok = epnp_beta_approx(s, beta);
        if (!ok || !(beta[0] > 0.0 || beta[1] != 0.0)) continue;
        epnp_gauss_newton(s, beta);
        if (epnp_beta_seen(seen, n_seen, beta)) continue;
        memcpy(seen[n_seen++], beta, sizeof seen[0]);
        double Rc[9], tc[3];
        if (epnp_pose(s, beta, Rc, tc) != 0) continue;
        double err = ckp__pnp_subset_cost(c, sel, k, Rc, tc);
        if (err < best_err) {
            best_err = err;
            memcpy(R, Rc, sizeof Rc);
            memcpy(t, tc, sizeof tc);
            found = 1;
        }
    }
    return found ? 0 : -1;
}

/* Declared in pnp_internal.h. The steps in order; any failing one rejects the subset. */
int ckp__epnp_solve(const ckp__pnp_ctx *c, const int32_t *sel, int32_t k, int mode, double R[9],
                    double t[3])
{
    epnp_sys s;
    epnp_frame f;
    epnp_moments mo;
    if (epnp_control_points(c, sel, k, &s, &f) != 0) return -1;
    epnp_barycentric(c, sel, k, s.nc, &f);
    epnp_moments_sum(c, sel, k, s.nc, &mo);
    if (mode == CKP__EPNP_FULL) {
        if (epnp_null_space_full(&mo, &s) != 0) return -1;
    } else if (epnp_null_space_reduced(&mo, k, &s) != 0) {
        return -1;
    }
    epnp_distance_constraints(&s);
    return epnp_best_candidate(c, sel, k, &s, R, t);
}
