/*
 * map_ops.h — private host side of the feature-map kernels of kernels/maps.cl: transposed conv
 * (ckp_convt3s2), max-pool (ckp_maxpool3s2), HRNet fuse add (ckp_add_upsample), bilinear x2 +
 * concat (ckp_upsample_bilinear_concat) and the CHW <-> HWC reorders (ckp_chw_to_hwc,
 * ckp_hwc_to_chw). All maps are NHWC float32 (a batch: nb maps one after another), unless
 * stated otherwise.
 *
 * Each *_enqueue(_t) sets the arguments of `k` (a kernel object of the named kernel, not shared
 * between threads) and enqueues one launch on `q`, with the tile and local sizes of tuning row
 * `t` as ckp__conv_enqueue takes it (conv.h); it does not wait. `nb` (1..CKP_MAX_BATCH) is the
 * batch: every map argument holds nb maps of the shape given, one after another. Errors:
 * CKP_E_INVALID_ARG (NULL object, bad size or batch), CKP_E_LIMIT (index range over INT_MAX),
 * CKP_E_CL / CKP_E_CL_RESOURCES via ckp__cl_fail.
 */
#ifndef CKP_MAP_OPS_H
#define CKP_MAP_OPS_H

#include <stddef.h>
#include <stdint.h>

#include "ckp_cl.h"
#include "conv.h"
#include "tuning.h" /* tile sizes (CKP__CONVT_CO, CKP__CONVT_PX, CKP__MAPS_PX: the CPU row) */

/* ConvTranspose2d k3 s2 p1 output_padding 1: in [h][w][ci] -> out [2h][2w][co],
 * out[o, 2iy-1+ky, 2ix-1+kx] += in[i, iy, ix] * W[i][o][ky][kx], then + bias, then act.
 * The packer takes the PyTorch layout [ci][co][3][3] and writes
 * [ceil(co/block)][ky 3][ci][kx 3][block] (channels past co zero; block: the tuning row's
 * convt_co); allocation and errors as ckp__pack_alloc (conv.h). */
ckp_status ckp__convt_pack_weights_block(const float *w_iokk, int32_t ci, int32_t co, int32_t block,
                                         float **packed, size_t *n_floats);
/* Kernel ckp_convt3s2. `bias` may be NULL (no bias); `act`/`slope` as in ckp__conv_desc. */
ckp_status ckp__convt_enqueue(const ckp__tuning *t, cl_command_queue q, cl_kernel k, int32_t h,
                              int32_t w, int32_t ci, int32_t co, cl_mem in, cl_mem w_packed,
                              cl_mem bias, cl_mem out, ckp__conv_act act, float slope, int32_t nb);

/* Max-pool 3x3 stride 2 pad 1 (ResNet stem; padding never wins: -inf): in [h][w][c] -> out
 * [oh][ow][c], oh = (h + 2 - 3)/2 + 1. Kernel ckp_maxpool3s2. */
ckp_status ckp__maxpool3s2_enqueue(const ckp__tuning *t, cl_command_queue q, cl_kernel k, int32_t h,
                                   int32_t w, int32_t c, cl_mem in, cl_mem out, int32_t nb);

/* HRNet fuse term: out[y][x][c] = base[y][x][c] + src[y >> shift][x >> shift][c], then ReLU if relu
 * != 0. base and out are [h][w][c], src is [h >> shift][w >> shift][c] (h, w multiples of 2^shift,
 * shift 0..15); shift 0 = plain add. out may be the same buffer as base (in-place accumulation).
 * Kernel ckp_add_upsample. */
ckp_status ckp__add_upsample_enqueue(const ckp__tuning *t, cl_command_queue q, cl_kernel k,
                                     int32_t h, int32_t w, int32_t c, int32_t shift, cl_mem base,
                                     cl_mem src, cl_mem out, int32_t relu, int32_t nb);

/* Decoder: out [2h][2w][ca+cb] = bilinear x2 (align_corners=True: src coordinate = dst *
 * (h-1)/(2h-1), same for x) of concat[a [h][w][ca], b [h][w][cb]] along channels (a first). cb may
 * be 0 (b unused, may be NULL). Kernel ckp_upsample_bilinear_concat. */
ckp_status ckp__upsample_bilinear_concat_enqueue(const ckp__tuning *t, cl_command_queue q,
                                                 cl_kernel k, int32_t h, int32_t w, int32_t ca,
                                                 int32_t cb, cl_mem a, cl_mem b, cl_mem out,
                                                 int32_t nb);

/* CHW float [c][h][w] -> HWC [h][w][c] (network input; kernel ckp_chw_to_hwc), and HWC -> CHW
 * (for the seg logits output; kernel ckp_hwc_to_chw). */
ckp_status ckp__chw_to_hwc_enqueue(const ckp__tuning *t, cl_command_queue q, cl_kernel k, int32_t c,
                                   int32_t h, int32_t w, cl_mem in, cl_mem out, int32_t nb);
ckp_status ckp__hwc_to_chw_enqueue(const ckp__tuning *t, cl_command_queue q, cl_kernel k, int32_t c,
                                   int32_t h, int32_t w, cl_mem in, cl_mem out, int32_t nb);

#endif /* CKP_MAP_OPS_H */
