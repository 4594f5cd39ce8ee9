/*
 * tuning.h — private: the kernels' tuning macros and the host's launch shapes, one set per
 * device class (the table is in lib/tuning.c).
 *
 * Every kernel tuning macro has an in-kernel default (#ifndef NAME / #define NAME default), so
 * that each .cl file compiles on its own (kernel lint). The host never relies on those defaults:
 * it picks one row of the table by CL_DEVICE_TYPE (and, for CPUs, the native float vector
 * width), passes its kernel macros as -D build options,
 * appends the caller's extra_build_options (which may redefine any of them; the last definition
 * wins, as in the compiler) and then uses the very same values for everything it mirrors: packed
 * weight layouts, global sizes and local sizes. No other host file holds a tile size.
 *
 * Tuning never changes results: a tile only decides which work-item computes an output, and
 * every output sums its terms in the same order whatever the tile (the tests compare bit for
 * bit across rows).
 */
#ifndef CKP_TUNING_H
#define CKP_TUNING_H

#include <stddef.h>
#include <stdint.h>

#ifndef CL_TARGET_OPENCL_VERSION
#define CL_TARGET_OPENCL_VERSION 120
#endif
#include <CL/cl.h>

#include "ckp_internal.h"

/* The "cpu" row of the table (16-lane CPUs). These equal the in-kernel defaults of the kernel
 * files. The packed block widths differ between rows: weights are packed with the row of the
 * context that runs them (the packers take the block width). */
#define CKP__CONV_PX 8   /* CKP_CONV_PX: output pixels per conv2d work-item (kernels/conv2d.cl) */
#define CKP__CONV_CO 32  /* CKP_CONV_CO: output channels per conv2d work-item = packed block */
#define CKP__CONVT_PX 8  /* CKP_CONVT_PX: input columns per convt3s2 work-item (kernels/maps.cl) */
#define CKP__CONVT_CO 16 /* CKP_CONVT_CO: output channels per convt3s2 work-item = packed block */
#define CKP__MAPS_PX 4   /* CKP_MAPS_PX: pixels per add_upsample work-item (kernels/maps.cl) */
#define CKP__LIN_PT 8    /* CKP_LIN_PT: points per linear_pm work-item (kernels/graph.cl) */
#define CKP__LIN_CO 32   /* CKP_LIN_CO: output channels per linear_pm work-item = packed block */
#define CKP__EC_CH 32    /* CKP_EC_CH: channels per edgeconv_max work-item (kernels/graph.cl) */
#define CKP__UTIL_VEC 16 /* CKP_UTIL_VEC: floats per ckp_copy_cols work-item (kernels/util.cl) */

/* One row: the kernel macros (names in the comments; passed as -D) and the host-only local
 * sizes along dim 0 (1 elsewhere; each is capped by the kernel's CL_KERNEL_WORK_GROUP_SIZE and
 * by the number of work-items along dim 0; every kernel returns early past its range, so the
 * host rounds global sizes up freely). The host-only values may be overridden too, with the
 * pseudo-macros CKP_WG_TILE, CKP_WG_MAP, CKP_WG_GATHER, CKP_WG_POINT, CKP_WG_UTIL in
 * extra_build_options (1..1024; CKP_WG_UTIL also 0), the algorithm choice CKP_WINO (0 / 1) and
 * the Winograd band size CKP_WINO_BAND (0..1024 MiB). */
typedef struct ckp__tuning {
    const char *profile; /* "cpu", "cpu-narrow", "gpu", "accelerator" */
    int32_t conv_px;     /* CKP_CONV_PX    1..16 */
    int32_t conv_co;     /* CKP_CONV_CO    16, 32, 48 or 64 */
    int32_t convt_px;    /* CKP_CONVT_PX   1..16 */
    int32_t convt_co;    /* CKP_CONVT_CO   16, 32, 48 or 64 */
    int32_t maps_px;     /* CKP_MAPS_PX    1..16 */
    int32_t lin_pt;      /* CKP_LIN_PT     1..16 */
    int32_t lin_co;      /* CKP_LIN_CO     16, 32, 48 or 64 */
    int32_t ec_ch;       /* CKP_EC_CH      16, 32, 48 or 64 */
    int32_t util_vec;    /* CKP_UTIL_VEC   1..64 */
    int32_t wg_tile;     /* CKP_WG_TILE    conv2d, convt3s2, linear_pm, chw/hwc reorders */
    int32_t wg_map;      /* CKP_WG_MAP     maxpool, add_upsample, upsample_bilinear_concat */
    int32_t wg_gather;   /* CKP_WG_GATHER  edgeconv_max, patch_gather, transpose */
    int32_t wg_point;    /* CKP_WG_POINT   init_decode, bit_update */
    int32_t wg_util;     /* CKP_WG_UTIL    copy_cols; 0 = the runtime's choice (NULL local size) */
    int32_t wino;        /* CKP_WINO       1: 3x3 convs as Winograd F(2x2,3x3), 0: direct */
    int32_t wino_band;   /* CKP_WINO_BAND  MiB of Winograd scratch (V + M) per band; 0: one band */
} ckp__tuning;

/* The table row for a device (CL_DEVICE_TYPE_GPU -> "gpu", CL_DEVICE_TYPE_ACCELERATOR ->
 * "accelerator", anything else, CPU included -> "cpu" when its CL_DEVICE_NATIVE_VECTOR_WIDTH_FLOAT
 * is >= 16, else "cpu-narrow"). Static storage. */
const ckp__tuning *ckp__tuning_for_device(cl_device_type type, cl_uint native_float_width);

/* The row of q's device class (the host side of a context built without tuning overrides);
 * the CPU row when q is NULL or cannot be queried. */
ckp__tuning ckp__tuning_for_queue(cl_command_queue q);

/* Applies the tuning macros redefined in `options` (the caller's extra_build_options) to *t:
 * every -DNAME=VALUE or -D NAME=VALUE whose NAME is one of the macros above, in order (the last
 * one wins). A decimal integer outside the field's range is CKP_E_INVALID_ARG. A value that is
 * not a decimal integer is not applied; its name is copied into `unparsed` (cap bytes, may be
 * NULL) so that the caller can refuse it once the compiler has accepted it: the host could not
 * mirror it. NULL options: no-op. */
ckp_status ckp__tuning_apply_options(ckp__tuning *t, const char *options, char *unparsed,
                                     size_t cap);

/* Writes the row's kernel macros as build options ("-DCKP_CONV_PX=8 -DCKP_CONV_CO=32 ...").
 * Returns the length written (excluding the NUL), or -1 if cap is too small. */
int ckp__tuning_build_options(const ckp__tuning *t, char *buf, size_t cap);

/* Local size along dim 0 for `items` work-items with at most `wg` per group: min(items, wg),
 * capped by the kernel's CL_KERNEL_WORK_GROUP_SIZE on q's device (not queried when that gives
 * 1 anyway: wg <= 1 or items <= 1), at least 1. Errors: the failing query (ckp__cl_fail). */
ckp_status ckp__tuning_local_size(cl_command_queue q, cl_kernel k, size_t items, int32_t wg,
                                  size_t *out);

#endif /* CKP_TUNING_H */
