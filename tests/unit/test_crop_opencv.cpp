// test_crop_opencv.cpp — ckp_crop_from_bbox / ckp_crop_resize / ckp_normalize_roi against the
// official pipeline (doc/network.md §4.1–4.2) written here with OpenCV as the oracle:
//   int() of the detection box, padding_Bbox, crop_square_resize (numpy zero canvas + copy,
//   cv::resize INTER_LINEAR on uint8), BGR ImageNet normalisation.
// The crop rectangle is compared with a reference of the official formulas written below with
// Python's int() (std::trunc); the pixels with 0 differing bytes allowed.
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <random>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "checkerpose/checkerpose.h"

static int g_failures = 0;
#define CHECK(cond, ...)                                                                           \
    do {                                                                                           \
        if (!(cond)) {                                                                             \
            if (g_failures < 30) {                                                                 \
                std::fprintf(stderr, "%s:%d: CHECK(%s) failed: ", __FILE__, __LINE__, #cond);      \
                std::fprintf(stderr, __VA_ARGS__);                                                 \
                std::fprintf(stderr, "\n");                                                        \
            }                                                                                      \
            g_failures++;                                                                          \
        }                                                                                          \
    } while (0)

// ---- reference of the official formulas (Python semantics) ---------------------------------
static long long py_int(double v)
{
    return (long long)std::trunc(v);
}

struct RefCrop {
    bool ok; // false: the library must answer CKP_E_BBOX
    long long x1, y1, x2, y2;
};

static RefCrop ref_crop(double x, double y, double w, double h, double ratio, int img_w, int img_h)
{
    RefCrop r{false, 0, 0, 0, 0};
    if (!(w > 0) || !(h > 0)) return r;
    // padding_Bbox
    double bx1 = x, bx2 = x + w, by1 = y, by2 = y + h;
    double cx = 0.5 * (bx1 + bx2), cy = 0.5 * (by1 + by2);
    long long pw = py_int(ratio * w), ph = py_int(ratio * h);
    long long px = py_int(cx - pw / 2.0), py = py_int(cy - ph / 2.0);
    // crop_square_resize
    double x1 = (double)px, x2 = (double)(px + pw), y1 = (double)py, y2 = (double)(py + ph);
    double ccx = (x1 + x2) / 2, ccy = (y1 + y2) / 2;
    if (ph > pw) {
        x1 = ccx - ph / 2.0;
        x2 = ccx + ph / 2.0;
    } else {
        y1 = ccy - pw / 2.0;
        y2 = ccy + pw / 2.0;
    }
    r.x1 = py_int(x1);
    r.y1 = py_int(y1);
    r.x2 = py_int(x2);
    r.y2 = py_int(y2);
    if (std::max(pw, ph) <= 0 || r.x2 <= r.x1 || r.y2 <= r.y1) return r;
    if (r.x2 <= 0 || r.y2 <= 0 || r.x1 >= img_w || r.y1 >= img_h) return r;
    r.ok = true;
    return r;
}

// The official crop_square_resize pixels: numpy zero canvas max(bh, bw) square, copy, cv2.resize.
static cv::Mat ref_pixels(const cv::Mat &img3, const RefCrop &c, int out_size)
{
    int side = (int)std::max(c.x2 - c.x1, c.y2 - c.y1);
    cv::Mat canvas = cv::Mat::zeros(side, side, CV_8UC3);
    long long x1 = c.x1, y1 = c.y1, x2 = c.x2, y2 = c.y2;
    long long roi_x1 = std::max(-x1, 0LL);
    x1 = std::max(x1, 0LL);
    long long roi_w = std::min((long long)img3.cols - x1, x2 - x1);
    long long roi_y1 = std::max(-y1, 0LL);
    y1 = std::max(y1, 0LL);
    long long roi_h = std::min((long long)img3.rows - y1, y2 - y1);
    if (roi_w > 0 && roi_h > 0)
        img3(cv::Rect((int)x1, (int)y1, (int)roi_w, (int)roi_h))
            .copyTo(canvas(cv::Rect((int)roi_x1, (int)roi_y1, (int)roi_w, (int)roi_h)));
    cv::Mat out;
    cv::resize(canvas, out, cv::Size(out_size, out_size), 0, 0, cv::INTER_LINEAR);
    return out;
}

// ---- random images with padded strides -------------------------------------------------------
struct TestImage {
    std::vector<uint8_t> buf;
    ckp_image_view view;
    cv::Mat first3; // the first three bytes of each pixel, as a CV_8UC3 Mat (same byte order)
};

static void make_image(TestImage &t, int w, int h, ckp_pixel_format fmt, size_t pad,
                       std::mt19937 &rng)
{
    int bpp = ckp_pixel_format_bytes(fmt);
    size_t stride = (size_t)w * bpp + pad;
    t.buf.resize(stride * h);
    for (auto &b : t.buf)
        b = (uint8_t)(rng() & 0xff);
    t.view = ckp_image_view{t.buf.data(), w, h, stride, fmt};
    t.first3.create(h, w, CV_8UC3);
    for (int y = 0; y < h; y++)
        for (int x = 0; x < w; x++)
            for (int k = 0; k < 3; k++)
                t.first3.at<cv::Vec3b>(y, x)[k] =
                    t.buf[y * stride + (size_t)x * bpp + (fmt == CKP_PIXEL_GRAY8 ? 0 : k)];
}

static long g_boxes_compared = 0, g_boxes_rejected = 0, g_bytes_compared = 0, g_bytes_differing = 0;
static long g_area_path = 0, g_identity = 0;

static void compare_pixels(const TestImage &t, const RefCrop &rc, const ckp_crop &c, int out_size,
                           const char *what)
{
    std::vector<uint8_t> got((size_t)out_size * out_size * 3, 0xAB);
    ckp_status s = ckp_crop_resize(&t.view, &c, out_size, got.data());
    CHECK(s == CKP_OK, "%s: ckp_crop_resize: %s", what, ckp_last_error_message());
    if (s != CKP_OK) return;
    cv::Mat want = ref_pixels(t.first3, rc, out_size);
    long diff = 0;
    int maxd = 0;
    for (size_t i = 0; i < got.size(); i++)
        if (got[i] != want.data[i]) {
            diff++;
            maxd = std::max(maxd, std::abs((int)got[i] - (int)want.data[i]));
        }
    long side = std::max(c.x2 - c.x1, c.y2 - c.y1);
    if (side == 2L * out_size) g_area_path++;
    if (side == out_size) g_identity++;
    g_bytes_compared += (long)got.size();
    g_bytes_differing += diff;
    CHECK(diff == 0, "%s: %ld bytes differ (max %d) crop [%d,%d)x[%d,%d) side %ld out %d", what,
          diff, maxd, c.x1, c.x2, c.y1, c.y2, side, out_size);
}

static void one_box(const TestImage &t, double x, double y, double w, double h, bool truncate,
                    int out_size, const char *what)
{
    ckp_bbox b{x, y, w, h};
    if (truncate) {
        CHECK(ckp_bbox_truncate(&b, &b) == CKP_OK, "%s: truncate", what);
        CHECK(b.x == std::trunc(x) && b.y == std::trunc(y) && b.width == std::trunc(w) &&
                  b.height == std::trunc(h),
              "%s: truncate values", what);
    }
    RefCrop rc = ref_crop(b.x, b.y, b.width, b.height, 1.5, t.view.width, t.view.height);
    ckp_crop c{1, 2, 3, 4};
    ckp_status s = ckp_crop_from_bbox(&b, 1.5, t.view.width, t.view.height, &c);
    if (!rc.ok) {
        g_boxes_rejected++;
        CHECK(s == CKP_E_BBOX, "%s: box (%g %g %g %g) should be CKP_E_BBOX, got %s", what, b.x, b.y,
              b.width, b.height, ckp_status_name(s));
        CHECK(c.x1 == 0 && c.x2 == 0 && c.y1 == 0 && c.y2 == 0, "%s: output not zeroed", what);
        return;
    }
    CHECK(s == CKP_OK, "%s: box (%g %g %g %g): %s", what, b.x, b.y, b.width, b.height,
          ckp_last_error_message());
    if (s != CKP_OK) return;
    CHECK(c.x1 == rc.x1 && c.y1 == rc.y1 && c.x2 == rc.x2 && c.y2 == rc.y2,
          "%s: box (%g %g %g %g): crop [%d,%d)x[%d,%d) want [%lld,%lld)x[%lld,%lld)", what, b.x,
          b.y, b.width, b.height, c.x1, c.x2, c.y1, c.y2, rc.x1, rc.x2, rc.y1, rc.y2);
    g_boxes_compared++;
    compare_pixels(t, rc, c, out_size, what);
}

// Truncation toward zero, not floor: hand-checked crops with negative half-integer edges.
static void test_negative_truncation()
{
    // box x=-3, w=3 -> x2=0, cx=-1.5, pw=4, px=int(-1.5-2)=int(-3.5)=-3 (floor would be -4).
    // h=1 -> ph=1 (int 1.5), py=int(10.5-0.5)=10. side 4, ccy = 10.5, y1=int(8.5)=8,
    // y2=int(12.5)=12.
    ckp_bbox b{-3, 10, 3, 1};
    ckp_crop c;
    CHECK(ckp_crop_from_bbox(&b, 1.5, 100, 100, &c) == CKP_OK, "neg1: %s",
          ckp_last_error_message());
    CHECK(c.x1 == -3 && c.x2 == 1 && c.y1 == 8 && c.y2 == 12, "neg1: [%d,%d)x[%d,%d)", c.x1, c.x2,
          c.y1, c.y2);
    // Short side re-centred across 0: x=-2, w=1, h=5 -> pw=1, ph=7; cx=-1.5, px=int(-2.0)=-2;
    // ccx=-1.5, x1=int(-5.0)=-5, x2=int(2.0)=2 -> 7 wide. y: cy=2.5, py=int(-1.0)=-1, y2=6.
    b = ckp_bbox{-2, 0, 1, 5};
    CHECK(ckp_crop_from_bbox(&b, 1.5, 100, 100, &c) == CKP_OK, "neg2: %s",
          ckp_last_error_message());
    CHECK(c.x1 == -5 && c.x2 == 2 && c.y1 == -1 && c.y2 == 6, "neg2: [%d,%d)x[%d,%d)", c.x1, c.x2,
          c.y1, c.y2);
    // side - 1 wide: x=-1, w=1, h=4 -> pw=1, ph=6, px=int(-1)=-1, ccx=-0.5, x1=int(-3.5)=-3,
    // x2=int(2.5)=2 -> 5 = side - 1 (floor would give -4..2 = 6).
    b = ckp_bbox{-1, 0, 1, 4};
    CHECK(ckp_crop_from_bbox(&b, 1.5, 100, 100, &c) == CKP_OK, "neg3: %s",
          ckp_last_error_message());
    CHECK(c.x1 == -3 && c.x2 == 2 && c.y1 == -1 && c.y2 == 5, "neg3: [%d,%d)x[%d,%d)", c.x1, c.x2,
          c.y1, c.y2);
}

static void test_normalize(std::mt19937 &rng)
{
    const int S = 37;
    std::vector<uint8_t> roi(S * S * 3);
    for (auto &v : roi)
        v = (uint8_t)(rng() & 0xff);
    const float mean[3] = {0.485f, 0.456f, 0.406f}, stdv[3] = {0.229f, 0.224f, 0.225f};
    std::vector<float> out(3 * S * S);
    const ckp_pixel_format fmts[4] = {CKP_PIXEL_BGR8, CKP_PIXEL_RGB8, CKP_PIXEL_BGRA8,
                                      CKP_PIXEL_RGBA8};
    double maxerr = 0;
    for (ckp_pixel_format f : fmts)
        for (uint32_t order = 0; order < 2; order++) {
            CHECK(ckp_normalize_roi(roi.data(), S, f, order, mean, stdv, out.data()) == CKP_OK,
                  "normalize: %s", ckp_last_error_message());
            bool src_bgr = f == CKP_PIXEL_BGR8 || f == CKP_PIXEL_BGRA8;
            for (int c = 0; c < 3; c++) {
                // tensor channel c is B (order 1) or R (order 0) for c = 0
                int colour = order == 1 ? 2 - c : c; // 0 R, 1 G, 2 B
                int byte = src_bgr ? 2 - colour : colour;
                for (int i = 0; i < S * S; i++) {
                    double want =
                        ((double)roi[3 * i + byte] / 255.0 - (double)mean[c]) / (double)stdv[c];
                    double err = std::fabs(out[(size_t)c * S * S + i] - want);
                    maxerr = std::max(maxerr, err);
                }
            }
        }
    CHECK(maxerr < 2e-6, "normalize max error %g", maxerr);
    // Official: BGR image, channel_order 1 -> tensor channel 0 is B with mean[0].
    uint8_t px[3] = {10, 20, 30}; // B G R
    float o[3];
    CHECK(ckp_normalize_roi(px, 1, CKP_PIXEL_BGR8, 1, mean, stdv, o) == CKP_OK, "normalize 1px");
    CHECK(std::fabs(o[0] - (10 / 255.0 - 0.485) / 0.229) < 1e-5, "official channel 0 is B: %g",
          o[0]);
    CHECK(ckp_normalize_roi(px, 1, CKP_PIXEL_BGR8, 0, mean, stdv, o) == CKP_OK,
          "normalize 1px rgb");
    CHECK(std::fabs(o[0] - (30 / 255.0 - 0.485) / 0.229) < 1e-5, "rgb channel 0 is R: %g", o[0]);
    float badstd[3] = {0.2f, 0.f, 0.2f};
    CHECK(ckp_normalize_roi(px, 1, CKP_PIXEL_BGR8, 1, mean, badstd, o) == CKP_E_INVALID_ARG,
          "std 0");
    CHECK(ckp_normalize_roi(px, 1, CKP_PIXEL_BGR8, 2, mean, stdv, o) == CKP_E_INVALID_ARG,
          "order 2");
}

int main()
{
    std::mt19937 rng(20240611u);
    cv::setNumThreads(1);
    struct Size {
        int w, h;
    } sizes[] = {{640, 480}, {37, 53}, {300, 17}, {1, 1}, {129, 200}};
    const ckp_pixel_format fmts[] = {CKP_PIXEL_BGR8, CKP_PIXEL_RGBA8, CKP_PIXEL_BGRA8,
                                     CKP_PIXEL_GRAY8};
    int n_random = 0;
    for (const Size &sz : sizes)
        for (ckp_pixel_format fmt : fmts) {
            if (fmt == CKP_PIXEL_GRAY8 && sz.w != 37) continue;
            TestImage t;
            make_image(t, sz.w, sz.h, fmt, 1 + rng() % 13, rng);
            int nbox =
                (sz.w == 640 && (fmt == CKP_PIXEL_BGR8 || fmt == CKP_PIXEL_RGBA8)) ? 160 : 40;
            std::uniform_real_distribution<double> u01(0.0, 1.0);
            for (int i = 0; i < nbox; i++) {
                double W = sz.w, H = sz.h;
                double kind = u01(rng);
                double w, h;
                if (kind < 0.15) { // tiny
                    w = 0.2 + 4 * u01(rng);
                    h = 0.2 + 4 * u01(rng);
                } else if (kind < 0.25) { // extreme aspect
                    w = 1 + 20 * u01(rng);
                    h = w * (5 + 30 * u01(rng));
                    if (rng() & 1) std::swap(w, h);
                } else {
                    w = 1 + u01(rng) * 1.2 * W;
                    h = 1 + u01(rng) * 1.2 * H;
                }
                double x = -1.5 * w + u01(rng) * (W + 2 * w); // includes partly and wholly outside
                double y = -1.5 * h + u01(rng) * (H + 2 * h);
                bool trunc = (i % 4) != 3; // official pipeline truncates; raw boxes too
                char what[64];
                std::snprintf(what, sizeof what, "img %dx%d fmt %d box %d", sz.w, sz.h, (int)fmt,
                              i);
                one_box(t, x, y, w, h, trunc, 256, what);
                n_random++;
            }
        }
    // Boxes that hit the special sides (2:1 area path, identity, 2× up) and other output sizes.
    {
        TestImage t;
        make_image(t, 640, 480, CKP_PIXEL_BGR8, 7, rng);
        // w = h = side/1.5 -> pw = side exactly for side divisible by 3
        const int sides[] = {512, 256, 128, 510, 513, 768, 1026, 3};
        for (int side : sides)
            for (int j = 0; j < 6; j++) {
                double w = side / 1.5 + 1e-9, x = -200.0 + (double)(rng() % 700),
                       y = -200.0 + (double)(rng() % 600);
                char what[64];
                std::snprintf(what, sizeof what, "side %d #%d", side, j);
                one_box(t, std::floor(x), std::floor(y), w, w * (0.5 + 0.5 * (j % 2)), false, 256,
                        what);
                n_random++;
            }
        const int outs[] = {1, 2, 7, 37, 64, 100, 128, 200, 255, 257, 300};
        for (int o : outs)
            for (int j = 0; j < 8; j++) {
                double w = 1 + (double)(rng() % 500), h = 1 + (double)(rng() % 400);
                double x = -100.0 + (double)(rng() % 700), y = -100.0 + (double)(rng() % 500);
                if (j == 0) w = h = 2.0 * o / 1.5; // 2:1 area path at this size
                char what[64];
                std::snprintf(what, sizeof what, "out %d #%d", o, j);
                one_box(t, x, y, w, h, true, o, what);
                n_random++;
            }
    }
    test_negative_truncation();
    test_normalize(rng);

    std::printf(
        "boxes tried %d: %ld crops compared with OpenCV (%ld bytes, %ld differing; %ld on the 2:1 "
        "area path, %ld identity), %ld rejected as CKP_E_BBOX as the reference says\n",
        n_random, g_boxes_compared, g_bytes_compared, g_bytes_differing, g_area_path, g_identity,
        g_boxes_rejected);
    CHECK(g_boxes_compared >= 500, "only %ld boxes compared", g_boxes_compared);
    CHECK(g_boxes_rejected > 0 && g_area_path > 0 && g_identity > 0, "coverage");
    if (g_failures) std::printf("%d failures\n", g_failures);
    return g_failures ? 1 : 0;
}
