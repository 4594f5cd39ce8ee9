/*
 * checkerpose_image.h — images, PNG files, detection boxes and the RoI crop; part of the public
 * C API of checkerpose, and its manual. Included by checkerpose.h; it can also be included on
 * its own (it then includes checkerpose.h, so the whole C API).
 *
 * Nothing here needs OpenCL, a context or a model: every function is plain C on caller-owned
 * memory, reentrant, touches no global state but the thread-local error text, and may be
 * called from any number of threads at once. On error every output is zeroed and the error
 * text (ckp_last_error_message) names the offending field.
 *
 * The preprocessing of one detection, exactly as the official CheckerPose test code does it
 * (doc/network.md §4.1–4.2):
 *
 *     ckp_bbox det = {x, y, w, h};                  // the detector's box, float pixels
 *     ckp_bbox_truncate(&det, &det);                // int() of each component (§4.1)
 *     ckp_crop crop;
 *     ckp_crop_from_bbox(&det, cfg.padding_ratio, img.width, img.height, &crop);
 *     uint8_t roi[256 * 256 * 3];
 *     ckp_crop_resize(&img, &crop, cfg.input_size, roi);  // bit-exact cv2.resize INTER_LINEAR
 *     ckp_normalize_roi(roi, cfg.input_size, img.format, cfg.channel_order, cfg.mean, cfg.std,
 *                       chw);                       // CHW float32 for ckp_session_run_tensor
 *     // decode keypoints against B = [crop.x1, crop.y1, crop.x2 - crop.x1, crop.y2 - crop.y1]
 */
/* Before the include guard on purpose: checkerpose.h defines CKP_API and ckp_status, then includes
 * this header and checkerpose_pose.h (which needs this one) itself. Entering through it puts the
 * API in dependency order (checkerpose.h, geometry, image, pose) whichever header comes first. */
#include "checkerpose/checkerpose.h"

#ifndef CHECKERPOSE_IMAGE_H
#define CHECKERPOSE_IMAGE_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* ============================================================================================
 * Image views
 * ============================================================================================
 * An image is interleaved 8-bit pixels, row 0 at the top; pixel (x, y) starts at byte
 * data + y·stride_bytes + x·bytes_per_pixel. Rows may be padded: stride_bytes ≥ width ·
 * bytes_per_pixel. A cv::Mat from cv::imread passes as CKP_PIXEL_BGR8 without a copy:
 *     ckp_image_view v = {m.data, m.cols, m.rows, m.step, CKP_PIXEL_BGR8};
 * The library only reads through a view and keeps no pointer to it after a call returns. */

/* Largest accepted width or height, and largest width·height. */
#define CKP_MAX_IMAGE_SIDE 16384
#define CKP_MAX_IMAGE_PIXELS (1u << 28)

/* Pixel formats (values pinned). Byte order within a pixel is the order in the name; the alpha
 * byte of RGBA8/BGRA8 is ignored everywhere (never composited). */
typedef enum ckp_pixel_format {
    CKP_PIXEL_RGB8 = 1, /* 3 bytes: R, G, B (libpng, stb_image) */
    CKP_PIXEL_BGR8,     /* 3 bytes: B, G, R (OpenCV CV_8UC3) */
    CKP_PIXEL_RGBA8,    /* 4 bytes: R, G, B, A */
    CKP_PIXEL_BGRA8,    /* 4 bytes: B, G, R, A (OpenCV CV_8UC4) */
    CKP_PIXEL_GRAY8     /* 1 byte: luminance (treated as R = G = B) */
} ckp_pixel_format;

/* A borrowed, read-only image. */
typedef struct ckp_image_view {
    const uint8_t *data;
    int32_t width, height; /* pixels, 1..CKP_MAX_IMAGE_SIDE each */
    size_t stride_bytes;   /* bytes from one row to the next, ≥ width · bytes per pixel */
    ckp_pixel_format format;
} ckp_image_view;

/* Bytes per pixel of a format (3, 3, 4, 4, 1), or 0 for a value outside the enum. */
CKP_API int32_t ckp_pixel_format_bytes(ckp_pixel_format format);

/* Checks a view: NULL view (CKP_E_INVALID_ARG); NULL data, unknown format, width or height
 * ≤ 0, stride_bytes < width · bytes per pixel (CKP_E_IMAGE); width or height over
 * CKP_MAX_IMAGE_SIDE, width·height over CKP_MAX_IMAGE_PIXELS, a byte extent that overflows
 * size_t (CKP_E_LIMIT). Every function below that takes a view calls it first. */
CKP_API ckp_status ckp_image_view_validate(const ckp_image_view *img);

/* ============================================================================================
 * Owned images and PNG files (libpng)
 * ============================================================================================ */

/* An image owned by the library (allocated by a loader, released by ckp_image_free). The
 * loaders always produce CKP_PIXEL_RGB8 with stride_bytes = 3 · width. */
typedef struct ckp_image {
    uint8_t *data;
    int32_t width, height;
    size_t stride_bytes;
    ckp_pixel_format format;
} ckp_image;

/* Largest PNG file ckp_image_load_png reads (bytes). */
#define CKP_MAX_PNG_FILE_SIZE (1ull << 30)

/* Decodes a PNG file into 8-bit RGB. Every PNG colour type and bit depth is accepted: gray
 * 1/2/4/8/16, RGB 8/16, palette 1/2/4/8, gray+alpha 8/16, RGBA 8/16, Adam7-interlaced or not.
 * Conversions (they match cv::imread(IMREAD_COLOR) and Pillow's convert("RGB")):
 *   - 16-bit samples keep their high byte (v >> 8);
 *   - gray 1/2/4 bits are scaled to 0..255 (v · 255 / (2^bits − 1)); gray is copied to R=G=B;
 *   - palette indices are looked up (an index past the palette gives black, never a crash);
 *   - alpha and tRNS are dropped, not composited; no gamma / colour-space correction (gAMA,
 *     cHRM, sRGB, iCCP are ignored).
 * Ancillary metadata chunks (text, ICC profiles, ...) are skipped without being decompressed;
 * libpng's chunk limits are set (at most 1000 ancillary chunks, 8 MiB per chunk). Bytes after
 * IEND are ignored (accepted).
 * Errors (on error *out is all zero):
 *   CKP_E_INVALID_ARG  NULL argument
 *   CKP_E_IO           the file cannot be opened or read, or is not a regular file
 *   CKP_E_IMAGE        "not a PNG" (bad signature, fewer than 8 bytes), truncated data, a
 *                      missing IEND, a CRC error in a critical chunk (IHDR, PLTE, IDAT, IEND),
 *                      an invalid IHDR (zero width/height, bad depth/colour type), a corrupt
 *                      zlib stream, an unknown critical chunk before the image data (libpng
 *                      ignores one after it), a chunk over the limits
 *   CKP_E_LIMIT        width or height > CKP_MAX_IMAGE_SIDE, width·height > CKP_MAX_IMAGE_PIXELS,
 *                      the file is larger than CKP_MAX_PNG_FILE_SIZE. Checked on the IHDR
 *                      values before any pixel memory is allocated.
 *   CKP_E_NOMEM        an allocation failed (everything allocated so far is released)
 * Free the result with ckp_image_free. */
CKP_API ckp_status ckp_image_load_png(const char *path, ckp_image *out);
/* Same from a PNG file held in memory (the caller keeps ownership of `data`). */
CKP_API ckp_status ckp_image_load_png_memory(const void *data, size_t size, ckp_image *out);
/* Releases the pixels of an image and zeroes it; NULL, or an already freed (zeroed) image, is a
 * no-op. */
CKP_API void ckp_image_free(ckp_image *img);

/* Writes a view as an 8-bit, non-interlaced PNG (for overlays and debugging): RGB8/BGR8 as
 * RGB, RGBA8/BGRA8 as RGBA (alpha kept), GRAY8 as gray. Written atomically: the PNG goes to a
 * new temporary file in the directory of `path`, every write and the close are checked, and only
 * then is it renamed over `path` (an existing regular file is replaced, keeping its permission
 * bits; a symbolic link is followed and the file it names replaced). On any failure the
 * temporary file is removed and nothing else is touched: an existing file at `path` keeps its
 * content, and a path that exists but is not a regular file (a directory, a device, a FIFO) is
 * refused with CKP_E_IO before anything is written. Errors: CKP_E_INVALID_ARG, the view's errors
 * (ckp_image_view_validate), CKP_E_IO, CKP_E_NOMEM. */
CKP_API ckp_status ckp_image_save_png(const char *path, const ckp_image_view *img);

/* ============================================================================================
 * Detection boxes and the RoI crop
 * ============================================================================================ */

/* A detection box in full-image pixels: top-left corner and size. */
typedef struct ckp_bbox {
    double x, y, width, height;
} ckp_bbox;

/* A crop rectangle [x1, x2) × [y1, y2) in full-image pixels; it may extend past the image
 * (outside = black). The box used to decode keypoints is B = [x1, y1, x2 − x1, y2 − y1]. */
typedef struct ckp_crop {
    int32_t x1, y1, x2, y2;
} ckp_crop;

/* Largest |value| accepted in a box (pixels). */
#define CKP_MAX_BBOX_COORD 1e7

/* Truncates each component toward zero, as the official detection reader does (`int()` of x,
 * y, w, h separately, doc/network.md §4.1): 12.9 → 12, −3.7 → −3. `in` and `out` may be
 * the same. Errors: CKP_E_INVALID_ARG (NULL), CKP_E_BBOX (a component not finite, or with
 * |value| > CKP_MAX_BBOX_COORD). Zero or negative sizes are left for ckp_crop_from_bbox. */
CKP_API ckp_status ckp_bbox_truncate(const ckp_bbox *in, ckp_bbox *out);

/* The official square RoI around a detection (padding_Bbox + crop_square_resize,
 * doc/network.md §4.2), with Python's int() (truncation toward zero) where it uses it:
 *   1. x1 = x, x2 = x + w, cx = (x1 + x2)/2; pw = int(padding_ratio·w); px = int(cx − pw/2);
 *      same for y (ph, py).
 *   2. side = max(pw, ph); centre recomputed from [px, py, pw, ph]; only the shorter dimension
 *      is re-centred to `side` (x when ph > pw, else y); then int() of x1, y1, x2, y2.
 *   The longer dimension is exactly `side` wide; the shorter one is side or side − 1 (the
 *   latter when a half-integer edge is negative).
 * Policy (doc/bad-inputs.md §3.3):
 *   B1 width or height ≤ 0                      CKP_E_BBOX "bbox.width" / "bbox.height"
 *   B2 a component NaN or ±Inf                  CKP_E_BBOX naming the component
 *   B6 |component| > CKP_MAX_BBOX_COORD (1e7)   CKP_E_BBOX, checked before any float→int cast
 *   B3 the final crop does not overlap the image (x2 ≤ 0, y2 ≤ 0, x1 ≥ img_w or y1 ≥ img_h)
 *                                               CKP_E_BBOX "entirely outside the image"
 *   B4 partly outside                           accepted; the outside part is black
 *   B5 tiny boxes (1×1) and any aspect ratio    accepted (the crop is square anyway); a crop
 *      that collapses to zero width or height (a box under ~1 px after padding) is CKP_E_BBOX.
 * padding_ratio must be finite and in (0, 100] (official 1.5; CKP_E_INVALID_ARG); img_w and
 * img_h as for an image view (CKP_E_IMAGE ≤ 0, CKP_E_LIMIT over CKP_MAX_IMAGE_SIDE). The box is
 * used as given: call ckp_bbox_truncate first to reproduce the official pipeline. */
CKP_API ckp_status ckp_crop_from_bbox(const ckp_bbox *det, double padding_ratio, int32_t img_w,
                                      int32_t img_h, ckp_crop *out);

/* Largest RoI side accepted by ckp_crop_resize / ckp_normalize_roi. */
#define CKP_MAX_ROI_SIZE 4096

/* Cuts `crop` out of `img` and resizes it to out_size × out_size, byte-exactly as the official
 * code does with OpenCV: a zero (black) canvas of side S = max(x2 − x1, y2 − y1), the image
 * pixels inside [x1, x2) × [y1, y2) copied at offset (x − x1, y − y1), then cv::resize with
 * INTER_LINEAR on uint8 (half-pixel centres, src = (dst + 0.5)·S/out_size − 0.5, replicated
 * borders, 11-bit fixed-point weights; a 2:1 downscale is the 2×2 box average, as OpenCV does).
 * The canvas is never materialised, so huge crops cost no memory.
 * `out` receives out_size² pixels × 3 bytes, HWC, in the channel order of the input's first
 * three bytes (RGB for RGB8/RGBA8, BGR for BGR8/BGRA8; GRAY8 is replicated to 3 channels).
 * Errors: CKP_E_INVALID_ARG (NULL, out_size outside 1..CKP_MAX_ROI_SIZE), the view's errors,
 * CKP_E_BBOX (x2 ≤ x1 or y2 ≤ y1), CKP_E_NOMEM (two row buffers). A crop not overlapping the
 * image is not an error here: the result is black. */
CKP_API ckp_status ckp_crop_resize(const ckp_image_view *img, const ckp_crop *crop,
                                   int32_t out_size, uint8_t *out);

/* Turns an HWC uint8 RoI (size × size × 3, as written by ckp_crop_resize from an image of
 * format `src_format`, which tells its channel order) into the network's input tensor: CHW
 * float32 [3][size][size], tensor channel c = (v/255 − mean[c]) / std[c] computed in float32
 * (as torchvision ToTensor + Normalize), where v is the R value for tensor channel 0 when
 * channel_order = 0 (RGB), the B value when channel_order = 1 (BGR, the official models).
 * Pass the model config's channel_order, mean and std. Errors: CKP_E_INVALID_ARG (NULL, size
 * outside 1..CKP_MAX_ROI_SIZE, channel_order not 0/1, unknown src_format, a mean or std not
 * finite, std ≤ 0). */
CKP_API ckp_status ckp_normalize_roi(const uint8_t *roi_hwc, int32_t size,
                                     ckp_pixel_format src_format, uint32_t channel_order,
                                     const float mean[3], const float std[3], float *out_chw);

#ifdef __cplusplus
}
#endif

#endif /* CHECKERPOSE_IMAGE_H */
