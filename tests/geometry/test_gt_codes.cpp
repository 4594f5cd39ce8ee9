// test_gt_codes.cpp — oracle CheckerPose codes through the library's decoding and RANSAC-EPnP.
//
// Input: the file of `python -m checkerpose_weights gt-codes` (data/gt_codes.py documents the
// format), path in CKP_GT_CODES; ctest makes it in the fixture test gt_codes_data (synth-bop duck +
// lego, 100 test images each = 200 instances, then gt-codes with 512 FPS keypoints from the PLYs).
//
// For every instance and every code condition below, the ids (x_id, y_id, roi) go through
// ckp_decode_keypoints (official top-left rule: u = B_x + x_id·B_w/64) and the valid points
// through two solvers on the same inputs:
//   C   ckp_solve_pnp_ransac, defaults: EPnP, 150 iterations, 2 px, confidence 0.99, >= 6 points
//   CV  cv::solvePnPRansac(SOLVEPNP_EPNP, 150 iterations, 2 px, 0.99), >= 4 points (official)
// A failed solve is a miss. ADD(-S) on all PLY vertices (ADD-S = BOP adi for objects with
// symmetries in models_info.json: lego), pass if < f·diameter, f = 0.02, 0.05, 0.10.
//
// Code conditions (the roi bit is never changed; only the 6 x + 6 y code bits):
//   exact       the GT codes
//   bit p       every one of the 12 code bits of every keypoint flipped independently with
//               probability p (p = 0.05, 0.10): the "random bit flips" of the doc/data.md §5 sweep,
//               whose numbers (99.5 % / 82 %) the acceptance thresholds come from. With p = 0.05,
//               1 − 0.95^12 = 46 % of the keypoints have at least one wrong bit.
//   kp q        each bit flipped with p_bit = 1 − (1 − q)^(1/12), so that a fraction q of the
//               keypoints (in expectation) has a corrupted code (q = 0.05, 0.10)
// Acceptance (C solver, ADD(-S) < 0.1 d): exact >= 99 %, bit 0.05 >= 99 %, bit 0.10 >= 80 %,
// kp 0.05 >= 99 %, kp 0.10 >= 80 %; and for every condition the C solver's pass rate at 0.02 d,
// 0.05 d and 0.1 d is >= OpenCV's. Median solve times for the exact codes are printed.
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <random>
#include <string>
#include <vector>

#include "bop_io.h"
#include "checkerpose/checkerpose.h"

namespace
{

int g_failures = 0;

#define CHECK(cond, ...)                                                                           \
    do {                                                                                           \
        if (!(cond)) {                                                                             \
            std::fprintf(stderr, "FAIL %s:%d: %s: ", __FILE__, __LINE__, #cond);                   \
            std::fprintf(stderr, __VA_ARGS__);                                                     \
            std::fprintf(stderr, "\n");                                                            \
            ++g_failures;                                                                          \
        }                                                                                          \
    } while (0)

struct Reader {
    std::vector<unsigned char> buf;
    size_t pos = 0;
    bool ok = true;
    template <typename T> T get()
    {
        T v{};
        if (pos + sizeof(T) > buf.size()) {
            ok = false;
            return v;
        }
        std::memcpy(&v, buf.data() + pos, sizeof(T));
        pos += sizeof(T);
        return v;
    }
    template <typename T> void get_n(T *out, size_t n)
    {
        if (n == 0) return; /* out may be NULL (an empty vector's data()) */
        if (n > (buf.size() - pos) / sizeof(T)) {
            ok = false;
            return;
        }
        std::memcpy(out, buf.data() + pos, n * sizeof(T));
        pos += n * sizeof(T);
    }
};

struct Object {
    int32_t obj_id = 0;
    double diameter = 0;
    bool symmetric = false;
    std::string ply;
    std::vector<double> kp; // N×3
    double *verts = nullptr;
    int32_t n_verts = 0;
};

struct Instance {
    int32_t scene_id, im_id, gt_index, obj_id;
    double K[9], R[9], t[3], visib;
    int32_t B[4];
    std::vector<double> uv;
    std::vector<int32_t> xid, yid;
    std::vector<uint8_t> roi;
};

struct Condition {
    const char *name;
    double p_bit;
    double min_pass_01; // acceptance at 0.1 d for the C solver
};

struct Tally {
    int pass_c[3] = {0, 0, 0}, pass_cv[3] = {0, 0, 0}, fail_c = 0, fail_cv = 0, n = 0;
};

const double kFrac[3] = {0.02, 0.05, 0.10};

double median(std::vector<double> v)
{
    if (v.empty()) return 0;
    std::sort(v.begin(), v.end());
    return v[v.size() / 2];
}

double err_mm(const Object &o, const ckp_pose &est, const ckp_pose &gt)
{
    double e = 0;
    ckp_status st = o.symmetric ? ckp_adds(&est, &gt, o.verts, o.n_verts, &e)
                                : ckp_add(&est, &gt, o.verts, o.n_verts, &e);
    return st == CKP_OK && std::isfinite(e) ? e : 10000.0;
}

} // namespace

int main()
{
    const char *path = std::getenv("CKP_GT_CODES");
    if (!path || !*path) {
        std::fprintf(stderr, "FAIL: CKP_GT_CODES is not set (ctest sets it; the fixture "
                             "gt_codes_data makes the file)\n");
        return 1;
    }
    Reader r;
    {
        FILE *f = std::fopen(path, "rb");
        if (!f) {
            std::fprintf(stderr, "FAIL: cannot open %s\n", path);
            return 1;
        }
        std::fseek(f, 0, SEEK_END);
        long n = std::ftell(f);
        std::fseek(f, 0, SEEK_SET);
        r.buf.resize(n > 0 ? static_cast<size_t>(n) : 0);
        size_t got = std::fread(r.buf.data(), 1, r.buf.size(), f);
        std::fclose(f);
        if (got != r.buf.size() || got < 28 || std::memcmp(r.buf.data(), "CKPGTC1\0", 8) != 0) {
            std::fprintf(stderr, "FAIL: %s is not a gt-codes file\n", path);
            return 1;
        }
        r.pos = 8;
    }
    const uint32_t version = r.get<uint32_t>(), N = r.get<uint32_t>(), bits = r.get<uint32_t>();
    const uint32_t n_obj = r.get<uint32_t>(), n_inst = r.get<uint32_t>();
    if (!r.ok || version != 1 || N < 6 || N > 100000 || bits < 1 || bits > 16 || n_obj < 1 ||
        n_obj > 1000 || n_inst < 1 || n_inst > 1000000) {
        std::fprintf(stderr, "FAIL: bad gt-codes header\n");
        return 1;
    }
    std::vector<Object> objs(n_obj);
    for (auto &o : objs) {
        o.obj_id = r.get<int32_t>();
        o.diameter = r.get<double>();
        uint32_t nd = r.get<uint32_t>();
        std::vector<double> tmp(static_cast<size_t>(nd) * 16);
        r.get_n(tmp.data(), tmp.size());
        uint32_t nc = r.get<uint32_t>();
        tmp.assign(static_cast<size_t>(nc) * 6, 0.0);
        r.get_n(tmp.data(), tmp.size());
        o.symmetric = nd > 0 || nc > 0;
        uint32_t L = r.get<uint32_t>();
        if (!r.ok || L > 4096) break;
        o.ply.resize(L);
        r.get_n(&o.ply[0], L);
        o.kp.resize(static_cast<size_t>(N) * 3);
        r.get_n(o.kp.data(), o.kp.size());
        char err[512];
        if (!r.ok || !bop_read_ply_vertices(o.ply.c_str(), &o.verts, &o.n_verts, err, sizeof err)) {
            std::fprintf(stderr, "FAIL: object %d: %s\n", o.obj_id, r.ok ? err : "truncated file");
            return 1;
        }
    }
    std::vector<Instance> inst(n_inst);
    for (auto &in : inst) {
        in.scene_id = r.get<int32_t>(), in.im_id = r.get<int32_t>(), in.gt_index = r.get<int32_t>();
        in.obj_id = r.get<int32_t>();
        r.get_n(in.K, 9), r.get_n(in.R, 9), r.get_n(in.t, 3);
        in.visib = r.get<double>();
        r.get_n(in.B, 4);
        in.uv.resize(2 * N), in.xid.resize(N), in.yid.resize(N), in.roi.resize(N);
        r.get_n(in.uv.data(), in.uv.size()), r.get_n(in.xid.data(), N), r.get_n(in.yid.data(), N);
        r.get_n(in.roi.data(), N);
    }
    if (!r.ok || r.pos != r.buf.size()) {
        std::fprintf(stderr, "FAIL: %s is truncated or has trailing bytes\n", path);
        return 1;
    }

    const Condition conds[] = {
        {"exact", 0.0, 0.99},
        {"bit p=0.05", 0.05, 0.99},
        {"bit p=0.10", 0.10, 0.80},
        {"kp q=0.05", 1.0 - std::pow(0.95, 1.0 / 12.0), 0.99},
        {"kp q=0.10", 1.0 - std::pow(0.90, 1.0 / 12.0), 0.80},
    };
    const int n_cond = static_cast<int>(sizeof conds / sizeof conds[0]);
    std::vector<Tally> tally(n_cond);
    std::vector<double> t_c, t_cv;
    std::vector<int> n_corrupt(n_cond, 0), n_kp(n_cond, 0);
    const int32_t G = 1 << bits;

    std::vector<float> roi_logit(N);
    std::vector<int32_t> xid(N), yid(N);
    std::vector<double> uv(2 * N);
    std::vector<uint8_t> valid(N);
    std::mt19937_64 rng(20240607u);
    std::uniform_real_distribution<double> U(0.0, 1.0);
    ckp_ransac_params rp;
    ckp_ransac_params_init(&rp);
    ckp_decode_params dp;
    ckp_decode_params_init(&dp);
    for (int c = 0; c < n_cond; ++c) {
        for (const auto &in : inst) {
            const Object *o = nullptr;
            for (const auto &ob : objs)
                if (ob.obj_id == in.obj_id) o = &ob;
            if (!o) {
                CHECK(false, "instance of unknown object %d", in.obj_id);
                continue;
            }
            // codes of this condition
            for (uint32_t i = 0; i < N; ++i) {
                roi_logit[i] = in.roi[i] ? 1.0f : -1.0f;
                int32_t x = in.xid[i], y = in.yid[i];
                if (conds[c].p_bit > 0) {
                    for (uint32_t b = 0; b < bits; ++b) {
                        if (U(rng) < conds[c].p_bit) x ^= 1 << b;
                        if (U(rng) < conds[c].p_bit) y ^= 1 << b;
                    }
                }
                if (in.roi[i]) {
                    n_kp[c]++;
                    n_corrupt[c] += (x != in.xid[i] || y != in.yid[i]);
                }
                xid[i] = x, yid[i] = y;
            }
            ckp_net_outputs net = {roi_logit.data(), nullptr,    nullptr,
                                   nullptr,          xid.data(), yid.data()};
            const double B[4] = {double(in.B[0]), double(in.B[1]), double(in.B[2]),
                                 double(in.B[3])};
            int32_t n_valid = 0;
            ckp_status st = ckp_decode_keypoints(&net, int32_t(N), int32_t(bits), B, &dp, uv.data(),
                                                 valid.data(), &n_valid);
            CHECK(st == CKP_OK, "decode: %s", ckp_last_error_message());
            if (c == 0) { // the decoded point is the cell's top-left corner: within one cell of the
                          // truth
                for (uint32_t i = 0; i < N; ++i)
                    if (valid[i]) {
                        double du = in.uv[2 * i] - uv[2 * i], dv = in.uv[2 * i + 1] - uv[2 * i + 1];
                        CHECK(du >= -1e-9 && du < B[2] / G + 1e-9 && dv >= -1e-9 &&
                                  dv < B[3] / G + 1e-9,
                              "keypoint %u off its cell by (%g, %g)", i, du, dv);
                    }
            }
            ckp_camera cam;
            CHECK(ckp_camera_from_matrix(in.K, &cam) == CKP_OK, "K");
            ckp_pose gt;
            std::memcpy(gt.R, in.R, sizeof gt.R), std::memcpy(gt.t, in.t, sizeof gt.t);
            Tally &T = tally[c];
            T.n++;
            // C solver
            ckp_pnp_result res;
            auto a0 = std::chrono::steady_clock::now();
            st = ckp_solve_pnp_ransac(o->kp.data(), uv.data(), valid.data(), int32_t(N), &cam, &rp,
                                      &res, nullptr);
            auto a1 = std::chrono::steady_clock::now();
            double e_c = st == CKP_OK ? err_mm(*o, res.pose, gt) : 10000.0;
            if (st != CKP_OK) T.fail_c++;
            // OpenCV on the same valid points
            std::vector<cv::Point3d> P3;
            std::vector<cv::Point2d> P2;
            for (uint32_t i = 0; i < N; ++i)
                if (valid[i]) {
                    P3.emplace_back(o->kp[3 * i], o->kp[3 * i + 1], o->kp[3 * i + 2]);
                    P2.emplace_back(uv[2 * i], uv[2 * i + 1]);
                }
            cv::Mat Km(3, 3, CV_64F, const_cast<double *>(in.K)), rvec, tvec, inl;
            bool ok_cv = false;
            auto b0 = std::chrono::steady_clock::now();
            if (P3.size() >= 4) {
                try {
                    ok_cv = cv::solvePnPRansac(P3, P2, Km, cv::noArray(), rvec, tvec, false, 150,
                                               2.0f, 0.99, inl, cv::SOLVEPNP_EPNP);
                } catch (const cv::Exception &) {
                    ok_cv = false;
                }
            }
            auto b1 = std::chrono::steady_clock::now();
            double e_cv = 10000.0;
            if (ok_cv) {
                cv::Mat Rm;
                cv::Rodrigues(rvec, Rm);
                ckp_pose pcv;
                for (int k = 0; k < 9; ++k)
                    pcv.R[k] = Rm.at<double>(k / 3, k % 3);
                for (int k = 0; k < 3; ++k)
                    pcv.t[k] = tvec.at<double>(k);
                e_cv = err_mm(*o, pcv, gt);
            } else {
                T.fail_cv++;
            }
            if (c == 0) {
                t_c.push_back(std::chrono::duration<double, std::milli>(a1 - a0).count());
                t_cv.push_back(std::chrono::duration<double, std::milli>(b1 - b0).count());
            }
            for (int f = 0; f < 3; ++f) {
                T.pass_c[f] += e_c < kFrac[f] * o->diameter;
                T.pass_cv[f] += e_cv < kFrac[f] * o->diameter;
            }
        }
    }

    int n_sym = 0;
    for (const auto &in : inst)
        for (const auto &o : objs)
            n_sym += (o.obj_id == in.obj_id && o.symmetric);
    std::printf(
        "gt-codes: %u instances (%d of symmetric objects, ADD-S), %u keypoints, %u bits/axis\n",
        n_inst, n_sym, N, bits);
    std::printf("%-12s %9s | %-27s | %-27s | %s\n", "codes", "kp corr.",
                "C: ADD(-S) <0.02/0.05/0.1d", "OpenCV: <0.02/0.05/0.1d", "solver failures C / CV");
    for (int c = 0; c < n_cond; ++c) {
        const Tally &T = tally[c];
        const double n = T.n;
        std::printf(
            "%-12s %8.2f%% | %7.2f%% %7.2f%% %7.2f%%  | %7.2f%% %7.2f%% %7.2f%%  | %d / %d\n",
            conds[c].name, 100.0 * n_corrupt[c] / std::max(1, n_kp[c]), 100 * T.pass_c[0] / n,
            100 * T.pass_c[1] / n, 100 * T.pass_c[2] / n, 100 * T.pass_cv[0] / n,
            100 * T.pass_cv[1] / n, 100 * T.pass_cv[2] / n, T.fail_c, T.fail_cv);
        CHECK(T.pass_c[2] >= conds[c].min_pass_01 * n, "%s: C pass rate at 0.1 d %.2f %% < %.0f %%",
              conds[c].name, 100 * T.pass_c[2] / n, 100 * conds[c].min_pass_01);
        for (int f = 0; f < 3; ++f)
            CHECK(T.pass_c[f] >= T.pass_cv[f], "%s: C pass rate at %.2f d (%d) below OpenCV's (%d)",
                  conds[c].name, kFrac[f], T.pass_c[f], T.pass_cv[f]);
    }
    std::printf(
        "median solve time, exact codes (~%u correspondences): ckp_solve_pnp_ransac %.3f ms, "
        "cv::solvePnPRansac %.3f ms\n",
        N, median(t_c), median(t_cv));
    for (auto &o : objs)
        std::free(o.verts);
    if (g_failures)
        std::fprintf(stderr, "%d check(s) failed\n", g_failures);
    else
        std::printf("all checks passed\n");
    return g_failures ? 1 : 0;
}
