/*
 * metrics.c — pose-error metrics with the BOP toolkit's definitions (bop_toolkit_lib/
 * pose_error.py, misc.get_symmetry_transformations) and the aggregate scores of the official
 * CheckerPose evaluation (compute_auc_posecnn, ADD(-S) pass rates).
 *
 * Numerical notes
 * - Distances between two posed copies of a point p are computed as ||ΔR·p + Δt|| with
 *   ΔR = R_e − R_g, Δt = t_e − t_g, which equals BOP's ||(R_e·p + t_e) − (R_g·p + t_g)|| up to
 *   rounding (and is slightly more accurate: no cancellation of two large translations).
 * - ADD-S uses an exact nearest-neighbour search over a uniform grid (ring search with a
 *   distance bound), so it returns the brute-force answer in about O(n) time for surface
 *   point sets instead of O(n²).
 */
#include <float.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "ckp_internal.h"
#include "linalg.h"

/* ---- argument checks ------------------------------------------------------------------------ */

static int pose_finite(const ckp_pose *p)
{
    for (int i = 0; i < 9; ++i)
        if (!isfinite(p->R[i])) return 0;
    for (int i = 0; i < 3; ++i)
        if (!isfinite(p->t[i])) return 0;
    return 1;
}

/* The common start of the pose metrics: clears the error and *out, then checks the poses and
 * the points, naming `who`. */
static ckp_status check_points(const char *who, const ckp_pose *est, const ckp_pose *gt,
                               const double *pts, int32_t n, double *out)
{
    ckp__clear_error();
    if (out) *out = 0.0;
    if (!est || !gt || !pts || !out)
        return ckp__fail(CKP_E_INVALID_ARG, "%s: %s is NULL", who,
                         !est   ? "est"
                         : !gt  ? "gt"
                         : !pts ? "pts_mm"
                                : "out");
    if (n <= 0) return ckp__fail(CKP_E_INVALID_ARG, "%s: n = %d must be >= 1", who, (int)n);
    if (n > CKP_GEOMETRY_MAX_POINTS)
        return ckp__fail(CKP_E_LIMIT, "%s: n = %d exceeds %d", who, (int)n,
                         CKP_GEOMETRY_MAX_POINTS);
    if (!pose_finite(est)) return ckp__fail(CKP_E_NUMERIC, "%s: est pose is not finite", who);
    if (!pose_finite(gt)) return ckp__fail(CKP_E_NUMERIC, "%s: gt pose is not finite", who);
    for (int32_t i = 0; i < 3 * n; ++i)
        if (!isfinite(pts[i]))
            return ckp__fail(CKP_E_NUMERIC, "%s: pts_mm[%d] (point %d) is not finite", who, (int)i,
                             (int)(i / 3));
    return CKP_OK;
}

static ckp_status finish(const char *who, double v, double *out)
{
    if (!isfinite(v)) return ckp__fail(CKP_E_NUMERIC, "%s: result is not finite", who);
    *out = v;
    return CKP_OK;
}

static void transform(const double R[9], const double t[3], const double p[3], double q[3])
{
    q[0] = R[0] * p[0] + R[1] * p[1] + R[2] * p[2] + t[0];
    q[1] = R[3] * p[0] + R[4] * p[1] + R[5] * p[2] + t[1];
    q[2] = R[6] * p[0] + R[7] * p[1] + R[8] * p[2] + t[2];
}

static void project(const ckp_camera *cam, const double q[3], double uv[2])
{
    double x = q[0] / q[2], y = q[1] / q[2];
    uv[0] = cam->fx * x + cam->skew * y + cam->cx;
    uv[1] = cam->fy * y + cam->cy;
}

/* ---- ADD ------------------------------------------------------------------------------------ */

ckp_status ckp_add(const ckp_pose *est, const ckp_pose *gt, const double *pts_mm, int32_t n,
                   double *out_mm)
{
    ckp_status st = check_points("add", est, gt, pts_mm, n, out_mm);
    if (st != CKP_OK) return st;
    double dR[9], dt[3];
    for (int i = 0; i < 9; ++i)
        dR[i] = est->R[i] - gt->R[i];
    for (int i = 0; i < 3; ++i)
        dt[i] = est->t[i] - gt->t[i];
    double sum = 0.0;
    for (int32_t i = 0; i < n; ++i) {
        double q[3];
        transform(dR, dt, pts_mm + 3 * (size_t)i, q);
        sum += sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2]);
    }
    return finish("add", sum / n, out_mm);
}

/* ---- ADD-S: exact nearest neighbours on a uniform grid --------------------------------------- */

typedef struct nn_grid {
    const double *pts; /* 3n, the indexed points               */
    double lo[3], h;   /* grid origin and cell size            */
    int32_t dim[3];    /* cells per axis                       */
    int32_t *start;    /* ncell + 1 offsets into order         */
    int32_t *order;    /* n point indices sorted by cell       */
} nn_grid;

static int32_t cell_coord(const nn_grid *g, int d, double v)
{
    double f = floor((v - g->lo[d]) / g->h);
    if (!(f > 0.0)) return 0;
    if (f >= (double)(g->dim[d] - 1)) return g->dim[d] - 1;
    return (int32_t)f;
}

/* Builds the grid; `mem` must hold (ncell + 1) + n int32 (see grid_size()). */
static void grid_plan(const double *pts, int32_t n, nn_grid *g)
{
    double lo[3] = {pts[0], pts[1], pts[2]}, hi[3] = {pts[0], pts[1], pts[2]};
    for (int32_t i = 1; i < n; ++i)
        for (int d = 0; d < 3; ++d) {
            double v = pts[3 * (size_t)i + d];
            if (v < lo[d]) lo[d] = v;
            if (v > hi[d]) hi[d] = v;
        }
    double ext = 0.0;
    for (int d = 0; d < 3; ++d)
        ext = fmax(ext, hi[d] - lo[d]);
    double h = (ext > 0.0) ? ext / cbrt((double)n) : 1.0;
    if (!(h > 0.0) || !isfinite(h)) h = 1.0;
    for (;;) {
        double cells = 1.0;
        for (int d = 0; d < 3; ++d) {
            double k = floor((hi[d] - lo[d]) / h) + 1.0;
            g->dim[d] = (int32_t)fmin(k, 1e6);
            cells *= g->dim[d];
        }
        if (cells <= 4.0 * n + 64.0) break;
        h *= 1.26;
    }
    for (int d = 0; d < 3; ++d)
        g->lo[d] = lo[d];
    g->h = h;
    g->pts = pts;
}

static int64_t grid_cells(const nn_grid *g)
{
    return (int64_t)g->dim[0] * g->dim[1] * g->dim[2];
}

static void grid_fill(nn_grid *g, int32_t n)
{
    int64_t nc = grid_cells(g);
    memset(g->start, 0, sizeof(int32_t) * (size_t)(nc + 1));
    for (int32_t i = 0; i < n; ++i) {
        const double *p = g->pts + 3 * (size_t)i;
        int64_t c =
            ((int64_t)cell_coord(g, 2, p[2]) * g->dim[1] + cell_coord(g, 1, p[1])) * g->dim[0] +
            cell_coord(g, 0, p[0]);
        g->start[c + 1]++;
    }
    for (int64_t c = 0; c < nc; ++c)
        g->start[c + 1] += g->start[c];
    /* Counting sort; use `order` itself with a running cursor per cell kept in start[c]. */
    for (int32_t i = 0; i < n; ++i) {
        const double *p = g->pts + 3 * (size_t)i;
        int64_t c =
            ((int64_t)cell_coord(g, 2, p[2]) * g->dim[1] + cell_coord(g, 1, p[1])) * g->dim[0] +
            cell_coord(g, 0, p[0]);
        g->order[g->start[c]++] = i;
    }
    for (int64_t c = nc; c > 0; --c)
        g->start[c] = g->start[c - 1];
    g->start[0] = 0;
}

static void scan_cell(const nn_grid *g, int64_t c, const double q[3], double *best)
{
    for (int32_t k = g->start[c]; k < g->start[c + 1]; ++k) {
        const double *p = g->pts + 3 * (size_t)g->order[k];
        double dx = p[0] - q[0], dy = p[1] - q[1], dz = p[2] - q[2];
        double d2 = dx * dx + dy * dy + dz * dz;
        if (d2 < *best) *best = d2;
    }
}

/* Squared distance from q to its nearest grid point. */
static double grid_nearest2(const nn_grid *g, const double q[3])
{
    int32_t home[3];
    for (int d = 0; d < 3; ++d)
        home[d] = cell_coord(g, d, q[d]);
    double best = INFINITY;
    for (int32_t r = 0;; ++r) {
        int32_t x0 = home[0] - r < 0 ? 0 : home[0] - r,
                x1 = home[0] + r >= g->dim[0] ? g->dim[0] - 1 : home[0] + r;
        int32_t y0 = home[1] - r < 0 ? 0 : home[1] - r,
                y1 = home[1] + r >= g->dim[1] ? g->dim[1] - 1 : home[1] + r;
        for (int32_t x = x0; x <= x1; ++x)
            for (int32_t y = y0; y <= y1; ++y) {
                int edge = (abs(x - home[0]) == r) || (abs(y - home[1]) == r);
                int64_t base = (int64_t)y * g->dim[0] + x;
                if (edge) {
                    int32_t z0 = home[2] - r < 0 ? 0 : home[2] - r;
                    int32_t z1 = home[2] + r >= g->dim[2] ? g->dim[2] - 1 : home[2] + r;
                    for (int32_t z = z0; z <= z1; ++z)
                        scan_cell(g, (int64_t)z * g->dim[0] * g->dim[1] + base, q, &best);
                } else {
                    if (home[2] - r >= 0)
                        scan_cell(g, (int64_t)(home[2] - r) * g->dim[0] * g->dim[1] + base, q,
                                  &best);
                    if (r > 0 && home[2] + r < g->dim[2])
                        scan_cell(g, (int64_t)(home[2] + r) * g->dim[0] * g->dim[1] + base, q,
                                  &best);
                }
            }
        /* Lower bound on the distance to any cell outside the visited box. */
        double bound = INFINITY;
        int any = 0;
        for (int d = 0; d < 3; ++d) {
            if (home[d] + r + 1 <= g->dim[d] - 1) {
                any = 1;
                bound = fmin(bound, fmax(0.0, g->lo[d] + (home[d] + r + 1) * g->h - q[d]));
            }
            if (home[d] - r - 1 >= 0) {
                any = 1;
                bound = fmin(bound, fmax(0.0, q[d] - (g->lo[d] + (home[d] - r) * g->h)));
            }
        }
        if (!any || best <= bound * bound) return best;
    }
}

ckp_status ckp_adds(const ckp_pose *est, const ckp_pose *gt, const double *pts_mm, int32_t n,
                    double *out_mm)
{
    ckp_status st = check_points("adds", est, gt, pts_mm, n, out_mm);
    if (st != CKP_OK) return st;
    size_t un = (size_t)n;
    double *pe = (double *)ckp__malloc(sizeof(double) * 3 * un);
    if (!pe)
        return ckp__fail(CKP_E_NOMEM, "adds: cannot allocate %zu bytes", sizeof(double) * 3 * un);
    for (size_t i = 0; i < un; ++i)
        transform(est->R, est->t, pts_mm + 3 * i, pe + 3 * i);
    nn_grid g;
    grid_plan(pe, n, &g);
    int64_t nc = grid_cells(&g);
    int32_t *mem = (int32_t *)ckp__malloc(sizeof(int32_t) * ((size_t)nc + 1 + un));
    if (!mem) {
        ckp__free(pe);
        return ckp__fail(CKP_E_NOMEM, "adds: cannot allocate the search grid");
    }
    g.start = mem;
    g.order = mem + nc + 1;
    grid_fill(&g, n);
    double sum = 0.0;
    for (size_t i = 0; i < un; ++i) {
        double q[3];
        transform(gt->R, gt->t, pts_mm + 3 * i, q);
        sum += sqrt(grid_nearest2(&g, q));
    }
    ckp__free(mem);
    ckp__free(pe);
    return finish("adds", sum / n, out_mm);
}

/* ---- projection error ------------------------------------------------------------------------ */

ckp_status ckp_proj_error(const ckp_pose *est, const ckp_pose *gt, const ckp_camera *cam,
                          const double *pts_mm, int32_t n, double *out_px)
{
    ckp_status st = check_points("proj_error", est, gt, pts_mm, n, out_px);
    if (st != CKP_OK) return st;
    st = ckp_camera_validate(cam, 0, 0);
    if (st != CKP_OK) {
        ckp__error_prefix("proj_error");
        return st;
    }
    double sum = 0.0;
    for (int32_t i = 0; i < n; ++i) {
        double qe[3], qg[3], ue[2], ug[2];
        transform(est->R, est->t, pts_mm + 3 * (size_t)i, qe);
        transform(gt->R, gt->t, pts_mm + 3 * (size_t)i, qg);
        project(cam, qe, ue);
        project(cam, qg, ug);
        sum += hypot(ue[0] - ug[0], ue[1] - ug[1]);
    }
    return finish("proj_error", sum / n, out_px);
}

/* ---- rotation / translation errors ----------------------------------------------------------- */

/* Clears the error and *out; refuses NULL arguments and non-finite elements, naming `who`. */
static ckp_status check_pair(const char *who, const double *a, const double *b, int n, double *out)
{
    ckp__clear_error();
    if (out) *out = 0.0;
    if (!a || !b || !out) return ckp__fail(CKP_E_INVALID_ARG, "%s: NULL argument", who);
    for (int i = 0; i < n; ++i)
        if (!isfinite(a[i]) || !isfinite(b[i]))
            return ckp__fail(CKP_E_NUMERIC, "%s: element %d is not finite", who, i);
    return CKP_OK;
}

ckp_status ckp_rotation_error_deg(const double R_est[9], const double R_gt[9], double *out_deg)
{
    ckp_status st = check_pair("rotation_error_deg", R_est, R_gt, 9, out_deg);
    if (st != CKP_OK) return st;
    double tr = 0.0;
    for (int i = 0; i < 9; ++i)
        tr += R_est[i] * R_gt[i]; /* trace(R_e·R_gᵀ) */
    double c = 0.5 * (tr - 1.0);
    if (c > 1.0) c = 1.0;
    if (c < -1.0) c = -1.0;
    *out_deg = acos(c) * (180.0 / 3.14159265358979323846);
    return CKP_OK;
}

ckp_status ckp_translation_error_mm(const double t_est[3], const double t_gt[3], double *out_mm)
{
    ckp_status st = check_pair("translation_error_mm", t_est, t_gt, 3, out_mm);
    if (st != CKP_OK) return st;
    double s = 0.0;
    for (int i = 0; i < 3; ++i) {
        double d = t_gt[i] - t_est[i];
        s += d * d;
    }
    return finish("translation_error_mm", sqrt(s), out_mm);
}

/* ---- symmetries ------------------------------------------------------------------------------ */

#define SYM_MAX_COUNT CKP_GEOMETRY_MAX_POINTS
#define SYM_MAX_STEPS 1000000

static ckp_status sym_steps(double max_step, int32_t *steps)
{
    if (!isfinite(max_step) || !(max_step > 0.0))
        return ckp__fail(CKP_E_INVALID_ARG,
                         "symmetries: max_sym_disc_step = %g must be finite and > 0", max_step);
    double k = ceil(3.14159265358979323846 / max_step);
    if (!(k <= SYM_MAX_STEPS))
        return ckp__fail(CKP_E_LIMIT, "symmetries: %g steps per continuous symmetry exceed %d", k,
                         SYM_MAX_STEPS);
    *steps = (int32_t)k;
    return CKP_OK;
}

ckp_status ckp_bop_symmetry_count(int32_t n_discrete, int32_t n_continuous,
                                  double max_sym_disc_step, int32_t *out_count)
{
    ckp__clear_error();
    if (out_count) *out_count = 0;
    if (!out_count) return ckp__fail(CKP_E_INVALID_ARG, "bop_symmetry_count: out_count is NULL");
    if (n_discrete < 0 || n_continuous < 0)
        return ckp__fail(CKP_E_INVALID_ARG, "bop_symmetry_count: negative count (%d, %d)",
                         (int)n_discrete, (int)n_continuous);
    int64_t per = 1;
    if (n_continuous > 0) {
        int32_t k = 0;
        ckp_status st = sym_steps(max_sym_disc_step, &k);
        if (st != CKP_OK) return st;
        per = (int64_t)n_continuous * k;
    }
    int64_t total = (1 + (int64_t)n_discrete) * per;
    if (total > SYM_MAX_COUNT)
        return ckp__fail(CKP_E_LIMIT, "bop_symmetry_count: %lld transforms exceed %d",
                         (long long)total, SYM_MAX_COUNT);
    *out_count = (int32_t)total;
    return CKP_OK;
}

ckp_status ckp_bop_symmetries(const double *discrete_4x4, int32_t n_discrete,
                              const double *cont_axis, const double *cont_offset,
                              int32_t n_continuous, double max_sym_disc_step, ckp_pose *out_syms,
                              int32_t cap, int32_t *out_count)
{
    ckp__clear_error();
    if (out_count) *out_count = 0;
    if (out_syms && cap > 0) memset(out_syms, 0, sizeof(ckp_pose) * (size_t)cap);
    if (!out_syms || !out_count)
        return ckp__fail(CKP_E_INVALID_ARG, "bop_symmetries: %s is NULL",
                         !out_syms ? "out_syms" : "out_count");
    if ((n_discrete > 0 && !discrete_4x4) || (n_continuous > 0 && !cont_axis))
        return ckp__fail(CKP_E_INVALID_ARG, "bop_symmetries: %s is NULL with a non-zero count",
                         (n_discrete > 0 && !discrete_4x4) ? "discrete_4x4" : "cont_axis");
    int32_t total;
    ckp_status st = ckp_bop_symmetry_count(n_discrete, n_continuous, max_sym_disc_step, &total);
    if (st != CKP_OK) return st;
    if (cap < total)
        return ckp__fail(CKP_E_LIMIT, "bop_symmetries: cap = %d < %d transforms", (int)cap,
                         (int)total);

    for (int32_t s = 0; s < n_discrete; ++s) {
        const double *m = discrete_4x4 + 16 * (size_t)s;
        for (int i = 0; i < 16; ++i)
            if (!isfinite(m[i]))
                return ckp__fail(CKP_E_INVALID_ARG,
                                 "bop_symmetries: discrete[%d][%d] is not finite", (int)s, i);
        if (fabs(m[12]) > 1e-6 || fabs(m[13]) > 1e-6 || fabs(m[14]) > 1e-6 ||
            fabs(m[15] - 1.0) > 1e-6)
            return ckp__fail(CKP_E_INVALID_ARG,
                             "bop_symmetries: discrete[%d] last row is not (0, 0, 0, 1)", (int)s);
        double R[9] = {m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]}, RtR[9];
        ckp__mat3_mul_bt(R, R, RtR);
        double dev = 0.0;
        for (int i = 0; i < 9; ++i)
            dev = fmax(dev, fabs(RtR[i] - ((i % 4 == 0) ? 1.0 : 0.0)));
        if (dev > 1e-3 || ckp__det3(R) <= 0.0)
            return ckp__fail(CKP_E_INVALID_ARG,
                             "bop_symmetries: discrete[%d] rotation block is not a rotation",
                             (int)s);
    }
    for (int32_t s = 0; s < n_continuous; ++s) {
        const double *a = cont_axis + 3 * (size_t)s;
        const double *o = cont_offset ? cont_offset + 3 * (size_t)s : NULL;
        for (int i = 0; i < 3; ++i)
            if (!isfinite(a[i]) || (o && !isfinite(o[i])))
                return ckp__fail(CKP_E_INVALID_ARG,
                                 "bop_symmetries: continuous[%d] axis/offset not finite", (int)s);
        if (!(a[0] * a[0] + a[1] * a[1] + a[2] * a[2] > 0.0))
            return ckp__fail(CKP_E_INVALID_ARG, "bop_symmetries: continuous[%d] axis is zero",
                             (int)s);
    }

    int32_t steps = 0;
    if (n_continuous > 0) {
        st = sym_steps(max_sym_disc_step, &steps);
        if (st != CKP_OK) return st;
    }
    int32_t w = 0;
    for (int32_t d = -1; d < n_discrete; ++d) { /* d = -1: identity */
        double Rd[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1}, td[3] = {0, 0, 0};
        if (d >= 0) {
            const double *m = discrete_4x4 + 16 * (size_t)d;
            const double r[9] = {m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10]};
            memcpy(Rd, r, sizeof r);
            td[0] = m[3];
            td[1] = m[7];
            td[2] = m[11];
        }
        if (n_continuous == 0) {
            memcpy(out_syms[w].R, Rd, sizeof Rd);
            memcpy(out_syms[w].t, td, sizeof td);
            ++w;
            continue;
        }
        for (int32_t s = 0; s < n_continuous; ++s) {
            const double *a = cont_axis + 3 * (size_t)s;
            double off[3] = {0, 0, 0};
            if (cont_offset) memcpy(off, cont_offset + 3 * (size_t)s, sizeof off);
            const double step = 2.0 * 3.14159265358979323846 / steps;
            for (int32_t i = 0; i < steps; ++i) {
                double Rc[9], tc[3];
                ckp__axis_angle_to_mat(a, i * step, Rc);
                for (int r = 0; r < 3; ++r)
                    tc[r] = off[r] -
                            (Rc[r * 3] * off[0] + Rc[r * 3 + 1] * off[1] + Rc[r * 3 + 2] * off[2]);
                ckp_pose *o = &out_syms[w++];
                ckp__mat3_mul(Rc, Rd, o->R);
                for (int r = 0; r < 3; ++r)
                    o->t[r] =
                        Rc[r * 3] * td[0] + Rc[r * 3 + 1] * td[1] + Rc[r * 3 + 2] * td[2] + tc[r];
            }
        }
    }
    *out_count = w;
    return CKP_OK;
}

/* ---- MSSD / MSPD ----------------------------------------------------------------------------- */

static ckp_status check_syms(const char *who, const ckp_pose *syms, int32_t n_syms)
{
    if (n_syms < 0)
        return ckp__fail(CKP_E_INVALID_ARG, "%s: n_syms = %d is negative", who, (int)n_syms);
    if (n_syms > 0 && !syms) return ckp__fail(CKP_E_INVALID_ARG, "%s: syms is NULL", who);
    for (int32_t s = 0; s < n_syms; ++s)
        if (!pose_finite(&syms[s]))
            return ckp__fail(CKP_E_NUMERIC, "%s: symmetry %d is not finite", who, (int)s);
    return CKP_OK;
}

/* The ground-truth pose composed with symmetry s: (R_g·R_s, R_g·t_s + t_g). */
static void gt_sym(const ckp_pose *gt, const ckp_pose *sym, double R[9], double t[3])
{
    if (!sym) {
        memcpy(R, gt->R, 9 * sizeof(double));
        memcpy(t, gt->t, 3 * sizeof(double));
        return;
    }
    ckp__mat3_mul(gt->R, sym->R, R);
    transform(gt->R, gt->t, sym->t, t);
}

ckp_status ckp_mssd(const ckp_pose *est, const ckp_pose *gt, const double *pts_mm, int32_t n,
                    const ckp_pose *syms, int32_t n_syms, double *out_mm)
{
    ckp_status st = check_points("mssd", est, gt, pts_mm, n, out_mm);
    if (st == CKP_OK) st = check_syms("mssd", syms, n_syms);
    if (st != CKP_OK) return st;
    double best = INFINITY;
    int32_t ns = n_syms > 0 ? n_syms : 1;
    for (int32_t s = 0; s < ns; ++s) {
        double Rg[9], tg[3], dR[9], dt[3];
        gt_sym(gt, n_syms > 0 ? &syms[s] : NULL, Rg, tg);
        for (int i = 0; i < 9; ++i)
            dR[i] = est->R[i] - Rg[i];
        for (int i = 0; i < 3; ++i)
            dt[i] = est->t[i] - tg[i];
        double mx = 0.0;
        for (int32_t i = 0; i < n; ++i) {
            double q[3];
            transform(dR, dt, pts_mm + 3 * (size_t)i, q);
            double d2 = q[0] * q[0] + q[1] * q[1] + q[2] * q[2];
            if (d2 > mx) mx = d2;
        }
        if (mx < best) best = mx;
    }
    return finish("mssd", sqrt(best), out_mm);
}

ckp_status ckp_mspd(const ckp_pose *est, const ckp_pose *gt, const ckp_camera *cam,
                    const double *pts_mm, int32_t n, const ckp_pose *syms, int32_t n_syms,
                    double *out_px)
{
    ckp_status st = check_points("mspd", est, gt, pts_mm, n, out_px);
    if (st == CKP_OK) st = check_syms("mspd", syms, n_syms);
    if (st != CKP_OK) return st;
    st = ckp_camera_validate(cam, 0, 0);
    if (st != CKP_OK) {
        ckp__error_prefix("mspd");
        return st;
    }
    size_t un = (size_t)n;
    double *ue = (double *)ckp__malloc(sizeof(double) * 2 * un);
    if (!ue)
        return ckp__fail(CKP_E_NOMEM, "mspd: cannot allocate %zu bytes", sizeof(double) * 2 * un);
    for (size_t i = 0; i < un; ++i) {
        double q[3];
        transform(est->R, est->t, pts_mm + 3 * i, q);
        project(cam, q, ue + 2 * i);
    }
    double best = INFINITY;
    int32_t ns = n_syms > 0 ? n_syms : 1;
    for (int32_t s = 0; s < ns; ++s) {
        double Rg[9], tg[3];
        gt_sym(gt, n_syms > 0 ? &syms[s] : NULL, Rg, tg);
        double mx = 0.0;
        for (size_t i = 0; i < un; ++i) {
            double q[3], ug[2];
            transform(Rg, tg, pts_mm + 3 * i, q);
            project(cam, q, ug);
            double dx = ue[2 * i] - ug[0], dy = ue[2 * i + 1] - ug[1];
            double d2 = dx * dx + dy * dy;
            if (d2 > mx || d2 != d2) mx = d2; /* NaN propagates */
        }
        if (mx < best || mx != mx) best = mx;
    }
    ckp__free(ue);
    return finish("mspd", sqrt(best), out_px);
}

/* ---- aggregate scores ------------------------------------------------------------------------ */

/* The common start of the error-list summaries: clears the error and *out, then checks the
 * list and its length, naming `who`. */
static ckp_status check_errors(const char *who, const double *errors, int32_t n, double *out)
{
    ckp__clear_error();
    if (out) *out = 0.0;
    if (!errors || !out) return ckp__fail(CKP_E_INVALID_ARG, "%s: NULL argument", who);
    if (n <= 0) return ckp__fail(CKP_E_INVALID_ARG, "%s: n = %d must be >= 1", who, (int)n);
    if (n > CKP_GEOMETRY_MAX_POINTS)
        return ckp__fail(CKP_E_LIMIT, "%s: n = %d exceeds %d", who, (int)n,
                         CKP_GEOMETRY_MAX_POINTS);
    return CKP_OK;
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

ckp_status ckp_auc_posecnn(const double *errors_mm, int32_t n, double max_mm, double *out_auc)
{
    ckp_status st = check_errors("auc_posecnn", errors_mm, n, out_auc);
    if (st != CKP_OK) return st;
    if (!isfinite(max_mm) || !(max_mm > 0.0))
        return ckp__fail(CKP_E_INVALID_ARG, "auc_posecnn: max_mm = %g must be finite and > 0",
                         max_mm);
    /* Work in metres like the official code (errors / 1000, cap 0.1 m for max_mm = 100). */
    const double cap = max_mm / 1000.0;
    double *d = (double *)ckp__malloc(sizeof(double) * (size_t)n);
    if (!d) return ckp__fail(CKP_E_NOMEM, "auc_posecnn: cannot allocate %d doubles", (int)n);
    int32_t m = 0;
    for (int32_t i = 0; i < n; ++i) {
        double e = errors_mm[i] / 1000.0;
        if (isfinite(e) && !(e > cap)) d[m++] = e;
    }
    double ap = 0.0;
    if (m > 0) {
        qsort(d, (size_t)m, sizeof(double), cmp_double);
        /* Curve points (rec, prec): (0, 0), (d_k, (k+1)/n) for k < m, (cap, m/n). The running
         * maximum of prec is the identity here (prec increases). */
        double prev_rec = 0.0;
        for (int32_t k = 0; k <= m; ++k) {
            double rec = (k < m) ? d[k] : cap;
            double prec = (k < m) ? (double)(k + 1) / n : (double)m / n;
            if (rec != prev_rec) ap += (rec - prev_rec) * prec;
            prev_rec = rec;
        }
        ap /= cap;
    }
    ckp__free(d);
    *out_auc = ap;
    return CKP_OK;
}

ckp_status ckp_pass_rate(const double *errors_mm, int32_t n, double diameter_mm, double fraction,
                         double *out_rate)
{
    ckp_status st = check_errors("pass_rate", errors_mm, n, out_rate);
    if (st != CKP_OK) return st;
    if (!isfinite(diameter_mm) || !(diameter_mm > 0.0) || !isfinite(fraction) || !(fraction > 0.0))
        return ckp__fail(CKP_E_INVALID_ARG,
                         "pass_rate: diameter_mm = %g and fraction = %g must be finite and > 0",
                         diameter_mm, fraction);
    const double thr = fraction * diameter_mm;
    int32_t pass = 0;
    for (int32_t i = 0; i < n; ++i)
        pass += (errors_mm[i] < thr);
    *out_rate = (double)pass / n;
    return CKP_OK;
}
