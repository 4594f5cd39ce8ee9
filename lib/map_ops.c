/*
 * map_ops.c — host side of kernels/maps.cl: weight packing for the transposed conv and the
 * launches of the feature-map kernels.
 */
#include <limits.h>
#include <string.h>

#include "map_ops.h"

ckp_status ckp__convt_pack_weights_block(const float *w_iokk, int32_t ci, int32_t co, int32_t block,
                                         float **packed, size_t *n_floats)
{
    const int dims[4] = {co, ci, 3, 3};
    ckp_status st = ckp__pack_alloc("convt pack", w_iokk, dims, 4, block, packed, n_floats);
    if (st != CKP_OK) return st;
    float *p = *packed;
    for (int32_t i = 0; i < ci; ++i)
        for (int32_t o = 0; o < co; ++o) {
            const int32_t b = o / block, j = o % block;
            for (int ky = 0; ky < 3; ++ky)
                for (int kx = 0; kx < 3; ++kx) {
                    const size_t src = (((size_t)i * co + o) * 3 + ky) * 3 + kx;
                    const size_t dst =
                        ((((size_t)b * 3 + ky) * ci + i) * 3 + kx) * (size_t)block + j;
                    p[dst] = w_iokk[src];
                }
        }
    return CKP_OK;
}

/* a*b*c <= INT_MAX (all positive) */
static int fits3(int64_t a, int64_t b, int64_t c)
{
    return a * b <= INT_MAX && a * b * c <= INT_MAX;
}

ckp_status ckp__convt_enqueue(const ckp__tuning *t, cl_command_queue q, cl_kernel k, int32_t h,
                              int32_t w, int32_t ci, int32_t co, cl_mem in, cl_mem w_packed,
                              cl_mem bias, cl_mem out, ckp__conv_act act, float slope, int32_t nb)
{
    ckp_status st = ckp__check_batch("convt", nb);
    if (st != CKP_OK) return st;
    if (!q || !k || !in || !w_packed || !out)
        return ckp__fail(CKP_E_INVALID_ARG, "convt: NULL OpenCL object");
    if (h <= 0 || w <= 0 || ci <= 0 || co <= 0)
        return ckp__fail(CKP_E_INVALID_ARG, "convt: bad shape in %dx%dx%d co %d", h, w, ci, co);
    cl_float sl;
    st = ckp__act_slope(act, slope, "convt", &sl);
    if (st != CKP_OK) return st;
    const ckp__tuning row = t ? *t : ckp__tuning_for_queue(q);
    const int64_t ncb = ((int64_t)co + row.convt_co - 1) / row.convt_co;
    if (!fits3(h, w, ci) || !fits3(2 * (int64_t)h, 2 * (int64_t)w, co) ||
        !fits3(ncb * 9, ci, row.convt_co))
        return ckp__fail(CKP_E_LIMIT, "convt: tensor too large for 32-bit indexing");
    const cl_int has_bias = bias != NULL;
    const cl_mem bias_arg = bias ? bias : in; /* never read when has_bias == 0 */
    const ckp__karg args[] = {CKP__KARG(in),  CKP__KARG(w_packed), CKP__KARG(bias_arg),
                              CKP__KARG(out), CKP__KARG(h),        CKP__KARG(w),
                              CKP__KARG(ci),  CKP__KARG(co),       CKP__KARG(has_bias),
                              CKP__KARG(sl)};
    const size_t items[3] = {((size_t)w + row.convt_px - 1) / row.convt_px,
                             2 * (size_t)h * (size_t)nb, (size_t)ncb};
    return ckp__launch(q, k, "ckp_convt3s2", args, CKP__COUNT(args), 3, items, row.wg_tile);
}

ckp_status ckp__maxpool3s2_enqueue(const ckp__tuning *t, cl_command_queue q, cl_kernel k, int32_t h,
                                   int32_t w, int32_t c, cl_mem in, cl_mem out, int32_t nb)
{
    if (!q || !k || !in || !out) return ckp__fail(CKP_E_INVALID_ARG, "maxpool: NULL OpenCL object");
    if (ckp__check_batch("maxpool", nb) != CKP_OK) return CKP_E_INVALID_ARG;
    if (h <= 0 || w <= 0 || c <= 0)
        return ckp__fail(CKP_E_INVALID_ARG, "maxpool: bad shape %dx%dx%d", h, w, c);
    if (!fits3(h, w, c))
        return ckp__fail(CKP_E_LIMIT, "maxpool: tensor too large for 32-bit indexing");
    const cl_int oh = (h + 2 - 3) / 2 + 1, ow = (w + 2 - 3) / 2 + 1;
    const ckp__karg args[] = {CKP__KARG(in), CKP__KARG(out), CKP__KARG(h), CKP__KARG(w),
                              CKP__KARG(c),  CKP__KARG(oh),  CKP__KARG(ow)};
    const ckp__tuning row = t ? *t : ckp__tuning_for_queue(q);
    const size_t items[3] = {(size_t)ow, (size_t)oh, (size_t)nb};
    return ckp__launch(q, k, "ckp_maxpool3s2", args, CKP__COUNT(args), 3, items, row.wg_map);
}

ckp_status ckp__add_upsample_enqueue(const ckp__tuning *t, cl_command_queue q, cl_kernel k,
                                     int32_t h, int32_t w, int32_t c, int32_t shift, cl_mem base,
                                     cl_mem src, cl_mem out, int32_t relu, int32_t nb)
{
    if (!q || !k || !base || !src || !out)
        return ckp__fail(CKP_E_INVALID_ARG, "add_upsample: NULL OpenCL object");
    if (ckp__check_batch("add_upsample", nb) != CKP_OK) return CKP_E_INVALID_ARG;
    if (h <= 0 || w <= 0 || c <= 0 || shift < 0 || shift > 15)
        return ckp__fail(CKP_E_INVALID_ARG, "add_upsample: bad shape %dx%dx%d shift %d", h, w, c,
                         shift);
    if ((h & ((1 << shift) - 1)) != 0 || (w & ((1 << shift) - 1)) != 0)
        return ckp__fail(CKP_E_INVALID_ARG, "add_upsample: %dx%d is not a multiple of 2^%d", h, w,
                         shift);
    if (!fits3(h, w, c))
        return ckp__fail(CKP_E_LIMIT, "add_upsample: tensor too large for 32-bit indexing");
    const cl_int do_relu = relu != 0;
    const ckp__karg args[] = {CKP__KARG(base),  CKP__KARG(src),    CKP__KARG(out),
                              CKP__KARG(h),     CKP__KARG(w),      CKP__KARG(c),
                              CKP__KARG(shift), CKP__KARG(do_relu)};
    const ckp__tuning row = t ? *t : ckp__tuning_for_queue(q);
    const size_t items[3] = {((size_t)w + row.maps_px - 1) / row.maps_px, (size_t)h, (size_t)nb};
    return ckp__launch(q, k, "ckp_add_upsample", args, CKP__COUNT(args), 3, items, row.wg_map);
}

ckp_status ckp__upsample_bilinear_concat_enqueue(const ckp__tuning *t, cl_command_queue q,
                                                 cl_kernel k, int32_t h, int32_t w, int32_t ca,
                                                 int32_t cb, cl_mem a, cl_mem b, cl_mem out,
                                                 int32_t nb)
{
    if (!q || !k || !a || (!b && cb != 0) || !out)
        return ckp__fail(CKP_E_INVALID_ARG, "upsample_bilinear_concat: NULL OpenCL object");
    if (ckp__check_batch("upsample_bilinear_concat", nb) != CKP_OK) return CKP_E_INVALID_ARG;
    if (h <= 0 || w <= 0 || ca <= 0 || cb < 0)
        return ckp__fail(CKP_E_INVALID_ARG, "upsample_bilinear_concat: bad shape %dx%d ca %d cb %d",
                         h, w, ca, cb);
    if (!fits3(2 * (int64_t)h, 2 * (int64_t)w, (int64_t)ca + cb))
        return ckp__fail(CKP_E_LIMIT,
                         "upsample_bilinear_concat: tensor too large for 32-bit indexing");
    const cl_mem b_arg = b ? b : a; /* never read when cb == 0 */
    const ckp__karg args[] = {CKP__KARG(a), CKP__KARG(b_arg), CKP__KARG(out), CKP__KARG(h),
                              CKP__KARG(w), CKP__KARG(ca),    CKP__KARG(cb)};
    const ckp__tuning row = t ? *t : ckp__tuning_for_queue(q);
    const size_t items[3] = {2 * (size_t)w, 2 * (size_t)h, (size_t)nb};
    return ckp__launch(q, k, "ckp_upsample_bilinear_concat", args, CKP__COUNT(args), 3, items,
                       row.wg_map);
}

static ckp_status reorder(const ckp__tuning *t, cl_command_queue q, cl_kernel k, const char *name,
                          int32_t c, int32_t h, int32_t w, cl_mem in, cl_mem out, int32_t nb)
{
    if (!q || !k || !in || !out)
        return ckp__fail(CKP_E_INVALID_ARG, "%s: NULL OpenCL object", name);
    if (ckp__check_batch(name, nb) != CKP_OK) return CKP_E_INVALID_ARG;
    if (c <= 0 || h <= 0 || w <= 0)
        return ckp__fail(CKP_E_INVALID_ARG, "%s: bad shape %dx%dx%d", name, c, h, w);
    if (!fits3(c, h, w))
        return ckp__fail(CKP_E_LIMIT, "%s: tensor too large for 32-bit indexing", name);
    const ckp__karg args[] = {CKP__KARG(in), CKP__KARG(out), CKP__KARG(c), CKP__KARG(h),
                              CKP__KARG(w)};
    const ckp__tuning row = t ? *t : ckp__tuning_for_queue(q);
    /* 16 pixels per work-item: fixed in the kernels (not a tuning macro) */
    const size_t items[3] = {((size_t)w + 15) / 16, (size_t)h, (size_t)nb};
    return ckp__launch(q, k, name, args, CKP__COUNT(args), 3, items, row.wg_tile);
}

ckp_status ckp__chw_to_hwc_enqueue(const ckp__tuning *t, cl_command_queue q, cl_kernel k, int32_t c,
                                   int32_t h, int32_t w, cl_mem in, cl_mem out, int32_t nb)
{
    return reorder(t, q, k, "ckp_chw_to_hwc", c, h, w, in, out, nb);
}

ckp_status ckp__hwc_to_chw_enqueue(const ckp__tuning *t, cl_command_queue q, cl_kernel k, int32_t c,
                                   int32_t h, int32_t w, cl_mem in, cl_mem out, int32_t nb)
{
    return reorder(t, q, k, "ckp_hwc_to_chw", c, h, w, in, out, nb);
}
