/*
 * graph_ops.c — host side of the point-major graph kernels (kernels/graph.cl): weight packing,
 * the EdgeConv weight split, argument checks and launches.
 */
#include <limits.h>
#include <string.h>

#include "graph_ops.h"

/* ---- Linear ------------------------------------------------------------------------------ */

ckp_status ckp__linear_pack_weights_block(const float *w_oi, int32_t co, int32_t ci, int32_t block,
                                          float **packed, size_t *n_floats)
{
    const int dims[2] = {co, ci};
    ckp_status st = ckp__pack_alloc("linear pack", w_oi, dims, 2, block, packed, n_floats);
    if (st != CKP_OK) return st;
    float *p = *packed;
    for (int32_t o = 0; o < co; ++o) {
        const size_t b = (size_t)(o / block), j = (size_t)(o % block);
        for (int32_t c = 0; c < ci; ++c)
            p[(b * (size_t)ci + (size_t)c) * (size_t)block + j] = w_oi[(size_t)o * ci + c];
    }
    return CKP_OK;
}

ckp_status ckp__linear_enqueue(const ckp__tuning *t, cl_command_queue q, cl_kernel k, int32_t n,
                               int32_t ci, int32_t co, cl_mem x, int32_t ldx, cl_mem w_packed,
                               cl_mem bias, cl_mem out, int32_t ldo, int32_t out_off,
                               ckp__conv_act act, float slope)
{
    if (!q || !k || !x || !w_packed || !out)
        return ckp__fail(CKP_E_INVALID_ARG, "linear: NULL OpenCL object");
    if (n <= 0 || ci <= 0 || co <= 0 || ldx < ci || out_off < 0 || ldo < 1 ||
        (int64_t)out_off + co > ldo)
        return ckp__fail(CKP_E_INVALID_ARG,
                         "linear: bad shape (n %d, ci %d, co %d, ldx %d, ldo %d, out_off %d)", n,
                         ci, co, ldx, ldo, out_off);
    cl_float s;
    ckp_status st = ckp__act_slope(act, slope, "linear", &s);
    if (st != CKP_OK) return st;
    const ckp__tuning row = t ? *t : ckp__tuning_for_queue(q);
    const int64_t nb = ((int64_t)co + row.lin_co - 1) / row.lin_co;
    if ((int64_t)n * ldx > INT_MAX || (int64_t)n * ldo > INT_MAX || nb * ci * row.lin_co > INT_MAX)
        return ckp__fail(CKP_E_LIMIT, "linear: tensor too large for 32-bit indexing");

    const cl_int has_bias = bias != NULL;
    const cl_mem bias_arg = bias ? bias : w_packed; /* never read when has_bias == 0 */
    const cl_int N = n, CI = ci, CO = co, LDX = ldx, LDO = ldo, OFF = out_off;
    const ckp__karg args[] = {CKP__KARG(x),   CKP__KARG(w_packed), CKP__KARG(bias_arg),
                              CKP__KARG(out), CKP__KARG(N),        CKP__KARG(CI),
                              CKP__KARG(CO),  CKP__KARG(LDX),      CKP__KARG(LDO),
                              CKP__KARG(OFF), CKP__KARG(has_bias), CKP__KARG(s)};
    const size_t items[2] = {((size_t)n + row.lin_pt - 1) / row.lin_pt, (size_t)nb};
    return ckp__launch(q, k, "ckp_linear_pm", args, CKP__COUNT(args), 2, items, row.wg_tile);
}

/* ---- EdgeConv ------------------------------------------------------------------------------ */

ckp_status ckp__edgeconv_split_weights(const float *w, int32_t co, int32_t ci, float **out)
{
    if (out) *out = NULL;
    if (!w || !out) return ckp__fail(CKP_E_INVALID_ARG, "edgeconv split: NULL argument");
    if (co <= 0 || ci <= 0)
        return ckp__fail(CKP_E_INVALID_ARG, "edgeconv split: bad shape %dx%d", co, ci);
    const int64_t total = 2 * (int64_t)co * ci;
    if (total > INT_MAX)
        return ckp__fail(CKP_E_LIMIT, "edgeconv split: %lld floats exceed INT_MAX",
                         (long long)total);
    float *p = (float *)ckp__malloc((size_t)total * sizeof(float));
    if (!p)
        return ckp__fail(CKP_E_NOMEM, "edgeconv split: out of memory for %lld floats",
                         (long long)total);
    /* W e_ij = Wa (x_j - x_i) + Wb x_i = Wa x_j + (Wb - Wa) x_i */
    for (int32_t o = 0; o < co; ++o) {
        const float *row = w + (size_t)o * 2 * ci;
        float *wa = p + (size_t)o * ci, *wd = p + ((size_t)co + o) * ci;
        for (int32_t c = 0; c < ci; ++c) {
            wa[c] = row[c];
            wd[c] = row[ci + c] - row[c];
        }
    }
    *out = p;
    return CKP_OK;
}

ckp_status ckp__edgeconv_max_enqueue(const ckp__tuning *t, cl_command_queue q, cl_kernel k,
                                     int32_t n, int32_t c, int32_t kk, cl_mem ab, cl_mem knn,
                                     cl_mem bias, float slope, cl_mem out, int32_t ldo,
                                     int32_t out_off, int32_t nb)
{
    if (!q || !k || !ab || !knn || !out)
        return ckp__fail(CKP_E_INVALID_ARG, "edgeconv max: NULL OpenCL object");
    if (ckp__check_batch("edgeconv max", nb) != CKP_OK) return CKP_E_INVALID_ARG;
    if (n <= 0 || c <= 0 || kk <= 0 || out_off < 0 || (int64_t)out_off + c > ldo)
        return ckp__fail(CKP_E_INVALID_ARG,
                         "edgeconv max: bad shape (n %d, c %d, k %d, ldo %d, out_off %d)", n, c, kk,
                         ldo, out_off);
    if ((int64_t)n * 2 * c > INT_MAX || (int64_t)n * kk > INT_MAX || (int64_t)n * ldo > INT_MAX)
        return ckp__fail(CKP_E_LIMIT, "edgeconv max: tensor too large for 32-bit indexing");
    const cl_int has_bias = bias != NULL;
    const cl_mem bias_arg = bias ? bias : ab; /* never read when has_bias == 0 */
    const cl_float s = slope;
    const cl_int N = n, C = c, K = kk, LDO = ldo, OFF = out_off;
    const ckp__karg args[] = {CKP__KARG(ab),       CKP__KARG(knn), CKP__KARG(bias_arg),
                              CKP__KARG(out),      CKP__KARG(N),   CKP__KARG(C),
                              CKP__KARG(K),        CKP__KARG(LDO), CKP__KARG(OFF),
                              CKP__KARG(has_bias), CKP__KARG(s)};
    const ckp__tuning row = t ? *t : ckp__tuning_for_queue(q);
    const size_t items[3] = {(size_t)n, ((size_t)c + row.ec_ch - 1) / row.ec_ch, (size_t)nb};
    return ckp__launch(q, k, "ckp_edgeconv_max", args, CKP__COUNT(args), 3, items, row.wg_gather);
}

/* ---- patch gather, transpose, decode --------------------------------------------------------- */

ckp_status ckp__patch_gather_enqueue(const ckp__tuning *t, cl_command_queue q, cl_kernel k,
                                     int32_t n, int32_t grid, int32_t p, cl_mem pmap, cl_mem x_id,
                                     cl_mem y_id, cl_mem roi, cl_mem out, int32_t ldo, int32_t nb)
{
    if (!q || !k || !pmap || !x_id || !y_id || !roi || !out)
        return ckp__fail(CKP_E_INVALID_ARG, "patch gather: NULL OpenCL object");
    if (ckp__check_batch("patch gather", nb) != CKP_OK) return CKP_E_INVALID_ARG;
    if (n <= 0 || grid < 2 || grid % 2 != 0 || p <= 0 || (int64_t)4 * p > ldo)
        return ckp__fail(CKP_E_INVALID_ARG, "patch gather: bad shape (n %d, grid %d, p %d, ldo %d)",
                         n, grid, p, ldo);
    if ((int64_t)(grid + 1) * (grid + 1) * p > INT_MAX || (int64_t)n * ldo > INT_MAX)
        return ckp__fail(CKP_E_LIMIT, "patch gather: tensor too large for 32-bit indexing");
    const cl_int N = n, G = grid, P = p, LDO = ldo;
    const ckp__karg args[] = {CKP__KARG(pmap), CKP__KARG(x_id), CKP__KARG(y_id),
                              CKP__KARG(roi),  CKP__KARG(out),  CKP__KARG(N),
                              CKP__KARG(G),    CKP__KARG(P),    CKP__KARG(LDO)};
    const ckp__tuning row = t ? *t : ckp__tuning_for_queue(q);
    const size_t items[3] = {(size_t)n, 4, (size_t)nb};
    return ckp__launch(q, k, "ckp_patch_gather", args, CKP__COUNT(args), 3, items, row.wg_gather);
}

ckp_status ckp__transpose_enqueue(const ckp__tuning *t, cl_command_queue q, cl_kernel k,
                                  int32_t rows, int32_t cols, cl_mem in, cl_mem out, int32_t nb)
{
    if (!q || !k || !in || !out)
        return ckp__fail(CKP_E_INVALID_ARG, "transpose: NULL OpenCL object");
    if (ckp__check_batch("transpose", nb) != CKP_OK) return CKP_E_INVALID_ARG;
    if (rows <= 0 || cols <= 0)
        return ckp__fail(CKP_E_INVALID_ARG, "transpose: bad shape %dx%d", rows, cols);
    if ((int64_t)rows * cols > INT_MAX)
        return ckp__fail(CKP_E_LIMIT, "transpose: %dx%d too large", rows, cols);
    const cl_int R = rows, C = cols;
    const ckp__karg args[] = {CKP__KARG(in), CKP__KARG(out), CKP__KARG(R), CKP__KARG(C)};
    const ckp__tuning row = t ? *t : ckp__tuning_for_queue(q);
    /* 16 rows per work-item: fixed in the kernel (not a tuning macro) */
    const size_t items[3] = {(size_t)cols, ((size_t)rows + 15) / 16, (size_t)nb};
    return ckp__launch(q, k, "ckp_transpose", args, CKP__COUNT(args), 3, items, row.wg_gather);
}

/* 2-D launch over n points and nb RoIs with the row's small explicit local size. */
static ckp_status launch_points(const ckp__tuning *t, cl_command_queue q, cl_kernel k,
                                const char *name, const ckp__karg *args, size_t n_args, int32_t n,
                                int32_t nb)
{
    const ckp__tuning row = t ? *t : ckp__tuning_for_queue(q);
    const size_t items[2] = {(size_t)n, (size_t)nb};
    return ckp__launch(q, k, name, args, n_args, 2, items, row.wg_point);
}

ckp_status ckp__init_decode_enqueue(const ckp__tuning *t, cl_command_queue q, cl_kernel k,
                                    int32_t n, int32_t b, int32_t tb, cl_mem logits,
                                    cl_mem roi_logits, cl_mem x_logits, cl_mem y_logits,
                                    cl_mem x_id, cl_mem y_id, cl_mem roi, int32_t nb)
{
    if (!q || !k || !logits || !roi_logits || !x_logits || !y_logits || !x_id || !y_id || !roi)
        return ckp__fail(CKP_E_INVALID_ARG, "init decode: NULL OpenCL object");
    if (n <= 0 || b < 1 || tb < b || tb > 30)
        return ckp__fail(CKP_E_INVALID_ARG, "init decode: bad shape (n %d, b %d, tb %d)", n, b, tb);
    if (ckp__check_batch("init decode", nb) != CKP_OK) return CKP_E_INVALID_ARG;
    if ((int64_t)n * (1 + 2 * tb) > INT_MAX)
        return ckp__fail(CKP_E_LIMIT, "init decode: n %d too large", n);
    const cl_int N = n, B = b, TB = tb;
    const ckp__karg args[] = {CKP__KARG(logits),   CKP__KARG(roi_logits), CKP__KARG(x_logits),
                              CKP__KARG(y_logits), CKP__KARG(x_id),       CKP__KARG(y_id),
                              CKP__KARG(roi),      CKP__KARG(N),          CKP__KARG(B),
                              CKP__KARG(TB)};
    return launch_points(t, q, k, "ckp_init_decode", args, CKP__COUNT(args), n, nb);
}

ckp_status ckp__bit_update_enqueue(const ckp__tuning *t, cl_command_queue q, cl_kernel k, int32_t n,
                                   int32_t level, int32_t tb, cl_mem logits, cl_mem x_logits,
                                   cl_mem y_logits, cl_mem x_id, cl_mem y_id, int32_t nb)
{
    if (!q || !k || !logits || !x_logits || !y_logits || !x_id || !y_id)
        return ckp__fail(CKP_E_INVALID_ARG, "bit update: NULL OpenCL object");
    if (n <= 0 || level < 0 || tb <= level || tb > 30)
        return ckp__fail(CKP_E_INVALID_ARG, "bit update: bad shape (n %d, level %d, tb %d)", n,
                         level, tb);
    if (ckp__check_batch("bit update", nb) != CKP_OK) return CKP_E_INVALID_ARG;
    if ((int64_t)n * tb > INT_MAX || (int64_t)n * 2 > INT_MAX)
        return ckp__fail(CKP_E_LIMIT, "bit update: n %d, tb %d too large", n, tb);
    const cl_int N = n, L = level, TB = tb;
    const ckp__karg args[] = {CKP__KARG(logits), CKP__KARG(x_logits), CKP__KARG(y_logits),
                              CKP__KARG(x_id),   CKP__KARG(y_id),     CKP__KARG(N),
                              CKP__KARG(L),      CKP__KARG(TB)};
    return launch_points(t, q, k, "ckp_bit_update", args, CKP__COUNT(args), n, nb);
}
