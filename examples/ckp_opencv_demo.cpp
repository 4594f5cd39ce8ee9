// ckp_opencv_demo.cpp — checkerpose from C++ with OpenCV, without copying the image.
//
//   checkerpose_demo --weights M.ckpw --image I.png --bbox x,y,w,h --K fx,fy,cx,cy
//                    [--obj-id N] [--official-decoding] [--out result.png]
//
// The decoding and RANSAC settings are the ones the model file recommends for the object
// (ckp_estimate_params_init_for_model; the official defaults where it has none), or with
// --official-decoding the official ones (ckp_estimate_params_init); the line "decoding: ..."
// says which were used and where each came from.
// cv::imread gives a BGR8 cv::Mat; it is passed to the library as a CKP_PIXEL_BGR8 view
// (data, cols, rows, step). The pose is printed (R row-major, t mm) and the model axes
// (length: half the diameter stored in the model) are drawn with cv::projectPoints.
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <sstream>
#include <string>
#include <vector>

#include "checkerpose/checkerpose.h"

namespace
{

bool parse_list(const char *s, double *v, int n)
{
    std::stringstream ss(s);
    std::string item;
    int i = 0;
    while (std::getline(ss, item, ',')) {
        if (i >= n) return false;
        char *end = nullptr;
        v[i] = std::strtod(item.c_str(), &end);
        if (item.empty() || *end) return false;
        ++i;
    }
    return i == n;
}

int usage()
{
    std::fprintf(
        stderr,
        "usage: checkerpose_demo --weights M.ckpw --image I.png --bbox x,y,w,h --K fx,fy,cx,cy "
        "[--obj-id N] [--official-decoding] [--out result.png]\n");
    return 2;
}

struct Handles {
    ckp_context *ctx = nullptr;
    ckp_model *model = nullptr;
    ckp_session *sess = nullptr;
    ~Handles()
    {
        ckp_session_free(sess);
        ckp_model_free(model);
        ckp_context_free(ctx);
    }
};

int fail(ckp_status st)
{
    std::fprintf(stderr, "checkerpose_demo: %s: %s\n", ckp_status_name(st),
                 ckp_last_error_message());
    return 1;
}

} // namespace

int main(int argc, char **argv)
{
    const char *weights = nullptr, *image = nullptr, *bbox_s = nullptr, *K_s = nullptr,
               *out = "result.png";
    long obj_id = -1;
    bool official = false;
    for (int i = 1; i < argc; ++i) {
        if (!std::strcmp(argv[i], "--official-decoding")) {
            official = true;
            continue;
        }
        if (i + 1 >= argc) return usage();
        const char *v = argv[++i];
        if (!std::strcmp(argv[i - 1], "--weights"))
            weights = v;
        else if (!std::strcmp(argv[i - 1], "--image"))
            image = v;
        else if (!std::strcmp(argv[i - 1], "--bbox"))
            bbox_s = v;
        else if (!std::strcmp(argv[i - 1], "--K"))
            K_s = v;
        else if (!std::strcmp(argv[i - 1], "--out"))
            out = v;
        else if (!std::strcmp(argv[i - 1], "--obj-id"))
            obj_id = std::strtol(v, nullptr, 10);
        else
            return usage();
    }
    double bb[4], k[4];
    if (!weights || !image || !bbox_s || !K_s || !parse_list(bbox_s, bb, 4) ||
        !parse_list(K_s, k, 4))
        return usage();

    cv::Mat img = cv::imread(image, cv::IMREAD_COLOR);
    if (img.empty()) {
        std::fprintf(stderr, "checkerpose_demo: cannot read the image '%s'\n", image);
        return 1;
    }
    // The cv::Mat is borrowed as is: BGR8, padded rows allowed through `step`.
    const ckp_image_view view = {img.data, img.cols, img.rows, img.step, CKP_PIXEL_BGR8};
    ckp_camera cam;
    const double K[9] = {k[0], 0, k[2], 0, k[1], k[3], 0, 0, 1};
    ckp_status st = ckp_camera_from_matrix(K, &cam);
    if (st != CKP_OK) return fail(st);

    Handles h;
    st = ckp_context_create(nullptr, &h.ctx);
    if (st == CKP_OK) st = ckp_model_load_file(h.ctx, weights, CKP_LOAD_CHECK_FINITE, &h.model);
    if (st == CKP_OK) st = ckp_session_create(h.model, &h.sess);
    if (st != CKP_OK) return fail(st);
    ckp_model_config cfg;
    ckp_model_get_config(h.model, &cfg);
    int32_t slot = 0;
    if (obj_id >= 0) {
        slot = -1;
        for (uint32_t i = 0; i < cfg.n_objects; ++i)
            if (cfg.obj_ids[i] == obj_id) slot = static_cast<int32_t>(i);
        if (slot < 0) {
            std::fprintf(stderr, "checkerpose_demo: the model has no object id %ld\n", obj_id);
            return 1;
        }
    }

    // The model's recommended settings for this object, or the official preset.
    ckp_estimate_params ep;
    uint32_t set = 0;
    if (official)
        ckp_estimate_params_init(&ep);
    else if ((st = ckp_estimate_params_init_for_model(h.model, slot, &ep, &set)) != CKP_OK)
        return fail(st);
    auto from = [&](uint32_t bit) { return (set & bit) ? "model" : "official default"; };
    static const char *const mask_names[4] = {"none", "visible", "full", "auto"};
    std::printf("decoding: cell %s (%s), mask filter %s (%s), RANSAC %.9g px (%s), %d iterations "
                "(%s), confidence %.9g (%s)\n",
                ep.decode.cell_centre == CKP_CELL_SUBCELL  ? "subcell"
                : ep.decode.cell_centre == CKP_CELL_CENTRE ? "centre"
                                                           : "corner",
                from(CKP_DECODE_SET_CELL_MODE), mask_names[ep.decode.mask_filter & 3],
                from(CKP_DECODE_SET_MASK_FILTER), ep.ransac.reproj_threshold_px,
                from(CKP_DECODE_SET_RANSAC_PX), static_cast<int>(ep.ransac.max_iterations),
                from(CKP_DECODE_SET_RANSAC_ITERATIONS), ep.ransac.confidence,
                from(CKP_DECODE_SET_RANSAC_CONFIDENCE));

    const ckp_bbox det = {bb[0], bb[1], bb[2], bb[3]};
    ckp_estimate_result res;
    std::memset(&res, 0, sizeof res);
    st = ckp_session_estimate_pose(h.sess, &view, &det, &cam, slot, &ep, &res);
    cv::rectangle(img, cv::Point(res.crop.x1, res.crop.y1), cv::Point(res.crop.x2, res.crop.y2),
                  cv::Scalar(0, 220, 255), 1);
    if (st != CKP_OK) {
        std::printf("no pose: %s (%s)\n", ckp_status_name(st), ckp_last_error_message());
    } else {
        const ckp_pose &p = res.pnp.pose;
        std::printf(
            "R = [%.6f %.6f %.6f; %.6f %.6f %.6f; %.6f %.6f %.6f]\nt = [%.3f %.3f %.3f] mm\n",
            p.R[0], p.R[1], p.R[2], p.R[3], p.R[4], p.R[5], p.R[6], p.R[7], p.R[8], p.t[0], p.t[1],
            p.t[2]);
        std::printf("%d of %d keypoints valid, %d inliers, RMSE %.2f px\n", res.n_valid,
                    res.n_keypoints, res.pnp.n_inliers, res.pnp.reproj_rmse_px);
        const double L = cfg.diameter_mm[slot] > 0 ? 0.5 * cfg.diameter_mm[slot] : 50.0;
        std::vector<cv::Point3d> axes = {{0, 0, 0}, {L, 0, 0}, {0, L, 0}, {0, 0, L}};
        cv::Mat R(3, 3, CV_64F, const_cast<double *>(p.R)), rvec;
        cv::Rodrigues(R, rvec);
        cv::Mat tvec(3, 1, CV_64F, const_cast<double *>(p.t));
        cv::Mat Km(3, 3, CV_64F, const_cast<double *>(K));
        std::vector<cv::Point2d> uv;
        cv::projectPoints(axes, rvec, tvec, Km, cv::noArray(), uv);
        const cv::Scalar colour[3] = {cv::Scalar(0, 0, 255), cv::Scalar(0, 255, 0),
                                      cv::Scalar(255, 0, 0)};
        for (int a = 0; a < 3; ++a)
            cv::line(img, uv[0], uv[static_cast<size_t>(a) + 1], colour[a], 2, cv::LINE_AA);
    }
    if (!cv::imwrite(out, img)) {
        std::fprintf(stderr, "checkerpose_demo: cannot write '%s'\n", out);
        return 1;
    }
    std::printf("wrote %s\n", out);
    return st == CKP_OK ? 0 : 1;
}
