/*
 * test_weights.c — the .ckpw reader against every weights-file case of doc/bad-inputs.md (W1–W28),
 * plus an exhaustive truncation test. Fixtures are built in memory by ckpw_builder from the
 * library's schema, then mutated one field at a time (CRCs recomputed where the case is not
 * about CRCs, so that each check is reached on its own).
 */
#define _GNU_SOURCE
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/types.h>
#include <sys/wait.h>
#include <unistd.h>
#include <malloc.h>

#include "ckpw_builder.h"
#include "test_util.h"

static ckpw_file g_small; /* hrnet_w18, N=16, two objects: the main fixture */
static ckpw_file g_v11;   /* the same config in the v1.1 layout, slots from v11_objects() */

static ckp_status open_mem(const ckpw_file *f, size_t size, uint32_t flags)
{
    ckp_weights *w = (ckp_weights *)0x1;
    ckp_status st = ckp_weights_open_memory(f->buf, size, flags, &w);
    if (st == CKP_OK) {
        assert_non_null(w);
        ckp_weights_free(w);
    } else {
        assert_null(w); /* outputs are NULL on failure */
    }
    return st;
}

/* Copies the fixture, applies a mutation, fixes CRCs as asked, opens it. */
typedef void (*mutator)(ckpw_file *f, void *arg);
enum { FIX_NONE = 0, FIX_HDR = 1, FIX_META = 2, FIX_DATA = 4, FIX_ALL = 7 };

static ckp_status mutate_file(const ckpw_file *base, mutator fn, void *arg, int fix, uint32_t flags)
{
    ckpw_file f = *base;
    f.buf = (unsigned char *)malloc(base->size);
    memcpy(f.buf, base->buf, base->size);
    fn(&f, arg);
    if (fix & FIX_DATA) ckpw_fix_tensor_crcs(&f);
    if (fix & FIX_META) ckpw_fix_meta_crc(&f);
    if (fix & FIX_HDR) ckpw_fix_header_crc(&f);
    ckp_status st = open_mem(&f, f.size, flags);
    free(f.buf);
    return st;
}

static ckp_status mutate(mutator fn, void *arg, int fix, uint32_t flags)
{
    return mutate_file(&g_small, fn, arg, fix, flags);
}

typedef struct field_set {
    size_t off;
    int width; /* 2, 4 or 8 */
    uint64_t value;
} field_set;

static void set_field(ckpw_file *f, void *arg)
{
    field_set *s = (field_set *)arg;
    if (s->width == 2) {
        f->buf[s->off] = (unsigned char)s->value;
        f->buf[s->off + 1] = (unsigned char)(s->value >> 8);
    } else if (s->width == 4) {
        put32(f->buf + s->off, (uint32_t)s->value);
    } else {
        put64(f->buf + s->off, s->value);
    }
}

static ckp_status with_field_of(const ckpw_file *base, size_t off, int width, uint64_t value,
                                int fix)
{
    field_set s = {off, width, value};
    return mutate_file(base, set_field, &s, fix, 0);
}

static ckp_status with_field(size_t off, int width, uint64_t value, int fix)
{
    return with_field_of(&g_small, off, width, value, fix);
}

static size_t rec(uint32_t i)
{
    return (size_t)g_small.dir_offset + 128u * i;
}

/* ---- the good file ------------------------------------------------------------------------ */
static void test_good_file(void **state)
{
    (void)state;
    ckp_weights *w = NULL;
    assert_int_equal(ckp_weights_open_memory(g_small.buf, g_small.size, CKP_LOAD_CHECK_FINITE, &w),
                     CKP_OK);
    ckp_model_config c;
    assert_int_equal(ckp_weights_config(w, &c), CKP_OK);
    assert_int_equal(c.n_keypoints, 16);
    assert_int_equal(c.n_objects, 2);
    assert_int_equal(c.obj_ids[1], 5);
    assert_int_equal(ckp_weights_tensor_count(w), (int32_t)g_small.n_tensors);
    int32_t i = ckp_weights_find(w, "keypoints.knn");
    assert_true(i >= 0);
    ckp_tensor_info t;
    assert_int_equal(ckp_weights_tensor(w, i, &t), CKP_OK);
    assert_int_equal(t.dtype, CKP_DTYPE_I32);
    assert_int_equal(t.dims[2], 4);
    assert_int_equal(ckp_weights_tensor(w, -1, &t), CKP_E_INVALID_ARG);
    assert_int_equal(ckp_weights_tensor(w, ckp_weights_tensor_count(w), &t), CKP_E_INVALID_ARG);
    ckp_weights_free(w);
    /* The official configurations' schemas have the expected sizes (720 folded + 3). */
    ckp__schema sc = {0};
    ckp_model_config off;
    ckpw_official_config(&off, CKP_BACKBONE_HRNET_W18);
    assert_int_equal(ckp__schema_build(&off, &sc), CKP_OK);
    assert_int_equal(sc.n, 723);
    ckp__schema_free(&sc);
    ckpw_official_config(&off, CKP_BACKBONE_RESNET34);
    assert_int_equal(ckp__schema_build(&off, &sc), CKP_OK);
    assert_int_equal(sc.n, 153);
    ckp__schema_free(&sc);
    ckpw_official_config(&off, CKP_BACKBONE_RESNET18); /* 40 backbone tensors instead of 72 */
    assert_int_equal(ckp__schema_build(&off, &sc), CKP_OK);
    assert_int_equal(sc.n, 121);
    ckp__schema_free(&sc);
    /* CRC32C check value. */
    assert_int_equal(ckp_crc32c(0, "123456789", 9), 0xE3069283u);
}

/* ---- W1, W2: sizes and truncation ---------------------------------------------------------- */
static void test_w1_too_small(void **state)
{
    (void)state;
    for (size_t n = 0; n < 8; ++n)
        expect(open_mem(&g_small, n, 0), CKP_E_FORMAT, "too small");
}

static void test_w2_truncation_exhaustive(void **state)
{
    (void)state;
    size_t meta_end = (size_t)g_small.config_offset + 1024;
    for (size_t n = 8; n <= meta_end; ++n) {
        ckp_status st = open_mem(&g_small, n, 0);
        if (st != CKP_E_FORMAT)
            fail_msg("truncated to %zu bytes: %s (%s)", n, ckp_status_name(st),
                     ckp_last_error_message());
    }
    /* Every tensor boundary ±1, and the end of the file −1. */
    for (uint32_t i = 0; i < g_small.n_tensors; ++i) {
        size_t b = (size_t)(g_small.data_offset + get64(g_small.buf + rec(i) + 104));
        for (int d = -1; d <= 1; ++d)
            expect(open_mem(&g_small, b + (size_t)d, 0), CKP_E_FORMAT, NULL);
    }
    expect(open_mem(&g_small, g_small.size - 1, 0), CKP_E_FORMAT, "file_size");
}

/* ---- W3: not a ckpw ----------------------------------------------------------------------- */
static void open_bytes(const void *b, size_t n, ckp_status want, const char *needle)
{
    ckp_weights *w = NULL;
    expect(ckp_weights_open_memory(b, n, 0, &w), want, needle);
    assert_null(w);
}

static void test_w3_magic(void **state)
{
    (void)state;
    unsigned char b[256];
    memset(b, 0, sizeof b);
    memcpy(b, "PK\x03\x04", 4);
    open_bytes(b, sizeof b, CKP_E_FORMAT, "zip");
    memset(b, 0, sizeof b);
    b[0] = 0x80, b[1] = 0x02;
    open_bytes(b, sizeof b, CKP_E_FORMAT, "pickle");
    memcpy(b, "\x89PNG\r\n\x1a\n", 8);
    open_bytes(b, sizeof b, CKP_E_FORMAT, "PNG");
    memcpy(b, "GGUF\x03\0\0\0", 8);
    open_bytes(b, sizeof b, CKP_E_FORMAT, "GGUF");
    memset(b, ' ', sizeof b);
    put64(b, 100);
    b[8] = '{';
    open_bytes(b, sizeof b, CKP_E_FORMAT, "safetensors");
    /* CRLF-mangled magic: \n became \r\n. */
    memcpy(b, g_small.buf, 128);
    memcpy(b,
           "\x89"
           "CKW\r\r\n\x1a",
           8);
    open_bytes(b, sizeof b, CKP_E_FORMAT, "text-mode");
    memcpy(b,
           "\x89"
           "CKW\n\x1a\n\0",
           8);
    open_bytes(b, sizeof b, CKP_E_FORMAT, "text-mode");
    memcpy(b, "hello, world\x01", 13);
    open_bytes(b, sizeof b, CKP_E_FORMAT, "bad magic \"hello, w\"");
}

/* ---- W4: version and endianness -------------------------------------------------------------- */
static void test_w4_version(void **state)
{
    (void)state;
    expect(with_field(12, 2, 0, FIX_HDR), CKP_E_VERSION, "version 0");
    expect(with_field(12, 2, 2, FIX_HDR), CKP_E_VERSION, "v2.0, this library supports v1");
    expect(with_field(12, 2, 0xFFFF, FIX_HDR), CKP_E_VERSION, "v65535");
    expect(with_field(8, 4, 0x04030201u, FIX_HDR), CKP_E_FORMAT, "byte-swapped");
    expect(with_field(8, 4, 0x01020305u, FIX_HDR), CKP_E_FORMAT, "endianness");
    /* A minor of 1 or more promises the object slots of FORMAT.md §4.1: a v1.0 layout
     * relabelled 1.1 (or 1.3) is missing them. */
    expect(with_field(14, 2, 1, FIX_HDR), CKP_E_SCHEMA, "a v1.1 config needs at least 1040");
    expect(with_field(14, 2, 3, FIX_HDR), CKP_E_SCHEMA, "a v1.3 config needs at least 1040");
    /* A later minor of a v1.1 layout is accepted (its additions would be skipped), and a v1.1
     * layout labelled 1.0 reads as a v1.0 file: the slots are then not looked at. */
    assert_int_equal(with_field_of(&g_v11, 14, 2, 3, FIX_HDR), CKP_OK);
    assert_int_equal(with_field_of(&g_v11, 14, 2, 0, FIX_HDR), CKP_OK);
    ckp_weights *w = NULL;
    ckpw_file f = g_v11;
    f.buf = (unsigned char *)malloc(g_v11.size);
    memcpy(f.buf, g_v11.buf, g_v11.size);
    f.buf[14] = 0;
    ckpw_fix_header_crc(&f);
    assert_int_equal(ckp_weights_open_memory(f.buf, f.size, 0, &w), CKP_OK);
    ckp_object_info o;
    assert_int_equal(ckp_weights_object(w, 0, &o), CKP_OK);
    assert_int_equal(o.decode_set, 0);
    assert_string_equal(o.name, "");
    assert_int_equal(o.n_sym_discrete, 0);
    ckp_weights_free(w);
    free(f.buf);
}

/* ---- W5: file_size field --------------------------------------------------------------------- */
static void test_w5_file_size(void **state)
{
    (void)state;
    expect(with_field(24, 8, g_small.size + 1, FIX_HDR), CKP_E_FORMAT, "file_size");
    expect(with_field(24, 8, g_small.size - 1, FIX_HDR), CKP_E_FORMAT, "file_size");
    /* Trailing junk (a polyglot): the file is longer than the header says. */
    unsigned char *b = (unsigned char *)malloc(g_small.size + 64);
    memcpy(b, g_small.buf, g_small.size);
    memset(b + g_small.size, 'J', 64);
    ckp_weights *w = NULL;
    expect(ckp_weights_open_memory(b, g_small.size + 64, 0, &w), CKP_E_FORMAT, "file_size");
    free(b);
}

/* ---- W6: section sizes --------------------------------------------------------------------- */
static void test_w6_sizes(void **state)
{
    (void)state;
    const uint64_t vals[] = {0, 1, 127, g_small.size + 1, UINT32_MAX, UINT64_MAX};
    for (size_t i = 0; i < sizeof vals / sizeof vals[0]; ++i) {
        expect(with_field(16, 4, vals[i] & 0xffffffffu, FIX_HDR), CKP_E_FORMAT, "header_size");
        expect(with_field(48, 8, vals[i], FIX_HDR), CKP_E_FORMAT, "dir_size");
        expect(with_field(64, 8, vals[i], FIX_HDR), CKP_E_FORMAT, "config_size");
    }
    expect(with_field(64, 8, 1023, FIX_HDR), CKP_E_FORMAT, "config_size");
    expect(with_field(40, 8, 0, FIX_HDR), CKP_E_FORMAT, "dir_offset");
    expect(with_field(56, 8, 0, FIX_HDR), CKP_E_FORMAT, "config_offset");
    expect(with_field(72, 8, g_small.data_offset + 64, FIX_HDR), CKP_E_FORMAT, "data_offset");
    expect(with_field(80, 8, 64, FIX_HDR), CKP_E_FORMAT, "data section");
}

/* ---- W7: n_tensors ------------------------------------------------------------------------- */
static void test_w7_n_tensors(void **state)
{
    (void)state;
    long before = ckp__alloc_count;
    expect(with_field(32, 4, 0, FIX_HDR), CKP_E_FORMAT, "n_tensors is 0");
    expect(with_field(32, 4, 1025, FIX_HDR), CKP_E_LIMIT, "n_tensors 1025");
    expect(with_field(32, 4, UINT32_MAX, FIX_HDR), CKP_E_LIMIT, "n_tensors");
    /* Only the handle itself may have been allocated: never n × 128 bytes. */
    assert_true(ckp__alloc_count - before <= 3);
    expect(with_field(32, 4, g_small.n_tensors - 1, FIX_HDR), CKP_E_FORMAT, "dir_size");
    expect(with_field(32, 4, g_small.n_tensors + 1, FIX_HDR), CKP_E_FORMAT, "dir_size");
}

/* ---- W8: alignment ------------------------------------------------------------------------- */
static void test_w8_alignment(void **state)
{
    (void)state;
    const uint64_t vals[] = {0, 1, 13, 32, 96, 1u << 31, 8192};
    for (size_t i = 0; i < sizeof vals / sizeof vals[0]; ++i)
        expect(with_field(20, 4, vals[i], FIX_HDR), CKP_E_FORMAT, "alignment");
}

/* ---- W9: reserved flags and padding ---------------------------------------------------------- */
static void poke(ckpw_file *f, void *arg)
{
    size_t off = *(size_t *)arg;
    f->buf[off] ^= 0x40;
}

static void test_w9_reserved_and_padding(void **state)
{
    (void)state;
    expect(with_field(36, 4, 1, FIX_HDR), CKP_E_FORMAT, "flags");
    expect(with_field(100, 4, 7, FIX_HDR), CKP_E_FORMAT, "reserved header bytes");
    /* Padding between config and data (if any), and after a tensor. */
    size_t cfg_end = (size_t)g_small.config_offset + 1024;
    if (cfg_end < g_small.data_offset) {
        size_t off = cfg_end;
        expect(mutate(poke, &off, FIX_ALL, 0), CKP_E_FORMAT, "padding between the config");
    }
    for (uint32_t i = 0; i < g_small.n_tensors; ++i) {
        uint64_t end = get64(g_small.buf + rec(i) + 104) + get64(g_small.buf + rec(i) + 112);
        if (end % 64) {
            size_t off = (size_t)(g_small.data_offset + end);
            expect(mutate(poke, &off, FIX_ALL, 0), CKP_E_FORMAT, "padding after tensor");
            break;
        }
    }
    /* Reserved record field and reserved config bytes. */
    expect(with_field(rec(3) + 124, 4, 1, FIX_META | FIX_HDR), CKP_E_FORMAT, "reserved field");
    expect(with_field((size_t)g_small.config_offset + 848, 4, 1, FIX_META | FIX_HDR), CKP_E_SCHEMA,
           "config: reserved bytes [848, 1024) are not zero");
    expect(with_field((size_t)g_small.config_offset + 1020, 4, 1u << 24, FIX_META | FIX_HDR),
           CKP_E_SCHEMA, "reserved bytes");
}

/* ---- W10: names ------------------------------------------------------------------------------ */
typedef struct name_set {
    uint32_t idx;
    const char *bytes;
    size_t n;
} name_set;

static void set_name(ckpw_file *f, void *arg)
{
    name_set *s = (name_set *)arg;
    unsigned char *r = f->buf + f->dir_offset + 128 * (size_t)s->idx;
    memset(r, 0, 64);
    memcpy(r, s->bytes, s->n);
}

static ckp_status with_name(uint32_t idx, const char *bytes, size_t n)
{
    name_set s = {idx, bytes, n};
    return mutate(set_name, &s, FIX_META | FIX_HDR, 0);
}

static void test_w10_names(void **state)
{
    (void)state;
    expect(with_name(2, "", 0), CKP_E_FORMAT, "empty name");
    char full[64];
    memset(full, 'a', 64);
    expect(with_name(2, full, 64), CKP_E_FORMAT, "not NUL-terminated");
    expect(with_name(2, "bad\x01name", 8), CKP_E_FORMAT, "bad\\x01name");
    expect(with_name(2, "caf\xc3\xa9", 5), CKP_E_FORMAT, "caf\\xc3\\xa9");
    expect(with_name(2, "Upper", 5), CKP_E_FORMAT, "outside [a-z0-9_.]");
    expect(with_name(2, "a\0b", 3), CKP_E_FORMAT, "after the name's NUL");
    /* Duplicate: record 2 renamed to record 1's name. */
    char n1[65] = {0};
    memcpy(n1, g_small.buf + rec(1), 64);
    expect(with_name(2, n1, strlen(n1)), CKP_E_FORMAT, "appears twice");
}

/* ---- W11: ndim, dims, nbytes ----------------------------------------------------------------- */
static void test_w11_dims(void **state)
{
    (void)state;
    expect(with_field(rec(0) + 68, 4, 0, FIX_META | FIX_HDR), CKP_E_FORMAT, "ndim 0");
    expect(with_field(rec(0) + 68, 4, 5, FIX_META | FIX_HDR), CKP_E_FORMAT, "ndim 5");
    expect(with_field(rec(0) + 72, 8, 0, FIX_META | FIX_HDR), CKP_E_FORMAT, "dims[0] is 0");
    expect(with_field(rec(0) + 72, 8, (1ull << 42) + 1, FIX_META | FIX_HDR), CKP_E_FORMAT, NULL);
    /* 2^32 × 2^32 overflows u64. */
    ckpw_file f = g_small;
    f.buf = (unsigned char *)malloc(g_small.size);
    memcpy(f.buf, g_small.buf, g_small.size);
    put64(f.buf + rec(0) + 72, 1ull << 32);
    put64(f.buf + rec(0) + 80, 1ull << 32);
    ckpw_fix_meta_crc(&f);
    ckpw_fix_header_crc(&f);
    expect(open_mem(&f, f.size, 0), CKP_E_FORMAT, "overflows");
    /* dims × element size overflows: 2^62 × 4. */
    memcpy(f.buf, g_small.buf, g_small.size);
    put64(f.buf + rec(0) + 72, 1ull << 62);
    ckpw_fix_meta_crc(&f);
    ckpw_fix_header_crc(&f);
    expect(open_mem(&f, f.size, 0), CKP_E_FORMAT, "overflows");
    free(f.buf);
    /* A dim beyond ndim is not zero; nbytes off by 4. */
    uint32_t nd = get32(g_small.buf + rec(1) + 68); /* a bias: 1-D */
    assert_int_equal(nd, 1);
    expect(with_field(rec(1) + 72 + 8 * nd, 8, 1, FIX_META | FIX_HDR), CKP_E_FORMAT, "beyond ndim");
    expect(with_field(rec(0) + 112, 8, get64(g_small.buf + rec(0) + 112) + 4, FIX_META | FIX_HDR),
           CKP_E_FORMAT, "nbytes");
}

/* ---- W12: dtype ------------------------------------------------------------------------------ */
static void test_w12_dtype(void **state)
{
    (void)state;
    const uint64_t vals[] = {0, 4, 7, 0x80000000u, 0xFFFFFFFFu};
    for (size_t i = 0; i < sizeof vals / sizeof vals[0]; ++i)
        expect(with_field(rec(1) + 64, 4, vals[i], FIX_META | FIX_HDR), CKP_E_FORMAT,
               "unknown dtype");
}

/* ---- W13: offsets
 * --------------------------------------------------------------------------------- */
static void swap_records(ckpw_file *f, void *arg)
{
    (void)arg;
    unsigned char tmp[128];
    memcpy(tmp, f->buf + f->dir_offset + 128, 128);
    memcpy(f->buf + f->dir_offset + 128, f->buf + f->dir_offset + 256, 128);
    memcpy(f->buf + f->dir_offset + 256, tmp, 128);
}

static void test_w13_offsets(void **state)
{
    (void)state;
    uint64_t o2 = get64(g_small.buf + rec(2) + 104);
    expect(with_field(rec(2) + 104, 8, o2 + 4, FIX_META | FIX_HDR), CKP_E_FORMAT, "not a multiple");
    expect(with_field(rec(2) + 104, 8, o2 + 64, FIX_META | FIX_HDR), CKP_E_FORMAT,
           "expected"); /* gap */
    expect(with_field(rec(2) + 104, 8, o2 - 64, FIX_META | FIX_HDR), CKP_E_FORMAT,
           "expected"); /* overlap */
    expect(with_field(rec(2) + 104, 8, 1ull << 40, FIX_META | FIX_HDR), CKP_E_FORMAT,
           "expected"); /* > data */
    /* The wrap-around case: offset 2^64-16 with nbytes 32 (the last record, so no tiling
     * expectation from a successor masks the bounds check). */
    uint32_t last = g_small.n_tensors - 1;
    expect(with_field(rec(last) + 104, 8, UINT64_MAX - 15, FIX_META | FIX_HDR), CKP_E_FORMAT, NULL);
    expect(mutate(swap_records, NULL, FIX_META | FIX_HDR, 0), CKP_E_FORMAT,
           "expected"); /* out of order */
    /* The first tensor must start at 0. */
    expect(with_field(rec(0) + 104, 8, 64, FIX_META | FIX_HDR), CKP_E_FORMAT, "expected 0");
}

/* ---- W14: data > 1 GiB, as a sparse file
 * ------------------------------------------------------------- */
static void test_w14_data_limit(void **state)
{
    (void)state;
    char path[200];
    tmp_template(path, sizeof path, "ckpw_w14");
    int fd = mkstemp(path);
    assert_true(fd >= 0);
    unsigned char h[128];
    memcpy(h, g_small.buf, 128);
    uint64_t data = (1ull << 30) + 64;
    put64(h + 80, data);
    put64(h + 24, g_small.data_offset + data);
    put32(h + 124, ckp_crc32c(0, h, 124));
    assert_int_equal(write(fd, h, 128), 128);
    assert_int_equal(ftruncate(fd, (off_t)(g_small.data_offset + data)), 0);
    close(fd);
    long before = ckp__alloc_count;
    ckp_weights *w = NULL;
    expect(ckp_weights_open_file(path, 0, &w), CKP_E_LIMIT, "data_size");
    assert_null(w);
    assert_true(ckp__alloc_count - before <= 1); /* nothing sized from the file */
    unlink(path);
}

/* ---- W15: config ----------------------------------------------------------------------------- */
static void test_w15_config(void **state)
{
    (void)state;
    const size_t c = (size_t)g_small.config_offset;
    expect(with_field(c + 0, 4, 1000, FIX_META | FIX_HDR), CKP_E_SCHEMA, "size field");
    expect(with_field(c + 0, 4, 0, FIX_META | FIX_HDR), CKP_E_SCHEMA, "size field");
    expect(with_field(c + 4, 4, 2, FIX_META | FIX_HDR), CKP_E_SCHEMA, "unknown arch");
    expect(with_field(c + 8, 4, 7, FIX_META | FIX_HDR), CKP_E_SCHEMA, "unknown backbone");
    const uint64_t nk[] = {0, 3, 1u << 20};
    for (int i = 0; i < 3; ++i)
        expect(with_field(c + 12, 4, nk[i], FIX_META | FIX_HDR), CKP_E_SCHEMA, "n_keypoints");
    const uint64_t crop[] = {0, 7, 65536};
    for (int i = 0; i < 3; ++i)
        expect(with_field(c + 56, 4, crop[i], FIX_META | FIX_HDR), CKP_E_SCHEMA, "input_size");
    expect(with_field(c + 96, 4, 0, FIX_META | FIX_HDR), CKP_E_SCHEMA, "std[0]");
    expect(with_field(c + 84, 4, 0x7fc00000u, FIX_META | FIX_HDR), CKP_E_SCHEMA,
           "mean[0]"); /* NaN */
    expect(with_field(c + 72, 4, 0x7f800000u, FIX_META | FIX_HDR), CKP_E_SCHEMA,
           "edge_slope"); /* Inf */
    expect(with_field(c + 16, 4, 0, FIX_META | FIX_HDR), CKP_E_SCHEMA, "graph_k");
    expect(with_field(c + 64, 4, 0, FIX_META | FIX_HDR), CKP_E_SCHEMA, "n_objects");
    expect(with_field(c + 112 + 4, 4, 1, FIX_META | FIX_HDR), CKP_E_SCHEMA, "repeats");
    expect(with_field(c + 112 + 8, 4, 9, FIX_META | FIX_HDR), CKP_E_SCHEMA, "beyond n_objects");
    expect(with_field(c + 60, 4, 2, FIX_META | FIX_HDR), CKP_E_SCHEMA, "channel_order");
    expect(with_field(c + 24, 4, 9, FIX_META | FIX_HDR), CKP_E_SCHEMA, "stages");
    expect(with_field(c + 44, 4, 12, FIX_META | FIX_HDR), CKP_E_SCHEMA, "query_dims[0]");
}

/* ---- W15: backbone (offset 8) and backbone_width (offset 108)
 * ------------------------------------ */
static void expect_dims(const ckp_weights *w, const char *name, uint64_t d0, uint64_t d1,
                        uint64_t d2, uint64_t d3)
{
    ckp_tensor_info t;
    assert_int_equal(ckp_weights_tensor(w, ckp_weights_find(w, name), &t), CKP_OK);
    const uint64_t want[4] = {d0, d1, d2, d3};
    for (int i = 0; i < 4; ++i)
        if (t.dims[i] != want[i])
            fail_msg("%s: dims[%d] = %llu, want %llu", name, i, (unsigned long long)t.dims[i],
                     (unsigned long long)want[i]);
}

static void test_w15_backbone_width(void **state)
{
    (void)state;
    const int FIX = FIX_META | FIX_HDR;
    /* hrnet_w18 (the main fixture): the field must be 0; backbone 4 is unknown. */
    const size_t c = (size_t)g_small.config_offset;
    expect(with_field(c + 108, 4, 1, FIX), CKP_E_SCHEMA,
           "config: backbone_width 1 is not allowed for hrnet_w18 (must be 0)");
    expect(with_field(c + 108, 4, 64, FIX), CKP_E_SCHEMA,
           "backbone_width 64 is not allowed for hrnet_w18");
    expect(with_field(c + 8, 4, 4, FIX), CKP_E_SCHEMA, "unknown backbone 4");

    /* resnet18 of width 32: the shapes follow the width, the decoder skips 8w/4w/2w. */
    ckp_model_config cfg;
    ckpw_resnet18_small_config(&cfg);
    ckpw_file r;
    assert_int_equal(ckpw_build(&cfg, NULL, 0, 2, &r), 0);
    ckp_weights *w = NULL;
    assert_int_equal(ckp_weights_open_memory(r.buf, r.size, CKP_LOAD_CHECK_FINITE, &w), CKP_OK);
    ckp_model_config got;
    assert_int_equal(ckp_weights_config(w, &got), CKP_OK);
    assert_int_equal(got.backbone, CKP_BACKBONE_RESNET18);
    assert_int_equal(got.backbone_width, 32);
    assert_string_equal(ckp_backbone_name(got.backbone), "resnet18");
    assert_int_equal(ckp_weights_tensor_count(w), 121);
    expect_dims(w, "backbone.conv1.weight", 32, 3, 7, 7);
    expect_dims(w, "backbone.layer1.1.conv2.weight", 32, 32, 3, 3);
    expect_dims(w, "backbone.layer2.0.conv1.weight", 64, 32, 3, 3);
    expect_dims(w, "backbone.layer2.0.downsample.0.weight", 64, 32, 1, 1);
    expect_dims(w, "backbone.layer4.1.conv2.weight", 256, 256, 3, 3);
    expect_dims(w, "init_net.conv1x1.weight", 64, 256, 1, 1);
    expect_dims(w, "init_net.pre_query_block.1.conv.0.weight", 16, 32, 1, 1); /* D0 = 4x4 */
    expect_dims(w, "up_net.0.0.weight", 256, 64, 3, 3);
    expect_dims(w, "up_net.1.1.weight", 64, 64 + 128, 3, 3);
    expect_dims(w, "up_net.2.1.weight", 64, 64 + 64, 3, 3);
    expect_dims(w, "refine_net.2.local_feat_ext_block.patch_generator.weight", 16, 64, 2, 2);
    assert_int_equal(ckp_weights_find(w, "backbone.layer1.0.downsample.0.weight"), -1);
    assert_int_equal(ckp_weights_find(w, "backbone.layer1.2.conv1.weight"), -1);
    ckp_weights_free(w);
    assert_int_equal(ckp__backbone_channels(&cfg, 4), 256);
    assert_int_equal(ckp__backbone_channels(&cfg, 3), 128);
    assert_int_equal(ckp__backbone_channels(&cfg, 2), 64);

    const size_t rc = (size_t)r.config_offset;
    expect(with_field_of(&r, rc + 108, 4, 12, FIX), CKP_E_SCHEMA,
           "config: backbone_width 12 is not 0 or a multiple of 8 in 8..256");
    expect(with_field_of(&r, rc + 108, 4, 264, FIX), CKP_E_SCHEMA, "backbone_width 264 is not 0");
    expect(with_field_of(&r, rc + 108, 4, 0x80000000u, FIX), CKP_E_SCHEMA, "backbone_width");
    /* valid widths that the tensors do not have: 0 is the official 64 */
    expect(with_field_of(&r, rc + 108, 4, 0, FIX), CKP_E_SCHEMA,
           "tensor 'backbone.conv1.weight': expected F32 [64, 3, 7, 7], found F32 [32, 3, 7, 7]");
    expect(with_field_of(&r, rc + 108, 4, 40, FIX), CKP_E_SCHEMA, "expected F32 [40, 3, 7, 7]");
    /* the other backbones with this file */
    expect(with_field_of(&r, rc + 8, 4, CKP_BACKBONE_RESNET34, FIX), CKP_E_SCHEMA,
           "tensor 'backbone.layer1.2.conv1.weight' is missing");
    expect(with_field_of(&r, rc + 8, 4, CKP_BACKBONE_HRNET_W18, FIX), CKP_E_SCHEMA,
           "backbone_width 32 is not allowed for hrnet_w18 (must be 0)");
    expect(with_field_of(&r, rc + 8, 4, 4, FIX), CKP_E_SCHEMA, "unknown backbone 4");
    ckpw_free(&r);

    /* the smallest and largest widths build valid schemas; official widths per backbone */
    ckp__schema sc = {0};
    const uint32_t widths[] = {8, 256};
    for (int i = 0; i < 2; ++i) {
        cfg.backbone_width = widths[i];
        assert_int_equal(ckp__schema_build(&cfg, &sc), CKP_OK);
        assert_int_equal(sc.n, 121);
        assert_int_equal(sc.items[0].dims[0], widths[i]);
        ckp__schema_free(&sc);
        assert_int_equal(ckp__backbone_channels(&cfg, 4), 8 * widths[i]);
    }
    ckp_model_config off;
    ckpw_official_config(&off, CKP_BACKBONE_RESNET34);
    assert_int_equal(ckp__backbone_channels(&off, 4), 512);
    assert_int_equal(ckp__backbone_channels(&off, 2), 128);
    ckpw_official_config(&off, CKP_BACKBONE_HRNET_W18);
    assert_int_equal(ckp__backbone_channels(&off, 4), 1024);
    assert_int_equal(ckp__backbone_channels(&off, 3), 512);
    off.backbone = 4;
    assert_int_equal(ckp__backbone_channels(&off, 4), 0);
    assert_string_equal(ckp_backbone_name(4), "unknown");
}

/* ---- W15: self_occlusion (offset 464, f32[32][3]) and the CKP_MASK_AUTO policy
 * ------------------- */

static void test_w15_self_occlusion(void **state)
{
    (void)state;
    const int FIX = FIX_META | FIX_HDR;
    const size_t so = (size_t)g_small.config_offset + 464; /* + 12·slot + 4·j */
    /* files without the field (all zeros) read as "not computed": the policy never filters */
    ckp_weights *w = NULL;
    ckp_model_config c;
    assert_int_equal(ckp_weights_open_memory(g_small.buf, g_small.size, 0, &w), CKP_OK);
    assert_int_equal(ckp_weights_config(w, &c), CKP_OK);
    ckp_weights_free(w);
    for (int i = 0; i < CKP_MAX_OBJECTS; ++i)
        for (int j = 0; j < 3; ++j)
            assert_true(c.self_occlusion[i][j] == 0.f);
    assert_int_equal(ckp_resolve_mask_filter(&c, 0, CKP_MASK_AUTO), CKP_MASK_NONE);

    /* a file with r_so stored: slot 0 severe (r_so(0.4) = 0.6), slot 1 not (0.3) */
    ckp_model_config cfg;
    ckpw_small_config(&cfg);
    const float r0[3] = {0.1f, 0.25f, 0.6f}, r1[3] = {0.05f, 0.1f, 0.3f};
    memcpy(cfg.self_occlusion[0], r0, sizeof r0);
    memcpy(cfg.self_occlusion[1], r1, sizeof r1);
    ckpw_file f;
    assert_int_equal(ckpw_build(&cfg, NULL, 0, 4, &f), 0);
    assert_int_equal(ckp_weights_open_memory(f.buf, f.size, CKP_LOAD_CHECK_FINITE, &w), CKP_OK);
    assert_int_equal(ckp_weights_config(w, &c), CKP_OK);
    ckp_weights_free(w);
    for (int j = 0; j < 3; ++j) {
        assert_true(c.self_occlusion[0][j] == r0[j]);
        assert_true(c.self_occlusion[1][j] == r1[j]);
        assert_true(c.self_occlusion[2][j] == 0.f);
    }
    assert_int_equal(ckp_resolve_mask_filter(&c, 0, CKP_MASK_AUTO), CKP_MASK_VISIBLE);
    assert_int_equal(ckp_resolve_mask_filter(&c, 1, CKP_MASK_AUTO), CKP_MASK_NONE);
    /* explicit choices override the policy; no config / no such slot: NONE */
    assert_int_equal(ckp_resolve_mask_filter(&c, 0, CKP_MASK_NONE), CKP_MASK_NONE);
    assert_int_equal(ckp_resolve_mask_filter(&c, 0, CKP_MASK_FULL), CKP_MASK_FULL);
    assert_int_equal(ckp_resolve_mask_filter(&c, 1, CKP_MASK_VISIBLE), CKP_MASK_VISIBLE);
    assert_int_equal(ckp_resolve_mask_filter(&c, 0, 7), 7);
    assert_int_equal(ckp_resolve_mask_filter(&c, 2, CKP_MASK_AUTO), CKP_MASK_NONE);
    assert_int_equal(ckp_resolve_mask_filter(&c, -1, CKP_MASK_AUTO), CKP_MASK_NONE);
    assert_int_equal(ckp_resolve_mask_filter(NULL, 0, CKP_MASK_AUTO), CKP_MASK_NONE);
    c.self_occlusion[1][2] = CKP_SELF_OCCLUSION_SEVERE; /* the threshold itself is severe */
    assert_int_equal(ckp_resolve_mask_filter(&c, 1, CKP_MASK_AUTO), CKP_MASK_VISIBLE);
    c.self_occlusion[1][2] = nextafterf(CKP_SELF_OCCLUSION_SEVERE, 0.f);
    assert_int_equal(ckp_resolve_mask_filter(&c, 1, CKP_MASK_AUTO), CKP_MASK_NONE);
    const float tau[3] = CKP_SELF_OCCLUSION_TAU;
    assert_true(tau[CKP_SELF_OCCLUSION_POLICY_INDEX] == 0.4f);
    ckpw_free(&f);

    /* the rules, each with a message naming the element */
    expect(with_field(so + 4, 4, 0x7fc00000u, FIX), CKP_E_SCHEMA,
           "config: self_occlusion[0][1] = nan is not a finite value in [0, 1]");
    expect(with_field(so + 12, 4, 0x7f800000u, FIX), CKP_E_SCHEMA,
           "self_occlusion[1][0] = inf is not a finite");
    expect(with_field(so + 8, 4, f32_bits(-0.25f), FIX), CKP_E_SCHEMA,
           "self_occlusion[0][2] = -0.25 is not");
    expect(with_field(so + 20, 4, f32_bits(1.5f), FIX), CKP_E_SCHEMA,
           "self_occlusion[1][2] = 1.5 is not");
    expect(with_field(so + 12, 4, f32_bits(0.5f), FIX), CKP_E_SCHEMA,
           "config: self_occlusion[1][1] = 0 is below self_occlusion[1][0] = 0.5");
    expect(with_field(so + 24, 4, f32_bits(0.1f), FIX), CKP_E_SCHEMA,
           "config: self_occlusion[2][0] beyond n_objects must be 0");
    expect(with_field(so + 31 * 12 + 8, 4, 1, FIX), CKP_E_SCHEMA,
           "self_occlusion[31][2] beyond n_objects");
    expect(with_field(so + 24, 4, 0x7fc00000u, FIX), CKP_E_SCHEMA, "self_occlusion[2][0] beyond");
    /* a lone 1 in slot 0 is valid only at the last threshold (non-decreasing); -0 beyond n_objects
     */
    for (int j = 0; j < 3; ++j)
        assert_int_equal(with_field(so + 4 * (size_t)j, 4, f32_bits(1.0f), FIX),
                         j < 2 ? CKP_E_SCHEMA : CKP_OK);
    assert_int_equal(with_field(so + 30 * 12, 4, 0x80000000u, FIX), CKP_OK);
    /* without fixing the CRCs it is the checksum that fails first */
    expect(with_field(so + 8, 4, f32_bits(0.5f), 0), CKP_E_CHECKSUM, NULL);
}

/* CKP_MASK_AUTO without a model decodes as CKP_MASK_NONE (and needs no seg_logits). */
static void test_decode_mask_auto(void **state)
{
    (void)state;
    enum { N = 8, B = 2, G = 4 };
    float roi[N], seg[2 * G * G];
    int32_t xi[N], yi[N];
    for (int i = 0; i < N; ++i)
        roi[i] = 1.0f, xi[i] = i % G, yi[i] = i / G;
    for (int k = 0; k < 2 * G * G; ++k)
        seg[k] = (k % 3) ? 1.0f : -1.0f;
    ckp_net_outputs net = {roi, NULL, NULL, seg, xi, yi};
    const double box[4] = {10, 20, 40, 40};
    double uv[2 * N], uv_none[2 * N];
    uint8_t valid[N], valid_none[N];
    int32_t nv = -1, nv_none = -1;
    ckp_decode_params p;
    ckp_decode_params_init(&p);
    assert_int_equal(p.mask_filter, CKP_MASK_NONE);
    assert_int_equal(ckp_decode_keypoints(&net, N, B, box, &p, uv_none, valid_none, &nv_none),
                     CKP_OK);
    assert_int_equal(nv_none, N);
    p.mask_filter = CKP_MASK_AUTO;
    assert_int_equal(ckp_decode_keypoints(&net, N, B, box, &p, uv, valid, &nv), CKP_OK);
    assert_int_equal(nv, nv_none);
    assert_memory_equal(valid, valid_none, N);
    assert_memory_equal(uv, uv_none, sizeof uv);
    net.seg_logits = NULL;
    assert_int_equal(ckp_decode_keypoints(&net, N, B, box, &p, uv, valid, &nv), CKP_OK);
    assert_int_equal(nv, N);
    p.mask_filter = CKP_MASK_VISIBLE; /* an explicit filter needs the masks */
    expect(ckp_decode_keypoints(&net, N, B, box, &p, uv, valid, &nv), CKP_E_INVALID_ARG,
           "seg_logits");
    net.seg_logits = seg;
    assert_int_equal(ckp_decode_keypoints(&net, N, B, box, &p, uv, valid, &nv), CKP_OK);
    int want = 0;
    for (int i = 0; i < N; ++i)
        want += seg[yi[i] * G + xi[i]] > 0;
    assert_int_equal(nv, want);
    assert_true(nv < N);
    p.mask_filter = CKP_MASK_AUTO + 1;
    expect(ckp_decode_keypoints(&net, N, B, box, &p, uv, valid, &nv), CKP_E_INVALID_ARG,
           "mask_filter 4");
    p.mask_filter = -1;
    expect(ckp_decode_keypoints(&net, N, B, box, &p, uv, valid, &nv), CKP_E_INVALID_ARG,
           "mask_filter -1");
}

/* ---- W16: schema
 * --------------------------------------------------------------------------------- */
static ckp_status build_with(void (*edit)(ckp__schema *), const char *needle)
{
    ckp_model_config cfg;
    ckpw_small_config(&cfg);
    ckp__schema sc = {0};
    assert_int_equal(ckp__schema_build(&cfg, &sc), CKP_OK);
    edit(&sc);
    ckpw_file f;
    assert_int_equal(ckpw_build(&cfg, sc.items, sc.n, 3, &f), 0);
    ckp_status st = open_mem(&f, f.size, 0);
    expect(st, CKP_E_SCHEMA, needle);
    ckpw_free(&f);
    ckp__schema_free(&sc);
    return st;
}

static void drop_one(ckp__schema *s)
{
    for (int32_t i = 0; i < s->n; ++i)
        if (!strcmp(s->items[i].name, "refine_net.1.pre_graph_module.2.bias")) {
            memmove(&s->items[i], &s->items[i + 1], (size_t)(s->n - i - 1) * sizeof s->items[0]);
            s->n--;
            return;
        }
}
static void add_one(ckp__schema *s)
{
    ckp__tensor_spec t = s->items[0];
    strcpy(t.name, "backbone.extra.weight");
    s->items[s->n - 1] = s->items[s->n - 1]; /* capacity is >= n + 1 (it grows by doubling) */
    if (s->n < s->cap) s->items[s->n++] = t;
}
static void off_by_one(ckp__schema *s)
{
    for (int32_t i = 0; i < s->n; ++i)
        if (!strcmp(s->items[i].name, "up_net.1.1.weight")) s->items[i].dims[1] += 1;
}
static void f16_keypoints(ckp__schema *s) /* geometry stays F32 (FORMAT.md §6) */
{
    for (int32_t i = 0; i < s->n; ++i)
        if (!strcmp(s->items[i].name, "keypoints.mm")) s->items[i].dtype = CKP_DTYPE_F16;
}

static void test_w16_schema(void **state)
{
    (void)state;
    build_with(drop_one, "'refine_net.1.pre_graph_module.2.bias' is missing");
    build_with(add_one, "unexpected tensor 'backbone.extra.weight'");
    build_with(off_by_one,
               "'up_net.1.1.weight': expected F32 [8, 520, 3, 3], found F32 [8, 521, 3, 3]");
    build_with(f16_keypoints, "'keypoints.mm': expected F32 [2, 16, 3], found F16");
}

/* ---- W28: half-precision weights
 * --------------------------------------------------------------------------------- */
/* Independent of lib/weights.c's bit shuffling: the value of a finite half by its definition,
 * (-1)^s · 2^(e-15) · (1 + m/1024), subnormals 2^-14 · m/1024. */
static float half_value(uint16_t h)
{
    int e = (h >> 10) & 0x1f, m = h & 0x3ff;
    double v = e ? ldexp(1024 + m, e - 25) : ldexp(m, -24);
    return (float)((h & 0x8000) ? -v : v);
}

static void all_weights_f16(ckp__schema *s)
{
    for (int32_t i = 0; i < s->n; ++i)
        if (s->items[i].f16_ok) s->items[i].dtype = CKP_DTYPE_F16;
}
static void f16_knn(ckp__schema *s)
{
    for (int32_t i = 0; i < s->n; ++i)
        if (!strcmp(s->items[i].name, "keypoints.knn")) s->items[i].dtype = CKP_DTYPE_F16;
}

static void i32_weight(ckp__schema *s)
{
    for (int32_t i = 0; i < s->n; ++i)
        if (!strcmp(s->items[i].name, "seg_block.weight")) s->items[i].dtype = CKP_DTYPE_I32;
}

static void build_f16(void (*edit)(ckp__schema *), ckpw_file *f)
{
    ckp_model_config cfg;
    ckpw_small_config(&cfg);
    ckp__schema sc = {0};
    assert_int_equal(ckp__schema_build(&cfg, &sc), CKP_OK);
    edit(&sc);
    assert_int_equal(ckpw_build(&cfg, sc.items, sc.n, 5, f), 0);
    ckp__schema_free(&sc);
}

/* Overwrites element k of F16 tensor `name` with the half bits `*(uint16_t *)arg`. */
typedef struct half_poke {
    const char *name;
    uint64_t k;
    uint16_t bits;
} half_poke;
static void poke_half(ckpw_file *f, void *arg)
{
    const half_poke *hp = (const half_poke *)arg;
    for (uint32_t i = 0; i < f->n_tensors; ++i) {
        const unsigned char *r = f->buf + f->dir_offset + 128 * (size_t)i;
        if (strcmp((const char *)r, hp->name) != 0) continue;
        unsigned char *p = f->buf + f->data_offset + get64(r + 104) + 2 * hp->k;
        p[0] = (unsigned char)hp->bits;
        p[1] = (unsigned char)(hp->bits >> 8);
    }
}

static void test_w28_f16_weights(void **state)
{
    (void)state;
    ckpw_file f;
    build_f16(all_weights_f16, &f);
    assert_true(f.size < g_small.size * 6 / 10); /* the weights are nearly all of the file */
    ckp_weights *w = NULL;
    assert_int_equal(ckp_weights_open_memory(f.buf, f.size, CKP_LOAD_CHECK_FINITE, &w), CKP_OK);
    int32_t n_f16 = 0, biggest = -1;
    uint64_t biggest_n = 0;
    for (int32_t i = 0; i < ckp_weights_tensor_count(w); ++i) {
        ckp_tensor_info t;
        assert_int_equal(ckp_weights_tensor(w, i, &t), CKP_OK);
        const float *x = ckp__weights_tensor_f32(w, i);
        const unsigned char *raw = (const unsigned char *)ckp_weights_tensor_data(w, i);
        if (t.dtype == CKP_DTYPE_I32) {
            assert_null(x);
            continue;
        }
        assert_non_null(x);
        if (t.dtype == CKP_DTYPE_F32) { /* keypoints: in place */
            assert_ptr_equal(x, raw);
            continue;
        }
        ++n_f16;
        if (t.nbytes / 2 > biggest_n) biggest_n = t.nbytes / 2, biggest = i;
        for (uint64_t k = 0; k < t.nbytes / 2; ++k) {
            uint16_t h = (uint16_t)(raw[2 * k] | raw[2 * k + 1] << 8);
            float want = half_value(h);
            if (memcmp(&x[k], &want, sizeof want) != 0) /* bit-exact, -0 included */
                fail_msg("'%s'[%llu]: half 0x%04x expanded to %a, want %a", t.name,
                         (unsigned long long)k, h, (double)x[k], (double)want);
        }
    }
    assert_true(n_f16 > 100);
    assert_true(biggest_n >= CKPW_F16_FINITE); /* so every finite half was compared above */
    /* A few values pinned by hand: 1, the extremes of the subnormals and normals, -0. */
    static const struct {
        uint16_t h;
        float v;
    } pins[] = {{0x3C00, 1.0f},     {0xC000, -2.0f},    {0x0001, 0x1p-24f},    {0x03FF, 0x3FFp-24f},
                {0x0400, 0x1p-14f}, {0x7BFF, 65504.0f}, {0x3555, 0x1.554p-2f}, {0x8000, -0.0f}};
    const float *x = ckp__weights_tensor_f32(w, biggest);
    const unsigned char *raw = (const unsigned char *)ckp_weights_tensor_data(w, biggest);
    for (size_t p = 0; p < sizeof pins / sizeof pins[0]; ++p) {
        uint64_t k = 0;
        while (k < biggest_n && (raw[2 * k] | raw[2 * k + 1] << 8) != pins[p].h)
            ++k;
        assert_true(k < biggest_n);
        assert_memory_equal(&x[k], &pins[p].v, sizeof(float));
    }
    ckp_weights_free(w);

    /* Inf and NaN are refused whatever the flags (the expansion reads every value). */
    static const uint16_t bad[] = {0x7C00, 0xFC00, 0x7E00, 0xFFFF, 0x7C01};
    for (size_t b = 0; b < sizeof bad / sizeof bad[0]; ++b) {
        half_poke hp = {"up_net.0.3.weight", 7, bad[b]};
        expect(mutate_file(&f, poke_half, &hp, FIX_ALL, 0), CKP_E_NUMERIC,
               "'up_net.0.3.weight': F16 element 7 is not finite");
        expect(mutate_file(&f, poke_half, &hp, FIX_ALL, CKP_LOAD_CHECK_FINITE), CKP_E_NUMERIC,
               "F16 element 7");
    }
    ckpw_free(&f);

    /* F16 stands in for F32 weights only: not for the I32 k-NN table, nor the keypoints (W16);
     * and a weight of another dtype is told both it may have. */
    build_with(f16_knn, "'keypoints.knn': expected I32 [2, 16, 4], found F16 [2, 16, 4]");
    build_with(i32_weight, "'seg_block.weight': expected F32 or F16 [2, 8, 1, 1], found I32");
}

/* ---- W17: checksums
 * ---------------------------------------------------------------------------------- */
static void test_w17_checksums(void **state)
{
    (void)state;
    size_t off = 30; /* inside file_size: only the CRC catches it */
    expect(mutate(poke, &off, FIX_NONE, 0), CKP_E_CHECKSUM, "header");
    off = rec(5) + 10;
    expect(mutate(poke, &off, FIX_NONE, 0), CKP_E_CHECKSUM, "directory");
    off = (size_t)g_small.config_offset + 380;
    expect(mutate(poke, &off, FIX_NONE, 0), CKP_E_CHECKSUM, "config");
    /* One bit in every tensor, in place. */
    unsigned char *b = g_small.buf;
    for (uint32_t i = 0; i < g_small.n_tensors; ++i) {
        char name[65] = {0};
        memcpy(name, b + rec(i), 64);
        size_t p =
            (size_t)(g_small.data_offset + get64(b + rec(i) + 104) + get64(b + rec(i) + 112) / 2);
        b[p] ^= 0x01;
        ckp_status st = open_mem(&g_small, g_small.size, 0);
        b[p] ^= 0x01;
        if (st != CKP_E_CHECKSUM || !strstr(ckp_last_error_message(), name))
            fail_msg("bit flip in '%s': %s: %s", name, ckp_status_name(st),
                     ckp_last_error_message());
    }
}

/* ---- W18: non-finite weights
 * -------------------------------------------------------------------------- */
static void put_nan(ckpw_file *f, void *arg)
{
    (void)arg;
    unsigned char *r = f->buf + f->dir_offset + 128 * 7;
    put32(f->buf + f->data_offset + get64(r + 104), 0x7fc00000u);
}

static void put_nan_kp(ckpw_file *f, void *arg)
{
    (void)arg;
    for (uint32_t i = 0; i < f->n_tensors; ++i) {
        unsigned char *r = f->buf + f->dir_offset + 128 * (size_t)i;
        if (!strcmp((const char *)r, "keypoints.mm"))
            put32(f->buf + f->data_offset + get64(r + 104) + 8, 0x7f800000u);
    }
}

static void test_w18_nonfinite(void **state)
{
    (void)state;
    assert_int_equal(mutate(put_nan, NULL, FIX_ALL, 0), CKP_OK);
    expect(mutate(put_nan, NULL, FIX_ALL, CKP_LOAD_CHECK_FINITE), CKP_E_NUMERIC, "not finite");
    /* Keypoints are always checked. */
    expect(mutate(put_nan_kp, NULL, FIX_ALL, 0), CKP_E_NUMERIC, "keypoints.mm");
}

/* ---- W19, W20: I/O
 * ------------------------------------------------------------------------------------ */
static void write_file(const char *path, const void *b, size_t n)
{
    FILE *f = fopen(path, "wb");
    assert_non_null(f);
    assert_int_equal(fwrite(b, 1, n, f), n);
    fclose(f);
}

static void test_w19_io(void **state)
{
    (void)state;
    ckp_weights *w = NULL;
    expect(ckp_weights_open_file("/nonexistent/dir/m.ckpw", 0, &w), CKP_E_IO, "No such file");
    expect(ckp_weights_open_file("/tmp", 0, &w), CKP_E_IO, "not a regular file");
    expect(ckp_weights_open_file("/dev/zero", 0, &w), CKP_E_IO, "not a regular file");
    char dir[200];
    tmp_template(dir, sizeof dir, "ckpw_w19");
    assert_non_null(mkdtemp(dir));
    char p[300];
    snprintf(p, sizeof p, "%s/fifo", dir);
    assert_int_equal(mkfifo(p, 0600), 0);
    expect(ckp_weights_open_file(p, 0, &w), CKP_E_IO,
           "not a regular file"); /* and it did not block */
    unlink(p);
    char a[300], b[300];
    snprintf(a, sizeof a, "%s/loop_a", dir);
    snprintf(b, sizeof b, "%s/loop_b", dir);
    assert_int_equal(symlink(b, a), 0);
    assert_int_equal(symlink(a, b), 0);
    expect(ckp_weights_open_file(a, 0, &w), CKP_E_IO, "symbolic links");
    unlink(a);
    unlink(b);
    /* No permission: checked in a child that drops root privileges when run as root. */
    snprintf(p, sizeof p, "%s/noperm.ckpw", dir);
    write_file(p, g_small.buf, g_small.size);
    assert_int_equal(chmod(p, 0), 0);
    pid_t pid = fork();
    if (pid == 0) {
        if (geteuid() == 0 && setuid(65534) != 0) _exit(3);
        ckp_weights *cw = NULL;
        ckp_status st = ckp_weights_open_file(p, 0, &cw);
        _exit(st == CKP_E_IO && strstr(ckp_last_error_message(), "Permission denied") ? 0 : 1);
    }
    int ws = 0;
    assert_int_equal(waitpid(pid, &ws, 0), pid);
    assert_true(WIFEXITED(ws));
    assert_int_equal(WEXITSTATUS(ws), 0);
    unlink(p);
    /* The good file from disk loads. */
    snprintf(p, sizeof p, "%s/good.ckpw", dir);
    write_file(p, g_small.buf, g_small.size);
    assert_int_equal(ckp_weights_open_file(p, 0, &w), CKP_OK);
    ckp_weights_free(w);
    unlink(p);
    rmdir(dir);
}

static int s_wfd = -1;
static void shrink(int fd)
{
    (void)fd; /* read-only: truncate through the test's own writable descriptor */
    assert_int_equal(ftruncate(s_wfd, 4096), 0);
}

static void test_w20_shrinking_file(void **state)
{
    (void)state;
    char path[200];
    tmp_template(path, sizeof path, "ckpw_w20");
    int fd = mkstemp(path);
    assert_true(fd >= 0);
    close(fd);
    write_file(path, g_small.buf, g_small.size);
    /* The hook truncates through its own writable descriptor. */
    int wfd = open(path, O_WRONLY);
    assert_true(wfd >= 0);
    s_wfd = wfd;
    ckp__io_after_stat_hook = shrink;
    ckp_weights *w = NULL;
    ckp_status st = ckp_weights_open_file(path, 0, &w);
    ckp__io_after_stat_hook = NULL;
    close(wfd);
    expect(st, CKP_E_IO, "short read");
    unlink(path);
}

/* ---- W21: every allocation fails once
 * ------------------------------------------------------------------- */
static void test_w21_alloc_failures(void **state)
{
    (void)state;
    int failures = 0;
    for (long k = 0;; ++k) {
        ckp__alloc_count = 0;
        ckp__alloc_fail_after = k;
        ckp_weights *w = NULL;
        ckp_status st = ckp_weights_open_memory(g_small.buf, g_small.size, 0, &w);
        ckp__alloc_fail_after = -1;
        if (st == CKP_OK) {
            ckp_weights_free(w);
            assert_true(k > 0);
            break;
        }
        expect(st, CKP_E_NOMEM, "memory");
        assert_null(w);
        ++failures;
    }
    assert_true(failures >= 4); /* handle, directory, table, data (+ schema) */
}

/* ---- W22: API misuse
 * ------------------------------------------------------------------------------------ */
static void test_w22_misuse(void **state)
{
    (void)state;
    ckp_weights *w = NULL;
    expect(ckp_weights_open_file(NULL, 0, &w), CKP_E_INVALID_ARG, "NULL");
    expect(ckp_weights_open_file("x", 0, NULL), CKP_E_INVALID_ARG, "NULL");
    expect(ckp_weights_open_memory(NULL, 10, 0, &w), CKP_E_INVALID_ARG, "NULL");
    expect(ckp_weights_open_memory(g_small.buf, g_small.size, 0x80, &w), CKP_E_INVALID_ARG,
           "flags");
    ckp_weights_free(NULL);
    ckp_model_free(NULL);
    ckp_context_free(NULL);
    ckp_file_header h;
    expect(ckp_weights_header(NULL, &h), CKP_E_INVALID_ARG, "NULL");
    assert_int_equal(ckp_weights_tensor_count(NULL), 0);
    assert_int_equal(ckp_weights_find(NULL, "x"), -1);
    assert_null(ckp_weights_tensor_data(NULL, 0));
    /* "Loading into a used handle": the API only ever returns fresh handles; a non-NULL *out is
     * overwritten (set to NULL on failure), never freed or reused. */
    w = (ckp_weights *)&h;
    expect(ckp_weights_open_memory(g_small.buf, 3, 0, &w), CKP_E_FORMAT, NULL);
    assert_null(w);
}

/* ---- v1.1 object slots (W23–W27) --------------------------------------------------------- */
/* Slot 0: every decode field set, a name and a discrete symmetry (180° about z, t = 5 mm on z);
 * slot 1: only the RANSAC threshold set, no name, one continuous symmetry about y. */
static void v11_objects(ckp_object_info o[2])
{
    memset(o, 0, 2 * sizeof *o);
    ckpw_object_full(&o[0], CKP_MASK_NONE, "duck");
    o[0].n_sym_discrete = 1;
    const float rz[16] = {-1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1, 5, 0, 0, 0, 1};
    memcpy(o[0].sym_discrete[0], rz, sizeof rz);
    o[1].decode_set = CKP_DECODE_SET_RANSAC_PX;
    o[1].ransac_px = 3.5;
    o[1].n_sym_continuous = 1;
    const float cy[6] = {0, 1, 0, 0, 0, 12.5f};
    memcpy(o[1].sym_continuous[0], cy, sizeof cy);
}

static size_t slot(uint32_t i)
{
    return ckpw_slot_offset(&g_v11, i);
}

static ckp_status v11_field(size_t off, int width, uint64_t value)
{
    return with_field_of(&g_v11, off, width, value, FIX_ALL);
}

/* Grows (or shrinks) the v1.1 config block by `delta` bytes and relabels the minor version:
 * both size fields change and the meta CRC then covers the new extent. */
typedef struct grow_config {
    int delta;
    uint16_t minor;
} grow_config;

static void grow(ckpw_file *f, void *arg)
{
    const grow_config *g = (const grow_config *)arg;
    f->config_size = (uint64_t)((int64_t)f->config_size + g->delta);
    put64(f->buf + 64, f->config_size);
    put32(f->buf + f->config_offset, (uint32_t)f->config_size);
    f->buf[14] = (unsigned char)g->minor;
    f->buf[15] = (unsigned char)(g->minor >> 8);
}

typedef struct name_fill {
    size_t n;
} name_fill;

static void fill_name(ckpw_file *f, void *arg)
{
    unsigned char *nm = f->buf + ckpw_slot_offset(f, 0) + 32;
    memset(nm, 0, 64);
    memset(nm, 'a', ((const name_fill *)arg)->n);
}

/* Slot 0 gets sixteen discrete symmetries: rotations by k·22.5° about z. */
static void sixteen_rotations(ckpw_file *f, void *arg)
{
    (void)arg;
    ckp_object_info o[2];
    v11_objects(o);
    o[0].n_sym_discrete = 16;
    for (int k = 0; k < 16; ++k) {
        const double a = k * 3.14159265358979323846 / 8.0;
        const float m[16] = {(float)cos(a),
                             (float)-sin(a),
                             0,
                             1,
                             (float)sin(a),
                             (float)cos(a),
                             0,
                             2,
                             0,
                             0,
                             1,
                             3,
                             0,
                             0,
                             0,
                             1};
        memcpy(o[0].sym_discrete[k], m, sizeof m);
    }
    ckpw_write_slot(f->buf + ckpw_slot_offset(f, 0), &o[0]);
}

/* The good v1.1 file reads back what was written; a v1.0 file has empty slots. */
static void test_w23_slots_read_back(void **state)
{
    (void)state;
    ckp_object_info want[2], o;
    v11_objects(want);
    ckp_weights *w = NULL;
    assert_int_equal(ckp_weights_open_memory(g_v11.buf, g_v11.size, CKP_LOAD_CHECK_FINITE, &w),
                     CKP_OK);
    ckp_file_header h;
    assert_int_equal(ckp_weights_header(w, &h), CKP_OK);
    assert_int_equal(h.version_minor, 1);
    assert_int_equal(h.config_size, 1024 + 16 + 2 * 1280);
    assert_int_equal(ckp_weights_object(w, 0, &o), CKP_OK);
    assert_int_equal(o.obj_id, 1);
    assert_true(o.diameter_mm == 100.f);
    assert_string_equal(o.name, "duck");
    assert_int_equal(o.decode_set, CKP_DECODE_SET_ALL);
    assert_int_equal(o.cell_centre, 1);
    assert_int_equal(o.mask_filter, CKP_MASK_NONE);
    assert_int_equal(o.ransac_iterations, 1000);
    assert_true(o.ransac_px == 5.0 && o.ransac_confidence == 0.995);
    assert_int_equal(o.n_sym_discrete, 1);
    assert_memory_equal(o.sym_discrete[0], want[0].sym_discrete[0], sizeof o.sym_discrete[0]);
    assert_int_equal(o.n_sym_continuous, 0);
    assert_int_equal(ckp_weights_object(w, 1, &o), CKP_OK);
    assert_int_equal(o.obj_id, 5);
    assert_string_equal(o.name, "");
    assert_int_equal(o.decode_set, CKP_DECODE_SET_RANSAC_PX);
    assert_true(o.ransac_px == 3.5);
    assert_int_equal(o.cell_centre + o.mask_filter + o.ransac_iterations, 0);
    assert_int_equal(o.n_sym_continuous, 1);
    assert_memory_equal(o.sym_continuous[0], want[1].sym_continuous[0], sizeof o.sym_continuous[0]);
    expect(ckp_weights_object(w, 2, &o), CKP_E_INVALID_ARG, "object slot 2 is not in 0..1");
    expect(ckp_weights_object(w, -1, &o), CKP_E_INVALID_ARG, "object slot -1");
    expect(ckp_weights_object(NULL, 0, &o), CKP_E_INVALID_ARG, "NULL");
    expect(ckp_weights_object(w, 0, NULL), CKP_E_INVALID_ARG, "NULL");
    ckp_weights_free(w);
    /* v1.0: the slots are empty, obj_id and diameter come from the config */
    assert_int_equal(ckp_weights_open_memory(g_small.buf, g_small.size, 0, &w), CKP_OK);
    assert_int_equal(ckp_weights_object(w, 1, &o), CKP_OK);
    assert_int_equal(o.obj_id, 5);
    assert_true(o.diameter_mm == 50.f);
    assert_int_equal(o.decode_set, 0);
    assert_string_equal(o.name, "");
    assert_int_equal(o.n_sym_discrete + o.n_sym_continuous, 0);
    ckp_weights_free(w);
}

/* W23: the slot header and the block size. */
static void test_w23_slot_header(void **state)
{
    (void)state;
    const size_t sh = (size_t)g_v11.config_offset + 1024;
    expect(v11_field(sh, 4, 1279), CKP_E_SCHEMA, "slot_size 1279, expected 1280 for v1.1");
    expect(v11_field(sh, 4, 0), CKP_E_SCHEMA, "slot_size 0");
    expect(v11_field(sh + 4, 4, 1), CKP_E_SCHEMA, "n_slots 1, expected n_objects = 2");
    expect(v11_field(sh + 4, 4, 3), CKP_E_SCHEMA, "n_slots 3");
    expect(v11_field(sh + 4, 4, 0xFFFFFFFFu), CKP_E_SCHEMA, "n_slots 4294967295");
    for (size_t i = 8; i < 16; ++i) {
        size_t off = sh + i;
        expect(mutate_file(&g_v11, poke, &off, FIX_ALL, 0), CKP_E_SCHEMA,
               "reserved bytes [1032, 1040) are not zero");
    }
    /* config_size 8 bytes beyond 1040 + 2·1280 (data_offset unchanged by the alignment): v1.1
     * wants it exact, a later minor accepts the extra bytes. */
    grow_config g = {8, 1};
    expect(mutate_file(&g_v11, grow, &g, FIX_ALL, 0), CKP_E_SCHEMA,
           "config: 3608 bytes, expected 3600 for 2 slots of 1280 bytes");
    g.minor = 2;
    assert_int_equal(mutate_file(&g_v11, grow, &g, FIX_ALL, 0), CKP_OK);
}

/* W24: the decoding fields of a slot. */
static void test_w24_decode_fields(void **state)
{
    (void)state;
    const size_t s0 = slot(0), s1 = slot(1);
    expect(v11_field(s0, 4, 0x3f), CKP_E_SCHEMA,
           "object slot 0: decode_set 0x3f has unknown bits (known: 0x1f)");
    expect(v11_field(s0, 4, 0x80000000u), CKP_E_SCHEMA, "unknown bits");
    expect(v11_field(s0 + 4, 4, 3), CKP_E_SCHEMA, "object slot 0: cell_mode 3");
    expect(v11_field(s0 + 8, 4, 4), CKP_E_SCHEMA, "object slot 0: mask_filter 4");
    expect(v11_field(s0 + 12, 4, 0), CKP_E_SCHEMA, "ransac_iterations 0 is not in 1..1000000");
    expect(v11_field(s0 + 12, 4, 1000001), CKP_E_SCHEMA, "ransac_iterations 1000001");
    assert_int_equal(v11_field(s0 + 12, 4, 1000000), CKP_OK);
    assert_int_equal(v11_field(s0 + 12, 4, 1), CKP_OK);
    const double bad_px[] = {0.0, -1.0, 1000.5, NAN, INFINITY};
    for (size_t i = 0; i < sizeof bad_px / sizeof bad_px[0]; ++i)
        expect(v11_field(s0 + 16, 8, f64_bits(bad_px[i])), CKP_E_SCHEMA, "ransac_px");
    assert_int_equal(v11_field(s0 + 16, 8, f64_bits(1000.0)), CKP_OK);
    const double bad_conf[] = {0.0, 1.0, -0.5, NAN};
    for (size_t i = 0; i < sizeof bad_conf / sizeof bad_conf[0]; ++i)
        expect(v11_field(s0 + 24, 8, f64_bits(bad_conf[i])), CKP_E_SCHEMA, "ransac_confidence");
    /* a field whose decode_set bit is clear must be 0 (slot 1 sets only ransac_px) */
    expect(v11_field(s1 + 4, 4, 1), CKP_E_SCHEMA, "object slot 1: cell_mode 1");
    expect(v11_field(s1 + 8, 4, 3), CKP_E_SCHEMA, "object slot 1: mask_filter 3");
    expect(v11_field(s1 + 12, 4, 150), CKP_E_SCHEMA, "object slot 1: ransac_iterations 150");
    expect(v11_field(s1 + 24, 8, f64_bits(0.99)), CKP_E_SCHEMA,
           "object slot 1: ransac_confidence 0.99");
    expect(v11_field(s1, 4, 0), CKP_E_SCHEMA, "object slot 1: ransac_px 3.5");
    /* the reserved bytes of a slot */
    const size_t reserved[] = {s0 + 104, s0 + 111, s1 + 1208, s1 + 1279};
    for (size_t i = 0; i < sizeof reserved / sizeof reserved[0]; ++i) {
        size_t off = reserved[i];
        expect(mutate_file(&g_v11, poke, &off, FIX_ALL, 0), CKP_E_SCHEMA,
               "reserved bytes are not zero");
    }
}

/* W25: the object name. */
static void test_w25_name(void **state)
{
    (void)state;
    const size_t nm = slot(0) + 32;
    expect(v11_field(nm + 2, 2, 0x0a), CKP_E_SCHEMA, "outside printable ASCII"); /* "du\n" */
    expect(v11_field(nm, 4, 0x7f6b6375), CKP_E_SCHEMA,                           /* "uck\x7f" */
           "object slot 0: name \"uck");
    expect(v11_field(nm + 4, 4, 0xe9), CKP_E_SCHEMA, "outside printable ASCII");
    expect(v11_field(nm + 20, 2, 0x41), CKP_E_SCHEMA, "name: bytes after its NUL are not zero");
    /* 63 characters fit, 64 do not */
    name_fill nf = {63};
    assert_int_equal(mutate_file(&g_v11, fill_name, &nf, FIX_ALL, 0), CKP_OK);
    nf.n = 64;
    expect(mutate_file(&g_v11, fill_name, &nf, FIX_ALL, 0), CKP_E_SCHEMA,
           "object slot 0: name is not NUL-terminated within 64 bytes");
}

/* W26: discrete symmetries (BOP 4×4 [R t; 0 0 0 1]). */
static void test_w26_sym_discrete(void **state)
{
    (void)state;
    const size_t s0 = slot(0), e0 = s0 + 112, e1 = s0 + 112 + 64;
    expect(v11_field(s0 + 96, 4, 17), CKP_E_SCHEMA, "n_symmetries_discrete 17 exceeds 16");
    expect(v11_field(s0 + 96, 4, 0), CKP_E_SCHEMA,
           "symmetries_discrete[0] beyond the count is not 0");
    expect(v11_field(s0 + 96, 4, 2), CKP_E_SCHEMA,
           "symmetries_discrete[1]: the last row is not 0 0 0 1");
    expect(v11_field(e1 + 8, 4, f32_bits(1.f)), CKP_E_SCHEMA,
           "symmetries_discrete[1] beyond the count is not 0");
    expect(v11_field(e0 + 4 * 5, 4, f32_bits(NAN)), CKP_E_SCHEMA,
           "object slot 0: symmetries_discrete[0][5] is not finite");
    expect(v11_field(e0 + 4 * 15, 4, f32_bits(2.f)), CKP_E_SCHEMA, "the last row is not 0 0 0 1");
    expect(v11_field(e0 + 4 * 12, 4, f32_bits(1e-6f)), CKP_E_SCHEMA, "the last row");
    expect(v11_field(e0, 4, f32_bits(-1.01f)), CKP_E_SCHEMA, "R is not orthonormal (R R^T [0][0]");
    expect(v11_field(e0 + 4, 4, f32_bits(0.1f)), CKP_E_SCHEMA, "R is not orthonormal");
    /* within the tolerance: R[0][0] = -1.0004 gives (R Rᵀ)[0][0] − 1 ≈ 8e-4 */
    assert_int_equal(v11_field(e0, 4, f32_bits(-1.0004f)), CKP_OK);
    /* a reflection: diag(-1, -1, -1) is orthonormal with det −1 */
    expect(v11_field(e0 + 4 * 10, 4, f32_bits(-1.f)), CKP_E_SCHEMA, "det R = -1 is not +1");
    expect(v11_field(e0 + 4 * 3, 4, f32_bits(10001.f)), CKP_E_SCHEMA,
           "translation 10001 mm is beyond 10000");
    expect(v11_field(e0 + 4 * 11, 4, f32_bits(-1e30f)), CKP_E_SCHEMA, "translation");
    assert_int_equal(v11_field(e0 + 4 * 11, 4, f32_bits(-10000.f)), CKP_OK);
    /* sixteen proper rotations are accepted */
    assert_int_equal(mutate_file(&g_v11, sixteen_rotations, NULL, FIX_ALL, 0), CKP_OK);
}

/* W27: continuous symmetries (BOP axis + offset). */
static void test_w27_sym_continuous(void **state)
{
    (void)state;
    const size_t s1 = slot(1), e0 = s1 + 1136, e1 = s1 + 1136 + 24;
    expect(v11_field(s1 + 100, 4, 4), CKP_E_SCHEMA, "n_symmetries_continuous 4 exceeds 3");
    expect(v11_field(s1 + 100, 4, 0), CKP_E_SCHEMA,
           "object slot 1: symmetries_continuous[0] beyond the count is not 0");
    expect(v11_field(s1 + 100, 4, 2), CKP_E_SCHEMA,
           "symmetries_continuous[1]: |axis| = 0 is not 1");
    expect(v11_field(e1 + 20, 4, f32_bits(1.f)), CKP_E_SCHEMA,
           "symmetries_continuous[1] beyond the count is not 0");
    expect(v11_field(e0 + 4, 4, f32_bits(1.01f)), CKP_E_SCHEMA, "|axis| = 1.01 is not 1");
    expect(v11_field(e0 + 4, 4, f32_bits(-INFINITY)), CKP_E_SCHEMA,
           "symmetries_continuous[0][1] is not finite");
    expect(v11_field(e0 + 20, 4, f32_bits(NAN)), CKP_E_SCHEMA,
           "symmetries_continuous[0][5] is not finite");
    expect(v11_field(e0 + 12, 4, f32_bits(-10001.f)), CKP_E_SCHEMA,
           "offset -10001 mm is beyond 10000");
    assert_int_equal(v11_field(e0 + 4, 4, f32_bits(-1.f)),
                     CKP_OK); /* the axis may point either way */
    assert_int_equal(v11_field(e0 + 4, 4, f32_bits(1.0009f)), CKP_OK);
}

static int setup(void **state)
{
    (void)state;
    ckp_model_config cfg;
    ckpw_small_config(&cfg);
    /* Keep freed 40 MB blocks in the heap: the tests parse the fixture hundreds of times and
     * would otherwise spend most of their time in mmap/munmap page faults. */
    mallopt(M_MMAP_THRESHOLD, 512 * 1024 * 1024);
    mallopt(M_TRIM_THRESHOLD, 1024 * 1024 * 1024);
    if (ckpw_build(&cfg, NULL, 0, 1, &g_small) != 0) return -1;
    ckp_object_info objs[2];
    v11_objects(objs);
    return ckpw_build_v11(&cfg, NULL, 0, 1, objs, &g_v11);
}

static int teardown(void **state)
{
    (void)state;
    ckpw_free(&g_small);
    ckpw_free(&g_v11);
    return 0;
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_good_file),
        cmocka_unit_test(test_w1_too_small),
        cmocka_unit_test(test_w2_truncation_exhaustive),
        cmocka_unit_test(test_w3_magic),
        cmocka_unit_test(test_w4_version),
        cmocka_unit_test(test_w5_file_size),
        cmocka_unit_test(test_w6_sizes),
        cmocka_unit_test(test_w7_n_tensors),
        cmocka_unit_test(test_w8_alignment),
        cmocka_unit_test(test_w9_reserved_and_padding),
        cmocka_unit_test(test_w10_names),
        cmocka_unit_test(test_w11_dims),
        cmocka_unit_test(test_w12_dtype),
        cmocka_unit_test(test_w13_offsets),
        cmocka_unit_test(test_w14_data_limit),
        cmocka_unit_test(test_w15_config),
        cmocka_unit_test(test_w15_backbone_width),
        cmocka_unit_test(test_w15_self_occlusion),
        cmocka_unit_test(test_decode_mask_auto),
        cmocka_unit_test(test_w16_schema),
        cmocka_unit_test(test_w17_checksums),
        cmocka_unit_test(test_w18_nonfinite),
        cmocka_unit_test(test_w19_io),
        cmocka_unit_test(test_w20_shrinking_file),
        cmocka_unit_test(test_w21_alloc_failures),
        cmocka_unit_test(test_w22_misuse),
        cmocka_unit_test(test_w23_slots_read_back),
        cmocka_unit_test(test_w23_slot_header),
        cmocka_unit_test(test_w24_decode_fields),
        cmocka_unit_test(test_w25_name),
        cmocka_unit_test(test_w26_sym_discrete),
        cmocka_unit_test(test_w27_sym_continuous),
        cmocka_unit_test(test_w28_f16_weights),
    };
    return cmocka_run_group_tests_name("weights", tests, setup, teardown);
}
