/*
 * crop.c — detection box → square RoI (the official integer arithmetic), the crop + 8-bit
 * bilinear resize (bit-exact with OpenCV's cv::resize INTER_LINEAR), and the normalisation to
 * the network's CHW float32 input.
 *
 * The resize reproduces OpenCV's documented fixed-point path for 8-bit images (our own code):
 *   - coordinates: f = (float)((d + 0.5)·scale − 0.5) with scale = 1/(dst/src) in double,
 *     s = floor(f), f −= s; weights saturate((1 − f)·2048) and saturate(f·2048), rounded to
 *     nearest even (INTER_RESIZE_COEF_BITS = 11);
 *   - columns: s < 0 → (s = 0, f = 0); s + 1 ≥ width → the edge pixel × 2048 (replicate);
 *     rows are clamped to [0, height − 1] with the weights unchanged;
 *   - horizontal pass into int rows (exact: S·a0 + S'·a1), vertical pass on the two rows as
 *     OpenCV's vectorised fixed-point path does it: ((S0 >> 4)·b0 >> 16) + ((S1 >> 4)·b1 >> 16),
 *     then (v + 2) >> 2 saturated to uint8. (The textbook (S0·b0 + S1·b1 + 2^21) >> 22 differs
 *     from it by one grey level on some pixels; measured against OpenCV 4.6 the vector form
 *     matches every element of a row, its tail included, so it is used throughout.)
 *   - an exact 2:1 downscale is turned by OpenCV into INTER_AREA's fast path: the 2×2 sum of
 *     each channel, (sum + 2) >> 2 (again for every element, as measured).
 * The zero canvas of the official code is virtual: canvas pixel (u, v) is image pixel
 * (x1 + u, y1 + v) when that lies inside both the image and the crop, else 0.
 */
#include <math.h>
#include <string.h>

#include "ckp_internal.h"

/* ---- boxes ---------------------------------------------------------------------------------- */

static ckp_status check_component(double v, const char *name)
{
    if (!isfinite(v)) return ckp__fail(CKP_E_BBOX, "bbox.%s is not finite", name);
    if (fabs(v) > CKP_MAX_BBOX_COORD)
        return ckp__fail(CKP_E_BBOX, "bbox.%s = %g exceeds CKP_MAX_BBOX_COORD (1e7)", name, v);
    return CKP_OK;
}

static ckp_status check_bbox(const ckp_bbox *b)
{
    ckp_status s;
    if ((s = check_component(b->x, "x")) != CKP_OK) return s;
    if ((s = check_component(b->y, "y")) != CKP_OK) return s;
    if ((s = check_component(b->width, "width")) != CKP_OK) return s;
    if ((s = check_component(b->height, "height")) != CKP_OK) return s;
    return CKP_OK;
}

ckp_status ckp_bbox_truncate(const ckp_bbox *in, ckp_bbox *out)
{
    if (!in || !out) {
        if (out) memset(out, 0, sizeof *out);
        return ckp__fail(CKP_E_INVALID_ARG, "%s is NULL", !in ? "in" : "out");
    }
    ckp_status s = check_bbox(in);
    if (s != CKP_OK) {
        memset(out, 0, sizeof *out);
        return s;
    }
    ckp_bbox t = {trunc(in->x), trunc(in->y), trunc(in->width), trunc(in->height)};
    *out = t;
    return CKP_OK;
}

/* Python int() of a double already known to be finite and small (|v| < 2^31): truncation. */
static int32_t py_int(double v)
{
    return (int32_t)v;
}

ckp_status ckp_crop_from_bbox(const ckp_bbox *det, double padding_ratio, int32_t img_w,
                              int32_t img_h, ckp_crop *out)
{
    if (out) memset(out, 0, sizeof *out);
    if (!det || !out) return ckp__fail(CKP_E_INVALID_ARG, "%s is NULL", !det ? "det" : "out");
    if (!isfinite(padding_ratio) || !(padding_ratio > 0.0) || padding_ratio > 100.0)
        return ckp__fail(CKP_E_INVALID_ARG, "padding_ratio %g must be in (0, 100]", padding_ratio);
    if (img_w <= 0 || img_h <= 0)
        return ckp__fail(CKP_E_IMAGE, "image %s %d must be positive",
                         img_w <= 0 ? "img_w" : "img_h", (int)(img_w <= 0 ? img_w : img_h));
    if (img_w > CKP_MAX_IMAGE_SIDE || img_h > CKP_MAX_IMAGE_SIDE)
        return ckp__fail(CKP_E_LIMIT, "image %s %d exceeds CKP_MAX_IMAGE_SIDE",
                         img_w > CKP_MAX_IMAGE_SIDE ? "img_w" : "img_h",
                         (int)(img_w > CKP_MAX_IMAGE_SIDE ? img_w : img_h));
    ckp_status s = check_bbox(det);
    if (s != CKP_OK) return s;
    if (!(det->width > 0.0))
        return ckp__fail(CKP_E_BBOX, "bbox.width %g must be positive", det->width);
    if (!(det->height > 0.0))
        return ckp__fail(CKP_E_BBOX, "bbox.height %g must be positive", det->height);

    /* 1. padding_Bbox. All values are below 1e7·100·2 < 2^31 in magnitude: the casts are safe. */
    double x1 = det->x, x2 = det->x + det->width, cx = (x1 + x2) / 2.0;
    double y1 = det->y, y2 = det->y + det->height, cy = (y1 + y2) / 2.0;
    int32_t pw = py_int(padding_ratio * det->width);
    int32_t ph = py_int(padding_ratio * det->height);
    int32_t px = py_int(cx - pw / 2.0);
    int32_t py = py_int(cy - ph / 2.0);

    /* 2. crop_square_resize: square to the longer side, re-centring the shorter one. */
    int32_t side = pw > ph ? pw : ph;
    if (side <= 0)
        return ckp__fail(CKP_E_BBOX, "bbox %gx%g is empty after padding", det->width, det->height);
    double bx1 = px, bx2 = (double)px + pw, by1 = py, by2 = (double)py + ph;
    double ccx = (bx1 + bx2) / 2.0, ccy = (by1 + by2) / 2.0;
    if (ph > pw) {
        bx1 = ccx - ph / 2.0;
        bx2 = ccx + ph / 2.0;
    } else {
        by1 = ccy - pw / 2.0;
        by2 = ccy + pw / 2.0;
    }
    ckp_crop c = {py_int(bx1), py_int(by1), py_int(bx2), py_int(by2)};
    if (c.x2 <= c.x1 || c.y2 <= c.y1)
        return ckp__fail(CKP_E_BBOX, "bbox %gx%g gives an empty crop [%d,%d)x[%d,%d)", det->width,
                         det->height, (int)c.x1, (int)c.x2, (int)c.y1, (int)c.y2);
    if (c.x2 <= 0 || c.y2 <= 0 || c.x1 >= img_w || c.y1 >= img_h)
        return ckp__fail(
            CKP_E_BBOX,
            "bbox (x %g, y %g, width %g, height %g) is entirely outside the image %dx%d after "
            "padding (crop [%d,%d)x[%d,%d))",
            det->x, det->y, det->width, det->height, (int)img_w, (int)img_h, (int)c.x1, (int)c.x2,
            (int)c.y1, (int)c.y2);
    *out = c;
    return CKP_OK;
}

/* ---- crop + resize -------------------------------------------------------------------------- */

#define CKP__COEF_BITS 11
#define CKP__COEF_ONE (1 << CKP__COEF_BITS)

typedef struct virt_canvas {
    const ckp_image_view *img;
    int32_t bpp;
    int32_t ch[3];      /* byte offsets of the three output channels within a pixel */
    int64_t x1, y1;     /* canvas origin in image pixels */
    int64_t u_lo, u_hi; /* canvas columns [u_lo, u_hi) hold image pixels */
    int64_t v_lo, v_hi; /* canvas rows    [v_lo, v_hi) hold image pixels */
    int32_t side;
} virt_canvas;

/* Pointer to the pixel at canvas (u, v), or NULL when it is black. */
static const uint8_t *canvas_px(const virt_canvas *c, int64_t u, int64_t v)
{
    if (u < c->u_lo || u >= c->u_hi || v < c->v_lo || v >= c->v_hi) return NULL;
    return c->img->data + (size_t)(c->y1 + v) * c->img->stride_bytes +
           (size_t)(c->x1 + u) * (size_t)c->bpp;
}

static int canvas_get(const virt_canvas *c, int64_t u, int64_t v, int k)
{
    const uint8_t *p = canvas_px(c, u, v);
    return p ? p[c->ch[k]] : 0;
}

static int32_t saturate_coef(float v)
{
    long r = lrintf(v); /* cvRound: nearest, ties to even */
    if (r < -32768) r = -32768;
    if (r > 32767) r = 32767;
    return (int32_t)r;
}

static uint8_t sat_u8(int v)
{
    return (uint8_t)(v < 0 ? 0 : v > 255 ? 255 : v);
}

static ckp_status resize_linear(const virt_canvas *c, int32_t out_size, uint8_t *out)
{
    const int32_t n = out_size, S = c->side, W = n * 3;
    int32_t *xofs = (int32_t *)ckp__malloc((size_t)n * sizeof(int32_t));
    int32_t *alpha = (int32_t *)ckp__malloc((size_t)n * 2u * sizeof(int32_t));
    int32_t *rows = (int32_t *)ckp__malloc((size_t)W * 2u * sizeof(int32_t));
    if (!xofs || !alpha || !rows) {
        ckp__free(xofs);
        ckp__free(alpha);
        ckp__free(rows);
        return ckp__fail(CKP_E_NOMEM, "crop resize: cannot allocate row buffers");
    }
    double scale = 1.0 / ((double)n / (double)S);
    for (int32_t d = 0; d < n; d++) {
        float f = (float)((d + 0.5) * scale - 0.5);
        int32_t s = (int32_t)floorf(f);
        f -= (float)s;
        if (s < 0) s = 0, f = 0.f;
        if (s + 1 >= S) {
            s = S - 1;
            alpha[2 * d] = CKP__COEF_ONE; /* OpenCV: S[x]·ONE past xmax */
            alpha[2 * d + 1] = 0;
            xofs[d] = -(s + 1); /* negative: one-tap */
            continue;
        }
        xofs[d] = s;
        alpha[2 * d] = saturate_coef((1.f - f) * CKP__COEF_ONE);
        alpha[2 * d + 1] = saturate_coef(f * CKP__COEF_ONE);
    }
    for (int32_t dy = 0; dy < n; dy++) {
        float f = (float)((dy + 0.5) * scale - 0.5);
        int32_t sy = (int32_t)floorf(f);
        f -= (float)sy;
        int32_t b0 = saturate_coef((1.f - f) * CKP__COEF_ONE),
                b1 = saturate_coef(f * CKP__COEF_ONE);
        const int32_t *src[2];
        for (int k = 0; k < 2; k++) {
            int64_t r = (int64_t)sy + k; /* rows clamped, weights unchanged */
            if (r < 0) r = 0;
            if (r > S - 1) r = S - 1;
            int32_t *D = rows + (size_t)k * (size_t)W;
            src[k] = D;
            if (r < c->v_lo || r >= c->v_hi) {
                memset(D, 0, (size_t)W * sizeof *D);
                continue;
            }
            for (int32_t d = 0; d < n; d++) {
                int32_t s = xofs[d];
                for (int ch = 0; ch < 3; ch++) {
                    if (s < 0)
                        D[3 * d + ch] = canvas_get(c, -(int64_t)s - 1, r, ch) * CKP__COEF_ONE;
                    else
                        D[3 * d + ch] = canvas_get(c, s, r, ch) * alpha[2 * d] +
                                        canvas_get(c, (int64_t)s + 1, r, ch) * alpha[2 * d + 1];
                }
            }
        }
        uint8_t *o = out + (size_t)dy * (size_t)W;
        const int32_t *S0 = src[0], *S1 = src[1];
        for (int32_t x = 0; x < W; x++) {
            int v = (int16_t)(((S0[x] >> 4) * b0) >> 16) + (int16_t)(((S1[x] >> 4) * b1) >> 16);
            o[x] = sat_u8((v + 2) >> 2);
        }
    }
    ckp__free(xofs);
    ckp__free(alpha);
    ckp__free(rows);
    return CKP_OK;
}

/* OpenCV's INTER_AREA fast path for an exact 2:1 downscale. */
static void resize_area2(const virt_canvas *c, int32_t out_size, uint8_t *out)
{
    const int32_t W = out_size * 3;
    for (int32_t dy = 0; dy < out_size; dy++) {
        uint8_t *o = out + (size_t)dy * (size_t)W;
        for (int32_t x = 0; x < W; x++) {
            int64_t u = 2 * (int64_t)(x / 3), v = 2 * (int64_t)dy;
            int k = x % 3;
            int sum = canvas_get(c, u, v, k) + canvas_get(c, u + 1, v, k) +
                      canvas_get(c, u, v + 1, k) + canvas_get(c, u + 1, v + 1, k);
            o[x] = (uint8_t)((sum + 2) >> 2);
        }
    }
}

ckp_status ckp_crop_resize(const ckp_image_view *img, const ckp_crop *crop, int32_t out_size,
                           uint8_t *out)
{
    if (!crop || !out) return ckp__fail(CKP_E_INVALID_ARG, "%s is NULL", !crop ? "crop" : "out");
    if (out_size < 1 || out_size > CKP_MAX_ROI_SIZE)
        return ckp__fail(CKP_E_INVALID_ARG, "out_size %d must be in 1..%d", (int)out_size,
                         CKP_MAX_ROI_SIZE);
    ckp_status s = ckp_image_view_validate(img);
    if (s != CKP_OK) return s;
    int64_t cw = (int64_t)crop->x2 - crop->x1, chh = (int64_t)crop->y2 - crop->y1;
    if (cw <= 0 || chh <= 0)
        return ckp__fail(CKP_E_BBOX, "crop [%d,%d)x[%d,%d) is empty", (int)crop->x1, (int)crop->x2,
                         (int)crop->y1, (int)crop->y2);
    int64_t side = cw > chh ? cw : chh;
    if (side > INT32_MAX)
        return ckp__fail(CKP_E_LIMIT, "crop side %lld is too large", (long long)side);

    virt_canvas c;
    memset(&c, 0, sizeof c);
    c.img = img;
    c.bpp = ckp_pixel_format_bytes(img->format);
    if (img->format == CKP_PIXEL_GRAY8)
        c.ch[0] = c.ch[1] = c.ch[2] = 0;
    else
        c.ch[0] = 0, c.ch[1] = 1, c.ch[2] = 2;
    c.x1 = crop->x1;
    c.y1 = crop->y1;
    c.side = (int32_t)side;
    /* canvas column u holds an image pixel iff 0 <= x1 + u < img_w and u < x2 - x1 */
    c.u_lo = c.x1 < 0 ? -c.x1 : 0;
    c.u_hi = (int64_t)img->width - c.x1;
    if (c.u_hi > cw) c.u_hi = cw;
    c.v_lo = c.y1 < 0 ? -c.y1 : 0;
    c.v_hi = (int64_t)img->height - c.y1;
    if (c.v_hi > chh) c.v_hi = chh;

    if (side == 2 * (int64_t)out_size) {
        resize_area2(&c, out_size, out);
        return CKP_OK;
    }
    return resize_linear(&c, out_size, out);
}

/* ---- normalisation -------------------------------------------------------------------------- */

ckp_status ckp_normalize_roi(const uint8_t *roi_hwc, int32_t size, ckp_pixel_format src_format,
                             uint32_t channel_order, const float mean[3], const float std[3],
                             float *out_chw)
{
    if (!roi_hwc || !mean || !std || !out_chw)
        return ckp__fail(CKP_E_INVALID_ARG, "%s is NULL",
                         !roi_hwc ? "roi_hwc"
                         : !mean  ? "mean"
                         : !std   ? "std"
                                  : "out_chw");
    if (size < 1 || size > CKP_MAX_ROI_SIZE)
        return ckp__fail(CKP_E_INVALID_ARG, "size %d must be in 1..%d", (int)size,
                         CKP_MAX_ROI_SIZE);
    if (channel_order > 1)
        return ckp__fail(CKP_E_INVALID_ARG, "channel_order %u must be 0 or 1", channel_order);
    if (ckp_pixel_format_bytes(src_format) == 0)
        return ckp__fail(CKP_E_INVALID_ARG, "src_format %d is not a ckp_pixel_format",
                         (int)src_format);
    for (int c = 0; c < 3; c++) {
        if (!isfinite(mean[c])) return ckp__fail(CKP_E_INVALID_ARG, "mean[%d] is not finite", c);
        if (!isfinite(std[c]) || !(std[c] > 0.f))
            return ckp__fail(CKP_E_INVALID_ARG, "std[%d] = %g must be finite and positive", c,
                             (double)std[c]);
    }
    /* Is the RoI stored B, G, R? Then byte k of a pixel is B for k = 0. */
    int src_bgr = src_format == CKP_PIXEL_BGR8 || src_format == CKP_PIXEL_BGRA8;
    int dst_bgr = channel_order == 1;
    size_t plane = (size_t)size * (size_t)size;
    for (int c = 0; c < 3; c++) {
        int k = (src_bgr == dst_bgr) ? c : 2 - c;
        float m = mean[c], sd = std[c];
        float *o = out_chw + (size_t)c * plane;
        for (size_t i = 0; i < plane; i++) {
            float v = (float)roi_hwc[3 * i + (size_t)k] / 255.0f;
            o[i] = (v - m) / sd;
        }
    }
    return CKP_OK;
}
