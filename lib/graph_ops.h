/*
 * graph_ops.h — private host side of the point-major graph kernels (kernels/graph.cl).
 *
 * Layouts: graph tensors are point-major [N][C] float32 (row n contiguous) with explicit row
 * strides (ld*, in floats) and output column offsets, so that results can be written straight into
 * a concatenation buffer. Ids and the roi flag are int32 buffers [N]. Per-level logits are
 * [total_bits][N]. All enqueue functions set the kernel's arguments (a kernel object must not be
 * shared between threads), enqueue one launch on `q` and do not wait. Output regions must not
 * overlap the inputs. The tuning row `t` of each is the one the program was built with, as for
 * ckp__conv_enqueue (conv.h). `nb` (1..CKP_MAX_BATCH) is the batch of RoIs: every tensor but
 * the k-NN table holds nb of the shape given, one after another (a batch of nb for
 * ckp__linear_enqueue is n*nb rows). Common errors: CKP_E_INVALID_ARG (NULL object, bad
 * size/stride/batch), CKP_E_LIMIT (an index over INT_MAX), CKP_E_CL / CKP_E_CL_RESOURCES via
 * ckp__cl_fail.
 */
#ifndef CKP_GRAPH_OPS_H
#define CKP_GRAPH_OPS_H

#include <stddef.h>
#include <stdint.h>

#include "ckp_cl.h"
#include "conv.h"
#include "tuning.h" /* tile sizes (CKP__LIN_PT, CKP__LIN_CO, CKP__EC_CH: the CPU row) */

/* Packs a PyTorch Linear weight [co][ci] into the kernel layout [ceil(co/block)][ci][block]
 * (block: the tuning row's lin_co), zero-filling channels past co; allocation and errors as
 * ckp__pack_alloc (conv.h). */
ckp_status ckp__linear_pack_weights_block(const float *w_oi, int32_t co, int32_t ci, int32_t block,
                                          float **packed, size_t *n_floats);
/* out[n*ldo + out_off + o] = act(bias[o] + sum_c x[n*ldx + c] * W[o][c]) for n < N, o < co.
 * x holds n rows of stride ldx >= ci; w_packed comes from ckp__linear_pack_weights_block (block =
 * the row's lin_co); bias (co floats) may be NULL (zero); out rows have stride ldo >= out_off + co.
 * act NONE / RELU / LEAKY (slope used only for LEAKY). Kernel: ckp_linear_pm. */
ckp_status ckp__linear_enqueue(const ckp__tuning *t, cl_command_queue q, cl_kernel k, int32_t n,
                               int32_t ci, int32_t co, cl_mem x, int32_t ldx, cl_mem w_packed,
                               cl_mem bias /*nullable*/, cl_mem out, int32_t ldo, int32_t out_off,
                               ckp__conv_act act, float slope);

/* EdgeConv max aggregation (factorised form). ab is [N][2C] (A = columns 0..C-1, B = C..2C-1), as
 * produced by ckp__linear_enqueue with weights [Wa ; Wb - Wa] (see ckp__edgeconv_split_weights);
 * knn [N][K] int32 (neighbour indices, self included; out-of-range indices are clamped into
 * [0, N), never read out of bounds).
 * out[i*ldo + out_off + c] = LReLU_slope( max_{j in knn[i]} A[j][c] + B[i][c] + bias[c] ).
 * bias (c floats) may be NULL (zero). Requires ldo >= out_off + c. Kernel: ckp_edgeconv_max. */
ckp_status ckp__edgeconv_max_enqueue(const ckp__tuning *t, cl_command_queue q, cl_kernel k,
                                     int32_t n, int32_t c, int32_t kk, cl_mem ab, cl_mem knn,
                                     cl_mem bias, float slope, cl_mem out, int32_t ldo,
                                     int32_t out_off, int32_t nb);

/* From a BN-folded EdgeConv weight [co][2*ci] (columns 0..ci-1 act on x_j - x_i, ci..2ci-1 on x_i)
 * builds the Linear weight [2*co][ci] = [Wa ; Wb - Wa] (row-major, allocated with ckp__malloc).
 * Errors: CKP_E_INVALID_ARG, CKP_E_LIMIT, CKP_E_NOMEM. */
ckp_status ckp__edgeconv_split_weights(const float *w, int32_t co, int32_t ci, float **out);

/* Patch gather-fusion. pmap: NHWC [(grid+1)][(grid+1)][p] (the 2x2 conv output, pad 1). For
 * keypoint i with previous cell (x, y) = (x_id[i], y_id[i]) in [0, grid/2) (clamped into it on the
 * device): out[i*ldo + q*p + c] = roi[i] * pmap[Y_q][X_q][c] with (Y,X)_q = (2y,2x), (2y+2,2x),
 * (2y,2x+2), (2y+2,2x+2) for q = 0..3 (TL, BL, TR, BR). Writes columns 0..4p-1; requires grid even
 * >= 2 and ldo >= 4p. Kernel: ckp_patch_gather. */
ckp_status ckp__patch_gather_enqueue(const ckp__tuning *t, cl_command_queue q, cl_kernel k,
                                     int32_t n, int32_t grid, int32_t p, cl_mem pmap, cl_mem x_id,
                                     cl_mem y_id, cl_mem roi, cl_mem out, int32_t ldo, int32_t nb);

/* out[c*rows + r] = in[r*cols + c] (e.g. the init conv1x1 NHWC output [64 pixels][N] -> G0
 * [N][64]). Kernel: ckp_transpose. */
ckp_status ckp__transpose_enqueue(const ckp__tuning *t, cl_command_queue q, cl_kernel k,
                                  int32_t rows, int32_t cols, cl_mem in, cl_mem out, int32_t nb);

/* Init head decode. logits [N][1+2b] (col 0 roi, 1..b x bits MSB first, b+1..2b y bits). Writes
 * roi_logits[i], x_logits[l*N + i] and y_logits[l*N + i] for l < b (x_logits/y_logits are
 * [tb][N], tb = total_bits), roi[i] = logit > 0, x_id[i] = sum_l (x bit l > 0) << (b-1-l),
 * same for y. Requires 1 <= b <= tb <= 30. Kernel: ckp_init_decode. */
ckp_status ckp__init_decode_enqueue(const ckp__tuning *t, cl_command_queue q, cl_kernel k,
                                    int32_t n, int32_t b, int32_t tb, cl_mem logits,
                                    cl_mem roi_logits, cl_mem x_logits, cl_mem y_logits,
                                    cl_mem x_id, cl_mem y_id, cl_mem roi, int32_t nb);

/* Refinement bit update. logits [N][2] (x, y); writes x_logits[level*N + i], y_logits[level*N + i]
 * (the logit arrays are [tb][N]) and x_id = 2*x_id + (x logit > 0), y_id likewise (in place).
 * Requires 0 <= level < tb <= 30. Kernel: ckp_bit_update. */
ckp_status ckp__bit_update_enqueue(const ckp__tuning *t, cl_command_queue q, cl_kernel k, int32_t n,
                                   int32_t level, int32_t tb, cl_mem logits, cl_mem x_logits,
                                   cl_mem y_logits, cl_mem x_id, cl_mem y_id, int32_t nb);

#endif /* CKP_GRAPH_OPS_H */
