/*
 * conv.h — private host side of the direct NHWC convolution kernel (kernels/conv2d.cl).
 */
#ifndef CKP_CONV_H
#define CKP_CONV_H

#include <stddef.h>
#include <stdint.h>

#include "ckp_cl.h"
#include "tuning.h" /* the tile sizes (CKP__CONV_CO, CKP__CONV_PX: the CPU row) */

/* Epilogue activation. */
typedef enum ckp__conv_act {
    CKP__ACT_NONE = 0,
    CKP__ACT_RELU = 1,
    CKP__ACT_LEAKY = 2
} ckp__conv_act;

/* One convolution layer, per image of a batch (the launch takes nb): NHWC in [h][w][ci] -> NHWC
 * out [oh][ow][co]. Input position (oy*stride - pad_top + ky, ox*stride - pad_left + kx);
 * outside the input reads zero, so the bottom/right padding is whatever oh/ow imply. */
typedef struct ckp__conv_desc {
    int32_t h, w, ci;
    int32_t oh, ow, co;
    int32_t kh, kw;
    int32_t stride;            /* 1 or 2 */
    int32_t pad_top, pad_left; /* >= 0 */
    ckp__conv_act act;
    float slope;          /* LeakyReLU negative slope (CKP__ACT_LEAKY only) */
    int32_t w_row_stride; /* 0: one weight set; else output row oy uses w + oy * w_row_stride floats
                             (the batched 1x1 product of a Winograd convolution) */
} ckp__conv_desc;

/* The kernels' epilogue slope of an activation: act(v) = max(v,0) + slope*min(v,0), i.e. 1 for
 * NONE, 0 for RELU, `slope` for LEAKY. An unknown activation is CKP_E_INVALID_ARG
 * ("who: unknown activation N"). */
ckp_status ckp__act_slope(ckp__conv_act act, float slope, const char *who, cl_float *out);

/* Output size of a symmetric-padding conv along one axis: (in + 2*pad - k) / stride + 1. */
static inline int32_t ckp__conv_out_size(int32_t in, int32_t k, int32_t stride, int32_t pad)
{
    return (in + 2 * pad - k) / stride + 1;
}

/* The zeroed buffer of a weight packer named `what` in messages ("conv pack"): `src` its input
 * (checked for NULL), dims (n_dims of them, each > 0) the tensor's shape with the blocked
 * channel count first, block > 0 a multiple of 16. *packed receives ceil(dims[0] / block) *
 * block * dims[1] * ... floats (ckp__calloc; free with ckp__free) and *n their count; both
 * are cleared first. Errors: CKP_E_INVALID_ARG, CKP_E_LIMIT (over INT_MAX floats),
 * CKP_E_NOMEM. */
ckp_status ckp__pack_alloc(const char *what, const void *src, const int *dims, int n_dims,
                           int block, float **packed, size_t *n);
/* Packs PyTorch OIHW weights [co][ci][kh][kw] into the kernel layout: ceil(co/block) panels
 * [kh][kw][ci][bw], bw = block for all but the last, which holds the co - (nb-1)*block channels
 * left (no padding channels: the device keeps the file's weight count), then `block` zeros that
 * the kernel's vector loads of a narrow last panel may reach. `block` is the tuning row's conv_co
 * (CKP_CONV_CO of the program), a multiple of 16. *n = co*ci*kh*kw + block floats (ckp__calloc;
 * free with ckp__free). Errors: CKP_E_INVALID_ARG, CKP_E_LIMIT (over INT_MAX floats),
 * CKP_E_NOMEM. */
ckp_status ckp__conv_pack_weights_block(const float *oihw, int co, int ci, int kh, int kw,
                                        int block, float **packed, size_t *n);
/* ---- Winograd F(2x2, 3x3) (kernels/winograd.cl) ----------------------------------------------
 * A 3x3, stride 1, pad 1 convolution with ci and co multiples of 16 is run as: ckp_wino_in
 * (input tiles -> V [16][T][ci]), ckp_conv2d_nhwc as a batched 1x1 product (H = 16 rows xi,
 * W = T tiles, w_row_stride = one packed U[xi]) into M [16][T][co], and ckp_wino_out (M -> the
 * output with bias, residual and activation). T = ceil(h/2) * ceil(w/2), or, for a band of
 * `rows` tile rows from tile row ty0 (the three steps once per band, V and M holding only the
 * band's rows * ceil(w/2) tiles), that many: the same results, with less scratch memory. */

/* 1 when `d` is planned as a Winograd convolution: 3x3, stride 1, pad 1, same size out, ci and
 * co multiples of 16, ci >= 32 and at least 64 output tiles (smaller layers gain nothing over
 * the direct kernel). */
int ckp__wino_eligible(const ckp__conv_desc *d);
/* Tiles of an h x w map: ceil(h/2) * ceil(w/2). */
static inline int32_t ckp__wino_tiles(int32_t h, int32_t w)
{
    return ((h + 1) / 2) * ((w + 1) / 2);
}
/* Transforms OIHW 3x3 weights into U[xi] = (G g G^T)[a][b] (xi = 4a + b; float64, rounded to
 * float32) and packs the 16 matrices as 1x1 layers of block `block`, one after another:
 * *packed holds 16 * *row_stride floats (ckp__malloc). Errors as ckp__conv_pack_weights_block. */
ckp_status ckp__wino_pack_weights(const float *oihw, int co, int ci, int block, float **packed,
                                  size_t *n, int32_t *row_stride);
/* Kernel ckp_wino_in: NHWC in [h][w][c] -> v [16][rows * ceil(w/2)][c], the tiles of tile rows
 * ty0 .. ty0 + rows - 1 (all: 0, ceil(h/2)). With a batch of nb maps (1..CKP_MAX_BATCH, as for
 * every launcher here): in [nb][h][w][c] -> v [16][nb][rows * ceil(w/2)][c], and the product
 * between the transforms is one ckp_conv2d_nhwc over nb times the tiles (with nb 1). */
ckp_status ckp__wino_in_enqueue(cl_command_queue q, cl_kernel k, int32_t h, int32_t w, int32_t c,
                                int32_t ty0, int32_t rows, cl_mem in, cl_mem v, int32_t nb);
/* Kernel ckp_wino_out: m [16][rows * ceil(ow/2)][co] -> the output rows of tile rows ty0 ..
 * ty0 + rows - 1 of out [oh][ow][co] = act(bias + residual + A^T M A); residual may be NULL. */
ckp_status ckp__wino_out_enqueue(cl_command_queue q, cl_kernel k, int32_t oh, int32_t ow,
                                 int32_t co, int32_t ty0, int32_t rows, cl_mem m, cl_mem bias,
                                 cl_mem residual, cl_mem out, ckp__conv_act act, float slope,
                                 int32_t nb);

/* Sets the arguments of `k` (a ckp_conv2d_nhwc kernel object, not shared between threads) and
 * enqueues one launch on `q`, with the tile sizes and local size of tuning row `t` (the one the
 * program was built with: the context's; NULL = the row of q's device class). `w` holds weights
 * packed with block t->conv_co, `bias` co floats, `residual` (NULL for none) and `out` oh*ow*co
 * floats per image of the batch of nb (in, residual and out hold nb images one after another;
 * the weights serve them all). Does not wait. Errors: CKP_E_INVALID_ARG (bad descriptor, nb
 * outside 1..CKP_MAX_BATCH), CKP_E_LIMIT (index range over INT_MAX), CKP_E_CL /
 * CKP_E_CL_RESOURCES via ckp__cl_fail. */
ckp_status ckp__conv_enqueue(const ckp__tuning *t, cl_command_queue q, cl_kernel k,
                             const ckp__conv_desc *d, cl_mem in, cl_mem w, cl_mem bias,
                             cl_mem residual, cl_mem out, int32_t nb);

#endif /* CKP_CONV_H */
