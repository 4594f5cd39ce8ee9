/*
 * image.c — image views (validation) and PNG files through libpng (decode to RGB8, encode).
 *
 * libpng reports errors by longjmp. Every function that calls setjmp keeps the state it must
 * release in a struct owned by its caller (so nothing it frees is an indeterminate automatic
 * object after the jump), and libpng allocates through ckp__malloc / ckp__free. The IHDR
 * values are checked against our caps right after png_read_info, before any pixel or row
 * memory exists.
 */
#define _POSIX_C_SOURCE 200809L
#include <limits.h>
#include <setjmp.h>
#include <stdio.h>
#include <string.h>

#include <png.h>

#include "ckp_internal.h"

/* ---- views ---------------------------------------------------------------------------------- */

int32_t ckp_pixel_format_bytes(ckp_pixel_format format)
{
    switch (format) {
    case CKP_PIXEL_RGB8:
    case CKP_PIXEL_BGR8:
        return 3;
    case CKP_PIXEL_RGBA8:
    case CKP_PIXEL_BGRA8:
        return 4;
    case CKP_PIXEL_GRAY8:
        return 1;
    }
    return 0;
}

ckp_status ckp_image_view_validate(const ckp_image_view *img)
{
    if (!img) return ckp__fail(CKP_E_INVALID_ARG, "image view is NULL");
    int32_t bpp = ckp_pixel_format_bytes(img->format);
    if (bpp == 0)
        return ckp__fail(CKP_E_IMAGE, "image format %d is not a ckp_pixel_format",
                         (int)img->format);
    if (!img->data) return ckp__fail(CKP_E_IMAGE, "image data is NULL");
    if (img->width <= 0)
        return ckp__fail(CKP_E_IMAGE, "image width %d must be positive", (int)img->width);
    if (img->height <= 0)
        return ckp__fail(CKP_E_IMAGE, "image height %d must be positive", (int)img->height);
    if (img->width > CKP_MAX_IMAGE_SIDE)
        return ckp__fail(CKP_E_LIMIT, "image width %d exceeds CKP_MAX_IMAGE_SIDE (%d)",
                         (int)img->width, CKP_MAX_IMAGE_SIDE);
    if (img->height > CKP_MAX_IMAGE_SIDE)
        return ckp__fail(CKP_E_LIMIT, "image height %d exceeds CKP_MAX_IMAGE_SIDE (%d)",
                         (int)img->height, CKP_MAX_IMAGE_SIDE);
    uint64_t pixels = (uint64_t)img->width * (uint64_t)img->height;
    if (pixels > CKP_MAX_IMAGE_PIXELS)
        return ckp__fail(CKP_E_LIMIT, "image width*height %llu exceeds CKP_MAX_IMAGE_PIXELS (%u)",
                         (unsigned long long)pixels, (unsigned)CKP_MAX_IMAGE_PIXELS);
    size_t row = (size_t)img->width * (size_t)bpp;
    if (img->stride_bytes < row)
        return ckp__fail(CKP_E_IMAGE,
                         "image stride_bytes %zu is less than width*bytes_per_pixel (%zu)",
                         img->stride_bytes, row);
    /* The last byte read is data + (height-1)*stride + row - 1: it must be addressable. */
    if (img->stride_bytes > (SIZE_MAX - row) / (size_t)img->height)
        return ckp__fail(CKP_E_LIMIT, "image stride_bytes %zu times height %d overflows",
                         img->stride_bytes, (int)img->height);
    return CKP_OK;
}

/* ---- libpng glue ---------------------------------------------------------------------------- */

typedef struct png_glue {
    char msg[200];           /* libpng's error text */
    int nomem;               /* an allocation through png_malloc_cb failed */
    ckp_status limit_status; /* set (non-OK) when our own check aborts the decode */
} png_glue;

static void png_error_cb(png_structp png, png_const_charp msg)
{
    png_glue *g = (png_glue *)png_get_error_ptr(png);
    if (g && g->msg[0] == 0) ckp__escape(g->msg, sizeof g->msg, msg, strlen(msg));
    png_longjmp(png, 1);
}

static void png_warning_cb(png_structp png, png_const_charp msg)
{
    (void)png;
    (void)msg; /* the library never prints; warnings (ancillary CRC, ...) are dropped */
}

static png_voidp png_malloc_cb(png_structp png, png_alloc_size_t n)
{
    void *p = ckp__malloc((size_t)n);
    if (!p && png) {
        png_glue *g = (png_glue *)png_get_error_ptr(png);
        if (g) g->nomem = 1;
    }
    return p;
}

static void png_free_cb(png_structp png, png_voidp p)
{
    (void)png;
    ckp__free(p);
}

/* ---- decode --------------------------------------------------------------------------------- */

typedef struct mem_reader {
    const uint8_t *data;
    size_t size, pos;
} mem_reader;

static void png_read_cb(png_structp png, png_bytep dst, size_t n)
{
    mem_reader *r = (mem_reader *)png_get_io_ptr(png);
    if (n > r->size - r->pos) png_error(png, "truncated PNG data");
    memcpy(dst, r->data + r->pos, n);
    r->pos += n;
}

/* Everything the decode may have to release, owned by the caller of decode_rows(). */
typedef struct png_decode {
    png_glue glue;
    mem_reader rd;
    png_structp png;
    png_infop info;
    uint8_t *pixels;
    png_bytep *rows;
    uint32_t width, height;
} png_decode;

/* Ancillary chunks we never use: libpng skips them as unknown chunks (no decompression of
 * zTXt / iTXt / iCCP, no text storage). */
static const png_byte k_ignored_chunks[] = "bKGD\0cHRM\0eXIf\0gAMA\0hIST\0iCCP\0iTXt\0oFFs\0pCAL\0"
                                           "pHYs\0sBIT\0sCAL\0sPLT\0sRGB\0tEXt\0tIME\0zTXt\0";
#define CKP__N_IGNORED_CHUNKS 17

/* Returns 0 on success, 1 after a libpng error, 2 after one of our own checks (the error text
 * is already set and d->glue.limit_status has the code). */
static int decode_rows(png_decode *d)
{
    if (setjmp(png_jmpbuf(d->png))) return d->glue.limit_status != CKP_OK ? 2 : 1;

    png_set_user_limits(d->png, 0x7fffffffu, 0x7fffffffu); /* our caps are checked below */
    png_set_chunk_cache_max(d->png, 1000);
    png_set_chunk_malloc_max(d->png, 8u << 20);
    png_set_keep_unknown_chunks(d->png, PNG_HANDLE_CHUNK_NEVER, k_ignored_chunks,
                                CKP__N_IGNORED_CHUNKS);
    png_set_read_fn(d->png, &d->rd, png_read_cb);

    png_read_info(d->png, d->info);
    png_uint_32 w = 0, h = 0;
    int depth = 0, color = 0, interlace = 0;
    png_get_IHDR(d->png, d->info, &w, &h, &depth, &color, &interlace, NULL, NULL);
    if (w > CKP_MAX_IMAGE_SIDE || h > CKP_MAX_IMAGE_SIDE) {
        d->glue.limit_status =
            ckp__fail(CKP_E_LIMIT, "PNG IHDR %s %lu exceeds CKP_MAX_IMAGE_SIDE (%d)",
                      w > CKP_MAX_IMAGE_SIDE ? "width" : "height",
                      (unsigned long)(w > CKP_MAX_IMAGE_SIDE ? w : h), CKP_MAX_IMAGE_SIDE);
        png_longjmp(d->png, 1);
    }
    if ((uint64_t)w * (uint64_t)h > CKP_MAX_IMAGE_PIXELS) {
        d->glue.limit_status = ckp__fail(
            CKP_E_LIMIT, "PNG IHDR width*height %llu exceeds CKP_MAX_IMAGE_PIXELS (%u)",
            (unsigned long long)((uint64_t)w * (uint64_t)h), (unsigned)CKP_MAX_IMAGE_PIXELS);
        png_longjmp(d->png, 1);
    }
    if (w == 0 || h == 0) png_error(d->png, "zero image size"); /* libpng already refuses it */

    if (color == PNG_COLOR_TYPE_PALETTE) png_set_palette_to_rgb(d->png);
    if (color == PNG_COLOR_TYPE_GRAY && depth < 8) png_set_expand_gray_1_2_4_to_8(d->png);
    if (depth == 16) png_set_strip_16(d->png);
    /* alpha, and the alpha channel libpng adds when it expands a palette with tRNS: dropped */
    if ((color & PNG_COLOR_MASK_ALPHA) || png_get_valid(d->png, d->info, PNG_INFO_tRNS))
        png_set_strip_alpha(d->png);
    if (color == PNG_COLOR_TYPE_GRAY || color == PNG_COLOR_TYPE_GRAY_ALPHA)
        png_set_gray_to_rgb(d->png);
    (void)png_set_interlace_handling(d->png);
    png_read_update_info(d->png, d->info);
    size_t rowbytes = png_get_rowbytes(d->png, d->info);
    if (rowbytes != (size_t)w * 3u)
        png_error(d->png, "unexpected row size after conversion to RGB8");

    /* w, h <= 16384 and w*h <= 2^28: every product below fits in size_t (64-bit arithmetic). */
    d->width = w;
    d->height = h;
    d->pixels = (uint8_t *)ckp__malloc((size_t)w * (size_t)h * 3u);
    d->rows = (png_bytep *)ckp__malloc((size_t)h * sizeof(png_bytep));
    if (!d->pixels || !d->rows) {
        d->glue.nomem = 1;
        png_error(d->png, "out of memory");
    }
    for (size_t y = 0; y < h; y++)
        d->rows[y] = d->pixels + y * (size_t)w * 3u;
    png_read_image(d->png, d->rows);
    png_read_end(d->png, NULL); /* reads up to IEND: a missing IEND / bad CRC is an error */
    return 0;
}

ckp_status ckp_image_load_png_memory(const void *data, size_t size, ckp_image *out)
{
    if (out) memset(out, 0, sizeof *out);
    if (!out) return ckp__fail(CKP_E_INVALID_ARG, "out is NULL");
    if (!data && size > 0) return ckp__fail(CKP_E_INVALID_ARG, "data is NULL");
    if (size < 8 || png_sig_cmp((png_const_bytep)data, 0, 8) != 0)
        return ckp__fail(CKP_E_IMAGE, "not a PNG (%s)",
                         size < 8 ? "fewer than 8 bytes" : "bad signature");

    png_decode d;
    memset(&d, 0, sizeof d);
    d.glue.limit_status = CKP_OK;
    d.rd.data = (const uint8_t *)data;
    d.rd.size = size;
    d.png = png_create_read_struct_2(PNG_LIBPNG_VER_STRING, &d.glue, png_error_cb, png_warning_cb,
                                     &d.glue, png_malloc_cb, png_free_cb);
    if (!d.png) return ckp__fail(CKP_E_NOMEM, "PNG decoder: out of memory");
    d.info = png_create_info_struct(d.png);
    if (!d.info) {
        png_destroy_read_struct(&d.png, NULL, NULL);
        return ckp__fail(CKP_E_NOMEM, "PNG decoder: out of memory");
    }
    int rc = decode_rows(&d);
    png_destroy_read_struct(&d.png, &d.info, NULL);
    ckp__free(d.rows);
    if (rc != 0) {
        ckp__free(d.pixels);
        if (rc == 2) return d.glue.limit_status;
        if (d.glue.nomem)
            return ckp__fail(CKP_E_NOMEM, "PNG decoder: out of memory (%s)", d.glue.msg);
        return ckp__fail(CKP_E_IMAGE, "invalid PNG: %s",
                         d.glue.msg[0] ? d.glue.msg : "decoder error");
    }
    out->data = d.pixels;
    out->width = (int32_t)d.width;
    out->height = (int32_t)d.height;
    out->stride_bytes = (size_t)d.width * 3u;
    out->format = CKP_PIXEL_RGB8;
    return CKP_OK;
}

ckp_status ckp_image_load_png(const char *path, ckp_image *out)
{
    if (out) memset(out, 0, sizeof *out);
    if (!path || !out) return ckp__fail(CKP_E_INVALID_ARG, "%s is NULL", !path ? "path" : "out");
    uint8_t *buf = NULL; /* doc/bad-inputs.md F1–F3: a FIFO cannot block, the size is checked */
    size_t size = 0;
    ckp_status s =
        ckp__read_input(path, CKP_MAX_PNG_FILE_SIZE, "CKP_MAX_PNG_FILE_SIZE", &buf, &size);
    if (s == CKP_OK && (s = ckp_image_load_png_memory(buf, size, out)) != CKP_OK)
        ckp__error_prefix("%s", path); /* (not for the file errors: they name the path) */
    ckp__free(buf);
    return s;
}

void ckp_image_free(ckp_image *img)
{
    if (!img) return;
    ckp__free(img->data);
    memset(img, 0, sizeof *img);
}

/* ---- encode --------------------------------------------------------------------------------- */

typedef struct png_encode {
    png_glue glue;
    png_structp png;
    png_infop info;
    FILE *f;
    uint8_t *row; /* one converted row (gray/RGB/RGBA order) */
} png_encode;

static int encode_rows(png_encode *e, const ckp_image_view *img)
{
    if (setjmp(png_jmpbuf(e->png))) return 1;
    int bpp = ckp_pixel_format_bytes(img->format);
    int color = bpp == 1   ? PNG_COLOR_TYPE_GRAY
                : bpp == 3 ? PNG_COLOR_TYPE_RGB
                           : PNG_COLOR_TYPE_RGB_ALPHA;
    int swap = img->format == CKP_PIXEL_BGR8 || img->format == CKP_PIXEL_BGRA8;
    png_init_io(e->png, e->f);
    png_set_IHDR(e->png, e->info, (png_uint_32)img->width, (png_uint_32)img->height, 8, color,
                 PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
    png_write_info(e->png, e->info);
    size_t rowbytes = (size_t)img->width * (size_t)bpp;
    for (int32_t y = 0; y < img->height; y++) {
        const uint8_t *src = img->data + (size_t)y * img->stride_bytes;
        memcpy(e->row, src, rowbytes);
        if (swap)
            for (size_t i = 0; i < rowbytes; i += (size_t)bpp) {
                uint8_t t = e->row[i];
                e->row[i] = e->row[i + 2];
                e->row[i + 2] = t;
            }
        png_write_row(e->png, e->row);
    }
    png_write_end(e->png, NULL);
    return 0;
}

ckp_status ckp_image_save_png(const char *path, const ckp_image_view *img)
{
    if (!path) return ckp__fail(CKP_E_INVALID_ARG, "path is NULL");
    ckp_status s = ckp_image_view_validate(img);
    if (s != CKP_OK) return s;
    png_encode e;
    memset(&e, 0, sizeof e);
    e.row =
        (uint8_t *)ckp__malloc((size_t)img->width * (size_t)ckp_pixel_format_bytes(img->format));
    if (!e.row) return ckp__fail(CKP_E_NOMEM, "cannot allocate a PNG row");
    e.png = png_create_write_struct_2(PNG_LIBPNG_VER_STRING, &e.glue, png_error_cb, png_warning_cb,
                                      &e.glue, png_malloc_cb, png_free_cb);
    if (e.png) e.info = png_create_info_struct(e.png);
    if (!e.png || !e.info) {
        png_destroy_write_struct(&e.png, &e.info);
        ckp__free(e.row);
        return ckp__fail(CKP_E_NOMEM, "PNG encoder: out of memory");
    }
    ckp__output out; /* doc/bad-inputs.md F4–F6: a temporary file renamed on success */
    if ((s = ckp__output_open(path, &out)) != CKP_OK) {
        png_destroy_write_struct(&e.png, &e.info);
        ckp__free(e.row);
        return s;
    }
    e.f = out.f;
    int rc = encode_rows(&e, img);
    png_destroy_write_struct(&e.png, &e.info);
    ckp__free(e.row);
    if (rc != 0) {
        ckp__output_close(&out, 0);
        if (e.glue.nomem) return ckp__fail(CKP_E_NOMEM, "PNG encoder: out of memory");
        return ckp__fail(CKP_E_IO, "cannot write '%s'%s%s", path, e.glue.msg[0] ? ": " : "",
                         e.glue.msg);
    }
    if ((s = ckp__output_close(&out, 1)) != CKP_OK) return s;
    return CKP_OK;
}
