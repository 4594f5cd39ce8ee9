/*
 * test_pnp_truth.c — the PnP solvers against the ground truth of synthetic scenes, without
 * OpenCV (test_pnp compares them with cv::solvePnP*; this test also runs where no OpenCV is,
 * e.g. the aarch64 build under qemu, tests/cross).
 *
 * Scenes are generated from a fixed seed: a random rotation (uniform quaternion), a translation
 * with z in [400, 900] mm, model points in a ±60 mm box, a 640×480 camera (fx 600, fy 610,
 * skew 0). The oracle is the pose the points were projected with:
 *   - EPnP (refine on and off) on exact projections of 6..64 points: rotation error
 *     ≤ 1e-6° and translation error ≤ 1e-6 mm + 1e-9 · |t|;
 *   - RANSAC-EPnP with the defaults on 512 points, 0.5 px Gaussian noise, 30 % outliers
 *     (uniform over the image): rotation ≤ 0.5°, translation ≤ 2 mm + 1 % of |t|, every outlier
 *     outside the inlier mask and ≥ 95 % of the true inliers in it;
 *   - the same call twice gives a bit-identical result (fixed seed);
 *   - with confidences (ckp_solve_pnp_ransac_conf): CKP_SAMPLER_UNIFORM is bit-identical to
 *     ckp_solve_pnp_ransac; PROSAC with the default 150 iterations finds every one of 40 scenes
 *     with 70 % outliers (same error bounds as above) when the confidences are informative
 *     (inliers ~ U(0.3, 1), outliers ~ U(0, 0.7)), where uniform sampling with 150 iterations
 *     misses some, in fewer than 20 iterations on average; a confidence that is NaN or
 *     outside [0, 1] and an unknown sampler are CKP_E_INVALID_ARG.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "checkerpose/checkerpose.h"

static uint64_t g_rng = 0x9e3779b97f4a7c15ull;

static double uniform(void) /* [0, 1) */
{
    g_rng ^= g_rng << 13, g_rng ^= g_rng >> 7, g_rng ^= g_rng << 17;
    return (double)(g_rng >> 11) * (1.0 / 9007199254740992.0);
}

static double gauss(void)
{
    const double u = uniform() + 1e-300, v = uniform();
    return sqrt(-2.0 * log(u)) * cos(6.283185307179586 * v);
}

static const ckp_camera k_cam = {600.0, 610.0, 320.0, 240.0, 0.0};

static void random_pose(ckp_pose *p)
{
    double q[4], n = 0;
    for (int i = 0; i < 4; ++i)
        q[i] = gauss(), n += q[i] * q[i];
    n = sqrt(n);
    const double w = q[0] / n, x = q[1] / n, y = q[2] / n, z = q[3] / n;
    const double R[9] = {1 - 2 * (y * y + z * z), 2 * (x * y - w * z),     2 * (x * z + w * y),
                         2 * (x * y + w * z),     1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                         2 * (x * z - w * y),     2 * (y * z + w * x),     1 - 2 * (x * x + y * y)};
    memcpy(p->R, R, sizeof R);
    p->t[0] = 80 * (uniform() - 0.5);
    p->t[1] = 60 * (uniform() - 0.5);
    p->t[2] = 400 + 500 * uniform();
}

static void project(const ckp_pose *p, const double X[3], double uv[2])
{
    const double *R = p->R;
    const double x = R[0] * X[0] + R[1] * X[1] + R[2] * X[2] + p->t[0];
    const double y = R[3] * X[0] + R[4] * X[1] + R[5] * X[2] + p->t[1];
    const double z = R[6] * X[0] + R[7] * X[1] + R[8] * X[2] + p->t[2];
    uv[0] = k_cam.fx * x / z + k_cam.skew * y / z + k_cam.cx;
    uv[1] = k_cam.fy * y / z + k_cam.cy;
}

/* Angle of R_a^T R_b in degrees, from the trace (clamped), and |t_a - t_b|. */
static double rot_err_deg(const double *a, const double *b)
{
    double tr = 0;
    for (int i = 0; i < 9; ++i)
        tr += a[i] * b[i];
    double c = (tr - 1) / 2;
    c = c > 1 ? 1 : c < -1 ? -1 : c;
    /* acos loses precision near 1: use the Frobenius norm there (|R_a - R_b|_F = 2√2 sin(θ/2)) */
    if (c > 0.999) {
        double f = 0;
        for (int i = 0; i < 9; ++i)
            f += (a[i] - b[i]) * (a[i] - b[i]);
        return 2 * asin(sqrt(f) / (2 * sqrt(2.0))) * 57.29577951308232;
    }
    return acos(c) * 57.29577951308232;
}

static double t_err_mm(const double *a, const double *b)
{
    return sqrt((a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1]) +
                (a[2] - b[2]) * (a[2] - b[2]));
}

static double norm3(const double *t)
{
    return sqrt(t[0] * t[0] + t[1] * t[1] + t[2] * t[2]);
}

static void test_epnp_exact(void **state)
{
    (void)state;
    g_rng = 0x243f6a8885a308d3ull;
    double X[64 * 3], uv[64 * 2];
    double worst_r = 0, worst_t = 0;
    for (int scene = 0; scene < 200; ++scene) {
        const int n = 6 + scene % 59;
        ckp_pose gt;
        random_pose(&gt);
        for (int i = 0; i < n; ++i) {
            for (int k = 0; k < 3; ++k)
                X[3 * i + k] = 120 * (uniform() - 0.5);
            project(&gt, &X[3 * i], &uv[2 * i]);
        }
        for (int refine = 0; refine <= 1; ++refine) {
            ckp_pnp_result r;
            const ckp_status st = ckp_solve_pnp_epnp(X, uv, NULL, n, &k_cam, refine, &r);
            if (st != CKP_OK)
                fail_msg("scene %d (n %d, refine %d): %s: %s", scene, n, refine,
                         ckp_status_name(st), ckp_last_error_message());
            const double er = rot_err_deg(r.pose.R, gt.R), et = t_err_mm(r.pose.t, gt.t);
            if (er > 1e-6 || et > 1e-6 + 1e-9 * norm3(gt.t))
                fail_msg("scene %d (n %d, refine %d): rotation %.3g deg, translation %.3g mm",
                         scene, n, refine, er, et);
            assert_int_equal(r.n_valid, n);
            worst_r = fmax(worst_r, er), worst_t = fmax(worst_t, et);
        }
    }
    printf("EPnP on exact projections, 200 scenes x 2: worst %.3g deg, %.3g mm\n", worst_r,
           worst_t);
}

static void test_ransac_outliers(void **state)
{
    (void)state;
    g_rng = 0x13198a2e03707344ull;
    enum { N = 512 };
    static double X[N * 3], uv[N * 2];
    static uint8_t outlier[N], mask[N], mask2[N];
    double worst_r = 0, worst_t = 0;
    for (int scene = 0; scene < 40; ++scene) {
        ckp_pose gt;
        random_pose(&gt);
        int n_in = 0;
        for (int i = 0; i < N; ++i) {
            for (int k = 0; k < 3; ++k)
                X[3 * i + k] = 120 * (uniform() - 0.5);
            project(&gt, &X[3 * i], &uv[2 * i]);
            outlier[i] = uniform() < 0.3;
            if (outlier[i]) {
                uv[2 * i] = 640 * uniform(), uv[2 * i + 1] = 480 * uniform();
            } else {
                uv[2 * i] += 0.5 * gauss(), uv[2 * i + 1] += 0.5 * gauss();
                ++n_in;
            }
        }
        ckp_pnp_result r, r2;
        const ckp_status st = ckp_solve_pnp_ransac(X, uv, NULL, N, &k_cam, NULL, &r, mask);
        if (st != CKP_OK)
            fail_msg("scene %d: %s: %s", scene, ckp_status_name(st), ckp_last_error_message());
        const double er = rot_err_deg(r.pose.R, gt.R), et = t_err_mm(r.pose.t, gt.t);
        if (er > 0.5 || et > 2 + 0.01 * norm3(gt.t))
            fail_msg("scene %d: rotation %.3g deg, translation %.3g mm", scene, er, et);
        int kept = 0, wrong = 0;
        for (int i = 0; i < N; ++i) {
            if (mask[i] && outlier[i]) {
                /* an outlier may fall on its own projection by chance: only then is it "in" */
                double p[2];
                project(&gt, &X[3 * i], p);
                if (hypot(p[0] - uv[2 * i], p[1] - uv[2 * i + 1]) > 3.0) ++wrong;
            }
            kept += mask[i] && !outlier[i];
        }
        if (wrong || kept < 0.95 * n_in)
            fail_msg("scene %d: %d outliers in the mask, %d of %d inliers kept", scene, wrong, kept,
                     n_in);
        /* the same call again: bit-identical */
        assert_int_equal(ckp_solve_pnp_ransac(X, uv, NULL, N, &k_cam, NULL, &r2, mask2), CKP_OK);
        assert_memory_equal(&r.pose, &r2.pose, sizeof r.pose);
        assert_memory_equal(mask, mask2, sizeof mask);
        assert_int_equal(r.iterations, r2.iterations);
        worst_r = fmax(worst_r, er), worst_t = fmax(worst_t, et);
    }
    printf("RANSAC-EPnP, 40 scenes of 512 points (30 %% outliers, 0.5 px noise): worst %.3g deg, "
           "%.3g mm\n",
           worst_r, worst_t);
}

/* 512 points, `outl` outliers; conf: inliers U(0.3, 1), outliers U(0, 0.7). */
static void outlier_scene(double outl, ckp_pose *gt, double *X, double *uv, double *conf,
                          uint8_t *outlier, int n)
{
    random_pose(gt);
    for (int i = 0; i < n; ++i) {
        for (int k = 0; k < 3; ++k)
            X[3 * i + k] = 120 * (uniform() - 0.5);
        project(gt, &X[3 * i], &uv[2 * i]);
        outlier[i] = uniform() < outl;
        if (outlier[i]) {
            uv[2 * i] = 640 * uniform(), uv[2 * i + 1] = 480 * uniform();
            conf[i] = 0.7 * uniform();
        } else {
            uv[2 * i] += 0.5 * gauss(), uv[2 * i + 1] += 0.5 * gauss();
            conf[i] = 0.3 + 0.7 * uniform();
        }
    }
}

static int pose_good(const ckp_pnp_result *r, const ckp_pose *gt)
{
    return rot_err_deg(r->pose.R, gt->R) <= 0.5 &&
           t_err_mm(r->pose.t, gt->t) <= 2 + 0.01 * norm3(gt->t);
}

static void test_prosac_confidences(void **state)
{
    (void)state;
    g_rng = 0xa4093822299f31d0ull;
    enum { N = 512, SCENES = 40 };
    static double X[N * 3], uv[N * 2], conf[N];
    static uint8_t outlier[N], m1[N], m2[N];
    ckp_ransac_params uni, pro;
    ckp_ransac_params_init(&pro);
    assert_int_equal(pro.sampler, CKP_SAMPLER_PROSAC); /* the default */
    assert_int_equal(pro.max_iterations, 150);
    uni = pro;
    uni.sampler = CKP_SAMPLER_UNIFORM;
    int uni_good = 0;
    long it_uni = 0, it_pro = 0;
    for (int scene = 0; scene < SCENES; ++scene) {
        ckp_pose gt;
        outlier_scene(0.7, &gt, X, uv, conf, outlier, N);
        ckp_pnp_result a, b, c;
        /* uniform with confidences == no confidences, to the bit */
        const ckp_status sa = ckp_solve_pnp_ransac_conf(X, uv, NULL, conf, N, &k_cam, &uni, &a, m1);
        const ckp_status sb = ckp_solve_pnp_ransac(X, uv, NULL, N, &k_cam, &uni, &b, m2);
        assert_int_equal(sa, sb);
        assert_memory_equal(&a, &b, sizeof a);
        assert_memory_equal(m1, m2, sizeof m1);
        uni_good += sa == CKP_OK && pose_good(&a, &gt);
        it_uni += a.iterations;
        const ckp_status sc = ckp_solve_pnp_ransac_conf(X, uv, NULL, conf, N, &k_cam, &pro, &c, m1);
        if (sc != CKP_OK || !pose_good(&c, &gt))
            fail_msg("scene %d: PROSAC %s (%s), rotation %.3g deg, translation %.3g mm", scene,
                     ckp_status_name(sc), ckp_last_error_message(), rot_err_deg(c.pose.R, gt.R),
                     t_err_mm(c.pose.t, gt.t));
        it_pro += c.iterations;
    }
    printf("70 %% outliers, %d scenes, 150 iterations: uniform %d good (mean %.1f iterations), "
           "PROSAC %d good (mean %.1f iterations; failures report 0)\n",
           SCENES, uni_good, (double)it_uni / SCENES, SCENES, (double)it_pro / SCENES);
    assert_true(uni_good < SCENES);    /* the case PROSAC is for: uniform sampling misses some */
    assert_true(it_pro < 20 * SCENES); /* the most confident points are inliers: found early */
}

static void test_prosac_bad_input(void **state)
{
    (void)state;
    g_rng = 0x082efa98ec4e6c89ull;
    enum { N = 64 };
    double X[N * 3], uv[N * 2], conf[N];
    uint8_t outlier[N], valid[N];
    ckp_pose gt;
    outlier_scene(0.0, &gt, X, uv, conf, outlier, N);
    ckp_pnp_result r;
    const double bad[3] = {NAN, 1.5, -0.1};
    for (int k = 0; k < 3; ++k) {
        conf[17] = bad[k];
        assert_int_equal(ckp_solve_pnp_ransac_conf(X, uv, NULL, conf, N, &k_cam, NULL, &r, NULL),
                         CKP_E_INVALID_ARG);
        if (!strstr(ckp_last_error_message(), "confidence[17]"))
            fail_msg("message: %s", ckp_last_error_message());
    }
    /* an unselected point's confidence is not read */
    memset(valid, 1, sizeof valid);
    valid[17] = 0;
    assert_int_equal(ckp_solve_pnp_ransac_conf(X, uv, valid, conf, N, &k_cam, NULL, &r, NULL),
                     CKP_OK);
    conf[17] = 1.0;
    ckp_ransac_params p;
    ckp_ransac_params_init(&p);
    p.sampler = 2;
    assert_int_equal(ckp_solve_pnp_ransac_conf(X, uv, NULL, conf, N, &k_cam, &p, &r, NULL),
                     CKP_E_INVALID_ARG);
    assert_non_null(strstr(ckp_last_error_message(), "sampler"));
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_epnp_exact), cmocka_unit_test(test_ransac_outliers),
        cmocka_unit_test(test_prosac_confidences), cmocka_unit_test(test_prosac_bad_input)};
    return cmocka_run_group_tests_name("pnp_truth", tests, NULL, NULL);
}
