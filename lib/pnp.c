/*
 * pnp.c — intrinsics validation, RANSAC-EPnP and reprojection statistics.
 *
 * Pipeline of ckp_solve_pnp_ransac() (the header is the user-level manual):
 *
 *   filter (finite, in range)  ->  normalise (3D: centre + unit RMS; 2D: K⁻¹)
 *   ->  degeneracy (PCA of the cloud)  ->  RANSAC over 5-point EPnP hypotheses
 *   ->  EPnP on all inliers  ->  Levenberg-Marquardt on the inliers  ->  cheirality check
 *
 * All per-call scratch (about 84 bytes per point) is one ckp__malloc block; the RANSAC loop,
 * the EPnP solver and the LM iterations allocate nothing.
 *
 * EPnP (Lepetit, Moreno-Noguer, Fua, IJCV 2009), as implemented here:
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
 *     (Horn's quaternion solution, SVD as the fallback). Because the control points are centred on the points' centroid and
 *     aligned with their principal axes, the Procrustes problem over all points reduces
 *     exactly to one over the control points (see epnp_pose()).
 *   - the candidate with the lowest pixel reprojection error over the points used wins.
 */
#include <float.h>
#include <math.h>
#include <string.h>

#include "ckp_internal.h"
#include "linalg.h"

#define SAMPLE_SIZE 5
#define DEGENERATE_RATIO 1e-6 /* σ2/σ1 below this: rank <= 1 */
#define PLANAR_RATIO 1e-3     /* σ3/σ1 below this: planar EPnP */
#define MAX_ABS_3D 1e100      /* mm */
#define MAX_ABS_RAY 1e6       /* normalised image coordinate */
#define GN_ITERS 5
#define LM_MAX_ITERS 10
#define FINAL_ROUNDS 3

/* ============================================================================================
 * Intrinsics
 * ========================================================================================== */

ckp_status ckp_camera_validate(const ckp_camera *cam, int32_t img_w, int32_t img_h)
{
    if (!cam) return ckp__fail(CKP_E_INVALID_ARG, "camera: cam is NULL (intrinsics are required)");
    if (img_w < 0 || img_h < 0)
        return ckp__fail(CKP_E_INVALID_ARG, "camera: image size %dx%d is negative", (int)img_w,
                         (int)img_h);
    if (!isfinite(cam->fx) || !(cam->fx > 0.0))
        return ckp__fail(CKP_E_INTRINSICS, "camera: fx = %g must be finite and > 0", cam->fx);
    if (!isfinite(cam->fy) || !(cam->fy > 0.0))
        return ckp__fail(CKP_E_INTRINSICS, "camera: fy = %g must be finite and > 0", cam->fy);
    if (cam->fx < 1.0 || cam->fx > 1e6)
        return ckp__fail(CKP_E_INTRINSICS, "camera: fx = %g px outside [1, 1e6]", cam->fx);
    if (cam->fy < 1.0 || cam->fy > 1e6)
        return ckp__fail(CKP_E_INTRINSICS, "camera: fy = %g px outside [1, 1e6]", cam->fy);
    if (!isfinite(cam->cx))
        return ckp__fail(CKP_E_INTRINSICS, "camera: cx = %g is not finite", cam->cx);
    if (!isfinite(cam->cy))
        return ckp__fail(CKP_E_INTRINSICS, "camera: cy = %g is not finite", cam->cy);
    if (img_w > 0 && fabs(cam->cx - 0.5 * img_w) > 2.0 * img_w)
        return ckp__fail(CKP_E_INTRINSICS, "camera: cx = %g is more than 2·W from W/2 (W = %d)",
                         cam->cx, (int)img_w);
    if (img_h > 0 && fabs(cam->cy - 0.5 * img_h) > 2.0 * img_h)
        return ckp__fail(CKP_E_INTRINSICS, "camera: cy = %g is more than 2·H from H/2 (H = %d)",
                         cam->cy, (int)img_h);
    if (!isfinite(cam->skew) || fabs(cam->skew) > cam->fx)
        return ckp__fail(CKP_E_INTRINSICS, "camera: skew = %g must be finite and |skew| <= fx",
                         cam->skew);
    return CKP_OK;
}

ckp_status ckp_camera_from_matrix(const double K[9], ckp_camera *out)
{
    if (out) memset(out, 0, sizeof *out);
    if (!K || !out) return ckp__fail(CKP_E_INVALID_ARG, "camera_from_matrix: NULL argument");
    if (!(fabs(K[3]) <= 1e-12) || !(fabs(K[6]) <= 1e-12) || !(fabs(K[7]) <= 1e-12) ||
        !(fabs(K[8] - 1.0) <= 1e-12))
        return ckp__fail(CKP_E_INTRINSICS,
                         "camera_from_matrix: K[1][0], K[2][0], K[2][1] must be 0 and K[2][2] 1 "
                         "(got %g, %g, %g, %g)",
                         K[3], K[6], K[7], K[8]);
    ckp_camera c;
    c.fx = K[0];
    c.skew = K[1];
    c.cx = K[2];
    c.fy = K[4];
    c.cy = K[5];
    ckp_status st = ckp_camera_validate(&c, 0, 0);
    if (st != CKP_OK) return st;
    *out = c;
    return CKP_OK;
}

/* ============================================================================================
 * Parameters
 * ========================================================================================== */

void ckp_ransac_params_init(ckp_ransac_params *p)
{
    if (!p) return;
    memset(p, 0, sizeof *p);
    p->struct_size = (uint32_t)sizeof *p;
    p->max_iterations = 150;
    p->reproj_threshold_px = 2.0;
    p->confidence = 0.99;
    p->min_points = 6;
    p->seed = 0;
    p->refine = 1;
    p->adaptive = 1;
    p->min_inlier_ratio = 0.10;
}

static ckp_status check_params(const ckp_ransac_params *p)
{
    if (p->struct_size != sizeof *p)
        return ckp__fail(CKP_E_INVALID_ARG,
                         "ransac_params.struct_size = %u, expected %u (call ckp_ransac_params_init)",
                         (unsigned)p->struct_size, (unsigned)sizeof *p);
    if (p->max_iterations < 1 || p->max_iterations > 1000000)
        return ckp__fail(CKP_E_INVALID_ARG, "ransac_params.max_iterations = %d outside [1, 1000000]",
                         (int)p->max_iterations);
    if (!isfinite(p->reproj_threshold_px) || !(p->reproj_threshold_px > 0.0))
        return ckp__fail(CKP_E_INVALID_ARG,
                         "ransac_params.reproj_threshold_px = %g must be finite and > 0",
                         p->reproj_threshold_px);
    if (!(p->confidence > 0.0 && p->confidence < 1.0))
        return ckp__fail(CKP_E_INVALID_ARG, "ransac_params.confidence = %g outside (0, 1)",
                         p->confidence);
    if (p->min_points < SAMPLE_SIZE || p->min_points > CKP_GEOMETRY_MAX_POINTS)
        return ckp__fail(CKP_E_INVALID_ARG, "ransac_params.min_points = %d outside [%d, %d]",
                         (int)p->min_points, SAMPLE_SIZE, CKP_GEOMETRY_MAX_POINTS);
    if (p->refine != 0 && p->refine != 1)
        return ckp__fail(CKP_E_INVALID_ARG, "ransac_params.refine = %d must be 0 or 1",
                         (int)p->refine);
    if (p->adaptive != 0 && p->adaptive != 1)
        return ckp__fail(CKP_E_INVALID_ARG, "ransac_params.adaptive = %d must be 0 or 1",
                         (int)p->adaptive);
    if (!(p->min_inlier_ratio >= 0.0 && p->min_inlier_ratio <= 1.0))
        return ckp__fail(CKP_E_INVALID_ARG, "ransac_params.min_inlier_ratio = %g outside [0, 1]",
                         p->min_inlier_ratio);
    return CKP_OK;
}

/* ============================================================================================
 * Deterministic sampler: splitmix64 seeding xoshiro256**, Lemire's bounded integers
 * ========================================================================================== */

typedef struct ckp_rng {
    uint64_t s[4];
} ckp_rng;

static uint64_t splitmix64_next(uint64_t *state)
{
    uint64_t z = (*state += UINT64_C(0x9E3779B97F4A7C15));
    z = (z ^ (z >> 30)) * UINT64_C(0xBF58476D1CE4E5B9);
    z = (z ^ (z >> 27)) * UINT64_C(0x94D049BB133111EB);
    return z ^ (z >> 31);
}

static uint64_t rotl64(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }

static void rng_seed(ckp_rng *r, uint64_t seed)
{
    uint64_t st = seed;
    for (int i = 0; i < 4; ++i) r->s[i] = splitmix64_next(&st);
}

static uint64_t rng_next(ckp_rng *r)
{
    uint64_t *s = r->s;
    uint64_t result = rotl64(s[1] * 5, 7) * 9;
    uint64_t t = s[1] << 17;
    s[2] ^= s[0];
    s[3] ^= s[1];
    s[1] ^= s[2];
    s[0] ^= s[3];
    s[2] ^= t;
    s[3] = rotl64(s[3], 45);
    return result;
}

/* Uniform integer in [0, bound), bound >= 1, without modulo bias. */
static uint32_t rng_below(ckp_rng *r, uint32_t bound)
{
    uint64_t m = (uint64_t)(uint32_t)(rng_next(r) >> 32) * bound;
    uint32_t low = (uint32_t)m;
    if (low < bound) {
        uint32_t thresh = (uint32_t)(0u - bound) % bound;
        while (low < thresh) {
            m = (uint64_t)(uint32_t)(rng_next(r) >> 32) * bound;
            low = (uint32_t)m;
        }
    }
    return (uint32_t)(m >> 32);
}

/* ============================================================================================
 * Working set
 * ========================================================================================== */

typedef struct pnp_ctx {
    int32_t m;                /* usable correspondences                              */
    int32_t *orig;            /* m: index in the caller's arrays                     */
    double *X, *Y, *Z;        /* m: normalised model points (centred, unit RMS)      */
    double *xn, *yn;          /* m: normalised image points K⁻¹·(u, v, 1)            */
    double *alpha;            /* 4m: EPnP barycentric coordinates (scratch)          */
    int32_t *sel;             /* m: index list of a subset (scratch)                 */
    uint8_t *inl, *tmp, *best; /* m: inlier flags (scratch)                          */
    double centre[3], scale;  /* model point = scale·normalised + centre             */
    double fx, fy, skew;      /* pixel error = [fx skew; 0 fy]·(normalised error)    */
    double thr2;              /* squared inlier threshold, px²                       */
    void *block;              /* the single allocation                               */
} pnp_ctx;

static int usable_point(const double *p3, const double *p2, const ckp_camera *cam, double *xn,
                        double *yn)
{
    for (int k = 0; k < 3; ++k)
        if (!isfinite(p3[k]) || fabs(p3[k]) > MAX_ABS_3D) return 0;
    if (!isfinite(p2[0]) || !isfinite(p2[1])) return 0;
    double y = (p2[1] - cam->cy) / cam->fy;
    double x = (p2[0] - cam->cx - cam->skew * y) / cam->fx;
    if (!(fabs(x) <= MAX_ABS_RAY) || !(fabs(y) <= MAX_ABS_RAY)) return 0;
    *xn = x;
    *yn = y;
    return 1;
}

/* Accumulates the upper triangle of a 3×3 scatter matrix (row-major). */
static void cov_add(double *cov, double dx, double dy, double dz)
{
    cov[0] += dx * dx;
    cov[1] += dx * dy;
    cov[2] += dx * dz;
    cov[4] += dy * dy;
    cov[5] += dy * dz;
    cov[8] += dz * dz;
}

/* Copies the upper triangle of a 3×3 matrix into the lower one. */
static void cov_symmetrize(double *cov)
{
    cov[3] = cov[1];
    cov[6] = cov[2];
    cov[7] = cov[5];
}

/* Filters, allocates and normalises. Returns CKP_OK, CKP_E_NUMERIC, CKP_E_PNP_TOO_FEW,
 * CKP_E_PNP_DEGENERATE or CKP_E_NOMEM (ctx->block freed on error). */
static ckp_status ctx_build(pnp_ctx *c, const double *pts3d, const double *pts2d,
                            const uint8_t *valid, int32_t n, const ckp_camera *cam,
                            int32_t min_points, const char *who)
{
    memset(c, 0, sizeof *c);
    int32_t n_sel = 0, m = 0;
    for (int32_t i = 0; i < n; ++i) {
        if (valid && !valid[i]) continue;
        ++n_sel;
        double x, y;
        if (usable_point(pts3d + 3 * (size_t)i, pts2d + 2 * (size_t)i, cam, &x, &y)) ++m;
    }
    if (n_sel > 0 && m == 0)
        return ckp__fail(CKP_E_NUMERIC,
                         "%s: all %d selected correspondences are non-finite or out of range",
                         who, (int)n_sel);
    if (m < min_points)
        return ckp__fail(CKP_E_PNP_TOO_FEW,
                         "%s: %d usable correspondences (%d selected of n = %d), need >= %d", who,
                         (int)m, (int)n_sel, (int)n, (int)min_points);

    size_t um = (size_t)m;
    size_t bytes = um * (9 * sizeof(double) + 2 * sizeof(int32_t) + 3);
    unsigned char *blk = (unsigned char *)ckp__malloc(bytes);
    if (!blk)
        return ckp__fail(CKP_E_NOMEM, "%s: cannot allocate %zu bytes of scratch", who, bytes);
    c->block = blk;
    double *d = (double *)(void *)blk;
    c->X = d;
    c->Y = d + um;
    c->Z = d + 2 * um;
    c->xn = d + 3 * um;
    c->yn = d + 4 * um;
    c->alpha = d + 5 * um;
    int32_t *ip = (int32_t *)(void *)(d + 9 * um);
    c->orig = ip;
    c->sel = ip + um;
    uint8_t *bp = (uint8_t *)(ip + 2 * um);
    c->inl = bp;
    c->tmp = bp + um;
    c->best = bp + 2 * um;
    c->m = m;
    c->fx = cam->fx;
    c->fy = cam->fy;
    c->skew = cam->skew;

    int32_t j = 0;
    double sx = 0.0, sy = 0.0, sz = 0.0;
    for (int32_t i = 0; i < n; ++i) {
        if (valid && !valid[i]) continue;
        const double *p3 = pts3d + 3 * (size_t)i;
        double x, y;
        if (!usable_point(p3, pts2d + 2 * (size_t)i, cam, &x, &y)) continue;
        c->orig[j] = i;
        c->X[j] = p3[0];
        c->Y[j] = p3[1];
        c->Z[j] = p3[2];
        c->xn[j] = x;
        c->yn[j] = y;
        sx += p3[0];
        sy += p3[1];
        sz += p3[2];
        ++j;
    }
    double cx = sx / m, cy = sy / m, cz = sz / m;
    /* Scale with a pre-division by the largest offset so that the squares cannot overflow. */
    double amax = 0.0;
    for (int32_t i = 0; i < m; ++i) {
        double a = fmax(fabs(c->X[i] - cx), fmax(fabs(c->Y[i] - cy), fabs(c->Z[i] - cz)));
        if (a > amax) amax = a;
    }
    if (!(amax > 0.0)) {
        ckp__free(blk);
        c->block = NULL;
        return ckp__fail(CKP_E_PNP_DEGENERATE, "%s: all %d usable 3D points are identical", who,
                         (int)m);
    }
    double ss = 0.0;
    for (int32_t i = 0; i < m; ++i) {
        double dx = (c->X[i] - cx) / amax, dy = (c->Y[i] - cy) / amax, dz = (c->Z[i] - cz) / amax;
        ss += dx * dx + dy * dy + dz * dz;
    }
    double scale = amax * sqrt(ss / m);
    double cov[9] = {0};
    for (int32_t i = 0; i < m; ++i) {
        double dx = (c->X[i] - cx) / scale, dy = (c->Y[i] - cy) / scale,
               dz = (c->Z[i] - cz) / scale;
        c->X[i] = dx;
        c->Y[i] = dy;
        c->Z[i] = dz;
        cov_add(cov, dx, dy, dz);
    }
    cov_symmetrize(cov);
    c->centre[0] = cx;
    c->centre[1] = cy;
    c->centre[2] = cz;
    c->scale = scale;

    double ev[3], evec[9];
    if (ckp__sym_eig(cov, 3, ev, evec) != 0) {
        ckp__free(blk);
        c->block = NULL;
        return ckp__fail(CKP_E_NUMERIC, "%s: eigen-decomposition of the 3D cloud failed", who);
    }
    double s1 = sqrt(fmax(ev[2], 0.0)), s2 = sqrt(fmax(ev[1], 0.0));
    if (!(s2 > DEGENERATE_RATIO * s1)) {
        ckp__free(blk);
        c->block = NULL;
        return ckp__fail(CKP_E_PNP_DEGENERATE,
                         "%s: usable 3D points are collinear or two-valued (sigma2/sigma1 = %.3g "
                         "< %g)",
                         who, s1 > 0 ? s2 / s1 : 0.0, DEGENERATE_RATIO);
    }
    return CKP_OK;
}

static void ctx_free(pnp_ctx *c)
{
    ckp__free(c->block);
    c->block = NULL;
}

/* Inlier test of one block of points: flags and count. Written as LANES independent lanes of
 * straight-line arithmetic over restrict-qualified arrays, which compilers turn into SIMD code
 * even at -O2 (superword-level vectorisation). pr = {R (9), t (3), fx, fy, skew, threshold²}.
 * For z > 0:  e² < thr²  ⇔  |e·z|² < thr²·z², so no division is needed. */
#define LANES 4
static int32_t score_block(const double *restrict X, const double *restrict Y,
                           const double *restrict Z, const double *restrict xn,
                           const double *restrict yn, uint8_t *restrict inl, int32_t n,
                           const double *restrict pr)
{
    const double r0 = pr[0], r1 = pr[1], r2 = pr[2], r3 = pr[3], r4 = pr[4], r5 = pr[5],
                 r6 = pr[6], r7 = pr[7], r8 = pr[8], t0 = pr[9], t1 = pr[10], t2 = pr[11],
                 fx = pr[12], fy = pr[13], sk = pr[14], thr2 = pr[15];
    int32_t cnt = 0, i = 0;
    for (; i + LANES <= n; i += LANES) {
        double margin[LANES], depth[LANES];
        for (int k = 0; k < LANES; ++k) {
            double xc = r0 * X[i + k] + r1 * Y[i + k] + r2 * Z[i + k] + t0;
            double yc = r3 * X[i + k] + r4 * Y[i + k] + r5 * Z[i + k] + t1;
            double zc = r6 * X[i + k] + r7 * Y[i + k] + r8 * Z[i + k] + t2;
            double dx = xc - xn[i + k] * zc, dy = yc - yn[i + k] * zc;
            double ex = fx * dx + sk * dy, ey = fy * dy;
            margin[k] = thr2 * zc * zc - (ex * ex + ey * ey);
            depth[k] = zc;
        }
        for (int k = 0; k < LANES; ++k) {
            int32_t ok = (depth[k] > 0.0) & (margin[k] > 0.0);
            inl[i + k] = (uint8_t)ok;
            cnt += ok;
        }
    }
    for (; i < n; ++i) {
        double xc = r0 * X[i] + r1 * Y[i] + r2 * Z[i] + t0;
        double yc = r3 * X[i] + r4 * Y[i] + r5 * Z[i] + t1;
        double zc = r6 * X[i] + r7 * Y[i] + r8 * Z[i] + t2;
        double dx = xc - xn[i] * zc, dy = yc - yn[i] * zc;
        double ex = fx * dx + sk * dy, ey = fy * dy;
        int32_t ok = (zc > 0.0) & (thr2 * zc * zc - (ex * ex + ey * ey) > 0.0);
        inl[i] = (uint8_t)ok;
        cnt += ok;
    }
    return cnt;
}

#define SCORE_BLOCK 64

/* Counts the inliers of (R, t) (normalised frame) and writes their flags. If `need` > 0 the
 * count stops early, returning -1, as soon as `need` inliers can no longer be reached (the
 * flags are then incomplete); the decision "count >= need" is exact either way. */
static int32_t score_pose(const pnp_ctx *c, const double *R, const double *t, uint8_t *inl,
                          int32_t need)
{
    double pr[16];
    memcpy(pr, R, 9 * sizeof(double));
    memcpy(pr + 9, t, 3 * sizeof(double));
    pr[12] = c->fx;
    pr[13] = c->fy;
    pr[14] = c->skew;
    pr[15] = c->thr2;
    int32_t cnt = 0;
    for (int32_t i0 = 0; i0 < c->m; i0 += SCORE_BLOCK) {
        int32_t len = c->m - i0 < SCORE_BLOCK ? c->m - i0 : SCORE_BLOCK;
        cnt += score_block(c->X + i0, c->Y + i0, c->Z + i0, c->xn + i0, c->yn + i0, inl + i0, len,
                           pr);
        if (need > 0 && cnt + (c->m - i0 - len) < need) return -1;
    }
    return cnt;
}

/* Sum of squared pixel errors of (R, t) over a subset (sel NULL: all); +Inf if a point is at
 * depth <= 0. Optionally counts the points. */
static double subset_cost(const pnp_ctx *c, const int32_t *sel, int32_t k, const double *R,
                          const double *t)
{
    double sum = 0.0;
    for (int32_t j = 0; j < k; ++j) {
        int32_t i = sel ? sel[j] : j;
        double xc = R[0] * c->X[i] + R[1] * c->Y[i] + R[2] * c->Z[i] + t[0];
        double yc = R[3] * c->X[i] + R[4] * c->Y[i] + R[5] * c->Z[i] + t[1];
        double zc = R[6] * c->X[i] + R[7] * c->Y[i] + R[8] * c->Z[i] + t[2];
        if (!(zc > 0.0)) return INFINITY;
        double dx = xc / zc - c->xn[i], dy = yc / zc - c->yn[i];
        double ex = c->fx * dx + c->skew * dy, ey = c->fy * dy;
        sum += ex * ex + ey * ey;
    }
    return sum;
}

/* ============================================================================================
 * EPnP
 * ========================================================================================== */

enum { EPNP_REDUCED = 0, EPNP_FULL = 1 };

typedef struct epnp_sys {
    int nc;             /* control points: 4, or 3 for a planar subset                       */
    int npairs;         /* 6 or 3                                                            */
    double cw[4][3];    /* control points, normalised model frame                            */
    double kv[4][12];   /* null-space basis, ascending eigenvalue; entry 3j+d = coord d of c_j */
    double rho[6];      /* squared control-point distances                                   */
    double D[6][4][4];  /* per pair: dot products of the kernel-vector differences          */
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
        double jtj[16] = {a00 + eps, a01, a02, a03, a01, a11 + eps, a12, a13,
                          a02,       a12, a22 + eps, a23, a03, a13, a23, a33 + eps};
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

static void procrustes_svd(const double H[9], double R[9])
{
    double U[9], S[3], V[9];
    ckp__svd3(H, U, S, V);
    ckp__mat3_mul_bt(U, V, R);
    if (ckp__det3(R) < 0.0) {
        for (int r = 0; r < 3; ++r) U[r * 3 + 2] = -U[r * 3 + 2];
        ckp__mat3_mul_bt(U, V, R);
    }
}

static void procrustes_rotation(const double H[9], double R[9])
{
    /* S[x][y] = H[y][x]: Horn's sums Σ b_x·a_y (b: model side, a: camera side). */
    const double sxx = H[0], sxy = H[3], sxz = H[6], syx = H[1], syy = H[4], syz = H[7],
                 szx = H[2], szy = H[5], szz = H[8];
    double N[4][4] = {
        {sxx + syy + szz, syz - szy, szx - sxz, sxy - syx},
        {syz - szy, sxx - syy - szz, sxy + syx, szx + sxz},
        {szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy},
        {sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz},
    };
    double f2 = 0.0;
    for (int i = 0; i < 9; ++i) f2 += H[i] * H[i];
    if (!(f2 > 0.0)) {
        procrustes_svd(H, R);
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
    for (int i = 0; i < 4; ++i) N[i][i] -= lam;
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
        procrustes_svd(H, R);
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
            for (int k = 0; k < s->nc; ++k) v += beta[k] * s->kv[k][3 * j + d];
            cc[j][d] = v;
        }
    if (cc[0][2] < 0.0) /* the centroid must be in front of the camera */
        for (int j = 0; j < s->nc; ++j)
            for (int d = 0; d < 3; ++d) cc[j][d] = -cc[j][d];
    double H[9] = {0};
    for (int j = 1; j < s->nc; ++j) {
        double a[3], b[3];
        for (int d = 0; d < 3; ++d) {
            a[d] = cc[j][d] - cc[0][d];
            b[d] = s->cw[j][d] - s->cw[0][d];
        }
        for (int r = 0; r < 3; ++r)
            for (int q = 0; q < 3; ++q) H[r * 3 + q] += a[r] * b[q];
    }
    double hn = 0.0;
    for (int i = 0; i < 9; ++i) {
        if (!isfinite(H[i])) return -1;
        hn += H[i] * H[i];
    }
    if (!(hn > 0.0)) return -1;
    procrustes_rotation(H, R);
    for (int d = 0; d < 3; ++d)
        t[d] = cc[0][d] -
               (R[d * 3 + 0] * s->cw[0][0] + R[d * 3 + 1] * s->cw[0][1] + R[d * 3 + 2] * s->cw[0][2]);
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
    for (int i = 0; i < 4; ++i) u1[i] = Q[i * 4 + j1] * in1;
    double best = -1.0;
    for (int j = 0; j < 4; ++j) {
        if (j == j1) continue;
        double c[4], d = 0.0, nrm = 0.0;
        for (int i = 0; i < 4; ++i) d += u1[i] * Q[i * 4 + j];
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
    for (int i = 0; i < 4; ++i) u2[i] *= in2;
    /* B = [u1 u2]ᵀ·Q·[u1 u2] */
    double qu1[4], qu2[4];
    for (int i = 0; i < 4; ++i) {
        qu1[i] = Q[i * 4] * u1[0] + Q[i * 4 + 1] * u1[1] + Q[i * 4 + 2] * u1[2] + Q[i * 4 + 3] * u1[3];
        qu2[i] = Q[i * 4] * u2[0] + Q[i * 4 + 1] * u2[1] + Q[i * 4 + 2] * u2[2] + Q[i * 4 + 3] * u2[3];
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
    double l1 = b11 - (b12 != 0.0 ? (sn / c) * b12 : 0.0), l2 = b22 + (b12 != 0.0 ? (sn / c) * b12 : 0.0);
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
    for (int e = 0; e < 4; ++e) res[e] = 1.0 - u1[e] * u1[e] - u2[e] * u2[e];
    for (int pick = 0; pick < 2; ++pick) {
        int be = -1;
        double bn = 0.0, bv[4] = {0, 0, 0, 0};
        for (int e = 0; e < 4; ++e) {
            if (res[e] <= bn) continue;
            double v[4] = {0, 0, 0, 0};
            v[e] = 1.0;
            const double *basis[3] = {u1, u2, have ? nul[0] : NULL};
            for (int q = 0; q < 2 + have; ++q) {
                double d = v[0] * basis[q][0] + v[1] * basis[q][1] + v[2] * basis[q][2] + v[3] * basis[q][3];
                for (int i = 0; i < 4; ++i) v[i] -= d * basis[q][i];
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
        for (int i = 0; i < 4; ++i) nul[have][i] = bv[i] * inn;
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
        for (int p = 0; p < m; ++p) v += L[p * nu + i] * rho[p];
        b[i] = v;
        for (int j = i; j < nu; ++j) {
            double w = 0.0;
            for (int p = 0; p < m; ++p) w += L[p * nu + i] * L[p * nu + j];
            a[i * nu + j] = a[j * nu + i] = w;
        }
    }
    double tr = 0.0;
    for (int i = 0; i < nu; ++i) tr += a[i * nu + i];
    for (int i = 0; i < nu; ++i) a[i * nu + i] += 1e-14 * tr;
    if (ckp__cholesky_solve(a, nu, b) != 0) return -1;
    memcpy(x, b, sizeof(double) * (size_t)nu);
    return 0;
}

/* Solves EPnP on the subset sel[0..k) (sel NULL: all m points). Returns 0 and the pose in the
 * normalised frame, or -1 (degenerate subset, numerical failure, no candidate in front). */
static int epnp_solve(const pnp_ctx *c, const int32_t *sel, int32_t k, int mode, double R[9],
                      double t[3])
{
    epnp_sys s;
    /* 1. Centroid and principal axes of the subset. */
    double c0[3] = {0.0, 0.0, 0.0};
    for (int32_t j = 0; j < k; ++j) {
        int32_t i = sel ? sel[j] : j;
        c0[0] += c->X[i];
        c0[1] += c->Y[i];
        c0[2] += c->Z[i];
    }
    for (int d = 0; d < 3; ++d) c0[d] /= k;
    double cov[9] = {0};
    for (int32_t j = 0; j < k; ++j) {
        int32_t i = sel ? sel[j] : j;
        double dx = c->X[i] - c0[0], dy = c->Y[i] - c0[1], dz = c->Z[i] - c0[2];
        cov_add(cov, dx, dy, dz);
    }
    cov_symmetrize(cov);
    double ev[3], evec[9];
    if (ckp__sym_eig(cov, 3, ev, evec) != 0) return -1;
    double l1 = fmax(ev[2], 0.0), l2 = fmax(ev[1], 0.0), l3 = fmax(ev[0], 0.0);
    if (!(l1 > 0.0) || !(l2 > DEGENERATE_RATIO * DEGENERATE_RATIO * l1)) return -1;
    const int nc = (l3 < PLANAR_RATIO * PLANAR_RATIO * l1) ? 3 : 4;
    s.nc = nc;
    s.npairs = (nc == 4) ? 6 : 3;
    double axis[3][3], ext[3];
    const double lam[3] = {l1, l2, l3};
    for (int a = 0; a < 3; ++a) {
        for (int d = 0; d < 3; ++d) axis[a][d] = evec[d * 3 + (2 - a)];
        ext[a] = sqrt(lam[a] / k);
    }
    for (int d = 0; d < 3; ++d) s.cw[0][d] = c0[d];
    for (int a = 0; a < nc - 1; ++a)
        for (int d = 0; d < 3; ++d) s.cw[a + 1][d] = c0[d] + ext[a] * axis[a][d];

    /* 2. Barycentric coordinates and the four nc×nc moment matrices:
     *    S = Σ a aᵀ, Bx = Σ x·a aᵀ, By = Σ y·a aᵀ, W = Σ (x² + y²)·a aᵀ. */
    double Sm[16] = {0}, Bx[16] = {0}, By[16] = {0}, Wm[16] = {0};
    for (int32_t j = 0; j < k; ++j) {
        int32_t i = sel ? sel[j] : j;
        double dx = c->X[i] - c0[0], dy = c->Y[i] - c0[1], dz = c->Z[i] - c0[2];
        double *al = c->alpha + 4 * (size_t)j;
        double sum = 0.0;
        for (int a = 0; a < nc - 1; ++a) {
            double v = (dx * axis[a][0] + dy * axis[a][1] + dz * axis[a][2]) / ext[a];
            al[a + 1] = v;
            sum += v;
        }
        al[0] = 1.0 - sum;
        double x = c->xn[i], y = c->yn[i], w = x * x + y * y;
        for (int a = 0; a < nc; ++a)
            for (int b = a; b < nc; ++b) {
                double p = al[a] * al[b];
                Sm[a * nc + b] += p;
                Bx[a * nc + b] += p * x;
                By[a * nc + b] += p * y;
                Wm[a * nc + b] += p * w;
            }
    }
    for (int a = 0; a < nc; ++a)
        for (int b = 0; b < a; ++b) {
            Sm[a * nc + b] = Sm[b * nc + a];
            Bx[a * nc + b] = Bx[b * nc + a];
            By[a * nc + b] = By[b * nc + a];
            Wm[a * nc + b] = Wm[b * nc + a];
        }

    /* 3. Null-space basis. Unknowns per control point j: (X_j, Y_j, Z_j); the two rows of
     *    point i are Σ_j a_ij (X_j − x_i Z_j) = 0 and Σ_j a_ij (Y_j − y_i Z_j) = 0, so the
     *    (j, l) 3×3 block of MᵀM is [[S, 0, −Bx], [0, S, −By], [−Bx, −By, W]]_jl. */
    if (mode == EPNP_FULL) {
        const int n3 = 3 * nc;
        double mtm[144], evals[12], evecs[144];
        for (int a = 0; a < nc; ++a)
            for (int b = 0; b < nc; ++b) {
                double sv = Sm[a * nc + b], bx = Bx[a * nc + b], by = By[a * nc + b],
                       wv = Wm[a * nc + b];
                double blk[9] = {sv, 0.0, -bx, 0.0, sv, -by, -bx, -by, wv};
                for (int r = 0; r < 3; ++r)
                    for (int q = 0; q < 3; ++q) mtm[(3 * a + r) * n3 + 3 * b + q] = blk[r * 3 + q];
            }
        if (ckp__sym_eig(mtm, n3, evals, evecs) != 0) return -1;
        for (int kk = 0; kk < nc; ++kk)
            for (int e = 0; e < n3; ++e) s.kv[kk][e] = evecs[e * n3 + kk];
    } else {
        /* Eliminate X, Y: for fixed Z, X = G·Bx·Z and Y = G·By·Z (G = S⁻¹) minimise the
         * residual, which leaves Zᵀ(W − Bx·G·Bx − By·G·By)Z. */
        double G[16];
        if (ckp__spd_inverse(Sm, nc, G) != 0) return -1;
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
                double v = Wm[r * nc + q];
                for (int l = 0; l < nc; ++l)
                    v -= Bx[r * nc + l] * GBx[l * nc + q] + By[r * nc + l] * GBy[l * nc + q];
                Q[r * nc + q] = v;
            }
        for (int r = 0; r < nc; ++r) /* symmetrise against rounding */
            for (int q = 0; q < r; ++q) Q[r * nc + q] = Q[q * nc + r] = 0.5 * (Q[r * nc + q] + Q[q * nc + r]);
        double evals[4], evecs[16];
        if (!(k == SAMPLE_SIZE && nc == 4 && rank2_eig4(Q, evecs) == 0))
            if (ckp__sym_eig(Q, nc, evals, evecs) != 0) return -1;
        for (int kk = 0; kk < nc; ++kk) {
            double zc[4];
            for (int j = 0; j < nc; ++j) zc[j] = evecs[j * nc + kk];
            double nrm = 0.0;
            for (int j = 0; j < nc; ++j) {
                double xv = 0.0, yv = 0.0;
                for (int l = 0; l < nc; ++l) {
                    xv += GBx[j * nc + l] * zc[l];
                    yv += GBy[j * nc + l] * zc[l];
                }
                s.kv[kk][3 * j + 0] = xv;
                s.kv[kk][3 * j + 1] = yv;
                s.kv[kk][3 * j + 2] = zc[j];
                nrm += xv * xv + yv * yv + zc[j] * zc[j];
            }
            nrm = sqrt(nrm);
            if (!(nrm > 0.0) || !isfinite(nrm)) return -1;
            for (int e = 0; e < 3 * nc; ++e) s.kv[kk][e] /= nrm;
        }
    }

    /* 4. Distance constraints. */
    const int(*pairs)[2] = (nc == 4) ? k_pairs4 : k_pairs3;
    for (int p = 0; p < s.npairs; ++p) {
        int i0 = pairs[p][0], i1 = pairs[p][1];
        double dv[4][3] = {{0}};
        double r = 0.0;
        for (int d = 0; d < 3; ++d) {
            double w = s.cw[i0][d] - s.cw[i1][d];
            r += w * w;
            for (int kk = 0; kk < nc; ++kk) dv[kk][d] = s.kv[kk][3 * i0 + d] - s.kv[kk][3 * i1 + d];
        }
        s.rho[p] = r;
        for (int a = 0; a < 4; ++a)
            for (int b = 0; b < 4; ++b)
                s.D[p][a][b] = (a < nc && b < nc)
                                   ? dv[a][0] * dv[b][0] + dv[a][1] * dv[b][1] + dv[a][2] * dv[b][2]
                                   : 0.0;
    }

    /* 5. Candidate betas, Gauss-Newton, pose, reprojection error; keep the best. */
    double best_err = INFINITY;
    int found = 0;
    double seen[4][4];
    int n_seen = 0;
    const int ncand = (nc == 4) ? 4 : 3;
    /* For a 5-point sample M is 10×(3·nc): its null space is exactly 2-D (non-planar), so the
     * N = 1 solution (one kernel vector) cannot be right even for exact data, and N = 3 mixes
     * in a vector outside the null space; both are skipped there (measured: same RANSAC pass
     * rates and no wrong pose in test_pnp's OpenCV comparison, 15 % + 20 % less time; dropping
     * the N = 4 approximation as well let one wrong pose through at 2 px / 50 % outliers).
     * Larger subsets try all. */
    const int five = (k == SAMPLE_SIZE && nc == 4);
    for (int cand = five ? 1 : 0; cand < ncand; ++cand) {
        if (five && cand == 2) continue;
        double beta[4] = {0.0, 0.0, 0.0, 0.0};
        double L[6 * 6], sol[6];
        int nu; /* unknowns of the linearised system */
        int ok = 1;
        if (cand == 0) { /* N = 1: β1² from the first kernel vector alone */
            double num = 0.0, den = 0.0;
            for (int p = 0; p < s.npairs; ++p) {
                num += s.rho[p] * s.D[p][0][0];
                den += s.D[p][0][0] * s.D[p][0][0];
            }
            if (!(den > 0.0)) continue;
            beta[0] = sqrt(fabs(num / den));
        } else if (cand == 1) { /* N = 2: [β11, β12, β22] */
            nu = 3;
            for (int p = 0; p < s.npairs; ++p) {
                L[p * nu + 0] = s.D[p][0][0];
                L[p * nu + 1] = 2.0 * s.D[p][0][1];
                L[p * nu + 2] = s.D[p][1][1];
            }
            ok = beta_lsq(L, s.npairs, nu, s.rho, sol) == 0;
            if (ok) {
                beta[0] = sqrt(fabs(sol[0]));
                beta[1] = (sol[1] >= 0.0 ? 1.0 : -1.0) * sqrt(fabs(sol[2]));
            }
        } else if (cand == 2 && nc == 4) { /* N = 3: [β11, β12, β22, β13, β23, β33] */
            nu = 6;
            for (int p = 0; p < 6; ++p) {
                L[p * nu + 0] = s.D[p][0][0];
                L[p * nu + 1] = 2.0 * s.D[p][0][1];
                L[p * nu + 2] = s.D[p][1][1];
                L[p * nu + 3] = 2.0 * s.D[p][0][2];
                L[p * nu + 4] = 2.0 * s.D[p][1][2];
                L[p * nu + 5] = s.D[p][2][2];
            }
            ok = beta_lsq(L, 6, nu, s.rho, sol) == 0;
            if (ok) {
                beta[0] = sqrt(fabs(sol[0]));
                ok = beta[0] > 0.0;
                if (ok) {
                    beta[1] = sol[1] / beta[0];
                    beta[2] = sol[3] / beta[0];
                }
            }
        } else { /* N = 4 (planar: N = 3) approximation: [β11, β12, β13 (, β14)] */
            nu = nc;
            for (int p = 0; p < s.npairs; ++p) {
                L[p * nu + 0] = s.D[p][0][0];
                for (int kk = 1; kk < nc; ++kk) L[p * nu + kk] = 2.0 * s.D[p][0][kk];
            }
            ok = beta_lsq(L, s.npairs, nu, s.rho, sol) == 0;
            if (ok) {
                beta[0] = sqrt(fabs(sol[0]));
                ok = beta[0] > 0.0;
                if (ok)
                    for (int kk = 1; kk < nc; ++kk) beta[kk] = sol[kk] / beta[0];
            }
        }
        if (!ok || !(beta[0] > 0.0 || beta[1] != 0.0)) continue;
        epnp_gauss_newton(&s, beta);
        /* Different initialisations often converge to the same betas: evaluate each once. */
        int dup = 0;
        for (int q = 0; q < n_seen && !dup; ++q) {
            /* β and −β give the same pose (the sign is fixed by the depth). */
            double dm = 0.0, dp = 0.0, bb = 0.0;
            for (int a = 0; a < 4; ++a) {
                dm += (beta[a] - seen[q][a]) * (beta[a] - seen[q][a]);
                dp += (beta[a] + seen[q][a]) * (beta[a] + seen[q][a]);
                bb += beta[a] * beta[a];
            }
            dup = fmin(dm, dp) <= 1e-16 * bb;
        }
        if (dup) continue;
        memcpy(seen[n_seen++], beta, sizeof seen[0]);
        double Rc[9], tc[3];
        if (epnp_pose(&s, beta, Rc, tc) != 0) continue;
        double err = subset_cost(c, sel, k, Rc, tc);
        if (err < best_err) {
            best_err = err;
            memcpy(R, Rc, sizeof Rc);
            memcpy(t, tc, sizeof tc);
            found = 1;
        }
    }
    return found ? 0 : -1;
}

/* ============================================================================================
 * Levenberg-Marquardt on (rotation, t), left-multiplicative rotation update R <- exp([w])·R
 * ========================================================================================== */

static int lm_normal_eq(const pnp_ctx *c, const int32_t *sel, int32_t k, const double R[9],
                        const double t[3], double jtj[36], double jtr[6], double *cost)
{
    double A[21] = {0}, g[6] = {0}, sum = 0.0;
    const double fx = c->fx, fy = c->fy, sk = c->skew;
    for (int32_t j = 0; j < k; ++j) {
        int32_t i = sel ? sel[j] : j;
        double qx = R[0] * c->X[i] + R[1] * c->Y[i] + R[2] * c->Z[i];
        double qy = R[3] * c->X[i] + R[4] * c->Y[i] + R[5] * c->Z[i];
        double qz = R[6] * c->X[i] + R[7] * c->Y[i] + R[8] * c->Z[i];
        double zc = qz + t[2];
        if (!(zc > 0.0)) return -1;
        double iz = 1.0 / zc;
        double x = (qx + t[0]) * iz, y = (qy + t[1]) * iz;
        double dx = x - c->xn[i], dy = y - c->yn[i];
        double ex = fx * dx + sk * dy, ey = fy * dy;
        sum += ex * ex + ey * ey;
        /* d(x, y)/d(w, t) for X_c = Q + t, δX_c = δw × Q + δt. */
        double jx[6] = {-x * qy * iz, (qz + x * qx) * iz, -qy * iz, iz, 0.0, -x * iz};
        double jy[6] = {(-qz - y * qy) * iz, y * qx * iz, qx * iz, 0.0, iz, -y * iz};
        double je[2][6];
        for (int a = 0; a < 6; ++a) {
            je[0][a] = fx * jx[a] + sk * jy[a];
            je[1][a] = fy * jy[a];
        }
        int idx = 0;
        for (int a = 0; a < 6; ++a) {
            for (int b = a; b < 6; ++b) A[idx++] += je[0][a] * je[0][b] + je[1][a] * je[1][b];
            g[a] += je[0][a] * ex + je[1][a] * ey;
        }
    }
    int idx = 0;
    for (int a = 0; a < 6; ++a)
        for (int b = a; b < 6; ++b) {
            jtj[a * 6 + b] = jtj[b * 6 + a] = A[idx++];
        }
    memcpy(jtr, g, sizeof g);
    *cost = sum;
    return isfinite(sum) ? 0 : -1;
}

static void lm_refine(const pnp_ctx *c, const int32_t *sel, int32_t k, double R[9], double t[3])
{
    double lambda = 1e-3;
    for (int it = 0; it < LM_MAX_ITERS; ++it) {
        double jtj[36], jtr[6], cost;
        if (lm_normal_eq(c, sel, k, R, t, jtj, jtr, &cost) != 0) return;
        if (cost == 0.0) return;
        int accepted = 0;
        double new_cost = cost;
        for (int tries = 0; tries < 10 && !accepted; ++tries) {
            double a[36], d[6];
            memcpy(a, jtj, sizeof a);
            for (int q = 0; q < 6; ++q) {
                a[q * 6 + q] += lambda * jtj[q * 6 + q] + 1e-15 * (1.0 + jtj[q * 6 + q]);
                d[q] = -jtr[q];
            }
            if (ckp__cholesky_solve(a, 6, d) != 0) {
                lambda *= 10.0;
                continue;
            }
            double dR[9], Rn[9], tn[3];
            ckp__rodrigues_to_mat(d, dR);
            ckp__mat3_mul(dR, R, Rn);
            tn[0] = t[0] + d[3];
            tn[1] = t[1] + d[4];
            tn[2] = t[2] + d[5];
            double cn = subset_cost(c, sel, k, Rn, tn);
            if (cn < cost) {
                accepted = 1;
                new_cost = cn;
                memcpy(R, Rn, sizeof Rn);
                memcpy(t, tn, sizeof tn);
                lambda = fmax(lambda * 0.1, 1e-12);
                double step = 0.0;
                for (int q = 0; q < 6; ++q) step += d[q] * d[q];
                if (step < 1e-24) return;
            } else {
                lambda *= 10.0;
            }
        }
        if (!accepted) return;
        if (cost - new_cost <= 1e-10 * cost) return; /* converged to ~1e-5 relative in RMSE */
    }
}

/* Re-orthonormalises R (polar decomposition via SVD): keeps accumulated LM updates exact. */
static void orthonormalise(double R[9])
{
    double U[9], S[3], V[9];
    ckp__svd3(R, U, S, V);
    ckp__mat3_mul_bt(U, V, R);
    if (ckp__det3(R) < 0.0) {
        for (int r = 0; r < 3; ++r) U[r * 3 + 2] = -U[r * 3 + 2];
        ckp__mat3_mul_bt(U, V, R);
    }
}

/* ============================================================================================
 * Public solvers
 * ========================================================================================== */

/* OpenCV-compatible adaptive iteration count (RANSACUpdateNumIters semantics). */
static int32_t update_num_iters(double conf, double outlier_ratio, int32_t max_iters)
{
    double ep = fmin(fmax(outlier_ratio, 0.0), 1.0);
    double num = log(fmax(1.0 - conf, DBL_MIN));
    double denom = 1.0 - pow(1.0 - ep, SAMPLE_SIZE);
    if (denom < DBL_MIN) return 0;
    denom = log(denom);
    if (denom >= 0.0 || -num >= max_iters * (-denom)) return max_iters;
    return (int32_t)lround(num / denom);
}

static void gather(const uint8_t *flags, int32_t m, int32_t *sel, int32_t *k)
{
    int32_t n = 0;
    for (int32_t i = 0; i < m; ++i)
        if (flags[i]) sel[n++] = i;
    *k = n;
}

/* Converts a normalised-frame pose to the caller's frame and fills the result. */
static void finish_result(const pnp_ctx *c, const double R[9], const double t[3], int32_t n_inl,
                          double sse, int32_t iterations, ckp_pnp_result *out)
{
    memset(out, 0, sizeof *out);
    memcpy(out->pose.R, R, 9 * sizeof(double));
    for (int d = 0; d < 3; ++d)
        out->pose.t[d] = c->scale * t[d] - (R[d * 3 + 0] * c->centre[0] +
                                            R[d * 3 + 1] * c->centre[1] +
                                            R[d * 3 + 2] * c->centre[2]);
    out->n_valid = c->m;
    out->n_inliers = n_inl;
    out->reproj_rmse_px = n_inl > 0 ? sqrt(sse / n_inl) : 0.0;
    out->inlier_ratio = c->m > 0 ? (double)n_inl / c->m : 0.0;
    out->iterations = iterations;
}

static int pose_ok(const ckp_pnp_result *r)
{
    for (int i = 0; i < 9; ++i)
        if (!isfinite(r->pose.R[i])) return 0;
    for (int i = 0; i < 3; ++i)
        if (!isfinite(r->pose.t[i])) return 0;
    return r->pose.t[2] > 0.0;
}

static ckp_status check_common(const double *pts3d, const double *pts2d, int32_t n,
                               const ckp_camera *cam, const void *out, const char *who)
{
    if (!pts3d || !pts2d || !out)
        return ckp__fail(CKP_E_INVALID_ARG, "%s: %s is NULL", who,
                         !pts3d ? "pts3d_mm" : !pts2d ? "pts2d_px" : "out");
    if (n < 0) return ckp__fail(CKP_E_INVALID_ARG, "%s: n = %d is negative", who, (int)n);
    if (n > CKP_GEOMETRY_MAX_POINTS)
        return ckp__fail(CKP_E_LIMIT, "%s: n = %d exceeds %d", who, (int)n,
                         CKP_GEOMETRY_MAX_POINTS);
    ckp_status st = ckp_camera_validate(cam, 0, 0);
    if (st != CKP_OK) ckp__error_prefix("%s", who);
    return st;
}

ckp_status ckp_solve_pnp_ransac(const double *pts3d_mm, const double *pts2d_px,
                                const uint8_t *valid, int32_t n, const ckp_camera *cam,
                                const ckp_ransac_params *p, ckp_pnp_result *out,
                                uint8_t *out_inlier_mask)
{
    static const char who[] = "solve_pnp_ransac";
    ckp__clear_error();
    if (out) memset(out, 0, sizeof *out);
    if (out_inlier_mask && n > 0 && n <= CKP_GEOMETRY_MAX_POINTS)
        memset(out_inlier_mask, 0, (size_t)n);
    ckp_status st = check_common(pts3d_mm, pts2d_px, n, cam, out, who);
    if (st != CKP_OK) return st;
    ckp_ransac_params defaults;
    if (!p) {
        ckp_ransac_params_init(&defaults);
        p = &defaults;
    }
    st = check_params(p);
    if (st != CKP_OK) return st;

    pnp_ctx c;
    st = ctx_build(&c, pts3d_mm, pts2d_px, valid, n, cam, p->min_points, who);
    if (st != CKP_OK) return st;
    c.thr2 = p->reproj_threshold_px * p->reproj_threshold_px;
    const int32_t m = c.m;

    ckp_rng rng;
    rng_seed(&rng, p->seed);
    double bestR[9] = {0}, bestt[3] = {0};
    int32_t best_cnt = 0;
    int32_t niters = p->max_iterations;
    int32_t it = 0;
    for (; it < niters; ++it) {
        int32_t smp[SAMPLE_SIZE];
        for (int a = 0; a < SAMPLE_SIZE; ++a) {
            int dup;
            do {
                smp[a] = (int32_t)rng_below(&rng, (uint32_t)m);
                dup = 0;
                for (int b = 0; b < a; ++b) dup |= (smp[b] == smp[a]);
            } while (dup);
        }
        double R[9], t[3];
        if (epnp_solve(&c, smp, SAMPLE_SIZE, EPNP_REDUCED, R, t) != 0) continue;
        int32_t cnt = score_pose(&c, R, t, c.inl, best_cnt + 1);
        if (cnt <= best_cnt) continue;
        /* Local optimisation: re-fit on the inliers while that adds inliers. */
        for (int lo = 0; lo < 2 && cnt > SAMPLE_SIZE; ++lo) {
            int32_t k;
            double R2[9], t2[3];
            gather(c.inl, m, c.sel, &k);
            if (epnp_solve(&c, c.sel, k, EPNP_REDUCED, R2, t2) != 0) break;
            int32_t cnt2 = score_pose(&c, R2, t2, c.tmp, cnt + 1);
            if (cnt2 <= cnt) break;
            cnt = cnt2;
            memcpy(R, R2, sizeof R);
            memcpy(t, t2, sizeof t);
            uint8_t *sw = c.inl;
            c.inl = c.tmp;
            c.tmp = sw;
        }
        best_cnt = cnt;
        memcpy(bestR, R, sizeof R);
        memcpy(bestt, t, sizeof t);
        memcpy(c.best, c.inl, (size_t)m);
        if (p->adaptive)
            niters = update_num_iters(p->confidence, (double)(m - best_cnt) / m, niters);
    }

    if (best_cnt < p->min_points) {
        ctx_free(&c);
        return ckp__fail(CKP_E_PNP_NO_CONSENSUS,
                         "%s: no hypothesis reached %d inliers in front of the camera (best %d of "
                         "%d usable, %d iterations, threshold %g px)",
                         who, (int)p->min_points, (int)best_cnt, (int)m, (int)it,
                         p->reproj_threshold_px);
    }

    /* Final fit: EPnP (full MᵀM) on the inliers, then LM, re-selecting inliers. A refit is
     * kept unless it loses more than 10 % of the inliers (a sign that it diverged). */
    double R[9], t[3];
    memcpy(R, bestR, sizeof R);
    memcpy(t, bestt, sizeof t);
    int32_t cnt = best_cnt;
    {
        int32_t k;
        double R2[9], t2[3];
        gather(c.best, m, c.sel, &k);
        if (epnp_solve(&c, c.sel, k, EPNP_FULL, R2, t2) == 0) {
            int32_t cnt2 = score_pose(&c, R2, t2, c.tmp, 0);
            if (cnt2 >= p->min_points && 10 * (int64_t)cnt2 >= 9 * (int64_t)cnt) {
                memcpy(R, R2, sizeof R);
                memcpy(t, t2, sizeof t);
                cnt = cnt2;
                memcpy(c.best, c.tmp, (size_t)m);
            }
        }
    }
    if (p->refine) {
        for (int round = 0; round < FINAL_ROUNDS; ++round) {
            int32_t k;
            double R2[9], t2[3];
            gather(c.best, m, c.sel, &k);
            memcpy(R2, R, sizeof R);
            memcpy(t2, t, sizeof t);
            lm_refine(&c, c.sel, k, R2, t2);
            orthonormalise(R2);
            int32_t cnt2 = score_pose(&c, R2, t2, c.tmp, 0);
            if (cnt2 < p->min_points || 10 * (int64_t)cnt2 < 9 * (int64_t)cnt) break;
            int same = memcmp(c.tmp, c.best, (size_t)m) == 0;
            memcpy(R, R2, sizeof R);
            memcpy(t, t2, sizeof t);
            cnt = cnt2;
            memcpy(c.best, c.tmp, (size_t)m);
            if (same) break;
        }
    }

    /* Final inlier set, statistics and cheirality. */
    cnt = score_pose(&c, R, t, c.best, 0);
    int32_t k;
    gather(c.best, m, c.sel, &k);
    double sse = (k > 0) ? subset_cost(&c, c.sel, k, R, t) : 0.0;
    finish_result(&c, R, t, cnt, sse, it, out);
    const double need_ratio = p->min_inlier_ratio * m;
    if (cnt < p->min_points || (double)cnt < need_ratio || !pose_ok(out) || !isfinite(sse)) {
        double tz = out->pose.t[2];
        memset(out, 0, sizeof *out);
        ctx_free(&c);
        return ckp__fail(CKP_E_PNP_NO_CONSENSUS,
                         "%s: final pose rejected (%d inliers of %d usable, need >= %d and >= "
                         "%.3g of them; t_z = %g mm must be > 0)",
                         who, (int)cnt, (int)m, (int)p->min_points, p->min_inlier_ratio, tz);
    }
    if (out_inlier_mask)
        for (int32_t j = 0; j < k; ++j) out_inlier_mask[c.orig[c.sel[j]]] = 1;
    ctx_free(&c);
    return CKP_OK;
}

ckp_status ckp_solve_pnp_epnp(const double *pts3d_mm, const double *pts2d_px,
                              const uint8_t *valid, int32_t n, const ckp_camera *cam,
                              int32_t refine, ckp_pnp_result *out)
{
    static const char who[] = "solve_pnp_epnp";
    ckp__clear_error();
    if (out) memset(out, 0, sizeof *out);
    ckp_status st = check_common(pts3d_mm, pts2d_px, n, cam, out, who);
    if (st != CKP_OK) return st;
    if (refine != 0 && refine != 1)
        return ckp__fail(CKP_E_INVALID_ARG, "%s: refine = %d must be 0 or 1", who, (int)refine);
    pnp_ctx c;
    /* 5, not 4: for 4 non-coplanar points the N = 4 linearisation is underdetermined and EPnP
     * returns a wrong pose in about a quarter of random cases; from 5 points on it is exact. */
    st = ctx_build(&c, pts3d_mm, pts2d_px, valid, n, cam, 5, who);
    if (st != CKP_OK) return st;
    double R[9], t[3];
    if (epnp_solve(&c, NULL, c.m, EPNP_FULL, R, t) != 0) {
        ctx_free(&c);
        return ckp__fail(CKP_E_PNP_DEGENERATE, "%s: EPnP found no solution in front of the camera",
                         who);
    }
    if (refine) {
        lm_refine(&c, NULL, c.m, R, t);
        orthonormalise(R);
    }
    double sse = subset_cost(&c, NULL, c.m, R, t);
    finish_result(&c, R, t, c.m, sse, 0, out);
    if (!isfinite(sse) || !pose_ok(out)) {
        double tz = out->pose.t[2];
        memset(out, 0, sizeof *out);
        ctx_free(&c);
        return ckp__fail(CKP_E_PNP_NO_CONSENSUS,
                         "%s: solution puts points behind the camera (t_z = %g mm)", who, tz);
    }
    ctx_free(&c);
    return CKP_OK;
}

ckp_status ckp_reprojection_stats(const double *pts3d_mm, const double *pts2d_px,
                                  const uint8_t *valid, int32_t n, const ckp_camera *cam,
                                  const ckp_pose *pose, double threshold_px, ckp_reproj_stats *out,
                                  uint8_t *out_inlier_mask, double *out_err_px)
{
    static const char who[] = "reprojection_stats";
    ckp__clear_error();
    if (out) memset(out, 0, sizeof *out);
    int n_ok = n > 0 && n <= CKP_GEOMETRY_MAX_POINTS;
    if (out_inlier_mask && n_ok) memset(out_inlier_mask, 0, (size_t)n);
    if (out_err_px && n_ok) memset(out_err_px, 0, sizeof(double) * (size_t)n);
    ckp_status st = check_common(pts3d_mm, pts2d_px, n, cam, out, who);
    if (st != CKP_OK) return st;
    if (!pose) return ckp__fail(CKP_E_INVALID_ARG, "%s: pose is NULL", who);
    if (!isfinite(threshold_px) || !(threshold_px > 0.0))
        return ckp__fail(CKP_E_INVALID_ARG, "%s: threshold_px = %g must be finite and > 0", who,
                         threshold_px);
    for (int i = 0; i < 9; ++i)
        if (!isfinite(pose->R[i])) return ckp__fail(CKP_E_NUMERIC, "%s: pose.R is not finite", who);
    for (int i = 0; i < 3; ++i)
        if (!isfinite(pose->t[i])) return ckp__fail(CKP_E_NUMERIC, "%s: pose.t is not finite", who);

    const double *R = pose->R, *t = pose->t;
    const double thr2 = threshold_px * threshold_px;
    ckp_reproj_stats s;
    memset(&s, 0, sizeof s);
    double sse_in = 0.0, sse_all = 0.0;
    int32_t n_front = 0;
    for (int32_t i = 0; i < n; ++i) {
        double err = NAN;
        double xn, yn;
        const double *p3 = pts3d_mm + 3 * (size_t)i;
        if ((!valid || valid[i]) && usable_point(p3, pts2d_px + 2 * (size_t)i, cam, &xn, &yn)) {
            ++s.n_valid;
            double xc = R[0] * p3[0] + R[1] * p3[1] + R[2] * p3[2] + t[0];
            double yc = R[3] * p3[0] + R[4] * p3[1] + R[5] * p3[2] + t[1];
            double zc = R[6] * p3[0] + R[7] * p3[1] + R[8] * p3[2] + t[2];
            if (!(zc > 0.0)) {
                ++s.n_behind;
                err = INFINITY;
            } else {
                double dx = xc / zc - xn, dy = yc / zc - yn;
                double ex = cam->fx * dx + cam->skew * dy, ey = cam->fy * dy;
                double e2 = ex * ex + ey * ey;
                err = sqrt(e2);
                ++n_front;
                sse_all += e2;
                if (err > s.max_err_px) s.max_err_px = err;
                if (e2 < thr2) {
                    ++s.n_inliers;
                    sse_in += e2;
                    if (out_inlier_mask) out_inlier_mask[i] = 1;
                }
            }
        }
        if (out_err_px) out_err_px[i] = err;
    }
    s.inlier_ratio = s.n_valid > 0 ? (double)s.n_inliers / s.n_valid : 0.0;
    s.rmse_inliers_px = s.n_inliers > 0 ? sqrt(sse_in / s.n_inliers) : 0.0;
    s.rmse_all_px = n_front > 0 ? sqrt(sse_all / n_front) : 0.0;
    if (!isfinite(s.rmse_all_px) || !isfinite(s.max_err_px)) {
        if (out_inlier_mask) memset(out_inlier_mask, 0, (size_t)n);
        if (out_err_px) memset(out_err_px, 0, sizeof(double) * (size_t)n);
        return ckp__fail(CKP_E_NUMERIC, "%s: reprojection errors overflow", who);
    }
    *out = s;
    return CKP_OK;
}
