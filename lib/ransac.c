/*
 * ransac.c — the PnP solvers' pipeline around EPnP (epnp.c): the RANSAC parameters, the
 * deterministic sampler, the working set (filtered and normalised correspondences, pose
 * scoring), Levenberg-Marquardt refinement, the public solvers ckp_solve_pnp_ransac() and
 * ckp_solve_pnp_epnp(), and ckp_reprojection_stats().
 *
 * Pipeline of ckp_solve_pnp_ransac() (the header is the user-level manual):
 *
 *   filter (finite, in range)  ->  normalise (3D: centre + unit RMS; 2D: K⁻¹)
 *   ->  degeneracy (PCA of the cloud)  ->  RANSAC over 5-point EPnP hypotheses
 *   ->  EPnP on all inliers  ->  Levenberg-Marquardt on the inliers  ->  cheirality check
 *
 * All per-call scratch (about 84 bytes per point) is one ckp__malloc block; the RANSAC loop,
 * the EPnP solver and the LM iterations allocate nothing.
 */
#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "linalg.h"
#include "pnp_internal.h"

#define LM_MAX_ITERS 10
#define FINAL_ROUNDS 3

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
    p->sampler = CKP_SAMPLER_PROSAC;
}

static ckp_status check_params(const ckp_ransac_params *p)
{
    if (p->struct_size != sizeof *p)
        return ckp__fail(
            CKP_E_INVALID_ARG,
            "ransac_params.struct_size = %u, expected %u (call ckp_ransac_params_init)",
            (unsigned)p->struct_size, (unsigned)sizeof *p);
    if (p->max_iterations < 1 || p->max_iterations > 1000000)
        return ckp__fail(CKP_E_INVALID_ARG,
                         "ransac_params.max_iterations = %d outside [1, 1000000]",
                         (int)p->max_iterations);
    if (!isfinite(p->reproj_threshold_px) || !(p->reproj_threshold_px > 0.0))
        return ckp__fail(CKP_E_INVALID_ARG,
                         "ransac_params.reproj_threshold_px = %g must be finite and > 0",
                         p->reproj_threshold_px);
    if (!(p->confidence > 0.0 && p->confidence < 1.0))
        return ckp__fail(CKP_E_INVALID_ARG, "ransac_params.confidence = %g outside (0, 1)",
                         p->confidence);
    if (p->min_points < CKP__PNP_SAMPLE_SIZE || p->min_points > CKP_GEOMETRY_MAX_POINTS)
        return ckp__fail(CKP_E_INVALID_ARG, "ransac_params.min_points = %d outside [%d, %d]",
                         (int)p->min_points, CKP__PNP_SAMPLE_SIZE, CKP_GEOMETRY_MAX_POINTS);
    if (p->refine != 0 && p->refine != 1)
        return ckp__fail(CKP_E_INVALID_ARG, "ransac_params.refine = %d must be 0 or 1",
                         (int)p->refine);
    if (p->adaptive != 0 && p->adaptive != 1)
        return ckp__fail(CKP_E_INVALID_ARG, "ransac_params.adaptive = %d must be 0 or 1",
                         (int)p->adaptive);
    if (!(p->min_inlier_ratio >= 0.0 && p->min_inlier_ratio <= 1.0))
        return ckp__fail(CKP_E_INVALID_ARG, "ransac_params.min_inlier_ratio = %g outside [0, 1]",
                         p->min_inlier_ratio);
    if (p->sampler != CKP_SAMPLER_UNIFORM && p->sampler != CKP_SAMPLER_PROSAC)
        return ckp__fail(CKP_E_INVALID_ARG, "ransac_params.sampler = %d is not a CKP_SAMPLER_*",
                         (int)p->sampler);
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

static uint64_t rotl64(uint64_t x, int k)
{
    return (x << k) | (x >> (64 - k));
}

static void rng_seed(ckp_rng *r, uint64_t seed)
{
    uint64_t st = seed;
    for (int i = 0; i < 4; ++i)
        r->s[i] = splitmix64_next(&st);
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

/* The working set itself, ckp__pnp_ctx, is defined in pnp_internal.h (epnp.c reads it). */

/* Filters, allocates and normalises. Returns CKP_OK, CKP_E_NUMERIC, CKP_E_PNP_TOO_FEW,
 * CKP_E_PNP_DEGENERATE or CKP_E_NOMEM (ctx->block freed on error). */
static ckp_status ctx_build(ckp__pnp_ctx *c, const double *pts3d, const double *pts2d,
                            const uint8_t *valid, int32_t n, const ckp_camera *cam,
                            int32_t min_points, const char *who)
{
    memset(c, 0, sizeof *c);
    int32_t n_sel = 0, m = 0;
    for (int32_t i = 0; i < n; ++i) {
        if (valid && !valid[i]) continue;
        ++n_sel;
        double x, y;
        if (ckp__pnp_usable_point(pts3d + 3 * (size_t)i, pts2d + 2 * (size_t)i, cam, &x, &y)) ++m;
    }
    if (n_sel > 0 && m == 0)
        return ckp__fail(CKP_E_NUMERIC,
                         "%s: all %d selected correspondences are non-finite or out of range", who,
                         (int)n_sel);
    if (m < min_points)
        return ckp__fail(CKP_E_PNP_TOO_FEW,
                         "%s: %d usable correspondences (%d selected of n = %d), need >= %d", who,
                         (int)m, (int)n_sel, (int)n, (int)min_points);

    size_t um = (size_t)m;
    size_t bytes = um * (9 * sizeof(double) + 2 * sizeof(int32_t) + 3);
    unsigned char *blk = (unsigned char *)ckp__malloc(bytes);
    if (!blk) return ckp__fail(CKP_E_NOMEM, "%s: cannot allocate %zu bytes of scratch", who, bytes);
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
        if (!ckp__pnp_usable_point(p3, pts2d + 2 * (size_t)i, cam, &x, &y)) continue;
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
        ckp__cov3_add(cov, dx, dy, dz);
    }
    ckp__cov3_symmetrize(cov);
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
    if (!(s2 > CKP__PNP_DEGENERATE_RATIO * s1)) {
        ckp__free(blk);
        c->block = NULL;
        return ckp__fail(CKP_E_PNP_DEGENERATE,
                         "%s: usable 3D points are collinear or two-valued (sigma2/sigma1 = %.3g "
                         "< %g)",
                         who, s1 > 0 ? s2 / s1 : 0.0, CKP__PNP_DEGENERATE_RATIO);
    }
    return CKP_OK;
}

static void ctx_free(ckp__pnp_ctx *c)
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
    const double r0 = pr[0], r1 = pr[1], r2 = pr[2], r3 = pr[3], r4 = pr[4], r5 = pr[5], r6 = pr[6],
                 r7 = pr[7], r8 = pr[8], t0 = pr[9], t1 = pr[10], t2 = pr[11], fx = pr[12],
                 fy = pr[13], sk = pr[14], thr2 = pr[15];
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
static int32_t score_pose(const ckp__pnp_ctx *c, const double *R, const double *t, uint8_t *inl,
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
        cnt +=
            score_block(c->X + i0, c->Y + i0, c->Z + i0, c->xn + i0, c->yn + i0, inl + i0, len, pr);
        if (need > 0 && cnt + (c->m - i0 - len) < need) return -1;
    }
    return cnt;
}

/* ============================================================================================
 * Levenberg-Marquardt on (rotation, t), left-multiplicative rotation update R <- exp([w])·R
 * ========================================================================================== */

static int lm_normal_eq(const ckp__pnp_ctx *c, const int32_t *sel, int32_t k, const double R[9],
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
            for (int b = a; b < 6; ++b)
                A[idx++] += je[0][a] * je[0][b] + je[1][a] * je[1][b];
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

static void lm_refine(const ckp__pnp_ctx *c, const int32_t *sel, int32_t k, double R[9],
                      double t[3])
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
            double cn = ckp__pnp_subset_cost(c, sel, k, Rn, tn);
            if (cn < cost) {
                accepted = 1;
                new_cost = cn;
                memcpy(R, Rn, sizeof Rn);
                memcpy(t, tn, sizeof tn);
                lambda = fmax(lambda * 0.1, 1e-12);
                double step = 0.0;
                for (int q = 0; q < 6; ++q)
                    step += d[q] * d[q];
                if (step < 1e-24) return;
            } else {
                lambda *= 10.0;
            }
        }
        if (!accepted) return;
        if (cost - new_cost <= 1e-10 * cost) return; /* converged to ~1e-5 relative in RMSE */
    }
}

/* ============================================================================================
 * Samplers: uniform (official) and PROSAC over the points in decreasing confidence
 * ========================================================================================== */

/* Draws smp[from..from+count) distinct from each other and from smp[0..from), below bound. */
static void draw_distinct(ckp_rng *r, uint32_t bound, int32_t *smp, int from, int count)
{
    for (int a = from; a < from + count; ++a) {
        int dup;
        do {
            smp[a] = (int32_t)rng_below(r, bound);
            dup = 0;
            for (int b = 0; b < a; ++b)
                dup |= (smp[b] == smp[a]);
        } while (dup);
    }
}

/* z of the one-sided 5 % level of the non-randomness test (normal approximation). */
#define PROSAC_Z 1.645

typedef struct prosac {
    int32_t *order;  /* m working indices, most confident first */
    int32_t *prefix; /* m + 1: prefix[k] = inliers of the best pose among order[0..k) */
    int32_t N, n;    /* every usable point; the sampling set is order[0..n) */
    double T_n;      /* the schedule's mean number of samples from a set of n */
    double T_prime;  /* the iteration from which the set grows by one */
    double beta;     /* probability that a wrong pose puts a point within the threshold */
    void *block;
} prosac;

typedef struct conf_idx {
    double c;
    int32_t i;
} conf_idx;

static int cmp_conf(const void *a, const void *b)
{
    const conf_idx *x = (const conf_idx *)a, *y = (const conf_idx *)b;
    if (x->c != y->c) return x->c > y->c ? -1 : 1;
    return (x->i > y->i) - (x->i < y->i);
}

/* Orders the working points by the caller's confidences and starts the schedule, whose T_N
 * (the paper's number of samples after which PROSAC draws as RANSAC does) is the iteration
 * budget: the set holds every point by the time the budget runs out. */
static ckp_status prosac_init(prosac *ps, const ckp__pnp_ctx *c, const double *conf, int32_t budget,
                              const char *who)
{
    const int32_t m = c->m, k = CKP__PNP_SAMPLE_SIZE;
    memset(ps, 0, sizeof *ps);
    for (int32_t w = 0; w < m; ++w) {
        const double v = conf[c->orig[w]];
        if (!(v >= 0.0 && v <= 1.0))
            return ckp__fail(CKP_E_INVALID_ARG, "%s: confidence[%d] = %g is not in [0, 1]", who,
                             (int)c->orig[w], v);
    }
    const size_t bytes = sizeof(conf_idx) * (size_t)m + sizeof(int32_t) * (2 * (size_t)m + 1);
    unsigned char *blk = (unsigned char *)ckp__malloc(bytes);
    if (!blk) return ckp__fail(CKP_E_NOMEM, "%s: out of memory for the PROSAC order", who);
    conf_idx *ci = (conf_idx *)blk;
    ps->block = blk;
    ps->order = (int32_t *)(ci + m);
    ps->prefix = ps->order + m;
    for (int32_t w = 0; w < m; ++w)
        ci[w] = (conf_idx){conf[c->orig[w]], w};
    qsort(ci, (size_t)m, sizeof *ci, cmp_conf);
    for (int32_t w = 0; w < m; ++w)
        ps->order[w] = ci[w].i;
    memset(ps->prefix, 0, sizeof(int32_t) * ((size_t)m + 1));
    ps->N = m;
    ps->n = k;
    ps->T_n = (double)budget;
    for (int i = 0; i < k; ++i)
        ps->T_n *= (double)(k - i) / (double)(m - i);
    ps->T_prime = 1.0;
    /* A wrong pose scatters the image points: the chance of one landing within the threshold
     * is about the threshold disc over the area the points span. */
    double x0 = DBL_MAX, x1 = -DBL_MAX, y0 = DBL_MAX, y1 = -DBL_MAX;
    for (int32_t w = 0; w < m; ++w) {
        x0 = fmin(x0, c->xn[w]), x1 = fmax(x1, c->xn[w]);
        y0 = fmin(y0, c->yn[w]), y1 = fmax(y1, c->yn[w]);
    }
    const double area = (x1 - x0) * c->fx * (y1 - y0) * c->fy;
    const double b = area > 0.0 ? 3.14159265358979323846 * c->thr2 / area : 0.5;
    ps->beta = fmin(fmax(b, 1e-6), 0.5);
    return CKP_OK;
}

/* Sample t (1-based) of the schedule: m points of the set, or the set's newest point and
 * m - 1 of the others while the schedule says it has not been drawn often enough. */
static void prosac_sample(prosac *ps, int32_t t, ckp_rng *r, int32_t *smp)
{
    const int k = CKP__PNP_SAMPLE_SIZE;
    if (t >= ps->T_prime && ps->n < ps->N) {
        const double T_next = ps->T_n * (ps->n + 1) / (ps->n + 1 - k);
        ps->T_prime += ceil(T_next - ps->T_n);
        ps->T_n = T_next;
        ++ps->n;
    }
    if (ps->T_prime < t || ps->n == ps->N) {
        draw_distinct(r, (uint32_t)ps->n, smp, 0, k);
    } else {
        smp[0] = ps->n - 1;
        draw_distinct(r, (uint32_t)(ps->n - 1), smp, 1, k - 1);
    }
    for (int a = 0; a < k; ++a)
        smp[a] = ps->order[smp[a]];
}

/* A new best pose's inlier flags (working order) -> the prefix counts in confidence order. */
static void prosac_update(prosac *ps, const uint8_t *best)
{
    for (int32_t j = 0; j < ps->N; ++j)
        ps->prefix[j + 1] = ps->prefix[j] + (best[ps->order[j]] != 0);
}

/* 1 when, after t samples all drawn from the current set, a better pose is unlikely to have
 * been missed there (maximality) and the set's inliers are not chance (non-randomness). */
static int prosac_done(const prosac *ps, int32_t t, double conf)
{
    const int k = CKP__PNP_SAMPLE_SIZE;
    const int32_t n = ps->n, in = ps->prefix[n];
    /* The sample's own k points fit its pose by construction: only the other n - k count, and
     * more of them must be inliers than a Binomial(n - k, beta) would give at the 5 % level. */
    const double rest = (double)(n - k);
    const double i_min =
        k + 1 + floor(rest * ps->beta + PROSAC_Z * sqrt(rest * ps->beta * (1.0 - ps->beta)));
    if (in < i_min) return 0;
    const double good = pow((double)in / n, k); /* an outlier-free sample from the set */
    if (good >= 1.0) return 1;
    return t >= log(1.0 - conf) / log(1.0 - good);
}

/* ============================================================================================
 * Public solvers
 * ========================================================================================== */

/* OpenCV-compatible adaptive iteration count (RANSACUpdateNumIters semantics). */
static int32_t update_num_iters(double conf, double outlier_ratio, int32_t max_iters)
{
    double ep = fmin(fmax(outlier_ratio, 0.0), 1.0);
    double num = log(fmax(1.0 - conf, DBL_MIN));
    double denom = 1.0 - pow(1.0 - ep, CKP__PNP_SAMPLE_SIZE);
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
static void finish_result(const ckp__pnp_ctx *c, const double R[9], const double t[3],
                          int32_t n_inl, double sse, int32_t iterations, ckp_pnp_result *out)
{
    memset(out, 0, sizeof *out);
    memcpy(out->pose.R, R, 9 * sizeof(double));
    for (int d = 0; d < 3; ++d)
        out->pose.t[d] =
            c->scale * t[d] - (R[d * 3 + 0] * c->centre[0] + R[d * 3 + 1] * c->centre[1] +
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
                         !pts3d   ? "pts3d_mm"
                         : !pts2d ? "pts2d_px"
                                  : "out");
    if (n < 0) return ckp__fail(CKP_E_INVALID_ARG, "%s: n = %d is negative", who, (int)n);
    if (n > CKP_GEOMETRY_MAX_POINTS)
        return ckp__fail(CKP_E_LIMIT, "%s: n = %d exceeds %d", who, (int)n,
                         CKP_GEOMETRY_MAX_POINTS);
    ckp_status st = ckp_camera_validate(cam, 0, 0);
    if (st != CKP_OK) ckp__error_prefix("%s", who);
    return st;
}

static ckp_status solve_ransac(const double *pts3d_mm, const double *pts2d_px, const uint8_t *valid,
                               const double *confidence, int32_t n, const ckp_camera *cam,
                               const ckp_ransac_params *p, ckp_pnp_result *out,
                               uint8_t *out_inlier_mask, const char *who)
{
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

    ckp__pnp_ctx c;
    st = ctx_build(&c, pts3d_mm, pts2d_px, valid, n, cam, p->min_points, who);
    if (st != CKP_OK) return st;
    c.thr2 = p->reproj_threshold_px * p->reproj_threshold_px;
    const int32_t m = c.m;
    prosac ps = {0};
    const int use_prosac = confidence && p->sampler == CKP_SAMPLER_PROSAC;
    if (use_prosac && (st = prosac_init(&ps, &c, confidence, p->max_iterations, who)) != CKP_OK) {
        ctx_free(&c);
        return st;
    }

    ckp_rng rng;
    rng_seed(&rng, p->seed);
    double bestR[9] = {0}, bestt[3] = {0};
    int32_t best_cnt = 0;
    int32_t niters = p->max_iterations;
    int32_t it = 0;
    for (; it < niters; ++it) {
        /* PROSAC's own stop, once the best pose would be accepted (steps 5-6) */
        if (use_prosac && p->adaptive && best_cnt >= p->min_points &&
            best_cnt >= p->min_inlier_ratio * m && prosac_done(&ps, it, p->confidence))
            break;
        int32_t smp[CKP__PNP_SAMPLE_SIZE];
        if (use_prosac)
            prosac_sample(&ps, it + 1, &rng, smp);
        else
            draw_distinct(&rng, (uint32_t)m, smp, 0, CKP__PNP_SAMPLE_SIZE);
        double R[9], t[3];
        if (ckp__epnp_solve(&c, smp, CKP__PNP_SAMPLE_SIZE, CKP__EPNP_REDUCED, R, t) != 0) continue;
        int32_t cnt = score_pose(&c, R, t, c.inl, best_cnt + 1);
        if (cnt <= best_cnt) continue;
        /* Local optimisation: re-fit on the inliers while that adds inliers. */
        for (int lo = 0; lo < 2 && cnt > CKP__PNP_SAMPLE_SIZE; ++lo) {
            int32_t k;
            double R2[9], t2[3];
            gather(c.inl, m, c.sel, &k);
            if (ckp__epnp_solve(&c, c.sel, k, CKP__EPNP_REDUCED, R2, t2) != 0) break;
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
        if (use_prosac) prosac_update(&ps, c.best);
        if (p->adaptive)
            niters = update_num_iters(p->confidence, (double)(m - best_cnt) / m, niters);
    }
    ckp__free(ps.block);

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
        if (ckp__epnp_solve(&c, c.sel, k, CKP__EPNP_FULL, R2, t2) == 0) {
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
            ckp__pnp_svd_rotation(R2, R2);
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
    double sse = (k > 0) ? ckp__pnp_subset_cost(&c, c.sel, k, R, t) : 0.0;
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
        for (int32_t j = 0; j < k; ++j)
            out_inlier_mask[c.orig[c.sel[j]]] = 1;
    ctx_free(&c);
    return CKP_OK;
}

ckp_status ckp_solve_pnp_ransac(const double *pts3d_mm, const double *pts2d_px,
                                const uint8_t *valid, int32_t n, const ckp_camera *cam,
                                const ckp_ransac_params *p, ckp_pnp_result *out,
                                uint8_t *out_inlier_mask)
{
    return solve_ransac(pts3d_mm, pts2d_px, valid, NULL, n, cam, p, out, out_inlier_mask,
                        "solve_pnp_ransac");
}

ckp_status ckp_solve_pnp_ransac_conf(const double *pts3d_mm, const double *pts2d_px,
                                     const uint8_t *valid, const double *confidence, int32_t n,
                                     const ckp_camera *cam, const ckp_ransac_params *p,
                                     ckp_pnp_result *out, uint8_t *out_inlier_mask)
{
    return solve_ransac(pts3d_mm, pts2d_px, valid, confidence, n, cam, p, out, out_inlier_mask,
                        "solve_pnp_ransac_conf");
}

ckp_status ckp_solve_pnp_epnp(const double *pts3d_mm, const double *pts2d_px, const uint8_t *valid,
                              int32_t n, const ckp_camera *cam, int32_t refine, ckp_pnp_result *out)
{
    static const char who[] = "solve_pnp_epnp";
    ckp__clear_error();
    if (out) memset(out, 0, sizeof *out);
    ckp_status st = check_common(pts3d_mm, pts2d_px, n, cam, out, who);
    if (st != CKP_OK) return st;
    if (refine != 0 && refine != 1)
        return ckp__fail(CKP_E_INVALID_ARG, "%s: refine = %d must be 0 or 1", who, (int)refine);
    ckp__pnp_ctx c;
    /* 5, not 4: for 4 non-coplanar points the N = 4 linearisation is underdetermined and EPnP
     * returns a wrong pose in about a quarter of random cases; from 5 points on it is exact. */
    st = ctx_build(&c, pts3d_mm, pts2d_px, valid, n, cam, 5, who);
    if (st != CKP_OK) return st;
    double R[9], t[3];
    if (ckp__epnp_solve(&c, NULL, c.m, CKP__EPNP_FULL, R, t) != 0) {
        ctx_free(&c);
        return ckp__fail(CKP_E_PNP_DEGENERATE, "%s: EPnP found no solution in front of the camera",
                         who);
    }
    if (refine) {
        lm_refine(&c, NULL, c.m, R, t);
        ckp__pnp_svd_rotation(R, R);
    }
    double sse = ckp__pnp_subset_cost(&c, NULL, c.m, R, t);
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

/* ============================================================================================
 * Reprojection statistics
 * ========================================================================================== */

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
        if ((!valid || valid[i]) &&
            ckp__pnp_usable_point(p3, pts2d_px + 2 * (size_t)i, cam, &xn, &yn)) {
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
