/*
 * conv.c — host side of ckp_conv2d_nhwc and of the Winograd transforms: weight packing and
 * launches (kernels/conv2d.cl, kernels/winograd.cl).
 */
#include <limits.h>
#include <stdio.h>
#include <string.h>

#include "conv.h"

ckp_status ckp__pack_alloc(const char *what, const void *src, const int *dims, int n_dims,
                           int block, float **packed, size_t *n)
{
    if (packed) *packed = NULL;
    if (n) *n = 0;
    if (!src || !packed || !n) return ckp__fail(CKP_E_INVALID_ARG, "%s: NULL argument", what);
    int ok = block > 0 && block % 16 == 0;
    char shape[64] = "";
    size_t at = 0;
    for (int i = 0; i < n_dims; ++i) {
        ok = ok && dims[i] > 0;
        if (at < sizeof shape)
            at += (size_t)snprintf(shape + at, sizeof shape - at, i ? "x%d" : "%d", dims[i]);
    }
    if (!ok) return ckp__fail(CKP_E_INVALID_ARG, "%s: bad shape %s (block %d)", what, shape, block);
    /* ceil(dims[0] / block) blocks of dims[1] * ... * block floats; stop once past INT_MAX */
    int64_t total = ((int64_t)dims[0] + block - 1) / block * block;
    for (int i = 1; i < n_dims && total <= INT_MAX; ++i)
        total *= dims[i];
    float *p = (float *)ckp__calloc((size_t)total, sizeof(float));
    if (!p)
        return ckp__fail(CKP_E_NOMEM, "%s: out of memory for %lld floats", what, (long long)total);
    *packed = p;
    *n = (size_t)total;
    return CKP_OK;
}

ckp_status ckp__conv_pack_weights_block(const float *oihw, int co, int ci, int kh, int kw,
                                        int block, float **packed, size_t *n)
{
    if (packed) *packed = NULL;
    if (n) *n = 0;
    if (!oihw || !packed || !n) return ckp__fail(CKP_E_INVALID_ARG, "conv pack: NULL argument");
    if (co <= 0 || ci <= 0 || kh <= 0 || kw <= 0 || block <= 0 || block % 16 != 0)
        return ckp__fail(CKP_E_INVALID_ARG, "conv pack: bad shape %dx%dx%dx%d (block %d)", co, ci,
                         kh, kw, block);
    /* co * ci * kh * kw weights, then one block of zeros: the kernel's vector loads of a narrow
     * last block may read up to `block` floats past its data */
    const int64_t total = (int64_t)co * ci * kh * kw + block;
    if (total > INT_MAX)
        return ckp__fail(CKP_E_LIMIT, "conv pack: %lld floats, over 32-bit indexing",
                         (long long)total);
    float *p = (float *)ckp__calloc((size_t)total, sizeof(float));
    if (!p)
        return ckp__fail(CKP_E_NOMEM, "conv pack: out of memory for %lld floats", (long long)total);
    const size_t panel = (size_t)kh * kw * ci; /* weights per output channel */
    for (int o = 0; o < co; ++o) {
        const int b = o / block, j = o % block;
        const int bw = co - b * block < block ? co - b * block : block; /* this block's width */
        float *dst = p + (size_t)b * block * panel + j;
        for (int c = 0; c < ci; ++c)
            for (int y = 0; y < kh; ++y)
                for (int x = 0; x < kw; ++x)
                    dst[(((size_t)y * kw + x) * ci + c) * bw] =
                        oihw[(((size_t)o * ci + c) * kh + y) * kw + x];
    }
    *packed = p;
    *n = (size_t)total;
    return CKP_OK;
}

ckp_status ckp__act_slope(ckp__conv_act act, float slope, const char *who, cl_float *out)
{
    if (act != CKP__ACT_NONE && act != CKP__ACT_RELU && act != CKP__ACT_LEAKY)
        return ckp__fail(CKP_E_INVALID_ARG, "%s: unknown activation %d", who, (int)act);
    *out = act == CKP__ACT_NONE ? 1.0f : act == CKP__ACT_RELU ? 0.0f : slope;
    return CKP_OK;
}

static ckp_status check_desc(const ckp__conv_desc *d, int32_t block)
{
    if (!d) return ckp__fail(CKP_E_INVALID_ARG, "conv: NULL descriptor");
    if (d->h <= 0 || d->w <= 0 || d->ci <= 0 || d->oh <= 0 || d->ow <= 0 || d->co <= 0 ||
        d->kh <= 0 || d->kw <= 0 || (d->stride != 1 && d->stride != 2) || d->pad_top < 0 ||
        d->pad_left < 0 || d->pad_top >= d->kh || d->pad_left >= d->kw)
        return ckp__fail(
            CKP_E_INVALID_ARG,
            "conv: bad descriptor (in %dx%dx%d, out %dx%dx%d, k %dx%d, s %d, pad %d,%d)", d->h,
            d->w, d->ci, d->oh, d->ow, d->co, d->kh, d->kw, d->stride, d->pad_top, d->pad_left);
    if (d->w_row_stride < 0) return ckp__fail(CKP_E_INVALID_ARG, "conv: negative w_row_stride");
    /* the last output must start inside the input (otherwise a whole row/column would be padding
     * only) */
    if ((int64_t)(d->oh - 1) * d->stride - d->pad_top >= d->h ||
        (int64_t)(d->ow - 1) * d->stride - d->pad_left >= d->w)
        return ckp__fail(CKP_E_INVALID_ARG, "conv: output %dx%d too large for input %dx%d", d->oh,
                         d->ow, d->h, d->w);
    const int64_t nb = ((int64_t)d->co + block - 1) / block;
    if ((int64_t)d->h * d->w * d->ci > INT_MAX || (int64_t)d->oh * d->ow * d->co > INT_MAX ||
        nb * d->kh * d->kw * d->ci * block > INT_MAX)
        return ckp__fail(CKP_E_LIMIT, "conv: tensor too large for 32-bit indexing");
    return CKP_OK;
}

ckp_status ckp__conv_enqueue(const ckp__tuning *t, cl_command_queue q, cl_kernel k,
                             const ckp__conv_desc *d, cl_mem in, cl_mem w, cl_mem bias,
                             cl_mem residual, cl_mem out, int32_t nb)
{
    const ckp__tuning row = t ? *t : ckp__tuning_for_queue(q);
    ckp_status st = check_desc(d, row.conv_co);
    if (st == CKP_OK) st = ckp__check_batch("conv", nb);
    if (st != CKP_OK) return st;
    if (!q || !k || !in || !w || !bias || !out)
        return ckp__fail(CKP_E_INVALID_ARG, "conv: NULL OpenCL object");
    const cl_int has_res = residual != NULL;
    cl_float slope;
    if ((st = ckp__act_slope(d->act, d->slope, "conv", &slope)) != CKP_OK) return st;
    const cl_mem res_arg =
        residual ? residual : in; /* never read when has_res == 0; avoids a NULL buffer arg */
    const ckp__karg args[] = {
        CKP__KARG(in),          CKP__KARG(w),         CKP__KARG(bias),
        CKP__KARG(res_arg),     CKP__KARG(out),       CKP__KARG(d->h),
        CKP__KARG(d->w),        CKP__KARG(d->ci),     CKP__KARG(d->oh),
        CKP__KARG(d->ow),       CKP__KARG(d->co),     CKP__KARG(d->kh),
        CKP__KARG(d->kw),       CKP__KARG(d->stride), CKP__KARG(d->pad_top),
        CKP__KARG(d->pad_left), CKP__KARG(has_res),   CKP__KARG(d->w_row_stride),
        CKP__KARG(slope)};
    /* explicit local size along the pixel-block axis (the row's wg_tile) */
    const size_t items[3] = {((size_t)d->ow + row.conv_px - 1) / row.conv_px, (size_t)nb * d->oh,
                             ((size_t)d->co + row.conv_co - 1) / row.conv_co};
    return ckp__launch(q, k, "ckp_conv2d_nhwc", args, CKP__COUNT(args), 3, items, row.wg_tile);
}

/* ---- Winograd F(2x2, 3x3) ------------------------------------------------------------------ */
int ckp__wino_eligible(const ckp__conv_desc *d)
{
    return d && d->kh == 3 && d->kw == 3 && d->stride == 1 && d->pad_top == 1 && d->pad_left == 1 &&
           d->oh == d->h && d->ow == d->w && d->ci % 16 == 0 && d->co % 16 == 0 && d->ci >= 32 &&
           ckp__wino_tiles(d->h, d->w) >= 64 && d->w_row_stride == 0;
}

ckp_status ckp__wino_pack_weights(const float *oihw, int co, int ci, int block, float **packed,
                                  size_t *n, int32_t *row_stride)
{
    *packed = NULL, *n = 0, *row_stride = 0;
    if (!oihw || co <= 0 || ci <= 0 || (size_t)co * (size_t)ci > (size_t)INT_MAX / 16)
        return ckp__fail(CKP_E_INVALID_ARG, "wino: bad weights (co %d, ci %d)", co, ci);
    static const double G[4][3] = {{1, 0, 0}, {0.5, 0.5, 0.5}, {0.5, -0.5, 0.5}, {0, 0, 1}};
    const size_t nm = (size_t)co * ci;
    float *u = (float *)ckp__malloc(16 * nm * sizeof(float)); /* [16][co][ci] */
    if (!u) return ckp__fail(CKP_E_NOMEM, "wino: out of memory");
    for (size_t oc = 0; oc < nm; ++oc) {
        const float *g = oihw + oc * 9;
        double gt[4][3]; /* G g */
        for (int a = 0; a < 4; ++a)
            for (int j = 0; j < 3; ++j)
                gt[a][j] = G[a][0] * g[j] + G[a][1] * g[3 + j] + G[a][2] * g[6 + j];
        for (int a = 0; a < 4; ++a)
            for (int b = 0; b < 4; ++b)
                u[(size_t)(4 * a + b) * nm + oc] =
                    (float)(gt[a][0] * G[b][0] + gt[a][1] * G[b][1] + gt[a][2] * G[b][2]);
    }
    float *out = NULL;
    size_t per = 0;
    ckp_status st = CKP_OK;
    for (int xi = 0; xi < 16 && st == CKP_OK; ++xi) {
        float *one = NULL;
        size_t m = 0;
        st = ckp__conv_pack_weights_block(u + (size_t)xi * nm, co, ci, 1, 1, block, &one, &m);
        if (st != CKP_OK) break;
        if (!out) {
            per = m;
            out = (float *)ckp__malloc(16 * per * sizeof(float));
            if (!out) st = ckp__fail(CKP_E_NOMEM, "wino: out of memory");
        }
        if (out) memcpy(out + (size_t)xi * per, one, per * sizeof(float));
        ckp__free(one);
    }
    ckp__free(u);
    if (st != CKP_OK) {
        ckp__free(out);
        return st;
    }
    if (per > (size_t)INT_MAX / 16) {
        ckp__free(out);
        return ckp__fail(CKP_E_LIMIT, "wino: weights too large for 32-bit indexing");
    }
    *packed = out, *n = 16 * per, *row_stride = (int32_t)per;
    return CKP_OK;
}

static ckp_status wino_check(const char *name, int32_t h, int32_t w, int32_t c)
{
    if (h <= 0 || w <= 0 || c <= 0 || c % 16 != 0)
        return ckp__fail(CKP_E_INVALID_ARG, "%s: bad shape %dx%dx%d (channels a multiple of 16)",
                         name, h, w, c);
    if ((int64_t)16 * ckp__wino_tiles(h, w) * c > INT_MAX || (int64_t)h * w * c > INT_MAX)
        return ckp__fail(CKP_E_LIMIT, "%s: tensor too large for 32-bit indexing", name);
    return CKP_OK;
}

/* The band: tile rows ty0 .. ty0 + rows - 1 of the ceil(h/2) of an h-row map. */
static ckp_status band_check(const char *name, int32_t h, int32_t ty0, int32_t rows)
{
    if (ty0 < 0 || rows < 1 || ty0 > (h + 1) / 2 - rows)
        return ckp__fail(CKP_E_INVALID_ARG, "%s: band of tile rows %d + %d outside 0..%d", name,
                         ty0, rows, (h + 1) / 2);
    return CKP_OK;
}

/* One work-item per 2x2 output tile of the band and 16 channels; the runtime's local size. */
static ckp_status wino_launch(cl_command_queue q, cl_kernel k, const char *name,
                              const ckp__karg *args, size_t n_args, int32_t w, int32_t rows,
                              int32_t c, int32_t nb)
{
    const size_t items[3] = {(size_t)(w + 1) / 2, (size_t)nb * rows, (size_t)c / 16};
    return ckp__launch(q, k, name, args, n_args, 3, items, 0);
}

ckp_status ckp__wino_in_enqueue(cl_command_queue q, cl_kernel k, int32_t h, int32_t w, int32_t c,
                                int32_t ty0, int32_t rows, cl_mem in, cl_mem v, int32_t nb)
{
    ckp_status st = wino_check("ckp_wino_in", h, w, c);
    if (st == CKP_OK) st = band_check("ckp_wino_in", h, ty0, rows);
    if (st == CKP_OK) st = ckp__check_batch("ckp_wino_in", nb);
    if (st != CKP_OK) return st;
    if (!q || !k || !in || !v)
        return ckp__fail(CKP_E_INVALID_ARG, "ckp_wino_in: NULL OpenCL object");
    const cl_int th = rows, tw = (w + 1) / 2, t0 = ty0;
    const ckp__karg args[] = {CKP__KARG(in), CKP__KARG(v),  CKP__KARG(h),  CKP__KARG(w),
                              CKP__KARG(c),  CKP__KARG(th), CKP__KARG(tw), CKP__KARG(t0)};
    return wino_launch(q, k, "ckp_wino_in", args, CKP__COUNT(args), w, rows, c, nb);
}

ckp_status ckp__wino_out_enqueue(cl_command_queue q, cl_kernel k, int32_t oh, int32_t ow,
                                 int32_t co, int32_t ty0, int32_t rows, cl_mem m, cl_mem bias,
                                 cl_mem residual, cl_mem out, ckp__conv_act act, float slope,
                                 int32_t nb)
{
    ckp_status st = wino_check("ckp_wino_out", oh, ow, co);
    if (st == CKP_OK) st = band_check("ckp_wino_out", oh, ty0, rows);
    if (st == CKP_OK) st = ckp__check_batch("ckp_wino_out", nb);
    if (st != CKP_OK) return st;
    if (!q || !k || !m || !bias || !out)
        return ckp__fail(CKP_E_INVALID_ARG, "ckp_wino_out: NULL OpenCL object");
    cl_float sl;
    if ((st = ckp__act_slope(act, slope, "ckp_wino_out", &sl)) != CKP_OK) return st;
    const cl_mem res_arg = residual ? residual : m;
    const cl_int th = rows, tw = (ow + 1) / 2, t0 = ty0, has_res = residual != NULL;
    const ckp__karg args[] = {CKP__KARG(m),  CKP__KARG(bias), CKP__KARG(res_arg), CKP__KARG(out),
                              CKP__KARG(oh), CKP__KARG(ow),   CKP__KARG(co),      CKP__KARG(th),
                              CKP__KARG(tw), CKP__KARG(t0),   CKP__KARG(has_res), CKP__KARG(sl)};
    return wino_launch(q, k, "ckp_wino_out", args, CKP__COUNT(args), ow, rows, co, nb);
}
