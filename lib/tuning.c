/*
 * tuning.c — the per-device-class tuning table (see tuning.h) and its -D build options.
 *
 * The rows (kernel macros first, then the host-only local sizes along dim 0):
 *
 *   macro        cpu  narrow  gpu  accel  what it sets
 *   CKP_CONV_PX    8     4      2     8   output pixels per conv2d work-item
 *   CKP_CONV_CO   32    16     32    32   output channels per conv2d work-item (packed block)
 *   CKP_CONVT_PX   8     8      2     8   input columns per convt3s2 work-item
 *   CKP_CONVT_CO  16    16     16    16   output channels per convt3s2 work-item (packed block)
 *   CKP_MAPS_PX    4     4      1     4   pixels per add_upsample work-item
 *   CKP_LIN_PT     8     4      2     8   points per linear_pm work-item
 *   CKP_LIN_CO    32    16     32    32   output channels per linear_pm work-item (packed block)
 *   CKP_EC_CH     32    16     16    32   channels per edgeconv_max work-item
 *   CKP_UTIL_VEC  16    16      1    16   floats per ckp_copy_cols work-item
 *   CKP_WG_TILE    4     4     64     4   local size: conv2d, convt3s2, linear_pm, reorders
 *   CKP_WG_MAP     8     8     64     8   local size: maxpool, add_upsample, bilinear concat
 *   CKP_WG_GATHER  1     1     64     1   local size: edgeconv_max, patch_gather, transpose
 *   CKP_WG_POINT  16    16     64    16   local size: init_decode, bit_update
 *   CKP_WG_UTIL    0     0     64     0   local size: copy_cols (0: the runtime's choice)
 *   CKP_WINO       1     1      1     1   3x3 stride-1 convs as Winograd F(2x2,3x3) (host only)
 *   CKP_WINO_BAND  4     4      0     4   MiB of Winograd V + M scratch per band of tile rows;
 *                                         a layer whose V + M is larger runs in bands (host
 *                                         only; 0: every layer in one band)
 *
 * (narrow: the cpu-narrow row; accel: accelerator.)
 *
 * The CPU rows are chosen by CL_DEVICE_NATIVE_VECTOR_WIDTH_FLOAT: "cpu" for 16 lanes or more
 * (AVX-512), "cpu-narrow" below (AVX2, SSE, NEON).
 *
 * cpu (PoCL and other CPU runtimes; also any device type not listed): the design measured on
 * PoCL (the kernel banners) — one work-item is a large register tile held in float16 accumulators
 * (8 px x 32 channels = 256 floats: 16 zmm registers), and work-groups are tiny so that the two
 * or more CPU threads get many groups each. These are the kernels' own defaults.
 * gpu: the same kernels with small register tiles (2 px x 32 channels = 64 accumulators per
 * work-item, well inside a GPU thread's register file, so there is no spilling and the occupancy
 * stays useful), one float per work-item in the elementwise kernels (neighbouring work-items
 * touch neighbouring addresses: coalesced), and 64-wide work-groups (two warps, one wavefront)
 * along dim 0 everywhere. No kernel uses __local memory or barriers, so the group size only
 * groups independent work-items. Not measured on a GPU yet: a starting point for tuning.
 * accelerator: the CPU row (vector-register style devices).
 * The packed block widths (CKP_*_CO) belong to the row: the host packs every weight with its
 * context's row (ctx->tuning), never with a fixed width.
 */
#include <errno.h>
#include <limits.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "tuning.h"

/* The CPU rows: local sizes PoCL's CPU device runs best with, and the register tiles of conv2d
 * and linear_pm (pixels / points x channel block) and the edgeconv_max channel count, which
 * depend on the vector width. Accelerator-class devices get the 16-lane CPU row. */
#define CKP__CPU_ROW(name, cpx, cco, lpt, lco, ec)                                                 \
    {                                                                                              \
        .profile = (name), .conv_px = (cpx), .conv_co = (cco), .convt_px = CKP__CONVT_PX,          \
        .convt_co = CKP__CONVT_CO, .maps_px = CKP__MAPS_PX, .lin_pt = (lpt), .lin_co = (lco),      \
        .ec_ch = (ec), .util_vec = CKP__UTIL_VEC, .wg_tile = 4, .wg_map = 8, .wg_gather = 1,       \
        .wg_point = 16, .wg_util = 0, .wino = 1, .wino_band = 4,                                   \
    }

/* 16-lane CPUs (AVX-512): the kernels' in-kernel defaults, 8 px x 32 channels = 16 zmm. */
static const ckp__tuning k_cpu =
    CKP__CPU_ROW("cpu", CKP__CONV_PX, CKP__CONV_CO, CKP__LIN_PT, CKP__LIN_CO, CKP__EC_CH);

/* CPUs whose native float vector is narrower than 16 lanes (AVX2: 8, SSE / NEON: 4; reported as
 * CL_DEVICE_NATIVE_VECTOR_WIDTH_FLOAT). A float16 accumulator then takes two (or four) registers,
 * and the 8 px x 32 channel tile (32 ymm) spills on a 16-register file. 4 px x 16 channels
 * (8 ymm) and 4 points x 16 channels for linear_pm fit; measured on a 2-core AVX2 EPYC under
 * PoCL: the hrnet_w18 forward 547 -> 215 ms, the 64x64x64 3x3 conv 65 -> 150-170 GFLOP/s. */
static const ckp__tuning k_cpu_narrow = CKP__CPU_ROW("cpu-narrow", 4, 16, 4, 16, 16);

static const ckp__tuning k_gpu = {
    .profile = "gpu",
    .conv_px = 2,
    .conv_co = CKP__CONV_CO,
    .convt_px = 2,
    .convt_co = CKP__CONVT_CO,
    .maps_px = 1,
    .lin_pt = 2,
    .lin_co = CKP__LIN_CO,
    .ec_ch = 16,
    .util_vec = 1,
    .wg_tile = 64,
    .wg_map = 64,
    .wg_gather = 64,
    .wg_point = 64,
    .wg_util = 64,
    .wino = 1,
};

static const ckp__tuning k_accelerator =
    CKP__CPU_ROW("accelerator", CKP__CONV_PX, CKP__CONV_CO, CKP__LIN_PT, CKP__LIN_CO, CKP__EC_CH);

/* Every tunable value: macro name, field, valid range, multiple of `step`, and whether the
 * kernels read it (else it is a host-only pseudo-macro, never emitted). */
typedef struct field {
    const char *name;
    size_t offset;
    int32_t lo, hi, step;
    int kernel;
} field;

#define F(name, member, lo, hi, step, kernel)                                                      \
    {                                                                                              \
        name, offsetof(ckp__tuning, member), lo, hi, step, kernel                                  \
    }
static const field k_fields[] = {
    F("CKP_CONV_PX", conv_px, 1, 16, 1, 1),
    F("CKP_CONV_CO", conv_co, 16, 64, 16, 1),
    F("CKP_CONVT_PX", convt_px, 1, 16, 1, 1),
    F("CKP_CONVT_CO", convt_co, 16, 64, 16, 1),
    F("CKP_MAPS_PX", maps_px, 1, 16, 1, 1),
    F("CKP_LIN_PT", lin_pt, 1, 16, 1, 1),
    F("CKP_LIN_CO", lin_co, 16, 64, 16, 1),
    F("CKP_EC_CH", ec_ch, 16, 64, 16, 1),
    F("CKP_UTIL_VEC", util_vec, 1, 64, 1, 1),
    F("CKP_WG_TILE", wg_tile, 1, 1024, 1, 0),
    F("CKP_WG_MAP", wg_map, 1, 1024, 1, 0),
    F("CKP_WG_GATHER", wg_gather, 1, 1024, 1, 0),
    F("CKP_WG_POINT", wg_point, 1, 1024, 1, 0),
    F("CKP_WG_UTIL", wg_util, 0, 1024, 1, 0),
    F("CKP_WINO", wino, 0, 1, 1, 0),
    F("CKP_WINO_BAND", wino_band, 0, 1024, 1, 0),
};
#undef F
#define N_FIELDS (sizeof k_fields / sizeof k_fields[0])

static int32_t *slot(ckp__tuning *t, const field *f)
{
    return (int32_t *)((char *)t + f->offset);
}
static int32_t value(const ckp__tuning *t, const field *f)
{
    return *(const int32_t *)((const char *)t + f->offset);
}

const ckp__tuning *ckp__tuning_for_device(cl_device_type type, cl_uint native_float_width)
{
    if (type & CL_DEVICE_TYPE_GPU) return &k_gpu;
    if (type & CL_DEVICE_TYPE_ACCELERATOR) return &k_accelerator;
    return native_float_width >= 16 ? &k_cpu : &k_cpu_narrow;
}

ckp__tuning ckp__tuning_for_queue(cl_command_queue q)
{
    cl_device_id dev = NULL;
    cl_device_type type = 0;
    cl_uint width = 16;
    if (!q || clGetCommandQueueInfo(q, CL_QUEUE_DEVICE, sizeof dev, &dev, NULL) != CL_SUCCESS ||
        clGetDeviceInfo(dev, CL_DEVICE_TYPE, sizeof type, &type, NULL) != CL_SUCCESS ||
        clGetDeviceInfo(dev, CL_DEVICE_NATIVE_VECTOR_WIDTH_FLOAT, sizeof width, &width, NULL) !=
            CL_SUCCESS)
        type = CL_DEVICE_TYPE_CPU, width = 16;
    return *ckp__tuning_for_device(type, width);
}

/* One "NAME=VALUE" (or "NAME") definition. */
static ckp_status apply_one(ckp__tuning *t, const char *def, size_t len, char *unparsed, size_t cap)
{
    const char *eq = memchr(def, '=', len);
    const size_t nlen = eq ? (size_t)(eq - def) : len;
    for (size_t i = 0; i < N_FIELDS; ++i) {
        const field *f = &k_fields[i];
        if (strlen(f->name) != nlen || memcmp(f->name, def, nlen) != 0) continue;
        char val[32] = "1"; /* -DNAME alone defines NAME as 1 */
        if (eq) {
            const size_t vlen = len - nlen - 1;
            if (vlen == 0 || vlen >= sizeof val) goto not_integer;
            memcpy(val, eq + 1, vlen);
            val[vlen] = '\0';
        }
        char *end = NULL;
        errno = 0;
        const long v = strtol(val, &end, 10);
        if (end == val || *end != '\0' || errno == ERANGE) goto not_integer;
        if (v < f->lo || v > f->hi || v % f->step != 0)
            return ckp__fail(CKP_E_INVALID_ARG, "extra_build_options: %s=%ld is outside %d..%d%s",
                             f->name, v, (int)f->lo, (int)f->hi,
                             f->step > 1 ? " (a multiple of 16)" : "");
        *slot(t, f) = (int32_t)v;
        return CKP_OK;
    not_integer:
        if (unparsed && cap) snprintf(unparsed, cap, "%s", f->name);
        return CKP_OK;
    }
    return CKP_OK; /* not a tuning macro: the compiler's business */
}

ckp_status ckp__tuning_apply_options(ckp__tuning *t, const char *options, char *unparsed,
                                     size_t cap)
{
    if (unparsed && cap) unparsed[0] = '\0';
    if (!t) return ckp__fail(CKP_E_INTERNAL, "tuning: NULL row");
    if (!options) return CKP_OK;
    const char *s = options;
    int pending_d = 0; /* the previous token was a lone "-D" */
    while (*s) {
        while (*s == ' ' || *s == '\t' || *s == '\n' || *s == '\r')
            ++s;
        if (!*s) break;
        const char *tok = s;
        while (*s && *s != ' ' && *s != '\t' && *s != '\n' && *s != '\r')
            ++s;
        const size_t len = (size_t)(s - tok);
        ckp_status st = CKP_OK;
        if (pending_d) {
            st = apply_one(t, tok, len, unparsed, cap);
            pending_d = 0;
        } else if (len == 2 && tok[0] == '-' && tok[1] == 'D') {
            pending_d = 1;
        } else if (len > 2 && tok[0] == '-' && tok[1] == 'D') {
            st = apply_one(t, tok + 2, len - 2, unparsed, cap);
        }
        if (st != CKP_OK) return st;
    }
    return CKP_OK;
}

int ckp__tuning_build_options(const ckp__tuning *t, char *buf, size_t cap)
{
    size_t o = 0;
    if (!t || !buf || cap == 0) return -1;
    buf[0] = '\0';
    for (size_t i = 0; i < N_FIELDS; ++i) {
        const field *f = &k_fields[i];
        if (!f->kernel) continue;
        const int w =
            snprintf(buf + o, cap - o, "%s-D%s=%d", o ? " " : "", f->name, (int)value(t, f));
        if (w < 0 || (size_t)w >= cap - o) return -1;
        o += (size_t)w;
    }
    return (int)o;
}

ckp_status ckp__tuning_local_size(cl_command_queue q, cl_kernel k, size_t items, int32_t wg,
                                  size_t *out)
{
    if (wg <= 1 || items <= 1) { /* nothing to cap: no query */
        *out = 1;
        return CKP_OK;
    }
    size_t max_wg = 0;
    cl_device_id dev = NULL;
    cl_int err = clGetCommandQueueInfo(q, CL_QUEUE_DEVICE, sizeof dev, &dev, NULL);
    if (err == CL_SUCCESS)
        err = clGetKernelWorkGroupInfo(k, dev, CL_KERNEL_WORK_GROUP_SIZE, sizeof max_wg, &max_wg,
                                       NULL);
    if (err != CL_SUCCESS) return ckp__cl_fail(err, "clGetKernelWorkGroupInfo");
    size_t lx = (size_t)wg;
    if (items < lx) lx = items;
    if (max_wg > 0 && lx > max_wg) lx = max_wg;
    *out = lx ? lx : 1;
    return CKP_OK;
}
