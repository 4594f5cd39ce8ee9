/*
 * test_pnp.cpp — ckp_solve_pnp_ransac / ckp_solve_pnp_epnp on synthetic scenes, against
 * cv::solvePnPRansac(SOLVEPNP_EPNP, 150 iterations, 2 px, 0.99), and every PnP row of
 * doc/bad-inputs.md (P1–P15) plus the intrinsics rows (K1–K5).
 *
 * Scenes: 512 "keypoints" on a perturbed ellipsoid of duck size (radii 41/38/29 mm), a uniformly
 * random rotation, t = (±100, ±80, 400…900) mm, LINEMOD intrinsics. 2D points are exact
 * projections plus Gaussian noise, or CheckerPose-style decoded cell corners (64×64 grid over the
 * 1.5×-padded box, top-left corner), with a fraction of outliers drawn uniformly in that box
 * (what a wrong code produces). A pose passes when ADD < 0.1·diameter (the CheckerPose rule).
 * A returned pose (status OK; OpenCV: returned true) that does not pass is either
 *   "inaccurate": rotation error < 10° and at least half as many inliers (2 px) as the ground-
 *                 truth pose has: the data support it as well as the truth (noise-limited), or
 *   "wrong":      anything else: RANSAC missed the consensus but reported success.
 * The solver must never return a wrong pose.
 *
 * Tolerances are written as |a − b| <= abs + rel·|b| where a comparison needs both.
 */
#include <stdint.h>

#include <checkerpose/checkerpose.h>

#include <Eigen/Dense>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <random>
#include <vector>

/* cmocka last: its macros (fail, ...) would clash with the C++ standard library. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
extern "C" {
#include <cmocka.h>
}

#ifdef CKP_TEST_ALLOC_HOOKS
extern "C" long ckp__alloc_fail_after;
extern "C" long ckp__alloc_count;
#endif

namespace
{

typedef Eigen::Matrix<double, 3, 3, Eigen::RowMajor> Mat3r;

const ckp_camera kCam = {572.4114, 573.57043, 325.2611, 242.04899, 0.0};
const int kN = 512;
const double kNaN = std::numeric_limits<double>::quiet_NaN();
const double kInf = std::numeric_limits<double>::infinity();

struct Scene {
    std::vector<double> p3, p2;
    std::vector<uint8_t> outlier;
    double R[9], t[3];
    double diameter;
};

enum Noise { GAUSS, QUANTISED };

struct SceneCfg {
    const char *name;
    Noise noise;
    double sigma;    /* px, GAUSS */
    double outliers; /* fraction */
};

Mat3r random_rotation(std::mt19937_64 &g)
{
    std::normal_distribution<double> N(0.0, 1.0);
    Eigen::Quaterniond q(N(g), N(g), N(g), N(g));
    q.normalize();
    return q.toRotationMatrix();
}

std::vector<double> object_points(std::mt19937_64 &g, int n, double *diameter)
{
    std::normal_distribution<double> N(0.0, 1.0);
    std::uniform_real_distribution<double> U(0.9, 1.1);
    std::vector<double> p(3 * (size_t)n);
    for (int i = 0; i < n; ++i) {
        Eigen::Vector3d d(N(g), N(g), N(g));
        d.normalize();
        double s = U(g);
        p[3 * i] = 41.0 * d.x() * s;
        p[3 * i + 1] = 38.0 * d.y() * s;
        p[3 * i + 2] = 29.0 * d.z() * s;
    }
    double dmax = 0.0;
    for (int i = 0; i < n; ++i)
        for (int j = i + 1; j < n; ++j) {
            double dx = p[3 * i] - p[3 * j], dy = p[3 * i + 1] - p[3 * j + 1],
                   dz = p[3 * i + 2] - p[3 * j + 2];
            dmax = std::max(dmax, dx * dx + dy * dy + dz * dz);
        }
    *diameter = std::sqrt(dmax);
    return p;
}

void project(const ckp_camera &cam, const Mat3r &R, const Eigen::Vector3d &t, const double *p,
             double *uv)
{
    Eigen::Vector3d c = R * Eigen::Map<const Eigen::Vector3d>(p) + t;
    uv[0] = cam.fx * c.x() / c.z() + cam.skew * c.y() / c.z() + cam.cx;
    uv[1] = cam.fy * c.y() / c.z() + cam.cy;
}

Scene make_scene(std::mt19937_64 &g, const SceneCfg &cfg, const ckp_camera &cam = kCam, int n = kN)
{
    std::normal_distribution<double> N(0.0, 1.0);
    std::uniform_real_distribution<double> U(-1.0, 1.0), U01(0.0, 1.0);
    Scene s;
    s.p3 = object_points(g, n, &s.diameter);
    Mat3r R = random_rotation(g);
    Eigen::Vector3d t(100.0 * U(g), 80.0 * U(g), 650.0 + 250.0 * U(g));
    Eigen::Map<Mat3r>(s.R) = R;
    Eigen::Map<Eigen::Vector3d>(s.t) = t;
    s.p2.resize(2 * (size_t)n);
    s.outlier.assign((size_t)n, 0);
    double umin = 1e30, umax = -1e30, vmin = 1e30, vmax = -1e30;
    for (int i = 0; i < n; ++i) {
        project(cam, R, t, &s.p3[3 * i], &s.p2[2 * i]);
        umin = std::min(umin, s.p2[2 * i]);
        umax = std::max(umax, s.p2[2 * i]);
        vmin = std::min(vmin, s.p2[2 * i + 1]);
        vmax = std::max(vmax, s.p2[2 * i + 1]);
    }
    /* CheckerPose RoI: box padded by 1.5 and squared, 64×64 cells. */
    double side = 1.5 * std::max(umax - umin, vmax - vmin);
    double bx = 0.5 * (umin + umax) - 0.5 * side, by = 0.5 * (vmin + vmax) - 0.5 * side;
    double cell = side / 64.0;
    for (int i = 0; i < n; ++i) {
        double *uv = &s.p2[2 * i];
        if (cfg.noise == GAUSS) {
            uv[0] += cfg.sigma * N(g);
            uv[1] += cfg.sigma * N(g);
        } else {
            uv[0] = bx + std::floor((uv[0] - bx) / cell) * cell;
            uv[1] = by + std::floor((uv[1] - by) / cell) * cell;
        }
        if (U01(g) < cfg.outliers) {
            s.outlier[i] = 1;
            uv[0] = bx + side * U01(g);
            uv[1] = by + side * U01(g);
        }
    }
    return s;
}

double add_error(const ckp_pose &pose, const Scene &s)
{
    Eigen::Map<const Mat3r> Re(pose.R), Rg(s.R);
    Eigen::Map<const Eigen::Vector3d> te(pose.t), tg(s.t);
    double sum = 0.0;
    int n = (int)s.p3.size() / 3;
    for (int i = 0; i < n; ++i) {
        Eigen::Map<const Eigen::Vector3d> p(&s.p3[3 * i]);
        sum += ((Re * p + te) - (Rg * p + tg)).norm();
    }
    return sum / n;
}

double rot_error_rad(const double *Ra, const double *Rb)
{
    Eigen::Map<const Mat3r> A(Ra), B(Rb);
    return Eigen::AngleAxisd(A * B.transpose()).angle();
}

int count_inliers(const ckp_pose &pose, const Scene &s)
{
    ckp_reproj_stats st;
    int n = (int)s.p3.size() / 3;
    if (ckp_reprojection_stats(s.p3.data(), s.p2.data(), nullptr, n, &kCam, &pose, 2.0, &st,
                               nullptr, nullptr) != CKP_OK)
        return 0;
    return st.n_inliers;
}

enum Verdict { PASS, INACCURATE, WRONG };

Verdict classify(const ckp_pose &pose, const Scene &s)
{
    if (add_error(pose, s) < 0.1 * s.diameter) return PASS;
    ckp_pose gt;
    memcpy(gt.R, s.R, sizeof gt.R);
    memcpy(gt.t, s.t, sizeof gt.t);
    bool supported = 2 * count_inliers(pose, s) >= count_inliers(gt, s);
    return (rot_error_rad(pose.R, s.R) < 10.0 * M_PI / 180.0 && supported) ? INACCURATE : WRONG;
}

/* P14: every OK result is a proper rotation with a finite translation in front. */
void check_ok_result(const ckp_pnp_result &r, int min_inliers = 6)
{
    Eigen::Map<const Mat3r> R(r.pose.R);
    double orth = (R.transpose() * R - Eigen::Matrix3d::Identity()).norm();
    assert_true(orth < 1e-6);
    assert_true(std::fabs(R.determinant() - 1.0) < 1e-6);
    for (double v : r.pose.t)
        assert_true(std::isfinite(v));
    assert_true(r.pose.t[2] > 0.0);
    assert_true(r.n_inliers >= min_inliers);
    assert_true(r.n_inliers <= r.n_valid);
    assert_true(std::isfinite(r.reproj_rmse_px) && r.reproj_rmse_px >= 0.0);
    assert_true(r.inlier_ratio > 0.0 && r.inlier_ratio <= 1.0);
}

void check_zeroed(const ckp_pnp_result &r, const uint8_t *mask = nullptr, int n = 0)
{
    static const ckp_pnp_result zero = {};
    assert_memory_equal(&r, &zero, sizeof r);
    for (int i = 0; i < n; ++i)
        assert_int_equal(mask[i], 0);
}

ckp_status solve(const Scene &s, ckp_pnp_result *r, const ckp_ransac_params *p = nullptr,
                 std::vector<uint8_t> *mask = nullptr, const uint8_t *valid = nullptr)
{
    int n = (int)s.p3.size() / 3;
    if (mask) mask->assign((size_t)n, 0xAB);
    return ckp_solve_pnp_ransac(s.p3.data(), s.p2.data(), valid, n, &kCam, p, r,
                                mask ? mask->data() : nullptr);
}

bool solve_opencv(const Scene &s, ckp_pose *pose)
{
    int n = (int)s.p3.size() / 3;
    cv::Mat obj(n, 3, CV_64F, const_cast<double *>(s.p3.data()));
    cv::Mat img(n, 2, CV_64F, const_cast<double *>(s.p2.data()));
    cv::Mat K = (cv::Mat_<double>(3, 3) << kCam.fx, 0, kCam.cx, 0, kCam.fy, kCam.cy, 0, 0, 1);
    cv::Mat rvec, tvec, inl;
    bool ok = false;
    try {
        ok = cv::solvePnPRansac(obj, img, K, cv::noArray(), rvec, tvec, false, 150, 2.0f, 0.99, inl,
                                cv::SOLVEPNP_EPNP);
    } catch (const cv::Exception &) {
        ok = false;
    }
    if (!ok) return false;
    cv::Mat R;
    cv::Rodrigues(rvec, R);
    for (int i = 0; i < 9; ++i)
        pose->R[i] = R.at<double>(i / 3, i % 3);
    for (int i = 0; i < 3; ++i)
        pose->t[i] = tvec.at<double>(i);
    return true;
}

/* ---- accuracy on exact data ------------------------------------------------------------------ */

void test_noiseless_general(void **)
{
    std::mt19937_64 g(1);
    const SceneCfg cfg = {"exact", GAUSS, 0.0, 0.0};
    for (int trial = 0; trial < 40; ++trial) {
        Scene s = make_scene(g, cfg);
        ckp_pnp_result r;
        std::vector<uint8_t> mask;
        assert_int_equal(solve(s, &r, nullptr, &mask), CKP_OK);
        check_ok_result(r);
        assert_true(rot_error_rad(r.pose.R, s.R) < 1e-9);
        for (int d = 0; d < 3; ++d)
            assert_true(std::fabs(r.pose.t[d] - s.t[d]) < 1e-6 + 1e-9 * std::fabs(s.t[d]));
        assert_int_equal(r.n_inliers, kN);
        assert_true(r.reproj_rmse_px < 1e-6);
        for (int i = 0; i < kN; ++i)
            assert_int_equal(mask[i], 1);
        for (int refine = 0; refine <= 1; ++refine) {
            ckp_pnp_result e;
            assert_int_equal(
                ckp_solve_pnp_epnp(s.p3.data(), s.p2.data(), nullptr, kN, &kCam, refine, &e),
                CKP_OK);
            check_ok_result(e);
            assert_true(rot_error_rad(e.pose.R, s.R) < 1e-9);
            assert_int_equal(e.iterations, 0);
            assert_int_equal(e.n_inliers, kN);
        }
    }
}

/* P4: coplanar model points (a tilted plane, and z = 0) must succeed to 1e-6 rad. */
void test_planar(void **)
{
    std::mt19937_64 g(4);
    std::uniform_real_distribution<double> U(-1.0, 1.0);
    for (int trial = 0; trial < 40; ++trial) {
        const int n = (trial % 2) ? 64 : 512;
        Mat3r P = (trial % 4 < 2) ? Mat3r::Identity() : random_rotation(g); /* plane orientation */
        Scene s;
        s.p3.resize(3 * (size_t)n);
        for (int i = 0; i < n; ++i) {
            Eigen::Vector3d q(50.0 * U(g), 35.0 * U(g), 0.0);
            Eigen::Vector3d p = P * q + Eigen::Vector3d(5.0, -3.0, 2.0);
            for (int d = 0; d < 3; ++d)
                s.p3[3 * i + d] = p[d];
        }
        Mat3r R = random_rotation(g);
        Eigen::Vector3d t(60.0 * U(g), 40.0 * U(g), 500.0 + 200.0 * U(g));
        Eigen::Map<Mat3r>(s.R) = R;
        Eigen::Map<Eigen::Vector3d>(s.t) = t;
        s.p2.resize(2 * (size_t)n);
        for (int i = 0; i < n; ++i)
            project(kCam, R, t, &s.p3[3 * i], &s.p2[2 * i]);
        ckp_pnp_result r;
        assert_int_equal(
            ckp_solve_pnp_ransac(s.p3.data(), s.p2.data(), nullptr, n, &kCam, nullptr, &r, nullptr),
            CKP_OK);
        check_ok_result(r);
        assert_true(rot_error_rad(r.pose.R, s.R) < 1e-6);
        for (int refine = 0; refine <= 1; ++refine) {
            ckp_pnp_result e;
            assert_int_equal(
                ckp_solve_pnp_epnp(s.p3.data(), s.p2.data(), nullptr, n, &kCam, refine, &e),
                CKP_OK);
            check_ok_result(e);
            assert_true(rot_error_rad(e.pose.R, s.R) < 1e-6);
        }
    }
}

/* EPnP at its lower end: 5…8 exact points, general and planar, always exact after LM. */
void test_epnp_few_points(void **)
{
    std::mt19937_64 g(41);
    std::uniform_real_distribution<double> U(-1.0, 1.0);
    for (int planar = 0; planar <= 1; ++planar)
        for (int n = 5; n <= 8; ++n)
            for (int trial = 0; trial < 50; ++trial) {
                Mat3r R = random_rotation(g);
                Eigen::Vector3d t(50.0 * U(g), 50.0 * U(g), 600.0 + 200.0 * U(g));
                std::vector<double> p3(3 * (size_t)n), p2(2 * (size_t)n);
                for (int i = 0; i < n; ++i) {
                    double p[3] = {40.0 * U(g), 40.0 * U(g), planar ? 0.0 : 40.0 * U(g)};
                    for (int d = 0; d < 3; ++d)
                        p3[3 * i + d] = p[d];
                    project(kCam, R, t, p, &p2[2 * i]);
                }
                ckp_pnp_result r;
                assert_int_equal(ckp_solve_pnp_epnp(p3.data(), p2.data(), nullptr, n, &kCam, 1, &r),
                                 CKP_OK);
                check_ok_result(r, n);
                double Rg[9];
                Eigen::Map<Mat3r> rg_map(Rg);
                rg_map = R;
                assert_true(rot_error_rad(r.pose.R, Rg) < 1e-6);
            }
}

/* A non-zero skew is supported (K4 accepts |skew| <= fx). */
void test_skew(void **)
{
    std::mt19937_64 g(5);
    ckp_camera cam = kCam;
    cam.skew = 3.5;
    const SceneCfg cfg = {"exact", GAUSS, 0.0, 0.0};
    Scene s = make_scene(g, cfg, cam);
    ckp_pnp_result r;
    assert_int_equal(
        ckp_solve_pnp_ransac(s.p3.data(), s.p2.data(), nullptr, kN, &cam, nullptr, &r, nullptr),
        CKP_OK);
    check_ok_result(r);
    assert_true(rot_error_rad(r.pose.R, s.R) < 1e-9);
    ckp_reproj_stats st;
    assert_int_equal(ckp_reprojection_stats(s.p3.data(), s.p2.data(), nullptr, kN, &cam, &r.pose,
                                            2.0, &st, nullptr, nullptr),
                     CKP_OK);
    assert_true(st.max_err_px < 1e-6);
}

/* ---- pass rates against OpenCV --------------------------------------------------------------- */

void test_vs_opencv(void **)
{
    const SceneCfg cfgs[] = {
        {"gauss 0.5px, 0% outl", GAUSS, 0.5, 0.0},
        {"gauss 1px, 20% outl", GAUSS, 1.0, 0.2},
        {"gauss 1px, 40% outl", GAUSS, 1.0, 0.4},
        {"gauss 2px, 50% outl", GAUSS, 2.0, 0.5},
        {"64-grid corners, 10% outl", QUANTISED, 0.0, 0.1},
        {"64-grid corners, 30% outl", QUANTISED, 0.0, 0.3},
        {"64-grid corners, 50% outl", QUANTISED, 0.0, 0.5},
    };
    const int trials = 100;
    std::printf("  %-27s | %-27s | %-27s\n", "scene (100 each)", "ours: pass inacc. WRONG",
                "OpenCV: pass inacc. WRONG");
    for (const SceneCfg &cfg : cfgs) {
        std::mt19937_64 g(1000);
        int ours[3] = {0, 0, 0}, cv[3] = {0, 0, 0};
        for (int trial = 0; trial < trials; ++trial) {
            Scene s = make_scene(g, cfg);
            ckp_pnp_result r;
            if (solve(s, &r) == CKP_OK) {
                check_ok_result(r);
                ++ours[classify(r.pose, s)];
            }
            ckp_pose pc;
            if (solve_opencv(s, &pc)) ++cv[classify(pc, s)];
        }
        std::printf("  %-27s | %9d%% %6d %6d  | %9d%% %6d %6d\n", cfg.name, ours[PASS],
                    ours[INACCURATE], ours[WRONG], cv[PASS], cv[INACCURATE], cv[WRONG]);
        assert_int_equal(ours[WRONG], 0);
        assert_true(ours[PASS] >=
                    cv[PASS] - 2); /* at least OpenCV's pass rate (2 scenes of slack) */
    }
}

/* ---- P1, P2: too few ------------------------------------------------------------------------- */

void test_too_few(void **)
{
    std::mt19937_64 g(11);
    const SceneCfg cfg = {"exact", GAUSS, 0.0, 0.0};
    Scene s = make_scene(g, cfg);
    for (int n = 0; n <= 5; ++n) { /* P1: 0…3, P2: 4, 5 */
        ckp_pnp_result r;
        std::vector<uint8_t> mask(8, 0xAB);
        memset(&r, 0xAB, sizeof r);
        assert_int_equal(ckp_solve_pnp_ransac(s.p3.data(), s.p2.data(), nullptr, n, &kCam, nullptr,
                                              &r, mask.data()),
                         CKP_E_PNP_TOO_FEW);
        check_zeroed(r, mask.data(), n);
        assert_true(std::strlen(ckp_last_error_message()) > 0);
    }
    /* Only 5 of 512 selected by the valid mask. */
    std::vector<uint8_t> valid(kN, 0), mask;
    for (int i = 0; i < 5; ++i)
        valid[i * 7] = 1;
    ckp_pnp_result r;
    assert_int_equal(solve(s, &r, nullptr, &mask, valid.data()), CKP_E_PNP_TOO_FEW);
    check_zeroed(r, mask.data(), kN);
    /* min_points = 20 with 19 points. */
    ckp_ransac_params p;
    ckp_ransac_params_init(&p);
    p.min_points = 20;
    assert_int_equal(
        ckp_solve_pnp_ransac(s.p3.data(), s.p2.data(), nullptr, 19, &kCam, &p, &r, nullptr),
        CKP_E_PNP_TOO_FEW);
    check_zeroed(r);
    assert_int_equal(
        ckp_solve_pnp_ransac(s.p3.data(), s.p2.data(), nullptr, 20, &kCam, &p, &r, nullptr),
        CKP_OK);
    /* EPnP: minimum 5. */
    assert_int_equal(ckp_solve_pnp_epnp(s.p3.data(), s.p2.data(), nullptr, 4, &kCam, 1, &r),
                     CKP_E_PNP_TOO_FEW);
    check_zeroed(r);
}

/* ---- P3, P5: degenerate clouds --------------------------------------------------------------- */

void degenerate_case(const std::vector<double> &p3, const char *what)
{
    int n = (int)p3.size() / 3;
    std::vector<double> p2(2 * (size_t)n);
    Mat3r R = Mat3r::Identity();
    Eigen::Vector3d t(10.0, -5.0, 600.0);
    for (int i = 0; i < n; ++i)
        project(kCam, R, t, &p3[3 * i], &p2[2 * i]);
    ckp_pnp_result r;
    std::vector<uint8_t> mask((size_t)n, 0xAB);
    ckp_status st =
        ckp_solve_pnp_ransac(p3.data(), p2.data(), nullptr, n, &kCam, nullptr, &r, mask.data());
    if (st != CKP_E_PNP_DEGENERATE) std::printf("  %s: got %s\n", what, ckp_status_name(st));
    assert_int_equal(st, CKP_E_PNP_DEGENERATE);
    check_zeroed(r, mask.data(), n);
    assert_int_equal(ckp_solve_pnp_epnp(p3.data(), p2.data(), nullptr, n, &kCam, 1, &r),
                     CKP_E_PNP_DEGENERATE);
    check_zeroed(r);
}

void test_degenerate(void **)
{
    std::mt19937_64 g(3);
    std::uniform_real_distribution<double> U(-1.0, 1.0);
    std::vector<double> same, line, nearline, two;
    for (int i = 0; i < 100; ++i) {
        double p[3] = {12.5, -3.0, 7.0};
        same.insert(same.end(), p, p + 3);
        double s = 50.0 * U(g);
        double q[3] = {1.0 + 0.6 * s, 2.0 - 0.3 * s, 0.74 * s};
        line.insert(line.end(), q, q + 3);
        double e = 1e-9 * U(g);
        double w[3] = {q[0] + e, q[1] - e, q[2] + 0.5 * e};
        nearline.insert(nearline.end(), w, w + 3);
        double a[3] = {-20.0, 5.0, 3.0}, b[3] = {30.0, -8.0, 11.0};
        const double *c = (i % 3) ? a : b;
        two.insert(two.end(), c, c + 3);
    }
    degenerate_case(same, "identical"); /* P3 */
    degenerate_case(line, "collinear"); /* P3 */
    degenerate_case(nearline, "near-collinear 1e-9");
    degenerate_case(two, "two distinct points"); /* P5 */
}

/* ---- P6, P7: outliers
 * ------------------------------------------------------------------------------- */

void test_all_outliers(void **)
{
    std::mt19937_64 g(6);
    std::uniform_real_distribution<double> U01(0.0, 1.0);
    int consensus = 0;
    for (int trial = 0; trial < 20; ++trial) {
        const SceneCfg cfg = {"all outliers", GAUSS, 0.0, 1.0};
        Scene s = make_scene(g, cfg);
        if (trial % 2) /* outliers anywhere in the image */
            for (int i = 0; i < kN; ++i) {
                s.p2[2 * i] = 640.0 * U01(g);
                s.p2[2 * i + 1] = 480.0 * U01(g);
            }
        ckp_pnp_result r;
        std::vector<uint8_t> mask;
        ckp_status st = solve(s, &r, nullptr, &mask);
        if (st == CKP_OK) ++consensus;
        assert_int_equal(st, CKP_E_PNP_NO_CONSENSUS); /* P6 */
        check_zeroed(r, mask.data(), kN);
    }
    assert_int_equal(consensus, 0);
}

void test_heavy_outliers(void **)
{
    /* P7. With the CheckerPose budget (150 iterations) 70 % outliers are at the edge of what a
     * 5-point RANSAC can do (P(all-inlier sample) = 0.3^5 = 0.24 %); with a larger budget the
     * adaptive rule stops as soon as 99 % confidence is reached and succeeds. 90 %: documented
     * outcome = CKP_E_PNP_NO_CONSENSUS unless a large budget is given; never a wrong pose. */
    const double fracs[] = {0.7, 0.9};
    for (double f : fracs) {
        const SceneCfg cfg = {"heavy", GAUSS, 0.5, f};
        int ok150 = 0, okbig = 0, cv = 0, wrong = 0, nocons = 0;
        long iters_big = 0;
        const int trials = (f < 0.8) ? 30 : 3;
        std::mt19937_64 g(7);
        for (int trial = 0; trial < trials; ++trial) {
            Scene s = make_scene(g, cfg);
            double thr = 0.1 * s.diameter;
            ckp_pnp_result r;
            ckp_status st = solve(s, &r);
            if (st == CKP_OK) {
                check_ok_result(r);
                if (add_error(r.pose, s) < thr)
                    ++ok150;
                else
                    wrong += classify(r.pose, s) == WRONG;
            } else {
                assert_int_equal(st, CKP_E_PNP_NO_CONSENSUS);
                check_zeroed(r);
                ++nocons;
            }
            ckp_ransac_params p;
            ckp_ransac_params_init(&p);
            p.max_iterations = (f < 0.8) ? 5000 : 100000;
            if (f > 0.8) p.min_inlier_ratio = 0.0; /* the true consensus is itself ~10 % */
            st = solve(s, &r, &p);
            if (st == CKP_OK) {
                check_ok_result(r);
                if (add_error(r.pose, s) < thr)
                    ++okbig;
                else
                    wrong += classify(r.pose, s) == WRONG;
                iters_big += r.iterations;
            }
            ckp_pose pc;
            if (solve_opencv(s, &pc) && add_error(pc, s) < thr) ++cv;
        }
        std::printf("  %.0f%% outliers: 150 it: ours %d/%d ok (%d no consensus), OpenCV %d/%d; "
                    "large budget: ours %d/%d ok, mean %.0f iterations\n",
                    100 * f, ok150, trials, nocons, cv, trials, okbig, trials,
                    okbig ? (double)iters_big / okbig : 0.0);
        assert_int_equal(wrong, 0);
        if (f < 0.8) {
            assert_true(okbig >= trials - 1); /* adaptive iterations succeed at 70 % */
            assert_true(ok150 >= cv - 2);
        }
    }
}

/* ---- P8, P9, P15: non-finite points, visibility
 * ----------------------------------------------------- */

void test_nonfinite_filtered(void **)
{
    std::mt19937_64 g(8);
    const SceneCfg cfg = {"noisy", GAUSS, 0.5, 0.1};
    Scene s = make_scene(g, cfg);
    const Scene clean = s;
    std::vector<uint8_t> bad(kN, 0);
    for (int i = 0; i < kN; i += 7) {
        bad[i] = 1;
        switch ((i / 7) % 5) {
        case 0:
            s.p2[2 * i] = kNaN;
            break;
        case 1:
            s.p2[2 * i + 1] = kInf;
            break;
        case 2:
            s.p3[3 * i] = kNaN;
            break;
        case 3:
            s.p3[3 * i + 2] = -kInf;
            break;
        default:
            s.p3[3 * i + 1] = 1e300;
            break; /* out of range */
        }
    }
    int nbad = 0;
    for (uint8_t b : bad)
        nbad += b;
    ckp_pnp_result r;
    std::vector<uint8_t> mask;
    assert_int_equal(solve(s, &r, nullptr, &mask), CKP_OK); /* P8 */
    check_ok_result(r);
    assert_int_equal(r.n_valid, kN - nbad);
    assert_true(add_error(r.pose, clean) < 0.02 * s.diameter);
    for (int i = 0; i < kN; ++i)
        if (bad[i]) assert_int_equal(mask[i], 0);

    /* P15: visibility mask; NaN points outside the mask are never read as data. */
    std::vector<uint8_t> valid(kN, 1);
    for (int i = 0; i < kN; ++i)
        if (bad[i] || s.outlier[i]) valid[i] = 0;
    assert_int_equal(solve(s, &r, nullptr, &mask, valid.data()), CKP_OK);
    check_ok_result(r);
    int nv = 0;
    for (uint8_t v : valid)
        nv += v;
    assert_int_equal(r.n_valid, nv);
    assert_true(r.inlier_ratio > 0.9);
    for (int i = 0; i < kN; ++i)
        if (!valid[i]) assert_int_equal(mask[i], 0);
}

void test_all_nan(void **)
{
    std::vector<double> p3(3 * 64, kNaN), p2(2 * 64, kNaN);
    for (int i = 0; i < 64; ++i) /* finite 3D, NaN/Inf 2D for half of them */
        if (i % 2) {
            p3[3 * i] = p3[3 * i + 1] = p3[3 * i + 2] = 1.0 * i;
            p2[2 * i] = kInf;
        }
    ckp_pnp_result r;
    std::vector<uint8_t> mask(64, 0xAB);
    assert_int_equal(
        ckp_solve_pnp_ransac(p3.data(), p2.data(), nullptr, 64, &kCam, nullptr, &r, mask.data()),
        CKP_E_NUMERIC); /* P9 */
    check_zeroed(r, mask.data(), 64);
    assert_int_equal(ckp_solve_pnp_epnp(p3.data(), p2.data(), nullptr, 64, &kCam, 1, &r),
                     CKP_E_NUMERIC);
    check_zeroed(r);
    /* P15: everything selected is NaN, the rest is fine but not selected. */
    std::mt19937_64 g(9);
    const SceneCfg cfg = {"exact", GAUSS, 0.0, 0.0};
    Scene s = make_scene(g, cfg);
    std::vector<uint8_t> valid(kN, 0);
    for (int i = 0; i < kN; i += 3) {
        valid[i] = 1;
        s.p2[2 * i] = kNaN;
    }
    assert_int_equal(solve(s, &r, nullptr, nullptr, valid.data()), CKP_E_NUMERIC);
    check_zeroed(r);
}

/* ---- P10: cheirality
 * -------------------------------------------------------------------------------- */

void test_behind_camera(void **)
{
    std::mt19937_64 g(10);
    std::uniform_real_distribution<double> U(-1.0, 1.0);
    const SceneCfg cfg = {"exact", GAUSS, 0.0, 0.0};
    for (int trial = 0; trial < 10; ++trial) {
        /* (a) The object is behind the camera (z in −450…−250 mm for a 200 mm cube) and is
         * projected from there: the image is that of a point reflection, which no rotation in
         * front of the camera explains under this strong perspective. */
        Scene s;
        s.p3.resize(3 * (size_t)kN);
        for (double &v : s.p3)
            v = 100.0 * U(g);
        Mat3r R = random_rotation(g);
        Eigen::Vector3d t(20.0 * U(g), 20.0 * U(g), -350.0);
        s.p2.resize(2 * (size_t)kN);
        for (int i = 0; i < kN; ++i)
            project(kCam, R, t, &s.p3[3 * i], &s.p2[2 * i]);
        ckp_pnp_result r;
        std::vector<uint8_t> mask;
        assert_int_equal(solve(s, &r, nullptr, &mask), CKP_E_PNP_NO_CONSENSUS);
        check_zeroed(r, mask.data(), kN);
        /* EPnP (no threshold) may return a front-facing least-squares fit; it must then show a
         * large error, never a small-RMSE pose. */
        ckp_status st = ckp_solve_pnp_epnp(s.p3.data(), s.p2.data(), nullptr, kN, &kCam, 1, &r);
        if (st == CKP_OK)
            assert_true(r.reproj_rmse_px > 10.0);
        else
            check_zeroed(r);

        /* (b) Points in front but the model origin behind the camera (t_z < 0): P14 requires
         * t_z > 0 for any OK result, so this is rejected by both solvers. */
        Scene o;
        o.p3.resize(3 * (size_t)kN);
        for (int i = 0; i < kN; ++i) {
            o.p3[3 * i] = 40.0 * U(g);
            o.p3[3 * i + 1] = 40.0 * U(g);
            o.p3[3 * i + 2] = 900.0 + 40.0 * U(g);
        }
        Mat3r I = Mat3r::Identity();
        Eigen::Vector3d t2(5.0, -5.0, -300.0);
        o.p2.resize(2 * (size_t)kN);
        for (int i = 0; i < kN; ++i)
            project(kCam, I, t2, &o.p3[3 * i], &o.p2[2 * i]);
        assert_int_equal(solve(o, &r, nullptr, &mask), CKP_E_PNP_NO_CONSENSUS);
        check_zeroed(r, mask.data(), kN);
        assert_non_null(std::strstr(ckp_last_error_message(), "t_z"));
        assert_int_equal(ckp_solve_pnp_epnp(o.p3.data(), o.p2.data(), nullptr, kN, &kCam, 1, &r),
                         CKP_E_PNP_NO_CONSENSUS);
        check_zeroed(r);
    }
    /* Reprojection statistics flag points behind the camera. */
    Scene s = make_scene(g, cfg);
    (void)cfg;
    ckp_pose pose;
    memcpy(pose.R, s.R, sizeof pose.R);
    pose.t[0] = s.t[0];
    pose.t[1] = s.t[1];
    pose.t[2] = -s.t[2];
    ckp_reproj_stats st;
    std::vector<double> err(kN);
    assert_int_equal(ckp_reprojection_stats(s.p3.data(), s.p2.data(), nullptr, kN, &kCam, &pose,
                                            2.0, &st, nullptr, err.data()),
                     CKP_OK);
    assert_int_equal(st.n_behind, kN);
    assert_int_equal(st.n_inliers, 0);
    for (double e : err)
        assert_true(std::isinf(e));
}

/* ---- P11: scale
 * ---------------------------------------------------------------------------------------- */

void test_scale(void **)
{
    std::mt19937_64 g(12);
    const SceneCfg cfg = {"noisy", GAUSS, 0.5, 0.2};
    Scene s = make_scene(g, cfg);
    ckp_pnp_result ref;
    assert_int_equal(solve(s, &ref), CKP_OK);

    /* 3D ×1e30: Hartley-style normalisation makes this the same problem; t scales by 1e30. */
    Scene big = s;
    for (double &v : big.p3)
        v *= 1e30;
    ckp_pnp_result r;
    assert_int_equal(solve(big, &r), CKP_OK);
    check_ok_result(r);
    assert_true(rot_error_rad(r.pose.R, ref.pose.R) < 1e-9);
    for (int d = 0; d < 3; ++d)
        assert_true(std::fabs(r.pose.t[d] - 1e30 * ref.pose.t[d]) <=
                    1e-6 * 1e30 * std::fabs(ref.pose.t[d]) + 1e21);

    /* 3D ×1e-30 likewise. */
    Scene tiny = s;
    for (double &v : tiny.p3)
        v *= 1e-30;
    assert_int_equal(solve(tiny, &r), CKP_OK);
    assert_true(rot_error_rad(r.pose.R, ref.pose.R) < 1e-9);

    /* 2D ×1e30: rays beyond 1e6 focal lengths are unusable: CKP_E_NUMERIC, never a pose. */
    Scene far2d = s;
    for (double &v : far2d.p2)
        v *= 1e30;
    assert_int_equal(solve(far2d, &r), CKP_E_NUMERIC);
    check_zeroed(r);

    /* Mixed mm / m: 25 % of the model points in metres act as outliers. */
    Scene mixed = s;
    for (int i = 0; i < kN; i += 4)
        for (int d = 0; d < 3; ++d)
            mixed.p3[3 * i + d] *= 1e-3;
    ckp_status st = solve(mixed, &r);
    if (st == CKP_OK) {
        check_ok_result(r);
        assert_true(add_error(r.pose, s) < 0.1 * s.diameter);
    } else {
        assert_int_equal(st, CKP_E_PNP_NO_CONSENSUS);
    }
}

/* ---- P12: parameters
 * ----------------------------------------------------------------------------------- */

void test_bad_params(void **)
{
    std::mt19937_64 g(13);
    const SceneCfg cfg = {"exact", GAUSS, 0.0, 0.0};
    Scene s = make_scene(g, cfg);
    struct Bad {
        const char *what;
        void (*set)(ckp_ransac_params *);
    } bad[] = {
        {"struct_size", [](ckp_ransac_params *p) { p->struct_size = 0; }},
        {"struct_size+1", [](ckp_ransac_params *p) { p->struct_size += 1; }},
        {"iterations 0", [](ckp_ransac_params *p) { p->max_iterations = 0; }},
        {"iterations -5", [](ckp_ransac_params *p) { p->max_iterations = -5; }},
        {"iterations 1e6+1", [](ckp_ransac_params *p) { p->max_iterations = 1000001; }},
        {"threshold 0", [](ckp_ransac_params *p) { p->reproj_threshold_px = 0.0; }},
        {"threshold <0", [](ckp_ransac_params *p) { p->reproj_threshold_px = -1.0; }},
        {"threshold NaN", [](ckp_ransac_params *p) { p->reproj_threshold_px = std::nan(""); }},
        {"threshold Inf", [](ckp_ransac_params *p) { p->reproj_threshold_px = HUGE_VAL; }},
        {"confidence 0", [](ckp_ransac_params *p) { p->confidence = 0.0; }},
        {"confidence 1", [](ckp_ransac_params *p) { p->confidence = 1.0; }},
        {"confidence <0", [](ckp_ransac_params *p) { p->confidence = -0.5; }},
        {"confidence NaN", [](ckp_ransac_params *p) { p->confidence = std::nan(""); }},
        {"min_points 4", [](ckp_ransac_params *p) { p->min_points = 4; }},
        {"refine 2", [](ckp_ransac_params *p) { p->refine = 2; }},
        {"adaptive -1", [](ckp_ransac_params *p) { p->adaptive = -1; }},
        {"min_inlier_ratio <0", [](ckp_ransac_params *p) { p->min_inlier_ratio = -0.1; }},
        {"min_inlier_ratio >1", [](ckp_ransac_params *p) { p->min_inlier_ratio = 1.5; }},
        {"min_inlier_ratio NaN", [](ckp_ransac_params *p) { p->min_inlier_ratio = std::nan(""); }},
    };
    for (const Bad &b : bad) {
        ckp_ransac_params p;
        ckp_ransac_params_init(&p);
        b.set(&p);
        ckp_pnp_result r;
        std::vector<uint8_t> mask;
        ckp_status st = solve(s, &r, &p, &mask);
        if (st != CKP_E_INVALID_ARG) std::printf("  %s: %s\n", b.what, ckp_status_name(st));
        assert_int_equal(st, CKP_E_INVALID_ARG);
        check_zeroed(r, mask.data(), kN);
        assert_non_null(std::strstr(ckp_last_error_message(), "ransac_params"));
    }
    /* Boundary values that are valid. */
    ckp_ransac_params p;
    ckp_ransac_params_init(&p);
    p.max_iterations = 1;
    p.confidence = 1e-9;
    ckp_pnp_result r;
    ckp_status st = solve(s, &r, &p);
    assert_true(st == CKP_OK || st == CKP_E_PNP_NO_CONSENSUS);
    /* NULL parameters = defaults; NULL pointers and negative n. */
    assert_int_equal(solve(s, &r, nullptr), CKP_OK);
    assert_int_equal(
        ckp_solve_pnp_ransac(nullptr, s.p2.data(), nullptr, kN, &kCam, nullptr, &r, nullptr),
        CKP_E_INVALID_ARG);
    check_zeroed(r);
    assert_int_equal(
        ckp_solve_pnp_ransac(s.p3.data(), nullptr, nullptr, kN, &kCam, nullptr, &r, nullptr),
        CKP_E_INVALID_ARG);
    assert_int_equal(ckp_solve_pnp_ransac(s.p3.data(), s.p2.data(), nullptr, kN, &kCam, nullptr,
                                          nullptr, nullptr),
                     CKP_E_INVALID_ARG);
    assert_int_equal(
        ckp_solve_pnp_ransac(s.p3.data(), s.p2.data(), nullptr, -1, &kCam, nullptr, &r, nullptr),
        CKP_E_INVALID_ARG);
    assert_int_equal(
        ckp_solve_pnp_ransac(s.p3.data(), s.p2.data(), nullptr, kN, nullptr, nullptr, &r, nullptr),
        CKP_E_INVALID_ARG); /* K5 */
    assert_int_equal(ckp_solve_pnp_epnp(s.p3.data(), s.p2.data(), nullptr, kN, &kCam, 2, &r),
                     CKP_E_INVALID_ARG);
    check_zeroed(r);
    ckp_ransac_params_init(nullptr); /* no-op */
}

/* ---- P13: determinism
 * ------------------------------------------------------------------------------------ */

void test_determinism(void **)
{
    std::mt19937_64 g(14);
    const SceneCfg cfg = {"noisy", GAUSS, 1.0, 0.4};
    Scene s = make_scene(g, cfg);
    ckp_pnp_result first;
    std::vector<uint8_t> mask0, mask;
    assert_int_equal(solve(s, &first, nullptr, &mask0), CKP_OK);
    for (int run = 0; run < 20; ++run) {
        ckp_pnp_result r;
        assert_int_equal(solve(s, &r, nullptr, &mask), CKP_OK);
        assert_memory_equal(&r, &first, sizeof r); /* bit-identical */
        assert_memory_equal(mask.data(), mask0.data(), kN);
    }
    /* Another seed is another sample sequence, still a good pose. */
    ckp_ransac_params p;
    ckp_ransac_params_init(&p);
    p.seed = 0x9E3779B97F4A7C15ull;
    ckp_pnp_result r;
    assert_int_equal(solve(s, &r, &p), CKP_OK);
    assert_true(add_error(r.pose, s) < 0.05 * s.diameter);
}

/* ---- P14 over many scenes, inlier mask consistency
 * ------------------------------------------------------- */

void test_result_invariants(void **)
{
    std::mt19937_64 g(15);
    const SceneCfg cfg = {"noisy", GAUSS, 1.0, 0.3};
    for (int trial = 0; trial < 30; ++trial) {
        Scene s = make_scene(g, cfg);
        ckp_ransac_params p;
        ckp_ransac_params_init(&p);
        p.refine = trial % 2;
        ckp_pnp_result r;
        std::vector<uint8_t> mask;
        assert_int_equal(solve(s, &r, &p, &mask), CKP_OK);
        check_ok_result(r);
        /* The reported inliers are the points within 2 px of the returned pose. */
        ckp_reproj_stats st;
        std::vector<uint8_t> mask2(kN);
        assert_int_equal(ckp_reprojection_stats(s.p3.data(), s.p2.data(), nullptr, kN, &kCam,
                                                &r.pose, 2.0, &st, mask2.data(), nullptr),
                         CKP_OK);
        int cnt = 0, diff = 0;
        for (int i = 0; i < kN; ++i) {
            cnt += mask[i];
            diff += mask[i] != mask2[i];
        }
        assert_int_equal(cnt, r.n_inliers);
        assert_true(diff <= 1); /* the two tests can differ only by rounding at the threshold */
        assert_true(std::fabs(st.rmse_inliers_px - r.reproj_rmse_px) <
                        1e-6 + 1e-3 * r.reproj_rmse_px ||
                    diff > 0);
        assert_true(std::fabs(r.inlier_ratio - (double)r.n_inliers / r.n_valid) < 1e-15);
        assert_true(r.iterations >= 1 && r.iterations <= 150);
    }
}

/* ---- K1–K5: intrinsics
 * ------------------------------------------------------------------------------------- */

void test_intrinsics(void **)
{
    assert_int_equal(ckp_camera_validate(&kCam, 640, 480), CKP_OK);
    assert_int_equal(ckp_camera_validate(&kCam, 0, 0), CKP_OK);
    assert_int_equal(ckp_camera_validate(nullptr, 640, 480), CKP_E_INVALID_ARG); /* K5 */
    assert_int_equal(ckp_camera_validate(&kCam, -1, 480), CKP_E_INVALID_ARG);
    const double bad_f[] = {0.0, -572.0, 0.5, 2e6, kNaN, kInf}; /* K1, K2 */
    for (double f : bad_f) {
        ckp_camera c = kCam;
        c.fx = f;
        assert_int_equal(ckp_camera_validate(&c, 0, 0), CKP_E_INTRINSICS);
        assert_non_null(std::strstr(ckp_last_error_message(), "fx"));
        c = kCam;
        c.fy = f;
        assert_int_equal(ckp_camera_validate(&c, 0, 0), CKP_E_INTRINSICS);
        assert_non_null(std::strstr(ckp_last_error_message(), "fy"));
    }
    ckp_camera c = kCam; /* K3 */
    c.cx = 320.0 + 2.0 * 640.0 + 1.0;
    assert_int_equal(ckp_camera_validate(&c, 640, 480), CKP_E_INTRINSICS);
    assert_int_equal(ckp_camera_validate(&c, 0, 480), CKP_OK); /* width 0: cx check skipped */
    c = kCam;
    c.cy = 240.0 - 2.0 * 480.0 - 1.0;
    assert_int_equal(ckp_camera_validate(&c, 640, 480), CKP_E_INTRINSICS);
    c.cy = kNaN;
    assert_int_equal(ckp_camera_validate(&c, 0, 0), CKP_E_INTRINSICS);
    c = kCam; /* K4 */
    c.skew = 600.0;
    assert_int_equal(ckp_camera_validate(&c, 0, 0), CKP_E_INTRINSICS);
    c.skew = kNaN;
    assert_int_equal(ckp_camera_validate(&c, 0, 0), CKP_E_INTRINSICS);

    double K[9] = {kCam.fx, 0.0, kCam.cx, 0.0, kCam.fy, kCam.cy, 0.0, 0.0, 1.0};
    ckp_camera out;
    assert_int_equal(ckp_camera_from_matrix(K, &out), CKP_OK);
    assert_true(out.fx == kCam.fx && out.fy == kCam.fy && out.cx == kCam.cx && out.cy == kCam.cy &&
                out.skew == 0.0);
    double K2[9];
    memcpy(K2, K, sizeof K);
    K2[8] = 2.0;
    assert_int_equal(ckp_camera_from_matrix(K2, &out), CKP_E_INTRINSICS);
    assert_true(out.fx == 0.0);
    memcpy(K2, K, sizeof K);
    K2[7] = 0.1;
    assert_int_equal(ckp_camera_from_matrix(K2, &out), CKP_E_INTRINSICS);
    memcpy(K2, K, sizeof K);
    K2[0] = -K2[0]; /* OpenCV would accept this and return a wrong pose */
    assert_int_equal(ckp_camera_from_matrix(K2, &out), CKP_E_INTRINSICS);
    assert_int_equal(ckp_camera_from_matrix(nullptr, &out), CKP_E_INVALID_ARG);

    /* The solver validates the camera. */
    std::mt19937_64 g(16);
    const SceneCfg cfg = {"exact", GAUSS, 0.0, 0.0};
    Scene s = make_scene(g, cfg);
    c = kCam;
    c.fx = -c.fx;
    ckp_pnp_result r;
    assert_int_equal(
        ckp_solve_pnp_ransac(s.p3.data(), s.p2.data(), nullptr, kN, &c, nullptr, &r, nullptr),
        CKP_E_INTRINSICS);
    check_zeroed(r);
    assert_non_null(std::strstr(ckp_last_error_message(), "solve_pnp_ransac"));
}

/* The row-major R maps to OpenCV's and Eigen's conventions: one known round trip. */
void test_layout_round_trip(void **)
{
    std::mt19937_64 g(17);
    const SceneCfg cfg = {"exact", GAUSS, 0.0, 0.0};
    Scene s = make_scene(g, cfg);
    ckp_pnp_result r;
    assert_int_equal(solve(s, &r), CKP_OK);
    cv::Mat Rcv(3, 3, CV_64F, r.pose.R), rvec, Rback;
    cv::Rodrigues(Rcv, rvec);
    cv::Rodrigues(rvec, Rback);
    Eigen::Map<const Mat3r> Re(r.pose.R);
    for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) {
            assert_true(std::fabs(Rback.at<double>(i, j) - r.pose.R[3 * i + j]) < 1e-12);
            assert_true(Re(i, j) == r.pose.R[3 * i + j]);
        }
    /* X_cam = R·X + t reproduces the input pixels. */
    double uv[2];
    project(kCam, Re, Eigen::Map<const Eigen::Vector3d>(r.pose.t), &s.p3[0], uv);
    assert_true(std::fabs(uv[0] - s.p2[0]) < 1e-6 && std::fabs(uv[1] - s.p2[1]) < 1e-6);
}

void test_reprojection_stats(void **)
{
    std::mt19937_64 g(18);
    const SceneCfg cfg = {"noisy", GAUSS, 0.5, 0.25};
    Scene s = make_scene(g, cfg);
    ckp_pose gt;
    memcpy(gt.R, s.R, sizeof gt.R);
    memcpy(gt.t, s.t, sizeof gt.t);
    ckp_reproj_stats st;
    std::vector<uint8_t> mask(kN);
    std::vector<double> err(kN);
    std::vector<uint8_t> valid(kN, 1);
    valid[3] = 0;
    assert_int_equal(ckp_reprojection_stats(s.p3.data(), s.p2.data(), valid.data(), kN, &kCam, &gt,
                                            2.0, &st, mask.data(), err.data()),
                     CKP_OK);
    assert_int_equal(st.n_valid, kN - 1);
    assert_true(std::isnan(err[3]));
    int expect = 0;
    for (int i = 0; i < kN; ++i)
        if (valid[i] && err[i] < 2.0) {
            ++expect;
            assert_int_equal(mask[i], 1);
        }
    assert_int_equal(st.n_inliers, expect);
    assert_true(st.rmse_inliers_px < 1.0 && st.max_err_px > 2.0);
    assert_true(std::fabs(st.inlier_ratio - (double)expect / (kN - 1)) < 1e-15);
    assert_int_equal(st.n_behind, 0);
    ckp_pose bad = gt;
    bad.t[0] = kNaN;
    assert_int_equal(ckp_reprojection_stats(s.p3.data(), s.p2.data(), nullptr, kN, &kCam, &bad, 2.0,
                                            &st, mask.data(), err.data()),
                     CKP_E_NUMERIC);
    for (int i = 0; i < kN; ++i)
        assert_int_equal(mask[i], 0);
    assert_int_equal(ckp_reprojection_stats(s.p3.data(), s.p2.data(), nullptr, kN, &kCam, &gt, 0.0,
                                            &st, nullptr, nullptr),
                     CKP_E_INVALID_ARG);
}

#ifdef CKP_TEST_ALLOC_HOOKS
void test_nomem(void **)
{
    std::mt19937_64 g(19);
    const SceneCfg cfg = {"noisy", GAUSS, 0.5, 0.1};
    Scene s = make_scene(g, cfg);
    ckp__alloc_count = 0;
    ckp__alloc_fail_after = 0;
    ckp_pnp_result r;
    std::vector<uint8_t> mask;
    ckp_status st = solve(s, &r, nullptr, &mask);
    ckp__alloc_fail_after = -1;
    assert_int_equal(st, CKP_E_NOMEM);
    check_zeroed(r, mask.data(), kN);
    assert_int_equal(solve(s, &r), CKP_OK);
}
#endif

} // namespace

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_noiseless_general),
        cmocka_unit_test(test_planar),
        cmocka_unit_test(test_epnp_few_points),
        cmocka_unit_test(test_skew),
        cmocka_unit_test(test_vs_opencv),
        cmocka_unit_test(test_too_few),
        cmocka_unit_test(test_degenerate),
        cmocka_unit_test(test_all_outliers),
        cmocka_unit_test(test_heavy_outliers),
        cmocka_unit_test(test_nonfinite_filtered),
        cmocka_unit_test(test_all_nan),
        cmocka_unit_test(test_behind_camera),
        cmocka_unit_test(test_scale),
        cmocka_unit_test(test_bad_params),
        cmocka_unit_test(test_determinism),
        cmocka_unit_test(test_result_invariants),
        cmocka_unit_test(test_intrinsics),
        cmocka_unit_test(test_layout_round_trip),
        cmocka_unit_test(test_reprojection_stats),
#ifdef CKP_TEST_ALLOC_HOOKS
        cmocka_unit_test(test_nomem),
#endif
    };
    cv::setNumThreads(1);
    return cmocka_run_group_tests(tests, nullptr, nullptr);
}
