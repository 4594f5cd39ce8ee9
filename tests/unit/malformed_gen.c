/* malformed_gen.c — see malformed_gen.h. */
#define _POSIX_C_SOURCE 200809L
#include "malformed_gen.h"

#include <math.h>
#include <png.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "ckpw_builder.h"

/* ============================================================================================
 * Weights
 * ============================================================================================ */
typedef struct wctx {
    ckpw_file f;             /* the base file, mutated in place */
    unsigned char *pristine; /* copy of the base file's bytes [0, data_offset) */
    size_t cap;              /* allocation of f.buf (base size + slack for trailing junk) */
    mf_sink sink;
    void *ctx;
    long n;
    char name[160];
} wctx;

static int emit(wctx *w, size_t size, uint32_t flags, long fail_alloc, int copy, ckp_status expect)
{
    mf_case c = {w->name, w->f.buf, size, flags, fail_alloc, copy, expect, 0};
    w->sink(w->ctx, &c);
    w->n++;
    return c.past_last;
}

/* restores the header/directory/config (every mutation outside the data section) */
static void restore_meta(wctx *w)
{
    memcpy(w->f.buf, w->pristine, (size_t)w->f.data_offset);
}

static uint64_t getw(const unsigned char *p, int width)
{
    return width == 2 ? (uint64_t)(p[0] | p[1] << 8) : width == 4 ? get32(p) : get64(p);
}
static void putw(unsigned char *p, int width, uint64_t v)
{
    if (width == 2)
        p[0] = (unsigned char)v, p[1] = (unsigned char)(v >> 8);
    else if (width == 4)
        put32(p, (uint32_t)v);
    else
        put64(p, v);
}

/* The header rules of FORMAT.md §8 steps 1–3 on a header whose CRC is right (the oracle). */
static ckp_status expect_header(const unsigned char *h, uint64_t real)
{
    uint32_t tag = get32(h + 8);
    if (tag != 0x01020304u) return CKP_E_FORMAT;
    uint32_t major = (uint32_t)getw(h + 12, 2);
    if (major == 0 || major > 1) return CKP_E_VERSION;
    uint32_t hs = get32(h + 16), a = get32(h + 20), n = get32(h + 32), flags = get32(h + 36);
    uint64_t fs = get64(h + 24), doff = get64(h + 40), dsz = get64(h + 48), coff = get64(h + 56),
             csz = get64(h + 64), daoff = get64(h + 72), dasz = get64(h + 80);
    if (hs != 128) return CKP_E_FORMAT;
    if (a < 64 || a > 4096 || (a & (a - 1))) return CKP_E_FORMAT;
    if (flags) return CKP_E_FORMAT;
    for (int i = 92; i < 124; ++i)
        if (h[i]) return CKP_E_FORMAT;
    if (n == 0) return CKP_E_FORMAT;
    if (n > 1024) return CKP_E_LIMIT;
    if (csz > 65536) return CKP_E_FORMAT;
    if (dasz > (1ull << 30)) return CKP_E_LIMIT;
    if (doff != 128) return CKP_E_FORMAT;
    if (dsz != 128ull * n) return CKP_E_FORMAT;
    if (coff != doff + dsz) return CKP_E_FORMAT;
    if (csz < 1024) return CKP_E_FORMAT;
    uint64_t end = coff + csz;
    if (daoff != (end + a - 1) / a * a) return CKP_E_FORMAT;
    if (fs != real) return CKP_E_FORMAT;
    if (daoff > real || dasz != real - daoff) return CKP_E_FORMAT;
    return CKP_OK;
}

static const uint64_t k_vals[8] = {0, 1, 0, 0, 1ull << 31, 1ull << 32, 1ull << 63, ~0ull};

/* {0, 1, max−1, max, 2^31, 2^32, 2^63, 2^64−1} restricted to the field width, deduplicated. */
static int field_values(int width, uint64_t *out)
{
    const uint64_t max = width == 8 ? ~0ull : (1ull << (8 * width)) - 1;
    int k = 0;
    uint64_t v[8];
    memcpy(v, k_vals, sizeof v);
    v[2] = max - 1;
    v[3] = max;
    for (int i = 0; i < 8; ++i) {
        if (v[i] > max) continue;
        int dup = 0;
        for (int j = 0; j < k; ++j)
            dup |= out[j] == v[i];
        if (!dup) out[k++] = v[i];
    }
    return k;
}

typedef struct field {
    const char *name;
    size_t off;
    int width;
} field;

static const field k_hdr_fields[] = {
    {"endian_tag", 8, 4},   {"version_major", 12, 2}, {"version_minor", 14, 2},
    {"header_size", 16, 4}, {"alignment", 20, 4},     {"file_size", 24, 8},
    {"n_tensors", 32, 4},   {"flags", 36, 4},         {"dir_offset", 40, 8},
    {"dir_size", 48, 8},    {"config_offset", 56, 8}, {"config_size", 64, 8},
    {"data_offset", 72, 8}, {"data_size", 80, 8},     {"meta_crc32c", 88, 4},
    {"reserved", 92, 4},    {"reserved+28", 120, 4},  {"header_crc32c", 124, 4},
};

static const field k_rec_fields[] = {
    {"dtype", 64, 4},   {"ndim", 68, 4},      {"dims0", 72, 8},   {"dims1", 80, 8},
    {"dims2", 88, 8},   {"dims3", 96, 8},     {"offset", 104, 8}, {"nbytes", 112, 8},
    {"crc32c", 120, 4}, {"reserved", 124, 4},
};

/* Header field set to v; crc_fix: recompute the header CRC. */
static void hdr_case(wctx *w, const field *fd, uint64_t v, int crc_fix)
{
    unsigned char *h = w->f.buf;
    if (getw(h + fd->off, fd->width) == v) return; /* not a mutation */
    if (crc_fix && fd->off == 124) return;         /* fixing the CRC would undo it */
    putw(h + fd->off, fd->width, v);
    ckp_status e;
    uint32_t tag = get32(h + 8), major = (uint32_t)getw(h + 12, 2);
    if (tag != 0x01020304u)
        e = CKP_E_FORMAT;
    else if (major == 0 || major > 1)
        e = CKP_E_VERSION;
    else if (!crc_fix)
        e = CKP_E_CHECKSUM; /* step 2 */
    else {
        ckpw_fix_header_crc(&w->f);
        e = expect_header(h, w->f.size);
        if (e == CKP_OK && fd->off == 88) e = CKP_E_CHECKSUM; /* the meta CRC field itself */
        if (e == CKP_OK && fd->off == 20) e = CKP_E_FORMAT; /* records not aligned / tiled to it */
        /* a minor >= 1 promises the object slots, which a v1.0 layout lacks (step 6) */
        if (e == CKP_OK && fd->off == 14 && getw(h + 14, 2) != 0 && w->f.version_minor == 0)
            e = CKP_E_SCHEMA;
    }
    snprintf(w->name, sizeof w->name, "hdr.%s=0x%llx%s", fd->name, (unsigned long long)v,
             crc_fix ? " crc-fixed" : "");
    emit(w, w->f.size, 0, -1, 0, e);
    restore_meta(w);
}

static unsigned char *rec(wctx *w, uint32_t i)
{
    return w->f.buf + w->f.dir_offset + 128 * (size_t)i;
}

static void fix_meta_hdr(wctx *w)
{
    ckpw_fix_meta_crc(&w->f);
    ckpw_fix_header_crc(&w->f);
}

static void rec_case(wctx *w, uint32_t i, const field *fd, uint64_t v, int crc_fix)
{
    unsigned char *r = rec(w, i);
    uint64_t old = getw(r + fd->off, fd->width);
    if (old == v) return;
    uint32_t dt = get32(r + 64);
    putw(r + fd->off, fd->width, v);
    ckp_status e = CKP_E_CHECKSUM; /* step 4: meta CRC */
    if (crc_fix) {
        fix_meta_hdr(w);
        e = CKP_E_FORMAT; /* step 5: every record rule */
        if (fd->off == 64 && (v == 1 || v == 3) && (dt == 1 || dt == 3))
            e = CKP_E_SCHEMA;                   /* same size */
        if (fd->off == 120) e = CKP_E_CHECKSUM; /* step 7: the tensor CRC */
    }
    snprintf(w->name, sizeof w->name, "rec[%u].%s=0x%llx%s", i, fd->name, (unsigned long long)v,
             crc_fix ? " crc-fixed" : "");
    emit(w, w->f.size, 0, -1, 0, e);
    restore_meta(w);
}

/* Config u32 field at config offset `off` := v; crc-fixed cases expect SCHEMA unless valid. */
static void cfg_case(wctx *w, const char *nm, size_t off, uint32_t v, int crc_fix,
                     ckp_status fixed_expect)
{
    unsigned char *c = w->f.buf + w->f.config_offset + off;
    if (get32(c) == v) return;
    put32(c, v);
    if (crc_fix) fix_meta_hdr(w);
    snprintf(w->name, sizeof w->name, "cfg.%s=0x%x%s", nm, v, crc_fix ? " crc-fixed" : "");
    emit(w, w->f.size, 0, -1, 0, crc_fix ? fixed_expect : CKP_E_CHECKSUM);
    restore_meta(w);
}

/* Two config u32 fields set together (CRCs fixed): expects SCHEMA. */
static void cfg_pair_case(wctx *w, const char *nm1, size_t off1, uint32_t v1, const char *nm2,
                          size_t off2, uint32_t v2)
{
    unsigned char *c = w->f.buf + w->f.config_offset;
    put32(c + off1, v1);
    put32(c + off2, v2);
    fix_meta_hdr(w);
    snprintf(w->name, sizeof w->name, "cfg.%s=0x%x cfg.%s=0x%x crc-fixed", nm1, v1, nm2, v2);
    emit(w, w->f.size, 0, -1, 0, CKP_E_SCHEMA);
    restore_meta(w);
}

static void cfg_f32_case(wctx *w, const char *nm, size_t off, float v)
{
    uint32_t u;
    memcpy(&u, &v, 4);
    cfg_case(w, nm, off, u, 1, CKP_E_SCHEMA);
}

/* A raw buffer case (W3-style foreign files): written over the head of the base buffer. */
static void raw_case(wctx *w, const char *nm, const void *bytes, size_t n, size_t size,
                     ckp_status e)
{
    memcpy(w->f.buf, bytes, n);
    snprintf(w->name, sizeof w->name, "%s", nm);
    emit(w, size, 0, -1, 1, e);
    restore_meta(w);
}

static int32_t find_tensor(wctx *w, const char *name)
{
    for (uint32_t i = 0; i < w->f.n_tensors; ++i)
        if (strcmp((const char *)rec(w, i), name) == 0) return (int32_t)i;
    return -1;
}

/* One byte of tensor data changed (CRC kept or fixed), reverted afterwards. */
static void data_case(wctx *w, const char *nm, uint32_t ti, uint64_t at, const void *bytes,
                      size_t n, int fix, uint32_t flags, ckp_status e)
{
    unsigned char *p = w->f.buf + w->f.data_offset + get64(rec(w, ti) + 104) + at;
    unsigned char save[8];
    memcpy(save, p, n);
    memcpy(p, bytes, n);
    if (fix) {
        unsigned char *r = rec(w, ti);
        put32(r + 120,
              ckp_crc32c(0, w->f.buf + w->f.data_offset + get64(r + 104), (size_t)get64(r + 112)));
        fix_meta_hdr(w);
    }
    snprintf(w->name, sizeof w->name, "%s", nm);
    emit(w, w->f.size, flags, -1, 0, e);
    memcpy(p, save, n);
    restore_meta(w);
}

/* ---- v1.1 object slots (W23–W27): a second base file in the v1.1 layout --------------------
 * Slot 0 recommends every decoding setting, is named "duck" and has one discrete symmetry;
 * slot 1 recommends nothing and has one continuous symmetry. Each field of both slots (and of
 * the slot header) is swept over boundary values; the expected code follows from FORMAT.md
 * §4.1 field by field (SCHEMA for a crc-fixed invalid value, CHECKSUM without the fix). */
static const float k_sym_d[16] = {-1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1, 5, 0, 0, 0, 1};
static const float k_sym_c[6] = {0, 1, 0, 0, 0, 12.5f};

static void slot_objects(ckp_object_info o[2])
{
    memset(o, 0, 2 * sizeof *o);
    ckpw_object_full(&o[0], CKP_MASK_NONE, "duck");
    o[0].n_sym_discrete = 1;
    memcpy(o[0].sym_discrete[0], k_sym_d, sizeof k_sym_d);
    o[1].n_sym_continuous = 1;
    memcpy(o[1].sym_continuous[0], k_sym_c, sizeof k_sym_c);
}

/* Sets `width` bytes at absolute offset `at` (u32 / u8 / raw f32 / f64 bits), emits without and
 * with the CRCs fixed, restores. */
static void slot_case(wctx *w, const char *nm, size_t at, int width, uint64_t v, int valid)
{
    unsigned char *p = w->f.buf + at;
    unsigned char save[8];
    memcpy(save, p, (size_t)width);
    for (int i = 0; i < width; ++i)
        p[i] = (unsigned char)(v >> (8 * i));
    if (memcmp(save, p, (size_t)width) == 0) return;
    for (int fix = 0; fix <= 1; ++fix) {
        if (fix) fix_meta_hdr(w);
        snprintf(w->name, sizeof w->name, "v1.1 %s=0x%llx%s", nm, (unsigned long long)v,
                 fix ? " crc-fixed" : "");
        emit(w, w->f.size, 0, -1, 0, !fix ? CKP_E_CHECKSUM : valid ? CKP_OK : CKP_E_SCHEMA);
    }
    restore_meta(w);
}

static void slot_sweep(wctx *w)
{
    const size_t head = (size_t)w->f.config_offset + 1024;
    static const uint32_t u32s[] = {0,    1,    2,       3,       4,        5,           0x1d,
                                    0x1f, 0x20, 1000000, 1000001, 1u << 31, 0xFFFFFFFFu, 1280};
    const size_t nu = sizeof u32s / sizeof u32s[0];
    char nm[96];
    for (size_t j = 0; j < nu; ++j) {
        const uint32_t v = u32s[j];
        slot_case(w, "slot_size", head, 4, v, v == 1280);
        slot_case(w, "n_slots", head + 4, 4, v, v == 2);
    }
    for (size_t b = 8; b < 16; ++b) {
        snprintf(nm, sizeof nm, "slot header reserved[%zu]", b - 8);
        slot_case(w, nm, head + b, 1, 0x80, 0);
    }
    for (uint32_t s = 0; s < 2; ++s) {
        const size_t at = ckpw_slot_offset(&w->f, s);
        const int full = s == 0; /* slot 0: every setting present and non-zero but mask 0 */
        for (size_t j = 0; j < nu; ++j) {
            const uint32_t v = u32s[j];
            /* decode_set: no unknown bits; slot 0's non-zero fields (cell, iterations, px,
             * confidence) need theirs; slot 1's zero iterations / px / confidence forbid theirs */
            const int ds_ok = !(v & ~0x1fu) && (full ? (v & 0x1du) == 0x1du : !(v & 0x1cu));
            snprintf(nm, sizeof nm, "slot[%u].decode_set", s);
            slot_case(w, nm, at, 4, v, ds_ok);
            snprintf(nm, sizeof nm, "slot[%u].cell_mode", s);
            slot_case(w, nm, at + 4, 4, v, full ? v <= 2 : v == 0);
            snprintf(nm, sizeof nm, "slot[%u].mask_filter", s);
            slot_case(w, nm, at + 8, 4, v, full ? v <= 3 : v == 0);
            snprintf(nm, sizeof nm, "slot[%u].ransac_iterations", s);
            slot_case(w, nm, at + 12, 4, v, full ? v >= 1 && v <= 1000000 : v == 0);
            snprintf(nm, sizeof nm, "slot[%u].n_symmetries_discrete", s);
            slot_case(w, nm, at + 96, 4, v, v == (full ? 1u : 0u));
            snprintf(nm, sizeof nm, "slot[%u].n_symmetries_continuous", s);
            slot_case(w, nm, at + 100, 4, v, v == (full ? 0u : 1u));
        }
        static const double dv[] = {0.0,    -0.0,      1e-300, 0.5,      0.995,     1.0, 5.0,
                                    1000.0, 1000.0001, -1.0,   INFINITY, -INFINITY, NAN};
        for (size_t j = 0; j < sizeof dv / sizeof dv[0]; ++j) {
            const double v = dv[j];
            snprintf(nm, sizeof nm, "slot[%u].ransac_px", s);
            slot_case(w, nm, at + 16, 8, f64_bits(v),
                      full ? isfinite(v) && v > 0.0 && v <= 1000.0 : v == 0.0);
            snprintf(nm, sizeof nm, "slot[%u].ransac_confidence", s);
            slot_case(w, nm, at + 24, 8, f64_bits(v),
                      full ? isfinite(v) && v > 0.0 && v < 1.0 : v == 0.0);
        }
        /* the name ("duck" in slot 0, "" in slot 1): one byte at a time */
        const size_t len = full ? 4 : 0;
        static const uint8_t bytes[] = {0x00, 0x09, 0x1f, 0x20, 0x41, 0x7e, 0x7f, 0x80, 0xff};
        const size_t pos[] = {0, 1, 3, 4, 5, 62, 63};
        for (size_t k = 0; k < sizeof pos / sizeof pos[0]; ++k)
            for (size_t j = 0; j < sizeof bytes / sizeof bytes[0]; ++j) {
                const size_t i = pos[k];
                const uint8_t b = bytes[j];
                const int printable = b >= 0x20 && b <= 0x7e;
                int ok;
                if (i < len) /* inside the name: NUL cuts it (junk after, unless last) */
                    ok = b ? printable : i == len - 1;
                else if (i == len) /* its NUL: a printable byte lengthens it */
                    ok = !b || (printable && len + 1 <= 63);
                else /* after its NUL */
                    ok = !b;
                snprintf(nm, sizeof nm, "slot[%u].name[%zu]", s, i);
                slot_case(w, nm, at + 32 + i, 1, b, ok);
            }
        const size_t reserved[] = {104, 111, 1208, 1243, 1279};
        for (size_t k = 0; k < sizeof reserved / sizeof reserved[0]; ++k) {
            snprintf(nm, sizeof nm, "slot[%u].reserved@%zu", s, reserved[k]);
            slot_case(w, nm, at + reserved[k], 1, 0x01, 0);
        }
        /* unused symmetry entries must stay 0 */
        snprintf(nm, sizeof nm, "slot[%u].symmetries_discrete[%d][0]", s, full ? 1 : 0);
        slot_case(w, nm, at + 112 + (full ? 64 : 0), 4, f32_bits(1.f), 0);
        snprintf(nm, sizeof nm, "slot[%u].symmetries_continuous[%d][2]", s, full ? 1 : 0);
        slot_case(w, nm, at + 1136 + (full ? 24 : 0) + 8, 4, f32_bits(1.f), 0);
    }
    /* the used discrete symmetry of slot 0, entry by entry: [R t; 0 0 0 1] with R = diag(-1,-1,1) */
    const size_t d0 = ckpw_slot_offset(&w->f, 0) + 112;
    for (int i = 0; i < 16; ++i) {
        const float o = k_sym_d[i];
        const int last_row = i >= 12, trans = i % 4 == 3 && !last_row;
        char base[64];
        snprintf(base, sizeof base, "slot[0].symmetries_discrete[0][%d]", i);
        slot_case(w, base, d0 + 4 * (size_t)i, 4, f32_bits(NAN), 0);
        slot_case(w, base, d0 + 4 * (size_t)i, 4, f32_bits(INFINITY), 0);
        if (trans) {
            slot_case(w, base, d0 + 4 * (size_t)i, 4, f32_bits(10000.f), 1);
            slot_case(w, base, d0 + 4 * (size_t)i, 4, f32_bits(-10000.f), 1);
            slot_case(w, base, d0 + 4 * (size_t)i, 4, f32_bits(10001.f), 0);
        } else if (last_row) {
            slot_case(w, base, d0 + 4 * (size_t)i, 4, f32_bits(o + 1e-6f), 0);
        } else { /* R: within 4e-4 stays proper, 0.01 off is not orthonormal, a sign flip of a
                  * diagonal entry a reflection (or worse) */
            slot_case(w, base, d0 + 4 * (size_t)i, 4, f32_bits(o + 4e-4f), 1);
            slot_case(w, base, d0 + 4 * (size_t)i, 4, f32_bits(o - 4e-4f), 1);
            slot_case(w, base, d0 + 4 * (size_t)i, 4, f32_bits(o + 0.01f), 0);
            if (o != 0.f) slot_case(w, base, d0 + 4 * (size_t)i, 4, f32_bits(-o), 0);
        }
    }
    /* the used continuous symmetry of slot 1: axis (0, 1, 0) must keep unit length */
    const size_t c0 = ckpw_slot_offset(&w->f, 1) + 1136;
    static const float cv[] = {0.f,   0.01f,   -0.04f,  0.9996f,  1.0f, 1.01f,
                               -1.0f, 10000.f, 10001.f, -10001.f, NAN,  INFINITY};
    for (int i = 0; i < 6; ++i)
        for (size_t j = 0; j < sizeof cv / sizeof cv[0]; ++j) {
            float v[6];
            memcpy(v, k_sym_c, sizeof v);
            v[i] = cv[j];
            int ok = 1;
            for (int k = 0; k < 6; ++k)
                ok = ok && isfinite(v[k]) && (k < 3 || fabs((double)v[k]) <= 10000.0);
            const double n = sqrt((double)v[0] * v[0] + (double)v[1] * v[1] + (double)v[2] * v[2]);
            ok = ok && fabs(n - 1.0) <= 1e-3;
            snprintf(nm, sizeof nm, "slot[1].symmetries_continuous[0][%d]", i);
            slot_case(w, nm, c0 + 4 * (size_t)i, 4, f32_bits(cv[j]), ok);
        }
}

static int slot_cases(wctx *w)
{
    ckp_model_config cfg;
    ckpw_small_config(&cfg);
    ckp_object_info objs[2];
    slot_objects(objs);
    ckpw_free(&w->f);
    free(w->pristine);
    w->pristine = NULL;
    if (ckpw_build_v11(&cfg, NULL, 0, 3, objs, &w->f) != 0) return -1;
    w->pristine = (unsigned char *)malloc((size_t)w->f.data_offset);
    if (!w->pristine) return -1;
    memcpy(w->pristine, w->f.buf, (size_t)w->f.data_offset);
    snprintf(w->name, sizeof w->name, "valid v1.1 base");
    emit(w, w->f.size, 0, -1, 0, CKP_OK);
    /* every truncation inside the v1.1 config block */
    for (size_t len = (size_t)w->f.config_offset + 1000; len <= (size_t)w->f.data_offset; ++len) {
        snprintf(w->name, sizeof w->name, "v1.1 truncated to %zu bytes", len);
        emit(w, len, 0, -1, 1, CKP_E_FORMAT);
    }
    /* a v1.1 layout relabelled 1.0 reads as a v1.0 file (its slots are skipped); 1.2 too */
    for (uint64_t m = 0; m <= 2; m += 2) {
        putw(w->f.buf + 14, 2, m);
        ckpw_fix_header_crc(&w->f);
        snprintf(w->name, sizeof w->name, "v1.1 layout labelled 1.%llu", (unsigned long long)m);
        emit(w, w->f.size, 0, -1, 0, CKP_OK);
        restore_meta(w);
    }
    slot_sweep(w);
    return 0;
}

/* ---- W28: a third base with every float weight F16 (FORMAT.md §6.2; replaces w->f) ----------
 * It loads (with and without CHECK_FINITE); an Inf or NaN half in a weight is NUMERIC whatever
 * the flags; every allocation of its load (the widened float32 buffer included) fails once. */
static int f16_cases(wctx *w)
{
    ckp_model_config cfg;
    ckpw_small_config(&cfg);
    ckp__schema sc = {0};
    if (ckp__schema_build(&cfg, &sc) != CKP_OK) return -1;
    for (int32_t i = 0; i < sc.n; ++i)
        if (sc.items[i].f16_ok) sc.items[i].dtype = CKP_DTYPE_F16;
    ckpw_free(&w->f);
    free(w->pristine);
    w->pristine = NULL;
    int rc = ckpw_build(&cfg, sc.items, sc.n, 3, &w->f);
    ckp__schema_free(&sc);
    if (rc != 0) return -1;
    w->pristine = (unsigned char *)malloc((size_t)w->f.data_offset);
    if (!w->pristine) return -1;
    memcpy(w->pristine, w->f.buf, (size_t)w->f.data_offset);
    snprintf(w->name, sizeof w->name, "valid F16 base");
    emit(w, w->f.size, 0, -1, 0, CKP_OK);
    snprintf(w->name, sizeof w->name, "valid F16 base CHECK_FINITE");
    emit(w, w->f.size, CKP_LOAD_CHECK_FINITE, -1, 0, CKP_OK);
    const int32_t ti = find_tensor(w, "up_net.0.3.weight");
    if (ti < 0) return -1;
    static const uint16_t bad[] = {0x7C00, 0xFC00, 0x7E00, 0xFFFF, 0x7C01};
    for (size_t b = 0; b < sizeof bad / sizeof bad[0]; ++b)
        for (uint32_t flags = 0; flags <= CKP_LOAD_CHECK_FINITE; ++flags) {
            char nm[64];
            snprintf(nm, sizeof nm, "W28 F16 weight 0x%04x%s", bad[b],
                     flags ? " CHECK_FINITE" : "");
            const unsigned char v[2] = {(unsigned char)bad[b], (unsigned char)(bad[b] >> 8)};
            data_case(w, nm, (uint32_t)ti, 6, v, 2, 1, flags, CKP_E_NUMERIC);
        }
    for (long k = 0; k < 64; ++k) {
        snprintf(w->name, sizeof w->name, "W28 F16 base: allocation %ld fails", k);
        if (emit(w, w->f.size, 0, k, 0, CKP_E_NOMEM)) break;
    }
    return 0;
}

long mf_weights_cases(mf_sink sink, void *ctx)
{
    wctx w;
    memset(&w, 0, sizeof w);
    w.sink = sink;
    w.ctx = ctx;
    ckp_model_config cfg;
    ckpw_small_config(&cfg);
    if (ckpw_build(&cfg, NULL, 0, 3, &w.f) != 0) return -1;
    w.cap = w.f.size + 4096;
    unsigned char *nb = (unsigned char *)realloc(w.f.buf, w.cap);
    if (!nb) return ckpw_free(&w.f), -1;
    w.f.buf = nb;
    memset(w.f.buf + w.f.size, 0, w.cap - w.f.size);
    w.pristine = (unsigned char *)malloc((size_t)w.f.data_offset);
    memcpy(w.pristine, w.f.buf, (size_t)w.f.data_offset);
    const size_t meta_end = (size_t)w.f.data_offset; /* header + directory + config (+ padding) */
    const uint32_t NT = w.f.n_tensors;

    snprintf(w.name, sizeof w.name, "valid base");
    emit(&w, w.f.size, 0, -1, 0, CKP_OK);
    snprintf(w.name, sizeof w.name, "valid base CHECK_FINITE");
    emit(&w, w.f.size, CKP_LOAD_CHECK_FINITE, -1, 0, CKP_OK);

    /* W1 + W2: every truncation of header + directory + config (0 … data_offset bytes). */
    for (size_t len = 0; len <= meta_end; ++len) {
        snprintf(w.name, sizeof w.name, "truncated to %zu bytes", len);
        emit(&w, len, 0, -1, 1, CKP_E_FORMAT);
    }
    /* W2: every tensor boundary ±1 of the data section, and one byte short of the end. */
    for (uint32_t i = 0; i < NT; ++i) {
        uint64_t b = w.f.data_offset + get64(rec(&w, i) + 104);
        for (int d = -1; d <= 1; ++d) {
            snprintf(w.name, sizeof w.name, "truncated at tensor %u start %+d", i, d);
            emit(&w, (size_t)(b + (uint64_t)(int64_t)d), 0, -1, 0, CKP_E_FORMAT);
        }
    }
    snprintf(w.name, sizeof w.name, "truncated by one byte");
    emit(&w, w.f.size - 1, 0, -1, 0, CKP_E_FORMAT);

    /* Every header field × every value, without and with the CRC fixed. */
    uint64_t vals[8];
    for (size_t k = 0; k < sizeof k_hdr_fields / sizeof k_hdr_fields[0]; ++k) {
        int nv = field_values(k_hdr_fields[k].width, vals);
        for (int j = 0; j < nv; ++j)
            for (int fix = 0; fix <= 1; ++fix)
                hdr_case(&w, &k_hdr_fields[k], vals[j], fix);
    }
    /* Every directory field × every value for the first, second, a middle and the last three
     * records (the keypoint tensors), without and with the CRCs fixed. */
    const uint32_t recs[] = {0, 1, NT / 2, NT - 3, NT - 2, NT - 1};
    for (size_t ri = 0; ri < sizeof recs / sizeof recs[0]; ++ri)
        for (size_t k = 0; k < sizeof k_rec_fields / sizeof k_rec_fields[0]; ++k) {
            int nv = field_values(k_rec_fields[k].width, vals);
            for (int j = 0; j < nv; ++j)
                for (int fix = 0; fix <= 1; ++fix)
                    rec_case(&w, recs[ri], &k_rec_fields[k], vals[j], fix);
        }

    /* W3: foreign files. */
    raw_case(&w, "W3 zip", "PK\x03\x04\x14\0\0\0", 8, 256, CKP_E_FORMAT);
    raw_case(&w, "W3 pickle", "\x80\x02}q\0(X\x05\0", 10, 256, CKP_E_FORMAT);
    raw_case(&w, "W3 safetensors", "\x10\0\0\0\0\0\0\0{\"a\":1}", 15, 256, CKP_E_FORMAT);
    raw_case(&w, "W3 png", "\x89PNG\r\n\x1a\n", 8, 256, CKP_E_FORMAT);
    raw_case(&w, "W3 gguf", "GGUF\x03\0\0\0", 8, 256, CKP_E_FORMAT);
    raw_case(&w, "W3 crlf->lf magic",
             "\x89"
             "CKW\n\x1a\n",
             7, 256, CKP_E_FORMAT);
    raw_case(&w, "W3 lf->crlf magic",
             "\x89"
             "CKW\r\r\n\x1a",
             8, 256, CKP_E_FORMAT);
    raw_case(&w, "W3 wrong magic",
             "\x89"
             "CKX\r\n\x1a\n",
             8, 256, CKP_E_FORMAT);
    raw_case(&w, "W1 magic only",
             "\x89"
             "CKW\r\n\x1a\n",
             8, 8, CKP_E_FORMAT);
    /* W4: byte-swapped, version SUPPORTED+1, 0xFFFF (also in the field sweep). */
    {
        const field tagf = {"endian_tag(byte-swapped)", 8, 4}, vmaj = {"version_major", 12, 2};
        hdr_case(&w, &tagf, 0x04030201u, 0);
        hdr_case(&w, &tagf, 0x04030201u, 1);
        hdr_case(&w, &vmaj, 2, 0);
        hdr_case(&w, &vmaj, 2, 1);
    }
    /* W5: trailing junk (polyglot) and file_size ± 1. */
    snprintf(w.name, sizeof w.name, "W5 16 bytes of trailing junk");
    emit(&w, w.f.size + 16, 0, -1, 0, CKP_E_FORMAT);
    {
        const field fs = {"file_size", 24, 8}, ds = {"data_size", 80, 8};
        hdr_case(&w, &fs, w.f.size + 1, 1);
        hdr_case(&w, &fs, w.f.size - 1, 1);
        hdr_case(&w, &ds, get64(w.f.buf + 80) + 64, 1);
        hdr_case(&w, &ds, get64(w.f.buf + 80) - 64, 1);
        /* W6: sizes below the minimum / above the file */
        const field cs = {"config_size", 64, 8}, hs = {"header_size", 16, 4};
        hdr_case(&w, &cs, 1023, 1);
        hdr_case(&w, &cs, 65537, 1);
        hdr_case(&w, &cs, 2048, 1);
        hdr_case(&w, &hs, 127, 1);
        hdr_case(&w, &hs, 256, 1);
        /* W7 */
        const field nt = {"n_tensors", 32, 4};
        hdr_case(&w, &nt, 1025, 1);
        hdr_case(&w, &nt, NT + 1, 1);
        hdr_case(&w, &nt, NT - 1, 1);
        /* W8 */
        const field al = {"alignment", 20, 4};
        const uint32_t aligns[] = {13, 32, 128, 8192, 4096, 3 << 6};
        for (size_t i = 0; i < sizeof aligns / sizeof aligns[0]; ++i)
            hdr_case(&w, &al, aligns[i], 1);
        /* W9 */
        const field fl = {"flags", 36, 4}, rs = {"reserved[8]", 100, 4};
        hdr_case(&w, &fl, 0x80000000u, 1);
        hdr_case(&w, &rs, 0x100, 1);
        /* W14 */
        hdr_case(&w, &ds, (1ull << 30) + 64, 1);
    }
    /* W10: names. */
    {
        unsigned char *r = rec(&w, 1);
        const char *nm_cases[][2] = {{"", "W10 empty name"},
                                     {"backbone.Conv1.weight", "W10 upper case"},
                                     {"backbone conv", "W10 space"},
                                     {"back\x01"
                                      "bone",
                                      "W10 control byte"},
                                     {"b\xc3\xa4"
                                      "ckbone",
                                      "W10 non-ASCII"}};
        for (size_t i = 0; i < 5; ++i) {
            memset(r, 0, 64);
            memcpy(r, nm_cases[i][0], strlen(nm_cases[i][0]));
            fix_meta_hdr(&w);
            snprintf(w.name, sizeof w.name, "%s", nm_cases[i][1]);
            emit(&w, w.f.size, 0, -1, 0, CKP_E_FORMAT);
            restore_meta(&w);
        }
        memset(r, 'a', 64); /* not NUL-terminated */
        fix_meta_hdr(&w);
        snprintf(w.name, sizeof w.name, "W10 name without NUL");
        emit(&w, w.f.size, 0, -1, 0, CKP_E_FORMAT);
        restore_meta(&w);
        r[60] = 'x'; /* junk after the NUL */
        fix_meta_hdr(&w);
        snprintf(w.name, sizeof w.name, "W10 junk after the name's NUL");
        emit(&w, w.f.size, 0, -1, 0, CKP_E_FORMAT);
        restore_meta(&w);
        memcpy(rec(&w, 1), rec(&w, 0), 64); /* duplicate */
        fix_meta_hdr(&w);
        snprintf(w.name, sizeof w.name, "W10 duplicate name");
        emit(&w, w.f.size, 0, -1, 0, CKP_E_FORMAT);
        restore_meta(&w);
        /* W16: a required tensor renamed (missing + unexpected) */
        r = rec(&w, 5);
        r[0] = 'z';
        fix_meta_hdr(&w);
        snprintf(w.name, sizeof w.name, "W16 required tensor renamed");
        emit(&w, w.f.size, 0, -1, 0, CKP_E_SCHEMA);
        restore_meta(&w);
    }
    /* W11 / W12 / W13 on record 0 (a 4-D conv weight). */
    {
        unsigned char *r = rec(&w, 0);
        struct {
            const char *nm;
            size_t off;
            int width;
            uint64_t v;
        } m[] = {
            {"W11 ndim 5", 68, 4, 5},
            {"W11 dims 2^42+1", 72, 8, (1ull << 42) + 1},
            {"W11 dims 2^32 x 2^32", 72, 8, 1ull << 32},
            {"W11 nbytes+4", 112, 8, get64(r + 112) + 4},
            {"W12 dtype 7", 64, 4, 7},
            {"W12 dtype negative", 64, 4, 0xFFFFFFFEu},
            {"W12 dtype F16 (size differs)", 64, 4, 2},
            {"W13 offset unaligned", 104, 8, 1},
            {"W13 offset 64 (gap)", 104, 8, 64},
            {"W13 offset 2^64-16", 104, 8, ~0ull - 15},
        };
        for (size_t i = 0; i < sizeof m / sizeof m[0]; ++i) {
            putw(r + m[i].off, m[i].width, m[i].v);
            if (i == 2) put64(r + 80, 1ull << 32);
            if (i == 9) put64(r + 112, 32);
            fix_meta_hdr(&w);
            snprintf(w.name, sizeof w.name, "%s", m[i].nm);
            emit(&w, w.f.size, 0, -1, 0, CKP_E_FORMAT);
            restore_meta(&w);
        }
        /* W13 overlap / out of order: record 1 starts where record 0 does */
        put64(rec(&w, 1) + 104, get64(rec(&w, 0) + 104));
        fix_meta_hdr(&w);
        snprintf(w.name, sizeof w.name, "W13 overlapping tensors");
        emit(&w, w.f.size, 0, -1, 0, CKP_E_FORMAT);
        restore_meta(&w);
        /* W16: F32 weight re-typed as I32 (same size, valid format) */
        put32(r + 64, 3);
        fix_meta_hdr(&w);
        snprintf(w.name, sizeof w.name, "W16 F32 tensor typed I32");
        emit(&w, w.f.size, 0, -1, 0, CKP_E_SCHEMA);
        restore_meta(&w);
    }
    /* W15: config values (crc-fixed → SCHEMA) and config bit flips (→ CHECKSUM). */
    {
        cfg_case(&w, "config_size", 0, 1025, 1, CKP_E_SCHEMA);
        cfg_case(&w, "arch", 4, 2, 1, CKP_E_SCHEMA);
        cfg_case(&w, "backbone", 8, 9, 1, CKP_E_SCHEMA);
        const uint32_t nk[] = {0, 3, 1u << 20, 8};
        for (int i = 0; i < 4; ++i)
            cfg_case(&w, "n_keypoints", 12, nk[i], 1, CKP_E_SCHEMA);
        const uint32_t crop[] = {0, 7, 65536, 96};
        for (int i = 0; i < 4; ++i)
            cfg_case(&w, "input_size", 56, crop[i], 1, CKP_E_SCHEMA);
        cfg_case(&w, "flags", 68, 1, 1, CKP_E_SCHEMA);
        cfg_case(&w, "backbone", 8, 4, 1, CKP_E_SCHEMA);
        /* backbone_width: must be 0 for the hrnet_w18 base; a resnet needs a multiple of 8 in
         * 8..256 (and tensors of that width: the hrnet tensors never match) */
        const uint32_t bw[] = {1, 8, 64, 256};
        for (int i = 0; i < 4; ++i)
            cfg_case(&w, "backbone_width", 108, bw[i], 1, CKP_E_SCHEMA);
        const uint32_t rw[] = {0, 12, 32, 264};
        for (uint32_t bb = CKP_BACKBONE_RESNET34; bb <= CKP_BACKBONE_RESNET18; ++bb)
            for (int i = 0; i < 4; ++i)
                cfg_pair_case(&w, "backbone", 8, bb, "backbone_width", 108, rw[i]);
        cfg_case(&w, "reserved[900]", 900, 1, 1, CKP_E_SCHEMA);
        cfg_case(&w, "n_objects", 64, 0, 1, CKP_E_SCHEMA);
        cfg_case(&w, "n_objects", 64, 33, 1, CKP_E_SCHEMA);
        cfg_case(&w, "graph_k", 16, 0, 1, CKP_E_SCHEMA);
        cfg_case(&w, "obj_ids[1]", 116, 1, 1, CKP_E_SCHEMA); /* duplicate id */
        cfg_f32_case(&w, "std[0]=0", 96, 0.0f);
        cfg_f32_case(&w, "std[1]=-1", 100, -1.0f);
        cfg_f32_case(&w, "mean[0]=NaN", 84, NAN);
        cfg_f32_case(&w, "mean[2]=Inf", 92, INFINITY);
        cfg_f32_case(&w, "padding_ratio=0.5", 80, 0.5f);
        cfg_f32_case(&w, "edge_slope=1", 72, 1.0f);
        cfg_f32_case(&w, "diameter[0]=NaN", 240, NAN);
        /* self_occlusion f32[32][3] at 464: finite, in [0, 1], non-decreasing over the three
         * thresholds, 0 beyond n_objects (2 here); the base file has all zeros */
        cfg_f32_case(&w, "self_occlusion[0][0]=NaN", 464, NAN);
        cfg_f32_case(&w, "self_occlusion[1][2]=Inf", 464 + 12 + 8, INFINITY);
        cfg_f32_case(&w, "self_occlusion[0][2]=-0.1", 464 + 8, -0.1f);
        cfg_f32_case(&w, "self_occlusion[1][2]=1.5", 464 + 12 + 8, 1.5f);
        cfg_f32_case(&w, "self_occlusion[0][0]=0.5 (decreasing)", 464, 0.5f);
        cfg_f32_case(&w, "self_occlusion[2][0]=0.1 (beyond n_objects)", 464 + 24, 0.1f);
        cfg_case(&w, "self_occlusion[31][2]=-0", 464 + 31 * 12 + 8, 0x80000000u, 1,
                 CKP_OK); /* == 0 */
        {
            const float r = 0.6f; /* r_so(0.4) alone: 0, 0, 0.6 is non-decreasing, a valid file */
            uint32_t u;
            memcpy(&u, &r, 4);
            cfg_case(&w, "self_occlusion[1][2]=0.6", 464 + 12 + 8, u, 1, CKP_OK);
        }
        /* every config u32 field × {0, 1, max-1, max, 2^31} without the CRC fixed */
        for (size_t off = 0; off < 72; off += 4) {
            int nv = field_values(4, vals);
            for (int j = 0; j < nv; ++j)
                cfg_case(&w, "u32", off, (uint32_t)vals[j], 0, CKP_E_CHECKSUM);
        }
    }
    /* W17: one bit flipped in the header, the directory, the config (no CRC fix). */
    const size_t flips[] = {10, 20, 33, 47, 70, 90, 100, 123};
    for (size_t i = 0; i < sizeof flips / sizeof flips[0]; ++i) {
        w.f.buf[flips[i]] ^= 0x10;
        snprintf(w.name, sizeof w.name, "W17 header bit flip at %zu", flips[i]);
        uint32_t tag = get32(w.f.buf + 8), major = (uint32_t)getw(w.f.buf + 12, 2);
        emit(&w, w.f.size, 0, -1, 0,
             tag != 0x01020304u          ? CKP_E_FORMAT
             : (major == 0 || major > 1) ? CKP_E_VERSION
                                         : CKP_E_CHECKSUM);
        restore_meta(&w);
    }
    for (size_t at = 128; at < meta_end; at += 997) {
        w.f.buf[at] ^= 0x04;
        snprintf(w.name, sizeof w.name, "W17 directory/config bit flip at %zu", at);
        emit(&w, w.f.size, 0, -1, 0, CKP_E_CHECKSUM);
        restore_meta(&w);
    }
    /* W17 tensors (each such case reads the whole data section: a sample of tensors). */
    for (uint32_t i = 0; i < NT; i += NT / 8) {
        unsigned char b = w.f.buf[w.f.data_offset + get64(rec(&w, i) + 104)] ^ 0x01;
        char nm[64];
        snprintf(nm, sizeof nm, "W17 tensor %u bit flip", i);
        data_case(&w, nm, i, 0, &b, 1, 0, 0, CKP_E_CHECKSUM);
    }
    /* W9 padding after a tensor not zero; W18 NaN; keypoint values. */
    {
        int32_t bias = -1; /* a tensor whose nbytes is not a multiple of 64 */
        for (uint32_t i = 0; i < NT && bias < 0; ++i)
            if (get64(rec(&w, i) + 112) % 64) bias = (int32_t)i;
        if (bias >= 0) {
            unsigned char one = 1;
            unsigned char *p = w.f.buf + w.f.data_offset + get64(rec(&w, (uint32_t)bias) + 104) +
                               get64(rec(&w, (uint32_t)bias) + 112);
            *p = 1;
            snprintf(w.name, sizeof w.name, "W9 padding after tensor %d not zero", bias);
            emit(&w, w.f.size, 0, -1, 0, CKP_E_FORMAT);
            *p = 0;
            (void)one;
        }
        const float nan = NAN, inf = INFINITY, big = 20000.f;
        data_case(&w, "W18 NaN in a weight, CHECK_FINITE", 0, 8, &nan, 4, 1, CKP_LOAD_CHECK_FINITE,
                  CKP_E_NUMERIC);
        data_case(&w, "W18 NaN in a weight, no CHECK_FINITE", 0, 8, &nan, 4, 1, 0, CKP_OK);
        data_case(&w, "W18 Inf in a weight, CHECK_FINITE", 2, 0, &inf, 4, 1, CKP_LOAD_CHECK_FINITE,
                  CKP_E_NUMERIC);
        int32_t kmm = find_tensor(&w, "keypoints.mm"), knn = find_tensor(&w, "keypoints.knn"),
                knr = find_tensor(&w, "keypoints.normalized");
        if (kmm >= 0) {
            data_case(&w, "keypoints.mm NaN", (uint32_t)kmm, 4, &nan, 4, 1, 0, CKP_E_NUMERIC);
            data_case(&w, "keypoints.mm 20 m", (uint32_t)kmm, 4, &big, 4, 1, 0, CKP_E_SCHEMA);
        }
        if (knr >= 0)
            data_case(&w, "keypoints.normalized 2.0", (uint32_t)knr, 0, (const float[]){2.0f}, 4, 1,
                      0, CKP_E_SCHEMA);
        if (knn >= 0) {
            const int32_t neg = -1, out = 16, zero = 0;
            data_case(&w, "keypoints.knn -1", (uint32_t)knn, 4, &neg, 4, 1, 0, CKP_E_SCHEMA);
            data_case(&w, "keypoints.knn N", (uint32_t)knn, 4, &out, 4, 1, 0, CKP_E_SCHEMA);
            /* row 1 without itself: its first entry (self) replaced by 0, if 0 is not in the row */
            data_case(&w, "keypoints.knn row without self", (uint32_t)knn, 16 * 4 + 4 * 0, &zero, 4,
                      1, 0, CKP_E_SCHEMA);
        }
    }
    /* W21: every allocation of a successful load failed once. */
    for (long k = 0; k < 64; ++k) {
        snprintf(w.name, sizeof w.name, "W21 allocation %ld fails", k);
        if (emit(&w, w.f.size, 0, k, 0, CKP_E_NOMEM)) break; /* past the last allocation: done */
    }
    /* W23–W27 on a v1.1 base, then W28 on an F16 base (each replaces w.f) */
    if (slot_cases(&w) != 0 || f16_cases(&w) != 0) {
        free(w.pristine);
        ckpw_free(&w.f);
        return -1;
    }

    free(w.pristine);
    ckpw_free(&w.f);
    return w.n;
}

/* ============================================================================================
 * PNG
 * ============================================================================================ */
typedef struct membuf {
    unsigned char *p;
    size_t n, cap;
} membuf;

static void mb_write(png_structp png, png_bytep d, size_t n)
{
    membuf *m = (membuf *)png_get_io_ptr(png);
    if (m->n + n > m->cap) {
        size_t nc = (m->n + n) * 2 + 256;
        unsigned char *np = (unsigned char *)realloc(m->p, nc);
        if (!np) png_error(png, "oom");
        m->p = np, m->cap = nc;
    }
    memcpy(m->p + m->n, d, n);
    m->n += n;
}
static void mb_flush(png_structp png)
{
    (void)png;
}

typedef struct png_spec {
    const char *name;
    int color, depth, interlace, trns;
} png_spec;

/* Writes a w×h image of the given type with libpng (pixel values from a fixed pattern). */
static int make_png(const png_spec *s, uint32_t w, uint32_t h, membuf *out)
{
    memset(out, 0, sizeof *out);
    png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, NULL, NULL, NULL);
    png_infop info = png ? png_create_info_struct(png) : NULL;
    unsigned char *rows = NULL;
    png_bytep *rp = NULL;
    if (!info) return png_destroy_write_struct(&png, NULL), -1;
    if (setjmp(png_jmpbuf(png))) {
        png_destroy_write_struct(&png, &info);
        free(rows);
        free(rp);
        free(out->p);
        return -1;
    }
    png_set_write_fn(png, out, mb_write, mb_flush);
    png_set_IHDR(png, info, w, h, s->depth, s->color, s->interlace, PNG_COMPRESSION_TYPE_DEFAULT,
                 PNG_FILTER_TYPE_DEFAULT);
    if (s->color == PNG_COLOR_TYPE_PALETTE) {
        png_color pal[256];
        int np = 1 << s->depth;
        for (int i = 0; i < np; ++i)
            pal[i].red = (png_byte)(i * 37), pal[i].green = (png_byte)(i * 91),
            pal[i].blue = (png_byte)(255 - i);
        png_set_PLTE(png, info, pal, np);
        if (s->trns) {
            png_byte t[4] = {0, 128, 255, 7};
            png_set_tRNS(png, info, t, 4, NULL);
        }
    }
    int ch = s->color == PNG_COLOR_TYPE_RGB          ? 3
             : s->color == PNG_COLOR_TYPE_RGB_ALPHA  ? 4
             : s->color == PNG_COLOR_TYPE_GRAY_ALPHA ? 2
                                                     : 1;
    size_t rowbytes = ((size_t)w * (size_t)ch * (size_t)s->depth + 7) / 8;
    rows = (unsigned char *)malloc(rowbytes * h);
    rp = (png_bytep *)malloc(sizeof *rp * h);
    uint32_t seed = 12345;
    for (size_t i = 0; i < rowbytes * h; ++i) {
        seed = seed * 1103515245u + 12345u;
        rows[i] = (unsigned char)(seed >> 16);
    }
    if (s->color == PNG_COLOR_TYPE_PALETTE && s->depth == 8)
        for (size_t i = 0; i < rowbytes * h; ++i)
            rows[i] &= 0x7F; /* < 256 entries anyway */
    for (uint32_t y = 0; y < h; ++y)
        rp[y] = rows + rowbytes * y;
    png_write_info(png, info);
    png_write_image(png, rp);
    png_write_end(png, NULL);
    png_destroy_write_struct(&png, &info);
    free(rows);
    free(rp);
    return 0;
}

typedef struct pctx {
    mf_sink sink;
    void *ctx;
    long n;
    char name[160];
} pctx;

static void pemit(pctx *c, const unsigned char *d, size_t n, long fail_alloc, ckp_status e)
{
    mf_case k = {c->name, d, n, 0, fail_alloc, 1, e, 0};
    c->sink(c->ctx, &k);
    c->n++;
}

static uint32_t be32(const unsigned char *p)
{
    return (uint32_t)p[0] << 24 | p[1] << 16 | p[2] << 8 | p[3];
}
static void put_be32(unsigned char *p, uint32_t v)
{
    p[0] = (unsigned char)(v >> 24), p[1] = (unsigned char)(v >> 16),
    p[2] = (unsigned char)(v >> 8), p[3] = (unsigned char)v;
}
/* PNG's CRC-32 (ISO 3309, reflected 0xEDB88320), bitwise: only used on a few chunks. */
static uint32_t png_crc(const unsigned char *p, size_t n)
{
    uint32_t c = 0xFFFFFFFFu;
    for (size_t i = 0; i < n; ++i) {
        c ^= p[i];
        for (int k = 0; k < 8; ++k)
            c = (c >> 1) ^ (0xEDB88320u & (0u - (c & 1u)));
    }
    return c ^ 0xFFFFFFFFu;
}

static void fix_chunk_crc(unsigned char *buf, size_t at)
{
    uint32_t len = be32(buf + at);
    put_be32(buf + at + 8 + len, png_crc(buf + at + 4, len + 4));
}

long mf_png_cases(mf_sink sink, void *ctx)
{
    static const png_spec specs[] = {
        {"gray1", PNG_COLOR_TYPE_GRAY, 1, 0, 0},
        {"gray2", PNG_COLOR_TYPE_GRAY, 2, 0, 0},
        {"gray4", PNG_COLOR_TYPE_GRAY, 4, 0, 0},
        {"gray8", PNG_COLOR_TYPE_GRAY, 8, 0, 0},
        {"gray16", PNG_COLOR_TYPE_GRAY, 16, 0, 0},
        {"rgb8", PNG_COLOR_TYPE_RGB, 8, 0, 0},
        {"rgb16", PNG_COLOR_TYPE_RGB, 16, 0, 0},
        {"pal1", PNG_COLOR_TYPE_PALETTE, 1, 0, 0},
        {"pal2", PNG_COLOR_TYPE_PALETTE, 2, 0, 1},
        {"pal4", PNG_COLOR_TYPE_PALETTE, 4, 0, 0},
        {"pal8+tRNS", PNG_COLOR_TYPE_PALETTE, 8, 0, 1},
        {"ga8", PNG_COLOR_TYPE_GRAY_ALPHA, 8, 0, 0},
        {"ga16", PNG_COLOR_TYPE_GRAY_ALPHA, 16, 0, 0},
        {"rgba8", PNG_COLOR_TYPE_RGB_ALPHA, 8, 0, 0},
        {"rgba16", PNG_COLOR_TYPE_RGB_ALPHA, 16, 0, 0},
        {"rgb8-adam7", PNG_COLOR_TYPE_RGB, 8, PNG_INTERLACE_ADAM7, 0},
        {"gray1-adam7", PNG_COLOR_TYPE_GRAY, 1, PNG_INTERLACE_ADAM7, 0},
    };
    pctx c = {sink, ctx, 0, {0}};
    for (size_t si = 0; si < sizeof specs / sizeof specs[0]; ++si) {
        const png_spec *s = &specs[si];
        membuf m;
        if (make_png(s, 13, 7, &m) != 0) return -1;
        unsigned char *b = (unsigned char *)malloc(m.n + 64);
        memcpy(b, m.p, m.n);
        snprintf(c.name, sizeof c.name, "%s valid", s->name);
        pemit(&c, b, m.n, -1, CKP_OK);
        /* I2: truncation at every chunk boundary (+ inside each chunk header and CRC), mid-IDAT */
        for (size_t at = 8; at + 12 <= m.n;) {
            uint32_t len = be32(m.p + at);
            const char *type = (const char *)m.p + at + 4;
            const size_t cuts[] = {at,           at + 4,       at + 8, at + 8 + len / 2,
                                   at + 8 + len, at + 10 + len};
            for (size_t k = 0; k < 6; ++k) {
                if (cuts[k] >= m.n || (k > 0 && cuts[k] == cuts[k - 1])) continue;
                if (k == 3 && memcmp(type, "IDAT", 4) != 0) continue; /* mid-data only for IDAT */
                snprintf(c.name, sizeof c.name, "%s truncated at %zu (%.4s +%zu)", s->name, cuts[k],
                         type, cuts[k] - at);
                pemit(&c, b, cuts[k], -1, CKP_E_IMAGE);
            }
            /* I3: bad CRC in IHDR / PLTE / IDAT (critical chunks) */
            if (!memcmp(type, "IHDR", 4) || !memcmp(type, "PLTE", 4) || !memcmp(type, "IDAT", 4)) {
                b[at + 8 + len] ^= 0x5A;
                snprintf(c.name, sizeof c.name, "%s bad %.4s CRC", s->name, type);
                pemit(&c, b, m.n, -1, CKP_E_IMAGE);
                b[at + 8 + len] ^= 0x5A;
            }
            at += 12 + len;
        }
        /* I1: the signature only, and 0…7 bytes */
        for (size_t k = 0; k <= 8; k += (k < 7 ? 3 : 1)) {
            snprintf(c.name, sizeof c.name, "%s first %zu bytes", s->name, k);
            pemit(&c, b, k, -1, CKP_E_IMAGE);
        }
        /* I4 / I5: IHDR width / height (CRC fixed) */
        struct {
            uint32_t w, h;
            ckp_status e;
        } dims[] = {
            {0, 7, CKP_E_IMAGE},         {13, 0, CKP_E_IMAGE},          {16385, 7, CKP_E_LIMIT},
            {13, 1000001, CKP_E_LIMIT},  {65536, 65536, CKP_E_LIMIT},   {8193, 7, CKP_E_IMAGE},
            {16384, 16385, CKP_E_LIMIT}, {0x7fffffffu, 7, CKP_E_LIMIT},
        };
        for (size_t k = 0; k < sizeof dims / sizeof dims[0]; ++k) {
            put_be32(b + 16, dims[k].w);
            put_be32(b + 20, dims[k].h);
            fix_chunk_crc(b, 8);
            snprintf(c.name, sizeof c.name, "%s IHDR %ux%u", s->name, dims[k].w, dims[k].h);
            pemit(&c, b, m.n, -1, dims[k].e);
            memcpy(b, m.p, 33);
        }
        /* I2: data after IEND (documented accept: the decoder stops at IEND) */
        memcpy(b + m.n, "junk after IEND", 15);
        snprintf(c.name, sizeof c.name, "%s data after IEND", s->name);
        pemit(&c, b, m.n + 15, -1, CKP_OK);
        /* I8: unknown critical chunk before IDAT (spliced after IHDR) */
        {
            unsigned char *u = (unsigned char *)malloc(m.n + 16);
            memcpy(u, m.p, 33);
            memcpy(u + 33,
                   "\0\0\0\x04"
                   "ABCDabcd",
                   12);
            fix_chunk_crc(u, 33);
            memcpy(u + 49, m.p + 33, m.n - 33);
            snprintf(c.name, sizeof c.name, "%s unknown critical chunk", s->name);
            pemit(&c, u, m.n + 16, -1, CKP_E_IMAGE);
            free(u);
        }
        /* I10: allocation failures inside our wrapper (libpng allocates through it) */
        for (long k = 0; k < 3; ++k) {
            snprintf(c.name, sizeof c.name, "%s allocation %ld fails", s->name, k);
            pemit(&c, b, m.n, k, CKP_E_NOMEM);
        }
        free(b);
        free(m.p);
    }
    /* I1: other formats */
    static const unsigned char jpeg[] = {0xFF, 0xD8, 0xFF, 0xE0, 0, 16, 'J', 'F', 'I', 'F', 0, 1};
    static const unsigned char bmp[] = {'B', 'M', 0x3e, 0, 0, 0, 0, 0, 0, 0, 0x3e, 0};
    snprintf(c.name, sizeof c.name, "JPEG bytes");
    pemit(&c, jpeg, sizeof jpeg, -1, CKP_E_IMAGE);
    snprintf(c.name, sizeof c.name, "BMP bytes");
    pemit(&c, bmp, sizeof bmp, -1, CKP_E_IMAGE);
    return c.n;
}
