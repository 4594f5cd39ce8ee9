/*
 * fuzz_pnp.c — libFuzzer harness for ckp_solve_pnp_ransac (and ckp_solve_pnp_epnp).
 *
 * The input picks n, the camera, the RANSAC parameters and, per point, either a projection
 * of a model point under a pose read from the input (so that CKP_OK is reachable), a
 * perturbed one (noise / outlier), or raw bit patterns (NaN, Inf, huge, zero, ...).
 * Asserts doc/bad-inputs.md P14 on every CKP_OK: ||RᵀR − I||_F < 1e-6, det R = +1, R and t finite,
 * t_z > 0, counts consistent with the inlier mask; on every error the outputs are zeroed.
 */
#include <math.h>

#include "checkerpose/checkerpose.h"
#include "fuzz_common.h"

#define MAX_N 64

static void check_ok(const ckp_pnp_result *r, const uint8_t *mask, int32_t n, int32_t min_points,
                     int epnp)
{
    const double *R = r->pose.R, *t = r->pose.t;
    for (int i = 0; i < 9; ++i)
        FZ_CHECK(isfinite(R[i]), "R[%d] = %g", i, R[i]);
    for (int i = 0; i < 3; ++i)
        FZ_CHECK(isfinite(t[i]), "t[%d] = %g", i, t[i]);
    double e = 0;
    for (int a = 0; a < 3; ++a)
        for (int b = 0; b < 3; ++b) {
            double s = 0;
            for (int k = 0; k < 3; ++k)
                s += R[3 * k + a] * R[3 * k + b];
            s -= a == b;
            e += s * s;
        }
    FZ_CHECK(sqrt(e) < 1e-6, "||R^T R - I||_F = %g", sqrt(e));
    double det = R[0] * (R[4] * R[8] - R[5] * R[7]) - R[1] * (R[3] * R[8] - R[5] * R[6]) +
                 R[2] * (R[3] * R[7] - R[4] * R[6]);
    FZ_CHECK(fabs(det - 1.0) < 1e-6, "det R = %.17g", det);
    FZ_CHECK(t[2] > 0, "t_z = %g", t[2]);
    FZ_CHECK(r->n_valid >= 0 && r->n_valid <= n, "n_valid %d, n %d", r->n_valid, n);
    FZ_CHECK(r->n_inliers <= r->n_valid, "n_inliers %d > n_valid %d", r->n_inliers, r->n_valid);
    if (!epnp)
        FZ_CHECK(r->n_inliers >= min_points, "n_inliers %d < min_points %d", r->n_inliers,
                 min_points);
    FZ_CHECK(isfinite(r->reproj_rmse_px) && r->reproj_rmse_px >= 0, "rmse %g", r->reproj_rmse_px);
    if (mask) {
        int32_t c = 0;
        for (int32_t i = 0; i < n; ++i)
            c += mask[i] != 0;
        FZ_CHECK(c == r->n_inliers, "mask has %d inliers, result %d", c, r->n_inliers);
    }
}

static void check_zero(const ckp_pnp_result *r, const uint8_t *mask, int32_t n)
{
    static const ckp_pnp_result z;
    FZ_CHECK(memcmp(r, &z, sizeof z) == 0, "result not zeroed on error");
    if (mask)
        for (int32_t i = 0; i < n; ++i)
            FZ_CHECK(mask[i] == 0, "mask[%d] not zeroed on error", i);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    fz f = {data, size, 0};
    uint8_t mode = fz_u8(&f);
    int32_t n = (int32_t)(fz_u8(&f) % (MAX_N + 1));
    if (mode & 0x80) n = (int32_t)(fz_u8(&f) % 9); /* small counts: P1/P2 */

    ckp_camera cam;
    if (mode & 0x40) {
        cam.fx = fz_num(&f, 2000);
        cam.fy = fz_num(&f, 2000);
        cam.cx = fz_num(&f, 1000);
        cam.cy = fz_num(&f, 1000);
        cam.skew = fz_num(&f, 1);
    } else {
        cam.fx = 400 + fz_u8(&f) * 4.0;
        cam.fy = cam.fx * (0.9 + fz_u8(&f) / 1275.0);
        cam.cx = 320 + (int8_t)fz_u8(&f);
        cam.cy = 240 + (int8_t)fz_u8(&f);
        cam.skew = 0;
    }

    /* A pose: rotation from a quaternion, translation in front of the camera. */
    double q[4];
    for (int i = 0; i < 4; ++i)
        q[i] = (int8_t)fz_u8(&f) / 127.0;
    double qn = sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    if (!(qn > 1e-3)) q[0] = 1, q[1] = q[2] = q[3] = 0, qn = 1;
    for (int i = 0; i < 4; ++i)
        q[i] /= qn;
    const double w = q[0], x = q[1], y = q[2], z = q[3];
    const double R[9] = {1 - 2 * (y * y + z * z), 2 * (x * y - w * z),     2 * (x * z + w * y),
                         2 * (x * y + w * z),     1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                         2 * (x * z - w * y),     2 * (y * z + w * x),     1 - 2 * (x * x + y * y)};
    const double tr[3] = {(int8_t)fz_u8(&f) * 2.0, (int8_t)fz_u8(&f) * 2.0, 200 + fz_u8(&f) * 8.0};
    const double scale = (mode & 0x20) ? pow(10.0, (int8_t)fz_u8(&f) / 4.0) : 1.0; /* P11 */

    double p3[3 * MAX_N], p2[2 * MAX_N];
    uint8_t valid[MAX_N], mask[MAX_N];
    for (int32_t i = 0; i < n; ++i) {
        uint8_t kind = fz_u8(&f);
        double X[3];
        for (int a = 0; a < 3; ++a)
            X[a] = (int8_t)fz_u8(&f) * (100.0 / 128.0);
        if ((kind & 0x70) == 0x10) X[2] = 0;           /* coplanar-ish */
        if ((kind & 0x70) == 0x20) X[1] = X[2] = X[0]; /* collinear-ish */
        double c[3];
        for (int a = 0; a < 3; ++a)
            c[a] = R[3 * a] * X[0] + R[3 * a + 1] * X[1] + R[3 * a + 2] * X[2] + tr[a];
        double u = cam.fx * c[0] / c[2] + cam.skew * c[1] / c[2] + cam.cx,
               v = cam.fy * c[1] / c[2] + cam.cy;
        switch (kind & 7) {
        case 0:
        case 1:
        case 2:
            break; /* exact */
        case 3:
            u += (int8_t)fz_u8(&f) / 64.0, v += (int8_t)fz_u8(&f) / 64.0;
            break; /* noise */
        case 4:
            u = fz_u16(&f) % 1024, v = fz_u16(&f) % 768;
            break; /* outlier */
        case 5:
            u = fz_num(&f, 1e4), v = fz_num(&f, 1e4);
            break; /* raw 2D */
        case 6:
            for (int a = 0; a < 3; ++a)
                X[a] = fz_num(&f, 1e3);
            break; /* raw 3D */
        default:
            X[fz_u8(&f) % 3] = (kind & 8) ? NAN : INFINITY;
            break;
        }
        for (int a = 0; a < 3; ++a)
            p3[3 * i + a] = X[a] * scale;
        p2[2 * i] = u;
        p2[2 * i + 1] = v;
        valid[i] = (kind & 0x80) ? (uint8_t)(fz_u8(&f) & 1) : 1;
    }

    ckp_ransac_params p;
    ckp_ransac_params_init(&p);
    uint8_t pm = fz_u8(&f);
    p.max_iterations = 1 + fz_u8(&f) % 40;
    p.seed = fz_u64(&f);
    p.refine = pm & 1;
    p.adaptive = (pm >> 1) & 1;
    p.min_points = 5 + (pm >> 2 & 3);
    p.reproj_threshold_px = 0.5 + fz_u8(&f) / 32.0;
    if (pm & 0x10) p.min_inlier_ratio = fz_u8(&f) / 255.0;
    if (pm & 0x20) { /* P12: arbitrary parameters */
        p.max_iterations = (int32_t)fz_u32(&f);
        if (p.max_iterations > 60 || p.max_iterations < -1)
            p.max_iterations %= 61; /* keep it fast */
        p.reproj_threshold_px = fz_f64(&f);
        p.confidence = fz_f64(&f);
        p.min_points = (int32_t)fz_u32(&f);
        p.refine = (int32_t)(int8_t)fz_u8(&f);
        p.adaptive = (int32_t)(int8_t)fz_u8(&f);
        p.min_inlier_ratio = fz_f64(&f);
        if (pm & 0x40) p.struct_size = fz_u32(&f);
    }
    const uint8_t *vm = (mode & 0x10) ? valid : NULL;
    uint8_t *om = (mode & 0x08) ? mask : NULL;
    if (om) memset(om, 0xAB, sizeof mask);

    ckp_pnp_result r;
    memset(&r, 0x5A, sizeof r);
    ckp_status st = ckp_solve_pnp_ransac(p3, p2, vm, n, &cam, &p, &r, om);
    if (st == CKP_OK)
        check_ok(&r, om, n, p.min_points, 0);
    else
        check_zero(&r, om, n);

    if (mode & 0x04) { /* EPnP without RANSAC on the same data */
        memset(&r, 0x5A, sizeof r);
        st = ckp_solve_pnp_epnp(p3, p2, vm, n, &cam, pm & 1, &r);
        if (st == CKP_OK)
            check_ok(&r, NULL, n, 5, 1);
        else
            check_zero(&r, NULL, n);
    }
    return 0;
}
