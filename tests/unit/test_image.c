/*
 * test_image.c — image views, the PNG loader/saver and detection boxes against doc/bad-inputs.md
 * §3.2 (I1–I10) and §3.3 (B1–B6). Test PNGs are written here with libpng (every colour type ×
 * bit depth, interlaced or not) and the decoded pixels compared with values computed from the
 * samples written; then the files are truncated at every length, their CRCs broken, and IHDR
 * rewritten (with a valid CRC, so that our own checks are what is reached).
 */
#define _POSIX_C_SOURCE 200809L
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <dirent.h>
#include <sys/stat.h>
#include <unistd.h>

#include <png.h>

#include "ckp_internal.h"
#include "test_util.h"

/* ---- CRC-32 (PNG) ------------------------------------------------------------------------- */
static uint32_t crc32_png(const uint8_t *p, size_t n)
{
    uint32_t c = 0xffffffffu;
    for (size_t i = 0; i < n; i++) {
        c ^= p[i];
        for (int k = 0; k < 8; k++)
            c = (c >> 1) ^ (0xedb88320u & (0u - (c & 1u)));
    }
    return c ^ 0xffffffffu;
}
static uint32_t rd32(const uint8_t *p)
{
    return (uint32_t)p[0] << 24 | (uint32_t)p[1] << 16 | (uint32_t)p[2] << 8 | p[3];
}
static void wr32(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)(v >> 24), p[1] = (uint8_t)(v >> 16), p[2] = (uint8_t)(v >> 8),
    p[3] = (uint8_t)v;
}

/* ---- writing test PNGs with libpng ---------------------------------------------------------- */
typedef struct buf {
    uint8_t *p;
    size_t n, cap;
} buf;

static void buf_write(png_structp png, png_bytep data, size_t n)
{
    buf *b = (buf *)png_get_io_ptr(png);
    if (b->n + n > b->cap) {
        b->cap = (b->n + n) * 2;
        b->p = (uint8_t *)realloc(b->p, b->cap);
        assert_non_null(b->p);
    }
    memcpy(b->p + b->n, data, n);
    b->n += n;
}
static void buf_flush(png_structp png)
{
    (void)png;
}

typedef struct spec {
    int w, h, color, depth, interlace;
    int n_palette, with_trns;
    int idat_chunk; /* >0: compression buffer size (splits IDAT) */
} spec;

static int channels_of(int color)
{
    switch (color) {
    case PNG_COLOR_TYPE_GRAY:
        return 1;
    case PNG_COLOR_TYPE_GRAY_ALPHA:
        return 2;
    case PNG_COLOR_TYPE_RGB:
        return 3;
    case PNG_COLOR_TYPE_RGB_ALPHA:
        return 4;
    default:
        return 1; /* palette */
    }
}

/* Sample value of channel c at (x, y) for a given spec (deterministic). */
static unsigned sample(const spec *s, int x, int y, int c)
{
    unsigned maxv = (1u << s->depth) - 1u;
    unsigned v = (unsigned)(x * 131 + y * 71 + c * 37 + x * y * 13) * 2654435761u >> 7;
    if (s->color == PNG_COLOR_TYPE_PALETTE) {
        unsigned lim = (unsigned)s->n_palette < maxv + 1 ? (unsigned)s->n_palette : maxv + 1;
        return v % lim;
    }
    return v & maxv;
}

static png_color palette_entry(int i)
{
    png_color c = {(png_byte)(i * 7 + 3), (png_byte)(255 - i), (png_byte)(i * 53)};
    return c;
}

static buf write_png(const spec *s)
{
    buf b = {NULL, 0, 0};
    png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, NULL, NULL, NULL);
    png_infop info = png_create_info_struct(png);
    assert_non_null(info);
    if (setjmp(png_jmpbuf(png))) fail_msg("libpng write failed");
    png_set_write_fn(png, &b, buf_write, buf_flush);
    if (s->idat_chunk > 0) png_set_compression_buffer_size(png, (size_t)s->idat_chunk);
    png_set_IHDR(png, info, (png_uint_32)s->w, (png_uint_32)s->h, s->depth, s->color, s->interlace,
                 PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
    if (s->color == PNG_COLOR_TYPE_PALETTE) {
        png_color pal[256];
        for (int i = 0; i < s->n_palette; i++)
            pal[i] = palette_entry(i);
        png_set_PLTE(png, info, pal, s->n_palette);
        if (s->with_trns) {
            png_byte t[256];
            for (int i = 0; i < s->n_palette; i++)
                t[i] = (png_byte)(i * 11);
            png_set_tRNS(png, info, t, s->n_palette, NULL);
        }
    }
    png_write_info(png, info);
    if (s->depth < 8) png_set_packing(png);
    if (s->depth == 16) png_set_swap(png); /* we give host-order uint16 on little endian */
    int ch = channels_of(s->color), bps = s->depth == 16 ? 2 : 1;
    size_t rowbytes = (size_t)s->w * (size_t)ch * (size_t)bps;
    uint8_t *img = (uint8_t *)malloc(rowbytes * (size_t)s->h);
    png_bytep *rows = (png_bytep *)malloc(sizeof(png_bytep) * (size_t)s->h);
    for (int y = 0; y < s->h; y++) {
        rows[y] = img + (size_t)y * rowbytes;
        for (int x = 0; x < s->w; x++)
            for (int c = 0; c < ch; c++) {
                unsigned v = sample(s, x, y, c);
                if (bps == 2) {
                    uint16_t u = (uint16_t)v;
                    memcpy(rows[y] + ((size_t)x * ch + c) * 2, &u, 2);
                } else {
                    rows[y][(size_t)x * ch + c] = (uint8_t)v;
                }
            }
    }
    png_write_image(png, rows);
    png_write_end(png, NULL);
    png_destroy_write_struct(&png, &info);
    free(rows);
    free(img);
    return b;
}

/* The RGB8 our loader must produce for pixel (x, y). */
static void expected_rgb(const spec *s, int x, int y, uint8_t rgb[3])
{
    if (s->color == PNG_COLOR_TYPE_PALETTE) {
        png_color c = palette_entry((int)sample(s, x, y, 0));
        rgb[0] = c.red, rgb[1] = c.green, rgb[2] = c.blue;
        return;
    }
    int gray = s->color == PNG_COLOR_TYPE_GRAY || s->color == PNG_COLOR_TYPE_GRAY_ALPHA;
    for (int k = 0; k < 3; k++) {
        unsigned v = sample(s, x, y, gray ? 0 : k);
        if (s->depth == 16)
            v >>= 8;
        else if (s->depth < 8)
            v = v * 255u / ((1u << s->depth) - 1u);
        rgb[k] = (uint8_t)v;
    }
}

static void check_decode(const spec *s)
{
    buf b = write_png(s);
    ckp_image im;
    ckp_status st = ckp_image_load_png_memory(b.p, b.n, &im);
    if (st != CKP_OK)
        fail_msg("color %d depth %d interlace %d: %s", s->color, s->depth, s->interlace,
                 ckp_last_error_message());
    assert_int_equal(im.width, s->w);
    assert_int_equal(im.height, s->h);
    assert_int_equal(im.format, CKP_PIXEL_RGB8);
    assert_int_equal(im.stride_bytes, (size_t)s->w * 3);
    for (int y = 0; y < s->h; y++)
        for (int x = 0; x < s->w; x++) {
            uint8_t e[3];
            expected_rgb(s, x, y, e);
            const uint8_t *g = im.data + (size_t)y * im.stride_bytes + (size_t)x * 3;
            if (memcmp(e, g, 3) != 0)
                fail_msg("color %d depth %d interlace %d pixel (%d,%d): got %u %u %u want %u %u %u",
                         s->color, s->depth, s->interlace, x, y, g[0], g[1], g[2], e[0], e[1],
                         e[2]);
        }
    ckp_image_free(&im);
    assert_null(im.data);
    ckp_image_free(&im); /* idempotent on a freed image */
    free(b.p);
}

/* I6, I7: every colour type × bit depth, Adam7 or not. */
static void test_decode_all_types(void **state)
{
    (void)state;
    static const struct {
        int color, depth;
    } types[] = {{PNG_COLOR_TYPE_GRAY, 1},        {PNG_COLOR_TYPE_GRAY, 2},
                 {PNG_COLOR_TYPE_GRAY, 4},        {PNG_COLOR_TYPE_GRAY, 8},
                 {PNG_COLOR_TYPE_GRAY, 16},       {PNG_COLOR_TYPE_RGB, 8},
                 {PNG_COLOR_TYPE_RGB, 16},        {PNG_COLOR_TYPE_PALETTE, 1},
                 {PNG_COLOR_TYPE_PALETTE, 2},     {PNG_COLOR_TYPE_PALETTE, 4},
                 {PNG_COLOR_TYPE_PALETTE, 8},     {PNG_COLOR_TYPE_GRAY_ALPHA, 8},
                 {PNG_COLOR_TYPE_GRAY_ALPHA, 16}, {PNG_COLOR_TYPE_RGB_ALPHA, 8},
                 {PNG_COLOR_TYPE_RGB_ALPHA, 16}};
    int n = 0;
    for (size_t i = 0; i < sizeof types / sizeof types[0]; i++)
        for (int il = 0; il < 2; il++)
            for (int trns = 0; trns < 2; trns++) {
                if (trns && types[i].color != PNG_COLOR_TYPE_PALETTE) continue;
                spec s = {13,
                          7,
                          types[i].color,
                          types[i].depth,
                          il ? PNG_INTERLACE_ADAM7 : PNG_INTERLACE_NONE,
                          types[i].depth >= 8 ? 200 : (1 << types[i].depth),
                          trns,
                          0};
                check_decode(&s);
                s.w = 1, s.h = 1;
                check_decode(&s);
                n++;
            }
    assert_int_equal(n, 38);
}

/* I7: palette indices past the palette: defined output, no crash. */
static void test_palette_index_out_of_range(void **state)
{
    (void)state;
    spec s = {16, 4, PNG_COLOR_TYPE_PALETTE, 8, PNG_INTERLACE_NONE, 256, 1, 0};
    buf b = write_png(&s);
    /* Shrink PLTE to 4 entries by rewriting the chunk in place (len 768 -> 12, CRC fixed). */
    size_t off = 8;
    buf nb = {(uint8_t *)malloc(b.n), 0, b.n};
    memcpy(nb.p, b.p, 8);
    nb.n = 8;
    while (off < b.n) {
        uint32_t len = rd32(b.p + off);
        if (memcmp(b.p + off + 4, "PLTE", 4) == 0 || memcmp(b.p + off + 4, "tRNS", 4) == 0) {
            uint8_t c[4 + 4 + 12 + 4];
            wr32(c, 12);
            memcpy(c + 4, b.p + off + 4, 4);
            memcpy(c + 8, b.p + off + 8, 12);
            wr32(c + 20, crc32_png(c + 4, 16));
            memcpy(nb.p + nb.n, c, sizeof c);
            nb.n += sizeof c;
        } else {
            memcpy(nb.p + nb.n, b.p + off, len + 12);
            nb.n += len + 12;
        }
        off += len + 12;
    }
    ckp_image im;
    ckp_status st = ckp_image_load_png_memory(nb.p, nb.n, &im);
    assert_true(st == CKP_OK || st == CKP_E_IMAGE);
    ckp_image_free(&im);
    free(b.p);
    free(nb.p);
}

/* Round trip through a file: strided BGR, RGBA, GRAY views. */
static void test_round_trip(void **state)
{
    (void)state;
    char path[256];
    tmp_template(path, sizeof path, "ckp_png");
    int fd = mkstemp(path);
    assert_true(fd >= 0);
    close(fd);
    const ckp_pixel_format fmts[] = {CKP_PIXEL_RGB8, CKP_PIXEL_BGR8, CKP_PIXEL_RGBA8,
                                     CKP_PIXEL_BGRA8, CKP_PIXEL_GRAY8};
    for (size_t f = 0; f < 5; f++) {
        int w = 31, h = 9, bpp = ckp_pixel_format_bytes(fmts[f]);
        size_t stride = (size_t)w * (size_t)bpp + 5;
        uint8_t *px = (uint8_t *)malloc(stride * (size_t)h);
        for (size_t i = 0; i < stride * (size_t)h; i++)
            px[i] = (uint8_t)(i * 29 + f);
        ckp_image_view v = {px, w, h, stride, fmts[f]};
        expect(ckp_image_save_png(path, &v), CKP_OK, NULL);
        ckp_image im;
        expect(ckp_image_load_png(path, &im), CKP_OK, NULL);
        assert_int_equal(im.width, w);
        assert_int_equal(im.height, h);
        int swap = fmts[f] == CKP_PIXEL_BGR8 || fmts[f] == CKP_PIXEL_BGRA8;
        for (int y = 0; y < h; y++)
            for (int x = 0; x < w; x++)
                for (int k = 0; k < 3; k++) {
                    const uint8_t *s = px + (size_t)y * stride + (size_t)x * (size_t)bpp;
                    uint8_t want = bpp == 1 ? s[0] : s[swap ? 2 - k : k];
                    assert_int_equal(
                        im.data[(size_t)y * im.stride_bytes + (size_t)x * 3 + (size_t)k], want);
                }
        ckp_image_free(&im);
        free(px);
    }
    unlink(path);
    ckp_image im;
    expect(ckp_image_load_png(path, &im), CKP_E_IO, "cannot open");
    assert_null(im.data);
    expect(ckp_image_load_png("/", &im), CKP_E_IO, "regular file");
    uint8_t px[3] = {1, 2, 3};
    ckp_image_view v = {px, 1, 1, 3, CKP_PIXEL_RGB8};
    expect(ckp_image_save_png("/nonexistent-dir/x.png", &v), CKP_E_IO, "cannot create");
    v.width = 0;
    expect(ckp_image_save_png(path, &v), CKP_E_IMAGE, "width");
}

/* doc/bad-inputs.md F1–F6: a FIFO is refused without blocking; a failed save touches nothing
 * (a directory at the path, a missing directory), leaves no temporary file behind and keeps an
 * existing file's content; a save through a symbolic link replaces the file it names. */
static size_t dir_entries(const char *dir)
{
    DIR *d = opendir(dir);
    assert_non_null(d);
    size_t n = 0;
    for (struct dirent *e; (e = readdir(d)) != NULL;)
        n += strcmp(e->d_name, ".") && strcmp(e->d_name, "..");
    closedir(d);
    return n;
}

static void test_file_handling(void **state)
{
    (void)state;
    char dir[256], path[512], fifo[512], sub[512], link[512];
    tmp_template(dir, sizeof dir, "ckp_files");
    assert_non_null(mkdtemp(dir));
    snprintf(path, sizeof path, "%s/a.png", dir);
    snprintf(fifo, sizeof fifo, "%s/fifo.png", dir);
    snprintf(sub, sizeof sub, "%s/sub.png", dir);
    snprintf(link, sizeof link, "%s/link.png", dir);
    assert_int_equal(mkfifo(fifo, 0600), 0);
    ckp_image im;
    expect(ckp_image_load_png(fifo, &im), CKP_E_IO, "not a regular file"); /* did not block */
    uint8_t px[6] = {1, 2, 3, 4, 5, 6};
    ckp_image_view v = {px, 2, 1, 6, CKP_PIXEL_RGB8};
    expect(ckp_image_save_png(path, &v), CKP_OK, NULL);
    assert_int_equal(mkdir(sub, 0700), 0);
    expect(ckp_image_save_png(sub, &v), CKP_E_IO, "not a regular file");
    expect(ckp_image_save_png(fifo, &v), CKP_E_IO, "not a regular file");
    struct stat sb;
    assert_int_equal(stat(sub, &sb), 0);
    assert_true(S_ISDIR(sb.st_mode));
    assert_int_equal(stat(fifo, &sb), 0);
    assert_true(S_ISFIFO(sb.st_mode));
    /* a save that fails (out of memory at any point) keeps a.png as it was */
    px[3] = 7;
    ckp_status st = CKP_E_NOMEM;
    for (long k = 0; st != CKP_OK && k < 100; ++k) { /* each allocation of the save fails in turn */
        ckp__alloc_fail_after = k;
        ckp__alloc_count = 0;
        st = ckp_image_save_png(path, &v);
        ckp__alloc_fail_after = -1;
        expect(ckp_image_load_png(path, &im), CKP_OK, NULL);
        assert_int_equal(im.data[3], st == CKP_OK ? 7 : 4);
        ckp_image_free(&im);
        assert_int_equal(dir_entries(dir), 3); /* a.png, fifo.png, sub.png: no temporary file */
    }
    assert_int_equal(st, CKP_OK);
    /* through a symbolic link: the file it names is replaced, the link stays */
    assert_int_equal(symlink("a.png", link), 0);
    px[3] = 9;
    expect(ckp_image_save_png(link, &v), CKP_OK, NULL);
    assert_int_equal(lstat(link, &sb), 0);
    assert_true(S_ISLNK(sb.st_mode));
    expect(ckp_image_load_png(path, &im), CKP_OK, NULL);
    assert_int_equal(im.data[3], 9);
    ckp_image_free(&im);
    assert_int_equal(dir_entries(dir), 4);
    unlink(link), unlink(path), unlink(fifo), rmdir(sub);
    assert_int_equal(rmdir(dir), 0);
}

static ckp_status load_mem(const void *p, size_t n)
{
    ckp_image im;
    memset(&im, 0x5a, sizeof im);
    ckp_status st = ckp_image_load_png_memory(p, n, &im);
    if (st != CKP_OK) {
        assert_null(im.data);
        assert_int_equal(im.width, 0);
        assert_int_equal(im.height, 0);
    }
    ckp_image_free(&im);
    return st;
}

/* I1: not a PNG. */
static void test_not_png(void **state)
{
    (void)state;
    static const uint8_t jpeg[] = {0xff, 0xd8, 0xff, 0xe0, 0, 16, 'J', 'F',
                                   'I',  'F',  0,    1,    1, 0,  0,   1};
    static const uint8_t bmp[] = {'B', 'M', 0x36, 0, 0, 0, 0, 0, 0, 0, 0x36, 0, 0, 0, 40, 0};
    static const uint8_t sig[] = {137, 80, 78, 71, 13, 10, 26, 10};
    expect(ckp_image_load_png_memory(jpeg, 0, &(ckp_image){0}), CKP_E_IMAGE, "not a PNG");
    expect(load_mem(jpeg, 5), CKP_E_IMAGE, "not a PNG");
    expect(load_mem(jpeg, sizeof jpeg), CKP_E_IMAGE, "not a PNG");
    expect(load_mem(bmp, sizeof bmp), CKP_E_IMAGE, "not a PNG");
    expect(load_mem(sig, sizeof sig), CKP_E_IMAGE, "truncated");
    expect(ckp_image_load_png_memory(NULL, 10, &(ckp_image){0}), CKP_E_INVALID_ARG, "data");
    expect(ckp_image_load_png_memory(sig, 8, NULL), CKP_E_INVALID_ARG, "out");
    expect(ckp_image_load_png(NULL, &(ckp_image){0}), CKP_E_INVALID_ARG, "path");
}

typedef struct chunk_pos {
    size_t off[256];
    int n;
} chunk_pos;

static void find_chunks(const buf *b, chunk_pos *c)
{
    c->n = 0;
    for (size_t off = 8; off + 12 <= b->n && c->n < 256; off += rd32(b->p + off) + 12)
        c->off[c->n++] = off;
}

/* I2: every truncation length (so every chunk boundary and every point inside IDAT), missing
 * IEND, data after IEND. */
static void test_truncation(void **state)
{
    (void)state;
    spec s = {40, 30, PNG_COLOR_TYPE_RGB, 8, PNG_INTERLACE_NONE, 0, 0, 256};
    buf b = write_png(&s);
    chunk_pos cp;
    find_chunks(&b, &cp);
    int n_idat = 0;
    for (int i = 0; i < cp.n; i++)
        n_idat += memcmp(b.p + cp.off[i] + 4, "IDAT", 4) == 0;
    assert_true(n_idat >= 3); /* the file really has several IDAT chunks */
    assert_int_equal(load_mem(b.p, b.n), CKP_OK);
    for (size_t len = 0; len < b.n; len++) {
        ckp_status st = load_mem(b.p, len);
        if (st != CKP_E_IMAGE)
            fail_msg("truncated to %zu of %zu bytes: %s", len, b.n, ckp_status_name(st));
    }
    /* at each chunk boundary, explicitly (the message says what went wrong) */
    for (int i = 0; i < cp.n; i++)
        expect(load_mem(b.p, cp.off[i]), CKP_E_IMAGE, "invalid PNG");
    /* data after IEND: accepted */
    uint8_t *big = (uint8_t *)malloc(b.n + 100);
    memcpy(big, b.p, b.n);
    memset(big + b.n, 0xcd, 100);
    assert_int_equal(load_mem(big, b.n + 100), CKP_OK);
    free(big);
    free(b.p);
}

/* I3: bad CRC in IHDR, PLTE, IDAT (critical chunks) are errors. */
static void test_bad_crc(void **state)
{
    (void)state;
    spec s = {20, 10, PNG_COLOR_TYPE_PALETTE, 8, PNG_INTERLACE_NONE, 200, 0, 128};
    buf b = write_png(&s);
    chunk_pos cp;
    find_chunks(&b, &cp);
    const char *names[] = {"IHDR", "PLTE", "IDAT", "IEND"};
    for (int k = 0; k < 4; k++) {
        int hit = 0;
        for (int i = 0; i < cp.n; i++) {
            if (memcmp(b.p + cp.off[i] + 4, names[k], 4) != 0) continue;
            size_t crc_at = cp.off[i] + 8 + rd32(b.p + cp.off[i]);
            b.p[crc_at] ^= 0x41;
            ckp_status st = load_mem(b.p, b.n);
            b.p[crc_at] ^= 0x41;
            if (st != CKP_E_IMAGE) fail_msg("bad CRC in %s: %s", names[k], ckp_status_name(st));
            hit++;
        }
        assert_true(hit > 0);
    }
    /* a flipped data byte in IDAT (CRC mismatch, possibly also a zlib error) */
    for (int i = 0; i < cp.n; i++)
        if (memcmp(b.p + cp.off[i] + 4, "IDAT", 4) == 0) {
            b.p[cp.off[i] + 9] ^= 0x10;
            expect(load_mem(b.p, b.n), CKP_E_IMAGE, NULL);
            b.p[cp.off[i] + 9] ^= 0x10;
        }
    assert_int_equal(load_mem(b.p, b.n), CKP_OK);
    free(b.p);
}

/* Rewrites IHDR width/height (CRC recomputed) and loads. */
static ckp_status load_with_ihdr(const buf *b, uint32_t w, uint32_t h)
{
    uint8_t *p = (uint8_t *)malloc(b->n);
    memcpy(p, b->p, b->n);
    assert_memory_equal(p + 12, "IHDR", 4);
    wr32(p + 16, w);
    wr32(p + 20, h);
    wr32(p + 29, crc32_png(p + 12, 17));
    ckp_status st = load_mem(p, b->n);
    free(p);
    return st;
}

/* I4, I5, I9: IHDR sizes, checked before the pixel buffer exists. */
static void test_ihdr_sizes(void **state)
{
    (void)state;
    spec s = {8, 8, PNG_COLOR_TYPE_RGB, 8, PNG_INTERLACE_NONE, 0, 0, 0};
    buf b = write_png(&s);
    assert_int_equal(load_with_ihdr(&b, 8, 8), CKP_OK);
    expect(load_with_ihdr(&b, 0, 8), CKP_E_IMAGE, NULL);
    expect(load_with_ihdr(&b, 8, 0), CKP_E_IMAGE, NULL);
    ckp_status st = load_with_ihdr(&b, 0x7fffffffu, 8);
    assert_true(st == CKP_E_IMAGE || st == CKP_E_LIMIT);
    expect(load_with_ihdr(&b, 1000001u, 8), CKP_E_LIMIT, "width");
    expect(load_with_ihdr(&b, 8, 1000001u), CKP_E_LIMIT, "height");
    expect(load_with_ihdr(&b, CKP_MAX_IMAGE_SIDE + 1, 8), CKP_E_LIMIT, "CKP_MAX_IMAGE_SIDE");
    expect(load_with_ihdr(&b, 65536u, 65536u), CKP_E_LIMIT, NULL);
    expect(load_with_ihdr(&b, 1, CKP_MAX_IMAGE_SIDE + 1), CKP_E_LIMIT, "height");
    st = load_with_ihdr(&b, 0x80000000u, 8);
    assert_true(st == CKP_E_IMAGE || st == CKP_E_LIMIT);
    /* I9: a tiny file declaring 8192x8192 (within the caps): fails fast on the short IDAT. */
    expect(load_with_ihdr(&b, 8192u, 8192u), CKP_E_IMAGE, NULL);
    free(b.p);
}

/* Inserts a chunk before IEND (CRC computed). */
static buf with_chunk_at(const buf *b, size_t iend, const char type[4], const uint8_t *data,
                         uint32_t len, int copies)
{
    buf o;
    o.cap = b->n + ((size_t)len + 12) * (size_t)copies;
    o.p = (uint8_t *)malloc(o.cap);
    memcpy(o.p, b->p, iend);
    o.n = iend;
    for (int c = 0; c < copies; c++) {
        wr32(o.p + o.n, len);
        memcpy(o.p + o.n + 4, type, 4);
        if (len) memcpy(o.p + o.n + 8, data, len);
        wr32(o.p + o.n + 8 + len, crc32_png(o.p + o.n + 4, (size_t)len + 4));
        o.n += (size_t)len + 12;
    }
    memcpy(o.p + o.n, b->p + iend, b->n - iend);
    o.n += b->n - iend;
    return o;
}

/* Inserts `copies` chunks before IEND. */
static buf with_chunk(const buf *b, const char type[4], const uint8_t *data, uint32_t len,
                      int copies)
{
    return with_chunk_at(b, b->n - 12, type, data, len, copies);
}

/* I8: huge ancillary chunks, many text chunks, an unknown critical chunk. */
static void test_chunks(void **state)
{
    (void)state;
    spec s = {8, 8, PNG_COLOR_TYPE_RGB, 8, PNG_INTERLACE_NONE, 0, 0, 0};
    buf b = write_png(&s);
    uint32_t big = 50u << 20;
    uint8_t *data = (uint8_t *)calloc(big, 1);
    memcpy(data, "Comment\0\0", 9);
    buf z = with_chunk(&b, "zTXt", data, big, 1);
    ckp_status st = load_mem(z.p, z.n);
    assert_true(st == CKP_OK || st == CKP_E_IMAGE);
    free(z.p);
    z = with_chunk(&b, "iCCP", data, big, 1);
    st = load_mem(z.p, z.n);
    assert_true(st == CKP_OK || st == CKP_E_IMAGE);
    free(z.p);
    free(data);
    static const uint8_t text[] = "Title\0hello";
    z = with_chunk(&b, "tEXt", text, sizeof text - 1, 10000);
    st = load_mem(z.p, z.n);
    assert_true(st == CKP_OK || st == CKP_E_IMAGE);
    free(z.p);
    z = with_chunk(&b, "ABCD", text, 4, 1); /* uppercase first letter: critical */
    st = load_mem(z.p, z.n); /* after the image data libpng ignores it: either answer is fine */
    assert_true(st == CKP_OK || st == CKP_E_IMAGE);
    free(z.p);
    z = with_chunk_at(&b, 33, "ABCD", text, 4, 1); /* before IDAT */
    expect(load_mem(z.p, z.n), CKP_E_IMAGE, NULL);
    free(z.p);
    z = with_chunk(&b, "abCd", text, 4, 1); /* unknown ancillary: ignored */
    assert_int_equal(load_mem(z.p, z.n), CKP_OK);
    free(z.p);
    free(b.p);
}

/* I10: every allocation failure is CKP_E_NOMEM (ASan builds check that nothing leaks). */
static void test_nomem(void **state)
{
    (void)state;
    spec s = {20, 20, PNG_COLOR_TYPE_PALETTE, 4, PNG_INTERLACE_ADAM7, 16, 1, 0};
    buf b = write_png(&s);
    int n_fail = 0;
    for (long k = 0; k < 200; k++) {
        ckp__alloc_count = 0;
        ckp__alloc_fail_after = k;
        ckp_status st = load_mem(b.p, b.n);
        ckp__alloc_fail_after = -1;
        if (st == CKP_OK) break;
        if (st != CKP_E_NOMEM)
            fail_msg("allocation %ld failing gave %s: %s", k, ckp_status_name(st),
                     ckp_last_error_message());
        n_fail++;
    }
    assert_true(n_fail >= 3);
    assert_int_equal(load_mem(b.p, b.n), CKP_OK);
    free(b.p);
}

/* ---- views ---------------------------------------------------------------------------------- */
static void test_view_validate(void **state)
{
    (void)state;
    uint8_t px[64] = {0};
    ckp_image_view v = {px, 4, 4, 12, CKP_PIXEL_RGB8};
    expect(ckp_image_view_validate(&v), CKP_OK, NULL);
    expect(ckp_image_view_validate(NULL), CKP_E_INVALID_ARG, NULL);
    v.data = NULL;
    expect(ckp_image_view_validate(&v), CKP_E_IMAGE, "data");
    v.data = px;
    v.width = 0;
    expect(ckp_image_view_validate(&v), CKP_E_IMAGE, "width");
    v.width = -3;
    expect(ckp_image_view_validate(&v), CKP_E_IMAGE, "width");
    v.width = 4, v.height = 0;
    expect(ckp_image_view_validate(&v), CKP_E_IMAGE, "height");
    v.height = 4;
    v.width = CKP_MAX_IMAGE_SIDE + 1, v.stride_bytes = (size_t)v.width * 3;
    expect(ckp_image_view_validate(&v), CKP_E_LIMIT, "width");
    v.width = 4, v.height = CKP_MAX_IMAGE_SIDE + 1, v.stride_bytes = 12;
    expect(ckp_image_view_validate(&v), CKP_E_LIMIT, "height");
    v.width = 16384, v.height = 16385 - 1, v.stride_bytes = 16384 * 3; /* exactly 2^28: ok */
    expect(ckp_image_view_validate(&v), CKP_OK, NULL);
    v.height = 4;
    v.width = 4, v.stride_bytes = 11;
    expect(ckp_image_view_validate(&v), CKP_E_IMAGE, "stride_bytes");
    v.format = CKP_PIXEL_RGBA8, v.stride_bytes = 15;
    expect(ckp_image_view_validate(&v), CKP_E_IMAGE, "stride_bytes");
    v.stride_bytes = 16;
    expect(ckp_image_view_validate(&v), CKP_OK, NULL);
    v.stride_bytes = SIZE_MAX / 2;
    expect(ckp_image_view_validate(&v), CKP_E_LIMIT, "overflows");
    v.stride_bytes = 16;
    v.format = (ckp_pixel_format)0;
    expect(ckp_image_view_validate(&v), CKP_E_IMAGE, "format");
    v.format = (ckp_pixel_format)6;
    expect(ckp_image_view_validate(&v), CKP_E_IMAGE, "format");
    assert_int_equal(ckp_pixel_format_bytes(CKP_PIXEL_GRAY8), 1);
    assert_int_equal(ckp_pixel_format_bytes(CKP_PIXEL_BGRA8), 4);
    assert_int_equal(ckp_pixel_format_bytes((ckp_pixel_format)99), 0);
}

/* ---- boxes (B1–B6) -------------------------------------------------------------------------- */
static ckp_status crop_of(double x, double y, double w, double h, ckp_crop *c)
{
    ckp_bbox b = {x, y, w, h};
    memset(c, 0x77, sizeof *c);
    ckp_status st = ckp_crop_from_bbox(&b, 1.5, 640, 480, c);
    if (st != CKP_OK) {
        assert_int_equal(c->x1, 0);
        assert_int_equal(c->x2, 0);
        assert_int_equal(c->y1, 0);
        assert_int_equal(c->y2, 0);
    }
    return st;
}

static void test_bbox(void **state)
{
    (void)state;
    ckp_crop c;
    /* a normal box: x 100, w 50 -> pw 75, cx 125, px int(87.5) = 87; y 70, h 30 -> ph 45, cy 85,
     * py int(62.5) = 62; side 75: y re-centred around 84.5 -> [47, 122) */
    expect(crop_of(100, 70, 50, 30, &c), CKP_OK, NULL);
    assert_int_equal(c.x1, 87);
    assert_int_equal(c.x2, 162);
    assert_int_equal(c.y1, 47);
    assert_int_equal(c.y2, 122);
    /* B1 */
    expect(crop_of(10, 10, 0, 5, &c), CKP_E_BBOX, "width");
    expect(crop_of(10, 10, -4, 5, &c), CKP_E_BBOX, "width");
    expect(crop_of(10, 10, 5, 0, &c), CKP_E_BBOX, "height");
    expect(crop_of(10, 10, 5, -1e-9, &c), CKP_E_BBOX, "height");
    /* B2 */
    expect(crop_of(NAN, 10, 5, 5, &c), CKP_E_BBOX, "bbox.x");
    expect(crop_of(10, INFINITY, 5, 5, &c), CKP_E_BBOX, "bbox.y");
    expect(crop_of(10, 10, -INFINITY, 5, &c), CKP_E_BBOX, "bbox.width");
    expect(crop_of(10, 10, 5, NAN, &c), CKP_E_BBOX, "bbox.height");
    /* B6: checked before any cast (UBSan float-cast-overflow stays quiet) */
    expect(crop_of(1e20, 10, 5, 5, &c), CKP_E_BBOX, "bbox.x");
    expect(crop_of(10, -1e20, 5, 5, &c), CKP_E_BBOX, "bbox.y");
    expect(crop_of(10, 10, 1e20, 5, &c), CKP_E_BBOX, "bbox.width");
    expect(crop_of(10, 10, 5, 1.0000001e7, &c), CKP_E_BBOX, "bbox.height");
    expect(crop_of(-1e7, -1e7, 1e7, 1e7, &c), CKP_OK, NULL); /* at the cap: no overflow */
    assert_int_equal(c.x1, -12500000);
    assert_int_equal(c.x2, 2500000);
    expect(crop_of(1e7, 1e7, 1e7, 1e7, &c), CKP_E_BBOX, "entirely outside");
    expect(crop_of(0, 0, 1e7, 1e7, &c), CKP_OK, NULL);
    /* B3: entirely outside after padding */
    expect(crop_of(-100, 10, 20, 20, &c), CKP_E_BBOX, "entirely outside");
    expect(crop_of(700, 10, 20, 20, &c), CKP_E_BBOX, "entirely outside");
    expect(crop_of(10, 490, 20, 20, &c), CKP_E_BBOX, "entirely outside");
    expect(crop_of(10, 480, 20, 20, &c), CKP_OK, NULL); /* padded square reaches row 475 */
    expect(crop_of(10, -40, 20, 20, &c), CKP_E_BBOX, "entirely outside");
    /* outside before padding but reached by the padded square: accepted */
    expect(crop_of(-22, 10, 20, 20, &c), CKP_OK, NULL);
    assert_true(c.x2 > 0);
    /* B4: partly outside */
    expect(crop_of(-10, -10, 40, 40, &c), CKP_OK, NULL);
    assert_int_equal(c.x1, -20);
    assert_int_equal(c.x2, 40);
    /* B5: 1x1 and extreme aspect ratios are accepted */
    expect(crop_of(5, 5, 1, 1, &c), CKP_OK, NULL);
    assert_int_equal(c.x2 - c.x1, 1);
    assert_int_equal(c.y2 - c.y1, 1);
    expect(crop_of(5, 5, 1, 400, &c), CKP_OK, NULL);
    assert_int_equal(c.y2 - c.y1, 600);
    assert_true(c.x2 - c.x1 == 600 || c.x2 - c.x1 == 599);
    /* a box that pads to nothing */
    expect(crop_of(5, 5, 0.5, 0.5, &c), CKP_E_BBOX, "empty");
    /* arguments */
    ckp_bbox b = {1, 1, 5, 5};
    expect(ckp_crop_from_bbox(NULL, 1.5, 10, 10, &c), CKP_E_INVALID_ARG, "det");
    expect(ckp_crop_from_bbox(&b, 1.5, 10, 10, NULL), CKP_E_INVALID_ARG, "out");
    expect(ckp_crop_from_bbox(&b, 0.0, 10, 10, &c), CKP_E_INVALID_ARG, "padding_ratio");
    expect(ckp_crop_from_bbox(&b, NAN, 10, 10, &c), CKP_E_INVALID_ARG, "padding_ratio");
    expect(ckp_crop_from_bbox(&b, 1.5, 0, 10, &c), CKP_E_IMAGE, "img_w");
    expect(ckp_crop_from_bbox(&b, 1.5, 10, CKP_MAX_IMAGE_SIDE + 1, &c), CKP_E_LIMIT, "img_h");
    /* ckp_bbox_truncate: int() toward zero, not floor */
    ckp_bbox in = {-3.7, 12.9, 50.99, -0.5}, out;
    expect(ckp_bbox_truncate(&in, &out), CKP_OK, NULL);
    assert_true(out.x == -3.0 && out.y == 12.0 && out.width == 50.0 && out.height == 0.0);
    in.x = NAN;
    expect(ckp_bbox_truncate(&in, &out), CKP_E_BBOX, "bbox.x");
    assert_true(out.x == 0.0 && out.y == 0.0);
    in.x = 2e7;
    expect(ckp_bbox_truncate(&in, &out), CKP_E_BBOX, "bbox.x");
    expect(ckp_bbox_truncate(NULL, &out), CKP_E_INVALID_ARG, "in");
    in.x = 1.5;
    expect(ckp_bbox_truncate(&in, &in), CKP_OK, NULL); /* in place */
    assert_true(in.x == 1.0);
}

static void test_crop_resize_args(void **state)
{
    (void)state;
    uint8_t px[4 * 4 * 3];
    for (int i = 0; i < 48; i++)
        px[i] = (uint8_t)(i * 5);
    ckp_image_view v = {px, 4, 4, 12, CKP_PIXEL_RGB8};
    ckp_crop c = {0, 0, 4, 4};
    uint8_t out[4 * 4 * 3];
    expect(ckp_crop_resize(&v, &c, 4, out), CKP_OK, NULL);
    assert_memory_equal(out, px, sizeof px); /* same size: a copy */
    ckp_crop far = {100, 100, 104, 104};
    expect(ckp_crop_resize(&v, &far, 4, out), CKP_OK, NULL); /* not overlapping: black */
    for (int i = 0; i < 48; i++)
        assert_int_equal(out[i], 0);
    expect(ckp_crop_resize(NULL, &c, 4, out), CKP_E_INVALID_ARG, NULL);
    expect(ckp_crop_resize(&v, NULL, 4, out), CKP_E_INVALID_ARG, "crop");
    expect(ckp_crop_resize(&v, &c, 0, out), CKP_E_INVALID_ARG, "out_size");
    expect(ckp_crop_resize(&v, &c, CKP_MAX_ROI_SIZE + 1, out), CKP_E_INVALID_ARG, "out_size");
    ckp_crop empty = {2, 2, 2, 5};
    expect(ckp_crop_resize(&v, &empty, 4, out), CKP_E_BBOX, "empty");
    ckp_crop huge = {-1000000000, -1000000000, 1000000000,
                     1000000000}; /* virtual canvas: no memory */
    expect(ckp_crop_resize(&v, &huge, 4, out), CKP_OK, NULL);
    v.stride_bytes = 2;
    expect(ckp_crop_resize(&v, &c, 4, out), CKP_E_IMAGE, "stride_bytes");
    /* gray is replicated to three channels */
    uint8_t g[4] = {10, 20, 30, 40};
    ckp_image_view gv = {g, 2, 2, 2, CKP_PIXEL_GRAY8};
    ckp_crop gc = {0, 0, 2, 2};
    uint8_t go[12];
    expect(ckp_crop_resize(&gv, &gc, 2, go), CKP_OK, NULL);
    for (int i = 0; i < 4; i++)
        for (int k = 0; k < 3; k++)
            assert_int_equal(go[3 * i + k], g[i]);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_decode_all_types), cmocka_unit_test(test_palette_index_out_of_range),
        cmocka_unit_test(test_round_trip),       cmocka_unit_test(test_file_handling),
        cmocka_unit_test(test_not_png),          cmocka_unit_test(test_truncation),
        cmocka_unit_test(test_bad_crc),          cmocka_unit_test(test_ihdr_sizes),
        cmocka_unit_test(test_chunks),           cmocka_unit_test(test_nomem),
        cmocka_unit_test(test_view_validate),    cmocka_unit_test(test_bbox),
        cmocka_unit_test(test_crop_resize_args),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
