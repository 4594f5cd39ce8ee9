/*
 * bench_pnp.cpp — timing of ckp_solve_pnp_ransac against cv::solvePnPRansac (not a test).
 *
 * Scenes: 512 correspondences on a 80×60×50 mm object at 300–900 mm, LINEMOD intrinsics,
 * Gaussian pixel noise σ = 1 px, a fraction of outliers drawn uniformly in a 200×200 px
 * box around the object. Both solvers use EPnP hypotheses, a 2 px threshold and 150 iterations.
 *
 * Two settings are timed:
 *   fixed150  50 % outliers, confidence 0.999: the adaptive rule of both solvers cannot lower
 *             the budget below 150, so both run exactly 150 iterations (ours reports it);
 *   default   20 % outliers, confidence 0.99: both stop early by the same adaptive rule.
 * Each configuration is timed per call over many scenes; the median is printed, with the ratio
 * ours / OpenCV (< 1 means ours is faster). OpenCV runs single-threaded (cv::setNumThreads(1)).
 *
 * Usage: bench_pnp [repetitions per scene, default 5] [scenes, default 40]
 */
#include <checkerpose/checkerpose.h>

#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <vector>

namespace
{

struct Scene {
    std::vector<double> p3, p2;
};

Scene make_scene(std::mt19937_64 &g, const ckp_camera &cam, int n, double noise, double outl)
{
    std::normal_distribution<double> N(0.0, 1.0);
    std::uniform_real_distribution<double> U(-1.0, 1.0), U01(0.0, 1.0);
    double q[4] = {N(g), N(g), N(g), N(g)};
    double qn = std::sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]);
    for (double &v : q)
        v /= qn;
    double w = q[0], x = q[1], y = q[2], z = q[3];
    double R[9] = {1 - 2 * (y * y + z * z), 2 * (x * y - z * w),     2 * (x * z + y * w),
                   2 * (x * y + z * w),     1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
                   2 * (x * z - y * w),     2 * (y * z + x * w),     1 - 2 * (x * x + y * y)};
    double t[3] = {U(g) * 100.0, U(g) * 80.0, 600.0 + 300.0 * U(g)};
    Scene s;
    s.p3.resize(3 * (size_t)n);
    s.p2.resize(2 * (size_t)n);
    double u0 = cam.fx * t[0] / t[2] + cam.cx, v0 = cam.fy * t[1] / t[2] + cam.cy;
    for (int i = 0; i < n; ++i) {
        double p[3] = {40.0 * U(g), 30.0 * U(g), 25.0 * U(g)};
        double c[3];
        for (int r = 0; r < 3; ++r)
            c[r] = R[3 * r] * p[0] + R[3 * r + 1] * p[1] + R[3 * r + 2] * p[2] + t[r];
        for (int r = 0; r < 3; ++r)
            s.p3[3 * i + r] = p[r];
        s.p2[2 * i] = cam.fx * c[0] / c[2] + cam.cx + noise * N(g);
        s.p2[2 * i + 1] = cam.fy * c[1] / c[2] + cam.cy + noise * N(g);
        if (U01(g) < outl) {
            s.p2[2 * i] = u0 + 100.0 * U(g);
            s.p2[2 * i + 1] = v0 + 100.0 * U(g);
        }
    }
    return s;
}

double median(std::vector<double> v)
{
    std::sort(v.begin(), v.end());
    size_t m = v.size() / 2;
    return v.size() % 2 ? v[m] : 0.5 * (v[m - 1] + v[m]);
}

double now_us()
{
    return std::chrono::duration<double, std::micro>(
               std::chrono::steady_clock::now().time_since_epoch())
        .count();
}

} // namespace

int main(int argc, char **argv)
{
    int reps = argc > 1 ? std::atoi(argv[1]) : 5;
    int nscenes = argc > 2 ? std::atoi(argv[2]) : 40;
    if (reps < 1) reps = 1;
    if (nscenes < 1) nscenes = 1;
    cv::setNumThreads(1);
    const ckp_camera cam = {572.4114, 573.57043, 325.2611, 242.04899, 0.0};
    const cv::Mat K = (cv::Mat_<double>(3, 3) << cam.fx, 0, cam.cx, 0, cam.fy, cam.cy, 0, 0, 1);
    const int n = 512;

    struct Setting {
        const char *name;
        double outliers, confidence;
    } settings[2] = {{"fixed150", 0.5, 0.999}, {"default", 0.2, 0.99}};

    std::printf("bench_pnp: %d correspondences, 150 iterations max, 2 px, %d scenes x %d reps\n", n,
                nscenes, reps);
    for (const Setting &st : settings) {
        std::mt19937_64 g(12345);
        std::vector<Scene> scenes;
        for (int i = 0; i < nscenes; ++i)
            scenes.push_back(make_scene(g, cam, n, 1.0, st.outliers));
        std::vector<double> t_ours, t_ours_norefine, t_cv;
        long iters_sum = 0, iters_cnt = 0;
        for (int warm = 0; warm < 2; ++warm) {
            for (const Scene &s : scenes) {
                for (int refine = 1; refine >= 0; --refine) {
                    ckp_ransac_params p;
                    ckp_ransac_params_init(&p);
                    p.confidence = st.confidence;
                    p.refine = refine;
                    for (int r = 0; r < reps; ++r) {
                        ckp_pnp_result res;
                        double t0 = now_us();
                        ckp_solve_pnp_ransac(s.p3.data(), s.p2.data(), nullptr, n, &cam, &p, &res,
                                             nullptr);
                        double t1 = now_us();
                        if (warm) {
                            (refine ? t_ours : t_ours_norefine).push_back(t1 - t0);
                            if (refine) {
                                iters_sum += res.iterations;
                                ++iters_cnt;
                            }
                        }
                    }
                }
                cv::Mat obj(n, 3, CV_64F, const_cast<double *>(s.p3.data()));
                cv::Mat img(n, 2, CV_64F, const_cast<double *>(s.p2.data()));
                for (int r = 0; r < reps; ++r) {
                    cv::Mat rvec, tvec, inl;
                    double t0 = now_us();
                    cv::solvePnPRansac(obj, img, K, cv::noArray(), rvec, tvec, false, 150, 2.0f,
                                       st.confidence, inl, cv::SOLVEPNP_EPNP);
                    double t1 = now_us();
                    if (warm) t_cv.push_back(t1 - t0);
                }
            }
        }
        double mo = median(t_ours), mn = median(t_ours_norefine), mc = median(t_cv);
        std::printf("[%s] outliers %.0f %%, confidence %g, mean iterations (ours) %.1f\n", st.name,
                    100.0 * st.outliers, st.confidence, (double)iters_sum / (double)iters_cnt);
        std::printf("  ckp_solve_pnp_ransac refine=1 : median %8.1f us\n", mo);
        std::printf("  ckp_solve_pnp_ransac refine=0 : median %8.1f us\n", mn);
        std::printf("  cv::solvePnPRansac EPNP       : median %8.1f us\n", mc);
        std::printf("  ratio ours/OpenCV             : %.3f (refine=1), %.3f (refine=0)\n", mo / mc,
                    mn / mc);
    }
    return 0;
}
