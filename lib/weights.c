/*
 * weights.c — the `.ckpw` reader: every rule of weights_tool/FORMAT.md, in the order of its §8.
 *
 * Everything a file says is untrusted. Sizes are checked by subtraction, products with
 * overflow checks, and nothing is allocated from a file field before the field has passed its
 * cap and the "fits in the file" test. The same parser serves files (read through a bounded
 * pread reader) and memory buffers.
 */
#define _POSIX_C_SOURCE 200809L
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <string.h>
#include <unistd.h>

#include "ckp_internal.h"

#define HDR_SIZE 128u
#define REC_SIZE 128u
#define CFG_V1_SIZE 1024u
#define CFG_SELF_OCCLUSION 464u /* f32[32][3] */
#define CFG_RESERVED 848u       /* [848, 1024) must be 0 */
#define CFG_OBJECTS_HEAD 16u    /* v1.1: slot_size, n_slots, 8 reserved bytes at 1024 */
#define SLOT_V11_SIZE 1280u     /* v1.1 object slot record (FORMAT.md §4.1) */
#define SYM_TOLERANCE 1e-3      /* rotation / unit-axis tolerance of the symmetry rules */
#define SYM_MAX_MM 10000.0      /* |translation|, |offset| bound, as the keypoints' */

static const unsigned char k_magic[8] = {0x89, 'C', 'K', 'W', '\r', '\n', 0x1a, '\n'};

/* Test-only hook (hidden symbol): called between fstat() and the first read, so that a test can
 * shrink the file in that window (doc/bad-inputs.md W20). NULL in normal use. */

void (*ckp__io_after_stat_hook)(int fd) = NULL;

struct ckp_weights {
    ckp_file_header hdr;
    ckp_model_config cfg;
    int32_t n;
    ckp_tensor_info *tensors;
    ckp_object_info *objects; /* n_objects slots */
    unsigned char *data;      /* data section, data_size bytes, 64-byte aligned */
    void *data_alloc;
    /* f32[i]: tensor i as float32 for the F32 and F16 tensors (NULL for I32): in place for F32;
     * for F16 in the expanded F16 tensors, one after the other, that follow the n pointers in
     * the same allocation. */
    const float **f32;
    /* ckp__weights_release: NULL, or one flag per tensor whose data is gone */
    uint8_t *released;
};

/* ---- bounded reader --------------------------------------------------------------------- */
typedef struct source {
    const unsigned char *mem; /* memory source, or NULL */
    int fd;                   /* file source when mem is NULL */
    uint64_t size;
} source;

static ckp_status src_read(const source *s, uint64_t off, size_t len, void *dst)
{
    if (off > s->size || len > s->size - off)
        return ckp__fail(CKP_E_FORMAT,
                         "read of %zu bytes at offset %llu is beyond the end (%llu bytes)", len,
                         (unsigned long long)off, (unsigned long long)s->size);
    if (s->mem) {
        if (len) memcpy(dst, s->mem + off, len);
        return CKP_OK;
    }
    unsigned char *p = (unsigned char *)dst;
    while (len) {
        size_t chunk = len > (1u << 30) ? (1u << 30) : len;
        ssize_t r = pread(s->fd, p, chunk, (off_t)off);
        if (r < 0) {
            if (errno == EINTR) continue;
            return ckp__fail(CKP_E_IO, "read at offset %llu failed: %s", (unsigned long long)off,
                             strerror(errno));
        }
        if (r == 0)
            return ckp__fail(CKP_E_IO,
                             "short read at offset %llu: the file shrank while being read",
                             (unsigned long long)off);
        p += r;
        off += (uint64_t)r;
        len -= (size_t)r;
    }
    return CKP_OK;
}

/* ---- little-endian field access --------------------------------------------------------- */
static uint16_t rd16(const unsigned char *p)
{
    return (uint16_t)(p[0] | p[1] << 8);
}
static uint32_t rd32(const unsigned char *p)
{
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}
static uint64_t rd64(const unsigned char *p)
{
    return (uint64_t)rd32(p) | (uint64_t)rd32(p + 4) << 32;
}
/* IEEE 754 binary16 bits → binary32, exact (every half is a float): *out and 1, or 0 for an
 * Inf or NaN (exponent 31), which no weight may be. Subnormal halves (exponent 0) become normal
 * floats: the mantissa is shifted up to its leading 1 and the exponent lowered to match. */
static int half_to_float(uint16_t h, float *out)
{
    uint32_t sign = (uint32_t)(h & 0x8000u) << 16, exp = (h >> 10) & 0x1fu, man = h & 0x3ffu;
    uint32_t bits;
    if (exp == 0x1fu) return 0;
    if (exp != 0) {
        bits = sign | (exp + 112u) << 23 | man << 13; /* rebias 15 → 127 */
    } else if (man == 0) {
        bits = sign; /* ±0 */
    } else {
        uint32_t e = 113u; /* 2^-14 = the subnormal scale, float exponent 113 - 127 */
        while (!(man & 0x400u)) {
            man <<= 1;
            --e;
        }
        bits = sign | e << 23 | (man & 0x3ffu) << 13;
    }
    memcpy(out, &bits, sizeof *out);
    return 1;
}

static float rdf32(const unsigned char *p)
{
    uint32_t u = rd32(p);
    float f;
    memcpy(&f, &u, sizeof f);
    return f;
}

static int all_zero(const unsigned char *p, size_t n)
{
    for (size_t i = 0; i < n; ++i)
        if (p[i]) return 0;
    return 1;
}

static int crc_ok(uint32_t stored, const void *p, size_t n)
{
#ifdef FUZZING_BUILD_MODE_UNSAFE_FOR_PRODUCTION
    (void)stored;
    (void)p;
    (void)n;
    return 1;
#else
    return ckp_crc32c(0, p, n) == stored;
#endif
}

static ckp_status sniff(const unsigned char *b, size_t n)
{
    const char *what = NULL;
    if (n >= 4 && memcmp(b, "PK\x03\x04", 4) == 0)
        what = "a zip archive (a PyTorch checkpoint?): convert it with `python -m "
               "checkerpose_weights convert`";
    else if (n >= 1 && b[0] == 0x80)
        what = "a Python pickle: convert it with `python -m checkerpose_weights convert`";
    else if (n >= 4 && memcmp(b, "\x89PNG", 4) == 0)
        what = "a PNG image";
    else if (n >= 4 && memcmp(b, "GGUF", 4) == 0)
        what = "a GGUF model file";
    else if (n >= 9 && b[8] == '{' && rd64(b) < (1ull << 32))
        what = "a safetensors file";
    else if (n >= 5 && memcmp(b, k_magic, 4) == 0)
        what = "a CKPW file damaged by a text-mode (CRLF/LF) transfer";
    if (what) return ckp__fail(CKP_E_FORMAT, "not a .ckpw file: this looks like %s", what);
    char esc[40];
    ckp__escape(esc, sizeof esc, b, n < 8 ? n : 8);
    return ckp__fail(CKP_E_FORMAT, "not a .ckpw file: bad magic \"%s\"", esc);
}

/* ---- header ------------------------------------------------------------------------------ */
/* The header and config are read byte by byte (rd16/rd32/...: any host), but tensor data are
 * little-endian float32 used in place (uploaded, packed, read as float *): a big-endian host
 * would see every weight byte-swapped, so it is refused (FORMAT.md §1). */
static int host_is_little_endian(void)
{
    const uint32_t one = 1;
    unsigned char b;
    memcpy(&b, &one, 1);
    return b == 1;
}

static ckp_status parse_header(const unsigned char *h, uint64_t real_size, ckp_file_header *o)
{
    if (!host_is_little_endian())
        return ckp__fail(CKP_E_UNSUPPORTED, "this host is big-endian: .ckpw tensor data are "
                                            "little-endian and read in place");
    uint32_t tag = rd32(h + 8);
    if (tag == 0x04030201u)
        return ckp__fail(CKP_E_FORMAT, "byte-swapped file (big-endian writer?)");
    if (tag != 0x01020304u) return ckp__fail(CKP_E_FORMAT, "bad endianness marker 0x%08x", tag);
    o->version_major = rd16(h + 12);
    o->version_minor = rd16(h + 14);
    if (o->version_major == 0)
        return ckp__fail(CKP_E_VERSION, "file version 0.%u is invalid", o->version_minor);
    if (o->version_major > 1)
        return ckp__fail(CKP_E_VERSION, "file is v%u.%u, this library supports v1.x",
                         o->version_major, o->version_minor);
    o->header_crc32c = rd32(h + 124);
    if (!crc_ok(o->header_crc32c, h, 124))
        return ckp__fail(CKP_E_CHECKSUM, "header CRC32C mismatch");
    o->header_size = rd32(h + 16);
    o->alignment = rd32(h + 20);
    o->file_size = rd64(h + 24);
    o->n_tensors = rd32(h + 32);
    o->flags = rd32(h + 36);
    o->dir_offset = rd64(h + 40);
    o->dir_size = rd64(h + 48);
    o->config_offset = rd64(h + 56);
    o->config_size = rd64(h + 64);
    o->data_offset = rd64(h + 72);
    o->data_size = rd64(h + 80);
    o->meta_crc32c = rd32(h + 88);

    if (o->header_size != HDR_SIZE)
        return ckp__fail(CKP_E_FORMAT, "header_size %u, expected %u", o->header_size, HDR_SIZE);
    uint32_t a = o->alignment;
    if (a < 64 || a > 4096 || (a & (a - 1)))
        return ckp__fail(CKP_E_FORMAT, "alignment %u is not a power of two in 64..4096", a);
    if (o->flags)
        return ckp__fail(CKP_E_FORMAT, "reserved header flags 0x%08x are not zero", o->flags);
    if (!all_zero(h + 92, 32)) return ckp__fail(CKP_E_FORMAT, "reserved header bytes are not zero");
    if (o->n_tensors == 0) return ckp__fail(CKP_E_FORMAT, "n_tensors is 0");
    if (o->n_tensors > CKP_MAX_TENSORS)
        return ckp__fail(CKP_E_LIMIT, "n_tensors %u exceeds the limit %u", o->n_tensors,
                         CKP_MAX_TENSORS);
    if (o->config_size > CKP_MAX_CONFIG_SIZE)
        return ckp__fail(CKP_E_FORMAT, "config_size %llu exceeds the limit %u",
                         (unsigned long long)o->config_size, CKP_MAX_CONFIG_SIZE);
    if (o->data_size > CKP_MAX_DATA_SIZE)
        return ckp__fail(CKP_E_LIMIT, "data_size %llu exceeds the limit %llu",
                         (unsigned long long)o->data_size, (unsigned long long)CKP_MAX_DATA_SIZE);
    if (o->dir_offset != HDR_SIZE)
        return ckp__fail(CKP_E_FORMAT, "dir_offset %llu, expected %u",
                         (unsigned long long)o->dir_offset, HDR_SIZE);
    if (o->dir_size != (uint64_t)o->n_tensors * REC_SIZE)
        return ckp__fail(CKP_E_FORMAT, "dir_size %llu, expected n_tensors × 128 = %llu",
                         (unsigned long long)o->dir_size,
                         (unsigned long long)o->n_tensors * REC_SIZE);
    if (o->config_offset != o->dir_offset + o->dir_size)
        return ckp__fail(CKP_E_FORMAT, "config_offset %llu, expected %llu",
                         (unsigned long long)o->config_offset,
                         (unsigned long long)(o->dir_offset + o->dir_size));
    if (o->config_size < CFG_V1_SIZE)
        return ckp__fail(CKP_E_FORMAT, "config_size %llu is below the v1 minimum %u",
                         (unsigned long long)o->config_size, CFG_V1_SIZE);
    uint64_t cfg_end = o->config_offset + o->config_size; /* both bounded above: no overflow */
    uint64_t expect_data = (cfg_end + a - 1) / a * a;
    if (o->data_offset != expect_data)
        return ckp__fail(CKP_E_FORMAT, "data_offset %llu, expected %llu",
                         (unsigned long long)o->data_offset, (unsigned long long)expect_data);
    if (o->file_size != real_size)
        return ckp__fail(CKP_E_FORMAT, "file_size field says %llu bytes but the file has %llu",
                         (unsigned long long)o->file_size, (unsigned long long)real_size);
    if (o->data_offset > real_size || o->data_size != real_size - o->data_offset)
        return ckp__fail(CKP_E_FORMAT,
                         "data section [%llu, +%llu) does not end at the file end %llu",
                         (unsigned long long)o->data_offset, (unsigned long long)o->data_size,
                         (unsigned long long)real_size);
    return CKP_OK;
}

/* ---- directory ----------------------------------------------------------------------------- */
static size_t dtype_size(uint32_t dt)
{
    switch (dt) {
    case CKP_DTYPE_F32:
        return 4;
    case CKP_DTYPE_F16:
        return 2;
    case CKP_DTYPE_I32:
        return 4;
    default:
        return 0;
    }
}

static ckp_status parse_record(const unsigned char *r, uint32_t idx, const ckp_file_header *h,
                               uint64_t expect_off, ckp_tensor_info *t)
{
    char esc[300];
    size_t len = 0;
    while (len < 64 && r[len])
        ++len;
    if (len == 0) return ckp__fail(CKP_E_FORMAT, "tensor %u: empty name", idx);
    if (len == 64) {
        ckp__escape(esc, sizeof esc, r, 64);
        return ckp__fail(CKP_E_FORMAT,
                         "tensor %u: name \"%s\" is not NUL-terminated within 64 bytes", idx, esc);
    }
    for (size_t i = 0; i < len; ++i) {
        unsigned char c = r[i];
        if (!((c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_' || c == '.')) {
            ckp__escape(esc, sizeof esc, r, len);
            return ckp__fail(CKP_E_FORMAT, "tensor %u: name \"%s\" has a byte outside [a-z0-9_.]",
                             idx, esc);
        }
    }
    if (!all_zero(r + len, 64 - len))
        return ckp__fail(CKP_E_FORMAT,
                         "tensor %u ('%.*s'): bytes after the name's NUL are not zero", idx,
                         (int)len, (const char *)r);
    memset(t, 0, sizeof *t);
    memcpy(t->name, r, len);
    const char *nm = t->name;
    uint32_t dt = rd32(r + 64), ndim = rd32(r + 68);
    size_t es = dtype_size(dt);
    if (!es)
        return ckp__fail(CKP_E_FORMAT, "tensor '%s': unknown dtype %u (1 = F32, 2 = F16, 3 = I32)",
                         nm, dt);
    if (ndim < 1 || ndim > 4)
        return ckp__fail(CKP_E_FORMAT, "tensor '%s': ndim %u is not in 1..4", nm, ndim);
    uint64_t count = 1;
    for (uint32_t d = 0; d < 4; ++d) {
        uint64_t v = rd64(r + 72 + 8 * d);
        t->dims[d] = v;
        if (d < ndim) {
            if (v == 0) return ckp__fail(CKP_E_FORMAT, "tensor '%s': dims[%u] is 0", nm, d);
            if (!ckp__mul_u64(count, v, &count))
                return ckp__fail(CKP_E_FORMAT, "tensor '%s': the product of dims overflows 64 bits",
                                 nm);
        } else if (v != 0) {
            return ckp__fail(CKP_E_FORMAT, "tensor '%s': dims[%u] beyond ndim is %llu, not 0", nm,
                             d, (unsigned long long)v);
        }
    }
    uint64_t want;
    if (!ckp__mul_u64(count, es, &want))
        return ckp__fail(CKP_E_FORMAT, "tensor '%s': the byte size overflows 64 bits", nm);
    t->dtype = (ckp_dtype)dt;
    t->ndim = (int32_t)ndim;
    t->offset = rd64(r + 104);
    t->nbytes = rd64(r + 112);
    t->crc32c = rd32(r + 120);
    if (rd32(r + 124))
        return ckp__fail(CKP_E_FORMAT, "tensor '%s': reserved field is not zero", nm);
    if (t->nbytes != want)
        return ckp__fail(CKP_E_FORMAT, "tensor '%s': nbytes %llu, expected prod(dims) × %zu = %llu",
                         nm, (unsigned long long)t->nbytes, es, (unsigned long long)want);
    if (t->offset % h->alignment)
        return ckp__fail(CKP_E_FORMAT,
                         "tensor '%s': offset %llu is not a multiple of the alignment %u", nm,
                         (unsigned long long)t->offset, h->alignment);
    if (t->offset != expect_off)
        return ckp__fail(
            CKP_E_FORMAT,
            "tensor '%s': offset %llu, expected %llu (tensors must tile the data section in order)",
            nm, (unsigned long long)t->offset, (unsigned long long)expect_off);
    if (t->offset > h->data_size || t->nbytes > h->data_size - t->offset)
        return ckp__fail(CKP_E_FORMAT,
                         "tensor '%s': [%llu, +%llu) runs past the data section (%llu bytes)", nm,
                         (unsigned long long)t->offset, (unsigned long long)t->nbytes,
                         (unsigned long long)h->data_size);
    (void)idx;
    return CKP_OK;
}

static ckp_status parse_directory(const unsigned char *dir, const ckp_file_header *h,
                                  ckp_tensor_info *ts)
{
    uint64_t expect = 0;
    const uint64_t a = h->alignment;
    for (uint32_t i = 0; i < h->n_tensors; ++i) {
        ckp_status st = parse_record(dir + (size_t)i * REC_SIZE, i, h, expect, &ts[i]);
        if (st != CKP_OK) return st;
        uint64_t end = ts[i].offset + ts[i].nbytes; /* bounded by data_size */
        expect = (end + a - 1) / a * a;
    }
    for (uint32_t i = 1; i < h->n_tensors; ++i)
        for (uint32_t j = 0; j < i; ++j)
            if (strcmp(ts[i].name, ts[j].name) == 0)
                return ckp__fail(CKP_E_FORMAT, "tensor name '%s' appears twice (records %u and %u)",
                                 ts[i].name, j, i);
    if (expect != h->data_size)
        return ckp__fail(CKP_E_FORMAT, "the tensors end at %llu (padded) but data_size is %llu",
                         (unsigned long long)expect, (unsigned long long)h->data_size);
    return CKP_OK;
}

/* ---- config -------------------------------------------------------------------------------- */
static void copy_text(char *dst, const unsigned char *src)
{
    size_t n = 0;
    while (n < 32 && src[n])
        ++n;
    ckp__escape(dst, 33, src, n);
}

static ckp_status parse_config(const unsigned char *c, const ckp_file_header *h,
                               ckp_model_config *o)
{
    memset(o, 0, sizeof *o);
    o->config_size = rd32(c + 0);
    if (o->config_size != h->config_size)
        return ckp__fail(CKP_E_SCHEMA, "config: its size field says %u bytes, the header %llu",
                         o->config_size, (unsigned long long)h->config_size);
    uint32_t *u[] = {&o->arch,
                     &o->backbone,
                     &o->n_keypoints,
                     &o->graph_k,
                     &o->init_bits,
                     &o->code_bits,
                     &o->local_k,
                     &o->num_filters,
                     &o->init_gnn_layers,
                     &o->refine_gnn_layers,
                     &o->query_dims[0],
                     &o->query_dims[1],
                     &o->query_dims[2],
                     &o->input_size,
                     &o->channel_order,
                     &o->n_objects,
                     &o->flags};
    for (size_t i = 0; i < sizeof u / sizeof u[0]; ++i)
        *u[i] = rd32(c + 4 + 4 * i);
    o->edge_slope = rdf32(c + 72);
    o->mlp_slope = rdf32(c + 76);
    o->padding_ratio = rdf32(c + 80);
    for (int i = 0; i < 3; ++i) {
        o->mean[i] = rdf32(c + 84 + 4 * i);
        o->std[i] = rdf32(c + 96 + 4 * i);
    }
    o->backbone_width = rd32(c + 108); /* its rules are checked with the others (schema.c) */
    for (int i = 0; i < CKP_MAX_OBJECTS; ++i) {
        o->obj_ids[i] = (int32_t)rd32(c + 112 + 4 * i);
        o->diameter_mm[i] = rdf32(c + 240 + 4 * i);
    }
    copy_text(o->converter_version, c + 368);
    copy_text(o->torch_version, c + 400);
    memcpy(o->source_sha256, c + 432, 32);
    for (int i = 0; i < CKP_MAX_OBJECTS; ++i) /* checked with the other rules (schema.c) */
        for (int j = 0; j < 3; ++j)
            o->self_occlusion[i][j] = rdf32(c + CFG_SELF_OCCLUSION + 12 * i + 4 * j);
    if (!all_zero(c + CFG_RESERVED, CFG_V1_SIZE - CFG_RESERVED))
        return ckp__fail(CKP_E_SCHEMA, "config: reserved bytes [%u, %u) are not zero", CFG_RESERVED,
                         CFG_V1_SIZE);
    return CKP_OK;
}

/* ---- v1.1 object slots (FORMAT.md §4.1, rules W23–W27 of doc/bad-inputs.md) ---------------- */
static ckp_status check_rotation(const float *m, uint32_t slot, uint32_t k)
{
#define BADSYM(...) return ckp__fail(CKP_E_SCHEMA, "config: object slot %u: " __VA_ARGS__)
    for (int i = 0; i < 16; ++i)
        if (!isfinite(m[i])) BADSYM("symmetries_discrete[%u][%d] is not finite", slot, k, i);
    if (m[12] != 0.f || m[13] != 0.f || m[14] != 0.f || m[15] != 1.f)
        BADSYM("symmetries_discrete[%u]: the last row is not 0 0 0 1", slot, k);
    for (int i = 0; i < 3; ++i) {
        if (fabs((double)m[4 * i + 3]) > SYM_MAX_MM)
            BADSYM("symmetries_discrete[%u]: translation %g mm is beyond %g", slot, k,
                   (double)m[4 * i + 3], SYM_MAX_MM);
        for (int j = 0; j < 3; ++j) {
            double d = 0.0; /* (R R^T)[i][j] */
            for (int c = 0; c < 3; ++c)
                d += (double)m[4 * i + c] * (double)m[4 * j + c];
            if (fabs(d - (i == j ? 1.0 : 0.0)) > SYM_TOLERANCE)
                BADSYM("symmetries_discrete[%u]: R is not orthonormal (R R^T [%d][%d] = %g)", slot,
                       k, i, j, d);
        }
    }
    const double det = (double)m[0] * ((double)m[5] * m[10] - (double)m[6] * m[9]) -
                       (double)m[1] * ((double)m[4] * m[10] - (double)m[6] * m[8]) +
                       (double)m[2] * ((double)m[4] * m[9] - (double)m[5] * m[8]);
    if (fabs(det - 1.0) > SYM_TOLERANCE)
        BADSYM("symmetries_discrete[%u]: det R = %g is not +1 (a reflection?)", slot, k, det);
    return CKP_OK;
}

static ckp_status parse_slot(const unsigned char *r, uint32_t slot, ckp_object_info *o)
{
    o->decode_set = rd32(r + 0);
    if (o->decode_set & ~CKP_DECODE_SET_ALL)
        BADSYM("decode_set 0x%x has unknown bits (known: 0x%x)", slot, o->decode_set,
               CKP_DECODE_SET_ALL);
    const uint32_t cell = rd32(r + 4), mask = rd32(r + 8), iters = rd32(r + 12);
    const uint64_t px_bits = rd64(r + 16), conf_bits = rd64(r + 24);
    double px, conf;
    memcpy(&px, &px_bits, 8);
    memcpy(&conf, &conf_bits, 8);
    const uint32_t set = o->decode_set;
    if (!(set & CKP_DECODE_SET_CELL_MODE) ? cell != 0 : cell > CKP_CELL_SUBCELL)
        BADSYM("cell_mode %u (0 = corner, 1 = centre, 2 = subcell; 0 when not set)", slot, cell);
    if (!(set & CKP_DECODE_SET_MASK_FILTER) ? mask != 0 : mask > CKP_MASK_AUTO)
        BADSYM("mask_filter %u (0 none, 1 visible, 2 full, 3 auto; 0 when not set)", slot, mask);
    if (!(set & CKP_DECODE_SET_RANSAC_ITERATIONS) ? iters != 0 : (iters < 1 || iters > 1000000))
        BADSYM("ransac_iterations %u is not in 1..1000000 (0 when not set)", slot, iters);
    if (!(set & CKP_DECODE_SET_RANSAC_PX) ? px != 0.0 : !(isfinite(px) && px > 0.0 && px <= 1000.0))
        BADSYM("ransac_px %g is not a finite value in (0, 1000] (0 when not set)", slot, px);
    if (!(set & CKP_DECODE_SET_RANSAC_CONFIDENCE) ? conf != 0.0
                                                  : !(isfinite(conf) && conf > 0.0 && conf < 1.0))
        BADSYM("ransac_confidence %g is not a finite value in (0, 1) (0 when not set)", slot, conf);
    o->cell_centre = (int32_t)cell;
    o->mask_filter = (int32_t)mask;
    o->ransac_iterations = (int32_t)iters;
    o->ransac_px = px;
    o->ransac_confidence = conf;
    const unsigned char *nm = r + 32;
    size_t len = 0;
    while (len < 64 && nm[len])
        ++len;
    if (len > CKP_MAX_OBJECT_NAME) BADSYM("name is not NUL-terminated within 64 bytes", slot);
    for (size_t i = 0; i < len; ++i)
        if (nm[i] < 0x20 || nm[i] > 0x7e) {
            char esc[4 * 64 + 1];
            ckp__escape(esc, sizeof esc, nm, len);
            BADSYM("name \"%s\" has a byte outside printable ASCII", slot, esc);
        }
    if (!all_zero(nm + len, 64 - len)) BADSYM("name: bytes after its NUL are not zero", slot);
    memcpy(o->name, nm, len);
    o->name[len] = 0;
    const uint32_t nd = rd32(r + 96), nc = rd32(r + 100);
    if (nd > CKP_MAX_SYM_DISCRETE)
        BADSYM("n_symmetries_discrete %u exceeds %d", slot, nd, CKP_MAX_SYM_DISCRETE);
    if (nc > CKP_MAX_SYM_CONTINUOUS)
        BADSYM("n_symmetries_continuous %u exceeds %d", slot, nc, CKP_MAX_SYM_CONTINUOUS);
    if (!all_zero(r + 104, 8) || !all_zero(r + 1208, SLOT_V11_SIZE - 1208))
        BADSYM("reserved bytes are not zero", slot);
    o->n_sym_discrete = (int32_t)nd;
    o->n_sym_continuous = (int32_t)nc;
    for (uint32_t k = 0; k < CKP_MAX_SYM_DISCRETE; ++k) {
        const unsigned char *e = r + 112 + 64 * k;
        if (k >= nd) {
            if (!all_zero(e, 64))
                BADSYM("symmetries_discrete[%u] beyond the count is not 0", slot, k);
            continue;
        }
        for (int i = 0; i < 16; ++i)
            o->sym_discrete[k][i] = rdf32(e + 4 * i);
        ckp_status st = check_rotation(o->sym_discrete[k], slot, k);
        if (st != CKP_OK) return st;
    }
    for (uint32_t k = 0; k < CKP_MAX_SYM_CONTINUOUS; ++k) {
        const unsigned char *e = r + 1136 + 24 * k;
        if (k >= nc) {
            if (!all_zero(e, 24))
                BADSYM("symmetries_continuous[%u] beyond the count is not 0", slot, k);
            continue;
        }
        float *v = o->sym_continuous[k];
        double n2 = 0.0;
        for (int i = 0; i < 6; ++i) {
            v[i] = rdf32(e + 4 * i);
            if (!isfinite(v[i])) BADSYM("symmetries_continuous[%u][%d] is not finite", slot, k, i);
            if (i < 3)
                n2 += (double)v[i] * v[i];
            else if (fabs((double)v[i]) > SYM_MAX_MM)
                BADSYM("symmetries_continuous[%u]: offset %g mm is beyond %g", slot, k,
                       (double)v[i], SYM_MAX_MM);
        }
        if (fabs(sqrt(n2) - 1.0) > SYM_TOLERANCE)
            BADSYM("symmetries_continuous[%u]: |axis| = %g is not 1", slot, k, sqrt(n2));
    }
#undef BADSYM
    return CKP_OK;
}

/* After the v1.0 config and the schema have passed (n_objects is valid). A v1.0 file has no
 * slots: every slot is then empty (official defaults). A minor above 1 may append fields to
 * the slots and to the block; this reader reads the v1.1 part of each. */
static ckp_status parse_objects(const unsigned char *c, const ckp_file_header *h,
                                const ckp_model_config *cfg, ckp_object_info *objs)
{
    for (uint32_t i = 0; i < cfg->n_objects; ++i) {
        memset(&objs[i], 0, sizeof objs[i]);
        objs[i].obj_id = cfg->obj_ids[i];
        objs[i].diameter_mm = cfg->diameter_mm[i];
    }
    if (h->version_minor == 0) return CKP_OK;
    const uint64_t head_end = CFG_V1_SIZE + CFG_OBJECTS_HEAD;
    if (h->config_size < head_end)
        return ckp__fail(CKP_E_SCHEMA, "config: %llu bytes, a v1.%u config needs at least %llu",
                         (unsigned long long)h->config_size, h->version_minor,
                         (unsigned long long)head_end);
    const uint32_t slot_size = rd32(c + CFG_V1_SIZE), n_slots = rd32(c + CFG_V1_SIZE + 4);
    if (h->version_minor == 1 ? slot_size != SLOT_V11_SIZE
                              : slot_size < SLOT_V11_SIZE || slot_size > CKP_MAX_CONFIG_SIZE)
        return ckp__fail(CKP_E_SCHEMA, "config: slot_size %u, expected %u for v1.%u", slot_size,
                         SLOT_V11_SIZE, h->version_minor);
    if (n_slots != cfg->n_objects)
        return ckp__fail(CKP_E_SCHEMA, "config: n_slots %u, expected n_objects = %u", n_slots,
                         cfg->n_objects);
    if (!all_zero(c + CFG_V1_SIZE + 8, 8))
        return ckp__fail(CKP_E_SCHEMA, "config: reserved bytes [%u, %u) are not zero",
                         CFG_V1_SIZE + 8, CFG_V1_SIZE + CFG_OBJECTS_HEAD);
    const uint64_t want = head_end + (uint64_t)n_slots * slot_size; /* ≤ 1040 + 32 · 64 KiB */
    if (h->version_minor == 1 ? h->config_size != want : h->config_size < want)
        return ckp__fail(CKP_E_SCHEMA, "config: %llu bytes, %s%llu for %u slots of %u bytes",
                         (unsigned long long)h->config_size,
                         h->version_minor == 1 ? "expected " : "expected at least ",
                         (unsigned long long)want, n_slots, slot_size);
    for (uint32_t i = 0; i < n_slots; ++i) {
        ckp_status st = parse_slot(c + head_end + (uint64_t)i * slot_size, i, &objs[i]);
        if (st != CKP_OK) return st;
    }
    return CKP_OK;
}

static void fmt_shape(char *buf, size_t cap, int32_t ndim, const uint64_t *dims)
{
    size_t o = 0;
    o += (size_t)snprintf(buf + o, cap - o, "[");
    for (int32_t i = 0; i < ndim && o < cap; ++i)
        o += (size_t)snprintf(buf + o, cap - o, i ? ", %llu" : "%llu", (unsigned long long)dims[i]);
    if (o < cap) snprintf(buf + o, cap - o, "]");
}

static const char *dtype_name(ckp_dtype d)
{
    return d == CKP_DTYPE_F32   ? "F32"
           : d == CKP_DTYPE_F16 ? "F16"
           : d == CKP_DTYPE_I32 ? "I32"
                                : "?";
}

static ckp_status check_schema(const ckp_model_config *cfg, const ckp_tensor_info *ts, int32_t n)
{
    ckp__schema sc = {0};
    ckp_status st = ckp__schema_build(cfg, &sc);
    if (st != CKP_OK) return st;
    /* match[i] = index of file tensor for schema item i, or -1. Both sets are ≤ a few thousand
     * names; a quadratic match is cheap here (≈ 0.5 M short compares at most). */
    int32_t *match = (int32_t *)ckp__calloc((size_t)sc.n + 1, sizeof *match);
    unsigned char *used = (unsigned char *)ckp__calloc((size_t)n + 1, 1);
    char a[96], b[96];
    if (!match || !used) {
        st = ckp__fail(CKP_E_NOMEM, "schema check: out of memory");
        goto done;
    }
    for (int32_t i = 0; i < sc.n; ++i) {
        match[i] = -1;
        for (int32_t j = 0; j < n; ++j)
            if (!used[j] && strcmp(sc.items[i].name, ts[j].name) == 0) {
                match[i] = j;
                used[j] = 1;
                break;
            }
        if (match[i] < 0) {
            fmt_shape(a, sizeof a, sc.items[i].ndim, sc.items[i].dims);
            st = ckp__fail(CKP_E_SCHEMA, "tensor '%s' is missing (expected %s %s for %s)",
                           sc.items[i].name, dtype_name(sc.items[i].dtype), a,
                           ckp_backbone_name(cfg->backbone));
            goto done;
        }
    }
    for (int32_t j = 0; j < n; ++j)
        if (!used[j]) {
            st = ckp__fail(CKP_E_SCHEMA, "unexpected tensor '%s' (not part of the %s architecture)",
                           ts[j].name, ckp_backbone_name(cfg->backbone));
            goto done;
        }
    for (int32_t i = 0; i < sc.n; ++i) {
        const ckp__tensor_spec *e = &sc.items[i];
        const ckp_tensor_info *t = &ts[match[i]];
        int same = e->ndim == t->ndim;
        for (int32_t d = 0; same && d < e->ndim; ++d)
            same = e->dims[d] == t->dims[d];
        int dtype_ok = e->dtype == t->dtype || (e->f16_ok && t->dtype == CKP_DTYPE_F16);
        if (!dtype_ok || !same) {
            fmt_shape(a, sizeof a, e->ndim, e->dims);
            fmt_shape(b, sizeof b, t->ndim, t->dims);
            st = ckp__fail(CKP_E_SCHEMA, "tensor '%s': expected %s%s %s, found %s %s", e->name,
                           dtype_name(e->dtype), e->f16_ok && !dtype_ok ? " or F16" : "", a,
                           dtype_name(t->dtype), b);
            goto done;
        }
    }
done:
    ckp__free(match);
    ckp__free(used);
    ckp__schema_free(&sc);
    return st;
}

/* ---- data ---------------------------------------------------------------------------------- */
/* Fills w->f32: F32 tensors in place, F16 tensors expanded exactly after the pointers. An F16 Inf or
 * NaN is refused (NUMERIC naming the tensor) whatever the flags: the expansion reads every
 * value anyway, and the converter never writes one. */
static ckp_status expand_f16(ckp_weights *w)
{
    size_t n_wide = 0;
    for (int32_t i = 0; i < w->n; ++i)
        if (w->tensors[i].dtype == CKP_DTYPE_F16) n_wide += (size_t)(w->tensors[i].nbytes / 2);
    /* data_size <= 1 GiB: no overflow */
    const size_t bytes = (size_t)w->n * sizeof *w->f32 + n_wide * sizeof(float);
    w->f32 = (const float **)ckp__malloc(bytes);
    if (!w->f32)
        return ckp__fail(CKP_E_NOMEM, "out of memory expanding %zu F16 weights to float32", n_wide);
    memset(w->f32, 0, (size_t)w->n * sizeof *w->f32);
    float *dst = (float *)(void *)(w->f32 + w->n); /* pointers are at least float-aligned */
    for (int32_t i = 0; i < w->n; ++i) {
        const ckp_tensor_info *t = &w->tensors[i];
        const unsigned char *p = w->data + t->offset;
        if (t->dtype == CKP_DTYPE_F32) {
            w->f32[i] = (const float *)(const void *)p;
        } else if (t->dtype == CKP_DTYPE_F16) {
            w->f32[i] = dst;
            for (uint64_t k = 0; k < t->nbytes / 2; ++k, ++dst)
                if (!half_to_float(rd16(p + 2 * k), dst))
                    return ckp__fail(CKP_E_NUMERIC,
                                     "tensor '%s': F16 element %llu is not finite (0x%04x)",
                                     t->name, (unsigned long long)k, rd16(p + 2 * k));
        }
    }
    return CKP_OK;
}

const float *ckp__weights_tensor_f32(const ckp_weights *w, int32_t index)
{
    if (!w || !w->f32 || index < 0 || index >= w->n || (w->released && w->released[index]))
        return NULL;
    return w->f32[index];
}

ckp_status ckp__weights_set_releasable(ckp_weights *w)
{
    if (!w || w->released) return CKP_OK;
    w->released = (uint8_t *)ckp__calloc((size_t)w->n ? (size_t)w->n : 1, 1);
    return w->released ? CKP_OK : ckp__fail(CKP_E_NOMEM, "out of memory");
}

void ckp__weights_release(const ckp_weights *cw, int32_t index)
{
    /* the flags are the object's own mutable state; the object itself was not made const */
    ckp_weights *w = (ckp_weights *)(uintptr_t)cw;
    if (!w || !w->released || index < 0 || index >= w->n || w->released[index]) return;
    w->released[index] = 1;
    const ckp_tensor_info *t = &w->tensors[index];
    ckp__release_pages(w->data + t->offset, (size_t)t->nbytes);
    if (t->dtype == CKP_DTYPE_F16 && w->f32 && w->f32[index])
        ckp__release_pages(w->f32[index], (size_t)(t->nbytes / 2) * sizeof(float));
}

static ckp_status check_data(ckp_weights *w, uint32_t flags)
{
    ckp_status st;
    const ckp_file_header *h = &w->hdr;
    for (int32_t i = 0; i < w->n; ++i) {
        const ckp_tensor_info *t = &w->tensors[i];
        uint64_t end = t->offset + t->nbytes;
        uint64_t next = i + 1 < w->n ? w->tensors[i + 1].offset : h->data_size;
        if (!all_zero(w->data + end, (size_t)(next - end)))
            return ckp__fail(CKP_E_FORMAT, "padding after tensor '%s' is not zero", t->name);
    }
    for (int32_t i = 0; i < w->n; ++i) {
        const ckp_tensor_info *t = &w->tensors[i];
        if (!crc_ok(t->crc32c, w->data + t->offset, (size_t)t->nbytes))
            return ckp__fail(CKP_E_CHECKSUM, "tensor '%s': CRC32C mismatch", t->name);
    }
    /* Keypoints: finite, |coord| <= 10 m; knn indices in range. */
    const uint32_t N = w->cfg.n_keypoints, K = w->cfg.graph_k;
    for (int pass = 0; pass < 2; ++pass) {
        const char *name = pass ? "keypoints.normalized" : "keypoints.mm";
        int32_t idx = ckp_weights_find(w, name);
        const float *p = (const float *)ckp_weights_tensor_data(w, idx);
        size_t cnt = (size_t)w->tensors[idx].nbytes / 4;
        for (size_t k = 0; k < cnt; ++k) {
            float v;
            memcpy(&v, p + k, sizeof v);
            if (!isfinite(v))
                return ckp__fail(CKP_E_NUMERIC, "tensor '%s': element %zu is not finite", name, k);
            if (fabsf(v) > (pass ? 1.0001f : 10000.f))
                return ckp__fail(CKP_E_SCHEMA, "tensor '%s': element %zu = %g is out of range",
                                 name, k, (double)v);
        }
    }
    {
        int32_t idx = ckp_weights_find(w, "keypoints.knn");
        const unsigned char *p = (const unsigned char *)ckp_weights_tensor_data(w, idx);
        for (uint32_t o = 0; o < w->cfg.n_objects; ++o)
            for (uint32_t i = 0; i < N; ++i) {
                int self = 0;
                for (uint32_t k = 0; k < K; ++k) {
                    int32_t v = (int32_t)rd32(p + 4 * (((size_t)o * N + i) * K + k));
                    if (v < 0 || (uint32_t)v >= N)
                        return ckp__fail(
                            CKP_E_SCHEMA,
                            "tensor 'keypoints.knn': object %u row %u has index %d outside [0, %u)",
                            o, i, v, N);
                    if ((uint32_t)v == i) self = 1;
                }
                if (!self)
                    return ckp__fail(CKP_E_SCHEMA,
                                     "tensor 'keypoints.knn': object %u row %u does not contain "
                                     "the point itself",
                                     o, i);
            }
    }
    if ((st = expand_f16(w)) != CKP_OK) return st;
    if (flags & CKP_LOAD_CHECK_FINITE) {
        for (int32_t i = 0; i < w->n; ++i) {
            const ckp_tensor_info *t = &w->tensors[i];
            if (t->dtype != CKP_DTYPE_F32) continue;
            const unsigned char *p = w->data + t->offset;
            for (uint64_t k = 0; k < t->nbytes / 4; ++k) {
                float v = rdf32(p + 4 * k);
                if (!isfinite(v))
                    return ckp__fail(CKP_E_NUMERIC, "tensor '%s': element %llu is not finite",
                                     t->name, (unsigned long long)k);
            }
        }
    }
    return CKP_OK;
}

static ckp_status parse(const source *src, uint32_t flags, ckp_weights **out)
{
    unsigned char h[HDR_SIZE];
    unsigned char *meta = NULL;
    ckp_weights *w = NULL;
    ckp_status st;
    ckp__crc32c_init();
    if (src->size < 8)
        return ckp__fail(CKP_E_FORMAT, "file too small (%llu bytes): not a .ckpw file",
                         (unsigned long long)src->size);
    size_t first = src->size < HDR_SIZE ? (size_t)src->size : HDR_SIZE;
    if ((st = src_read(src, 0, first, h)) != CKP_OK) return st;
    if (memcmp(h, k_magic, 8) != 0) return sniff(h, first);
    if (src->size < HDR_SIZE)
        return ckp__fail(CKP_E_FORMAT,
                         "truncated header: the file has %llu bytes, the header needs 128",
                         (unsigned long long)src->size);
    w = (ckp_weights *)ckp__calloc(1, sizeof *w);
    if (!w) return ckp__fail(CKP_E_NOMEM, "out of memory");
    if ((st = parse_header(h, src->size, &w->hdr)) != CKP_OK) goto fail;

    /* Directory + config: both sizes are capped (≤ 128 KiB + 64 KiB) and inside the file. */
    size_t meta_size = (size_t)(w->hdr.dir_size + w->hdr.config_size);
    size_t pad_size = (size_t)(w->hdr.data_offset - (w->hdr.config_offset + w->hdr.config_size));
    meta = (unsigned char *)ckp__malloc(meta_size + pad_size);
    if (!meta) {
        st = ckp__fail(CKP_E_NOMEM, "out of memory reading the directory");
        goto fail;
    }
    if ((st = src_read(src, w->hdr.dir_offset, meta_size + pad_size, meta)) != CKP_OK) goto fail;
    if (!crc_ok(w->hdr.meta_crc32c, meta, meta_size)) {
        st = ckp__fail(CKP_E_CHECKSUM, "directory/config CRC32C mismatch");
        goto fail;
    }
    w->tensors = (ckp_tensor_info *)ckp__calloc(w->hdr.n_tensors, sizeof *w->tensors);
    if (!w->tensors) {
        st = ckp__fail(CKP_E_NOMEM, "out of memory for the tensor table");
        goto fail;
    }
    if ((st = parse_directory(meta, &w->hdr, w->tensors)) != CKP_OK) goto fail;
    w->n = (int32_t)w->hdr.n_tensors;
    if ((st = parse_config(meta + w->hdr.dir_size, &w->hdr, &w->cfg)) != CKP_OK) goto fail;
    if ((st = check_schema(&w->cfg, w->tensors, w->n)) != CKP_OK) goto fail;
    w->objects = (ckp_object_info *)ckp__calloc(w->cfg.n_objects, sizeof *w->objects);
    if (!w->objects) {
        st = ckp__fail(CKP_E_NOMEM, "out of memory for the object slots");
        goto fail;
    }
    if ((st = parse_objects(meta + w->hdr.dir_size, &w->hdr, &w->cfg, w->objects)) != CKP_OK)
        goto fail;
    if (!all_zero(meta + meta_size, pad_size)) {
        st = ckp__fail(CKP_E_FORMAT, "padding between the config and the data section is not zero");
        goto fail;
    }
    ckp__free(meta);
    meta = NULL;

    /* Data: data_size is capped (≤ 1 GiB) and equals the remaining file bytes. */
    w->data_alloc = ckp__malloc((size_t)w->hdr.data_size + 64);
    if (!w->data_alloc) {
        st = ckp__fail(CKP_E_NOMEM, "out of memory for %llu bytes of weights",
                       (unsigned long long)w->hdr.data_size);
        goto fail;
    }
    w->data = (unsigned char *)(((uintptr_t)w->data_alloc + 63) & ~(uintptr_t)63);
    if ((st = src_read(src, w->hdr.data_offset, (size_t)w->hdr.data_size, w->data)) != CKP_OK)
        goto fail;
    if ((st = check_data(w, flags)) != CKP_OK) goto fail;
    *out = w;
    return CKP_OK;
fail:
    ckp__free(meta);
    ckp_weights_free(w);
    return st;
}

ckp_status ckp_weights_open_memory(const void *data, size_t size, uint32_t flags, ckp_weights **out)
{
    if (out) *out = NULL;
    ckp__clear_error();
    if (!out || (!data && size))
        return ckp__fail(CKP_E_INVALID_ARG, "ckp_weights_open_memory: NULL argument");
    if (flags & ~CKP_LOAD_CHECK_FINITE)
        return ckp__fail(CKP_E_INVALID_ARG, "unknown load flags 0x%x", flags);
    source s = {(const unsigned char *)(data ? data : ""), -1, size};
    return parse(&s, flags, out);
}

ckp_status ckp_weights_open_file(const char *path, uint32_t flags, ckp_weights **out)
{
    if (out) *out = NULL;
    ckp__clear_error();
    if (!out || !path) return ckp__fail(CKP_E_INVALID_ARG, "ckp_weights_open_file: NULL argument");
    if (flags & ~CKP_LOAD_CHECK_FINITE)
        return ckp__fail(CKP_E_INVALID_ARG, "unknown load flags 0x%x", flags);
    int fd; /* W19, doc/bad-inputs.md F1–F2: a FIFO cannot block the open */
    uint64_t size;
    ckp_status so = ckp__open_input(path, UINT64_MAX, "the size limit", &fd, &size);
    if (so != CKP_OK) return so;
    if (ckp__io_after_stat_hook) ckp__io_after_stat_hook(fd);
    source s = {NULL, fd, size};
    ckp_status st = parse(&s, flags, out);
    close(fd);
    if (st != CKP_OK) ckp__error_prefix("%s", path);
    return st;
}

void ckp_weights_free(ckp_weights *w)
{
    if (!w) return;
    ckp__free(w->tensors);
    ckp__free(w->objects);
    ckp__free(w->data_alloc);
    ckp__free(w->f32); /* and the expanded F16 data, in the same block */
    ckp__free(w->released);
    ckp__free(w);
}

ckp_status ckp_weights_header(const ckp_weights *w, ckp_file_header *out)
{
    if (!w || !out) return ckp__fail(CKP_E_INVALID_ARG, "ckp_weights_header: NULL argument");
    *out = w->hdr;
    return CKP_OK;
}

ckp_status ckp_weights_config(const ckp_weights *w, ckp_model_config *out)
{
    if (!w || !out) return ckp__fail(CKP_E_INVALID_ARG, "ckp_weights_config: NULL argument");
    *out = w->cfg;
    return CKP_OK;
}

ckp_status ckp__object_slot(const ckp_object_info *objs, uint32_t n, int32_t obj_index,
                            ckp_object_info *out, const char *fn)
{
    if (out) memset(out, 0, sizeof *out);
    if (!objs || !out) return ckp__fail(CKP_E_INVALID_ARG, "%s: NULL argument", fn);
    if (obj_index < 0 || (uint32_t)obj_index >= n)
        return ckp__fail(CKP_E_INVALID_ARG, "object slot %d is not in 0..%u", obj_index, n - 1);
    *out = objs[obj_index];
    return CKP_OK;
}

ckp_status ckp_weights_object(const ckp_weights *w, int32_t obj_index, ckp_object_info *out)
{
    return ckp__object_slot(w ? w->objects : NULL, w ? w->cfg.n_objects : 0, obj_index, out,
                            "ckp_weights_object");
}

int32_t ckp_weights_tensor_count(const ckp_weights *w)
{
    return w ? w->n : 0;
}

ckp_status ckp_weights_tensor(const ckp_weights *w, int32_t index, ckp_tensor_info *out)
{
    if (out) memset(out, 0, sizeof *out);
    if (!w || !out) return ckp__fail(CKP_E_INVALID_ARG, "ckp_weights_tensor: NULL argument");
    if (index < 0 || index >= w->n)
        return ckp__fail(CKP_E_INVALID_ARG, "tensor index %d is not in 0..%d", index, w->n - 1);
    *out = w->tensors[index];
    return CKP_OK;
}

int32_t ckp_weights_find(const ckp_weights *w, const char *name)
{
    if (!w || !name) return -1;
    for (int32_t i = 0; i < w->n; ++i)
        if (strcmp(w->tensors[i].name, name) == 0) return i;
    return -1;
}

const void *ckp_weights_tensor_data(const ckp_weights *w, int32_t index)
{
    if (!w || index < 0 || index >= w->n || (w->released && w->released[index])) return NULL;
    return w->data + w->tensors[index].offset;
}
