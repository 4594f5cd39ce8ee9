/*
 * camera.c — the pinhole camera of the PnP solvers: validation of the intrinsics
 * (doc/bad-inputs.md §3.4, checks K1–K5), ckp_camera from a 3×3 matrix, and the back-projection
 * of an image point to normalised coordinates, K⁻¹·(u, v, 1), with the range checks that decide
 * whether a correspondence is usable at all, and the reprojection cost of a pose over a set of
 * correspondences (squared pixel errors), which EPnP and RANSAC both rank poses by.
 */
#include <math.h>
#include <string.h>

#include "ckp_internal.h"
#include "pnp_internal.h"

#define MAX_ABS_3D 1e100 /* mm */
#define MAX_ABS_RAY 1e6  /* normalised image coordinate */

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
 * Normalised image coordinates
 * ========================================================================================== */

int ckp__pnp_usable_point(const double *p3, const double *p2, const ckp_camera *cam, double *xn,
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

/* Sum of squared pixel errors of (R, t) over a subset (sel NULL: all); +Inf if a point is at
 * depth <= 0 (EPnP ranks its candidates with it, RANSAC its refits). */
double ckp__pnp_subset_cost(const ckp__pnp_ctx *c, const int32_t *sel, int32_t k, const double *R,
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
