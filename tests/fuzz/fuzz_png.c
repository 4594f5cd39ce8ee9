/*
 * fuzz_png.c — libFuzzer harness for ckp_image_load_png_memory (our libpng wrapper and its
 * caps; libpng itself is not instrumented for coverage, only our glue is).
 *
 * Inputs whose IHDR declares more than FUZZ_MAX_PIXELS (but not more than our caps) are
 * skipped: decoding them is legal and only slow (doc/bad-inputs.md I9), which would drown the run
 * in timeouts. Everything else goes through; on CKP_OK the image must be RGB8, within the caps,
 * with stride = 3·width; on error the output must be zeroed.
 */
#include "checkerpose/checkerpose.h"
#include "fuzz_common.h"

#define FUZZ_MAX_PIXELS (1u << 20)

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    if (size >= 24 && memcmp(data + 12, "IHDR", 4) == 0) {
        uint64_t w = (uint64_t)data[16] << 24 | data[17] << 16 | data[18] << 8 | data[19];
        uint64_t h = (uint64_t)data[20] << 24 | data[21] << 16 | data[22] << 8 | data[23];
        if (w <= CKP_MAX_IMAGE_SIDE && h <= CKP_MAX_IMAGE_SIDE && w * h > FUZZ_MAX_PIXELS) return 0;
    }
    ckp_image img;
    memset(&img, 0x5A, sizeof img);
    ckp_status st = ckp_image_load_png_memory(data, size, &img);
    if (st == CKP_OK) {
        FZ_CHECK(img.data != NULL, "NULL pixels");
        FZ_CHECK(img.width >= 1 && img.width <= CKP_MAX_IMAGE_SIDE && img.height >= 1 &&
                     img.height <= CKP_MAX_IMAGE_SIDE,
                 "size %dx%d", img.width, img.height);
        FZ_CHECK(img.format == CKP_PIXEL_RGB8 && img.stride_bytes == (size_t)img.width * 3,
                 "layout");
        /* touch the first and last pixel byte (ASan checks the allocation size) */
        volatile uint8_t s = img.data[0];
        s ^= img.data[(size_t)(img.height - 1) * img.stride_bytes + (size_t)img.width * 3 - 1];
        (void)s;
        ckp_image_free(&img);
    } else {
        FZ_CHECK(st == CKP_E_IMAGE || st == CKP_E_LIMIT || st == CKP_E_NOMEM,
                 "unexpected status %d", (int)st);
        static const ckp_image z;
        FZ_CHECK(memcmp(&img, &z, sizeof z) == 0, "output not zeroed on error");
    }
    return 0;
}
