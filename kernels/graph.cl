/*
 * graph.cl — point-major graph kernels of the CheckerPose GNN head: per-point Linear (GEMM with a
 * fused epilogue), EdgeConv neighbour max (factorised form), patch gather, transpose and the
 * bit-decode steps of the init head and the refinement blocks.
 *
 * Layouts: graph tensors are point-major [N][C] float32 with an explicit row stride (ld, in floats)
 * and, for outputs, a column offset, so results land straight in a concatenation buffer. Ids and
 * the roi flag are int32 [N]. Per-level logits are [total_bits][N] (level-major).
 * act(v) = max(v,0) + slope*min(v,0): slope 1 = none, 0 = ReLU, s = LeakyReLU(s).
 * No __local memory and no barriers anywhere (PoCL CPU style: one work-item = one register tile).
 *
 * The batch: NB RoIs, every tensor [NB][...] of the single-RoI layout given below. ckp_linear_pm
 * and ckp_copy_cols (util.cl) treat the NB*N rows as one matrix (the host passes N = NB*N); the
 * kernels whose rows refer to one RoI's other rows or maps take one more NDRange dimension for
 * the batch (its last), and work-item n of it handles RoI n.
 *
 * Kernel: ckp_linear_pm
 *   out[n*ldo + out_off + o] = act(bias[o] + sum_c x[n*ldx + c] * W[o][c]),  n < N, o < CO
 *   NDRange 2-D, global = (round_up(ceil(N / CKP_LIN_PT), lx), ceil(CO / CKP_LIN_CO)),
 *   local (lx, 1) with lx <= 4. Work-item (pb, cb) computes CKP_LIN_PT points (pb*CKP_LIN_PT ...) times
 *   CKP_LIN_CO output channels (cb*CKP_LIN_CO ...) in float16 accumulators; dim 0 walks point
 *   blocks so consecutive work-items reuse one weight panel. Rows past N are clamped for loads and
 *   never stored.
 *   w      packed [ceil(CO/CKP_LIN_CO)][CI][CKP_LIN_CO], channels past CO zero
 *          (host: ckp__linear_pack_weights_block)
 *   bias   [CO], read only when has_bias != 0
 *
 * Kernel: ckp_edgeconv_max
 *   out[i*ldo + out_off + c] = LReLU_slope(max_{k<K} A[j_k][c] + B[i][c] + bias[c]),
 *   j_k = knn[i*K + k] (clamped into [0, N)), A = ab[.][0..C), B = ab[.][C..2C), ab is [N][2C].
 *   NDRange 3-D, global = (round_up(N, lx), ceil(C / CKP_EC_CH), NB), local (lx, 1, 1) chosen by
 *   the host; the k-NN table is the same for every RoI.
 *   Work-item (i, cb) handles CKP_EC_CH channels with float16 loads; a channel tail is scalar.
 *   bias [C], read only when has_bias != 0.
 *
 * Kernel: ckp_patch_gather
 *   out[i*ldo + q*P + c] = roi[i] * pmap[Y_q][X_q][c], (Y,X)_q = (2y,2x), (2y+2,2x), (2y,2x+2),
 *   (2y+2,2x+2) for q = 0..3 (TL, BL, TR, BR), (x, y) = (x_id[i], y_id[i]) clamped into [0, G/2).
 *   pmap NHWC [(G+1)][(G+1)][P]. NDRange 3-D, global = (round_up(N, lx), 4, NB), local (lx, 1, 1).
 *
 * Kernel: ckp_transpose
 *   out[c*rows + r] = in[r*cols + c]. NDRange 3-D, global = (round_up(cols, lx), ceil(rows / 16),
 *   NB), local (lx, 1, 1);
 *   a work-item writes 16 consecutive rows of one output row.
 *
 * Kernel: ckp_init_decode
 *   logits [N][1+2B]: col 0 roi, 1..B x bits (MSB first), B+1..2B y bits. Writes roi_logits[i],
 *   x_logits[l*N + i], y_logits[l*N + i] (l < B; the logit arrays are [TB][N], TB >= B the
 *   total bit count), roi[i] = logit > 0, x_id/y_id = the bits as an integer, MSB first.
 *   NDRange 2-D, global = (N, NB).
 *
 * Kernel: ckp_bit_update
 *   logits [N][2] (x, y): x_logits[level*N + i] = logits[2i], x_id[i] = 2*x_id[i] + (logit > 0),
 *   same for y (ids updated in place); the logit arrays are [TB][N]. NDRange 2-D, global = (N, NB).
 *
 * Tuning macros (defaults here = the CPU row; the host passes its per-device-class row of
 * lib/tuning.c as -D and sizes NDRanges and the weight packing from the same row):
 *   CKP_LIN_PT  points per ckp_linear_pm work-item (default 8)
 *   CKP_LIN_CO  output channels per work-item = packed block width, a multiple of 16 (default 32)
 *   CKP_EC_CH   channels per ckp_edgeconv_max work-item, a multiple of 16 (default 32)
 * lx is the host's local size along dim 0, from the same row (CPU: <= 4 for ckp_linear_pm, 1 for
 * the gather kernels, 16 for the 1-D ones); no kernel uses __local memory, so any grouping is
 * valid.
 */
#ifndef CKP_LIN_PT
#define CKP_LIN_PT 8
#endif
#ifndef CKP_LIN_CO
#define CKP_LIN_CO 32
#endif
#define CKP_LIN_NV (CKP_LIN_CO / 16)
#ifndef CKP_EC_CH
#define CKP_EC_CH 32
#endif
#define CKP_EC_NV (CKP_EC_CH / 16)

__kernel void ckp_linear_pm(__global const float *restrict x, __global const float *restrict w,
                            __global const float *restrict bias, __global float *restrict out,
                            const int N, const int CI, const int CO, const int ldx, const int ldo,
                            const int out_off, const int has_bias, const float slope)
{
    const int pb = (int)get_global_id(0);
    const int cb = (int)get_global_id(1);
    const int n0 = pb * CKP_LIN_PT;
    if (n0 >= N) return;

    /* row pointers; rows past N repeat the last row (loaded, never stored) */
    const __global float *xr[CKP_LIN_PT];
#pragma unroll
    for (int p = 0; p < CKP_LIN_PT; ++p)
        xr[p] = x + (size_t)min(n0 + p, N - 1) * ldx;

    float16 acc[CKP_LIN_PT][CKP_LIN_NV];
#pragma unroll
    for (int p = 0; p < CKP_LIN_PT; ++p)
#pragma unroll
        for (int v = 0; v < CKP_LIN_NV; ++v)
            acc[p][v] = (float16)(0.0f);

    const __global float *wp = w + (size_t)cb * CI * CKP_LIN_CO;
    for (int c = 0; c < CI; ++c) {
        float16 wv[CKP_LIN_NV];
#pragma unroll
        for (int v = 0; v < CKP_LIN_NV; ++v)
            wv[v] = vload16(0, wp + c * CKP_LIN_CO + v * 16);
#pragma unroll
        for (int p = 0; p < CKP_LIN_PT; ++p) {
            const float16 a = (float16)(xr[p][c]);
#pragma unroll
            for (int v = 0; v < CKP_LIN_NV; ++v)
                acc[p][v] = fma(a, wv[v], acc[p][v]);
        }
    }

    /* epilogue: + bias, activation, store (vector path for full channel blocks) */
    const int co0 = cb * CKP_LIN_CO;
    if (co0 + CKP_LIN_CO <= CO) {
        float16 bv[CKP_LIN_NV];
#pragma unroll
        for (int v = 0; v < CKP_LIN_NV; ++v)
            bv[v] = has_bias ? vload16(0, bias + co0 + v * 16) : (float16)(0.0f);
#pragma unroll
        for (int p = 0; p < CKP_LIN_PT; ++p) {
            if (n0 + p < N) {
                __global float *o = out + (size_t)(n0 + p) * ldo + out_off + co0;
#pragma unroll
                for (int v = 0; v < CKP_LIN_NV; ++v) {
                    const float16 r = acc[p][v] + bv[v];
                    vstore16(fmax(r, (float16)(0.0f)) + slope * fmin(r, (float16)(0.0f)), 0,
                             o + v * 16);
                }
            }
        }
    } else {
        /* channel tail: scalar stores of the CO - co0 valid channels */
        const int nc = CO - co0;
#pragma unroll
        for (int p = 0; p < CKP_LIN_PT; ++p) {
            if (n0 + p < N) {
                __global float *o = out + (size_t)(n0 + p) * ldo + out_off + co0;
                float tmp[CKP_LIN_CO];
#pragma unroll
                for (int v = 0; v < CKP_LIN_NV; ++v)
                    vstore16(acc[p][v], 0, tmp + v * 16);
                for (int j = 0; j < nc; ++j) {
                    const float r = tmp[j] + (has_bias ? bias[co0 + j] : 0.0f);
                    o[j] = fmax(r, 0.0f) + slope * fmin(r, 0.0f);
                }
            }
        }
    }
}

__kernel void ckp_edgeconv_max(__global const float *restrict ab, __global const int *restrict knn,
                               __global const float *restrict bias, __global float *restrict out,
                               const int N, const int C, const int K, const int ldo,
                               const int out_off, const int has_bias, const float slope)
{
    const int i = (int)get_global_id(0);
    const int cb = (int)get_global_id(1);
    const int c0 = cb * CKP_EC_CH;
    if (i >= N || c0 >= C) return;
    const int lda = 2 * C;
    ab += (size_t)get_global_id(2) * N * lda;
    out += (size_t)get_global_id(2) * N * ldo;
    const __global int *nb = knn + (size_t)i * K;
    const __global float *brow = ab + (size_t)i * lda + C; /* B[i][.] */
    __global float *o = out + (size_t)i * ldo + out_off;

    if (c0 + CKP_EC_CH <= C) {
        float16 m[CKP_EC_NV];
#pragma unroll
        for (int v = 0; v < CKP_EC_NV; ++v)
            m[v] = (float16)(-INFINITY);
        for (int k = 0; k < K; ++k) {
            const int j = clamp(nb[k], 0, N - 1);
            const __global float *arow = ab + (size_t)j * lda + c0;
#pragma unroll
            for (int v = 0; v < CKP_EC_NV; ++v)
                m[v] = fmax(m[v], vload16(0, arow + v * 16));
        }
#pragma unroll
        for (int v = 0; v < CKP_EC_NV; ++v) {
            float16 r = m[v] + vload16(0, brow + c0 + v * 16);
            if (has_bias) r += vload16(0, bias + c0 + v * 16);
            vstore16(fmax(r, (float16)(0.0f)) + slope * fmin(r, (float16)(0.0f)), 0,
                     o + c0 + v * 16);
        }
    } else {
        /* channel tail: one channel at a time */
        for (int c = c0; c < C; ++c) {
            float m = -INFINITY;
            for (int k = 0; k < K; ++k) {
                const int j = clamp(nb[k], 0, N - 1);
                m = fmax(m, ab[(size_t)j * lda + c]);
            }
            const float r = m + brow[c] + (has_bias ? bias[c] : 0.0f);
            o[c] = fmax(r, 0.0f) + slope * fmin(r, 0.0f);
        }
    }
}

__kernel void ckp_patch_gather(__global const float *restrict pmap,
                               __global const int *restrict x_id, __global const int *restrict y_id,
                               __global const int *restrict roi, __global float *restrict out,
                               const int N, const int G, const int P, const int ldo)
{
    const int i = (int)get_global_id(0);
    const int q = (int)get_global_id(1);
    if (i >= N || q >= 4) return;
    const size_t img = get_global_id(2);
    pmap += img * (G + 1) * (G + 1) * P;
    x_id += img * N, y_id += img * N, roi += img * N;
    out += img * N * ldo;
    const int hg = G / 2;
    const int x = clamp(x_id[i], 0, hg - 1);
    const int y = clamp(y_id[i], 0, hg - 1);
    const int Y = 2 * y + ((q & 1) ? 2 : 0); /* q = 0 TL, 1 BL, 2 TR, 3 BR */
    const int X = 2 * x + ((q & 2) ? 2 : 0);
    const float r = (float)roi[i];
    const __global float *src = pmap + ((size_t)Y * (G + 1) + X) * P;
    __global float *dst = out + (size_t)i * ldo + q * P;
    int c = 0;
    for (; c + 16 <= P; c += 16)
        vstore16(r * vload16(0, src + c), 0, dst + c);
    for (; c < P; ++c)
        dst[c] = r * src[c];
}

__kernel void ckp_transpose(__global const float *restrict in, __global float *restrict out,
                            const int rows, const int cols)
{
    const int c = (int)get_global_id(0);
    const int r0 = (int)get_global_id(1) * 16;
    if (c >= cols || r0 >= rows) return;
    in += (size_t)get_global_id(2) * rows * cols;
    out += (size_t)get_global_id(2) * rows * cols;
    const int nr = min(16, rows - r0);
    __global float *dst = out + (size_t)c * rows + r0;
    for (int t = 0; t < nr; ++t)
        dst[t] = in[(size_t)(r0 + t) * cols + c];
}

__kernel void ckp_init_decode(__global const float *restrict logits,
                              __global float *restrict roi_logits,
                              __global float *restrict x_logits, __global float *restrict y_logits,
                              __global int *restrict x_id, __global int *restrict y_id,
                              __global int *restrict roi, const int N, const int B, const int TB)
{
    const int i = (int)get_global_id(0);
    if (i >= N) return;
    const size_t img = get_global_id(1);
    logits += img * N * (1 + 2 * B);
    roi_logits += img * N, roi += img * N, x_id += img * N, y_id += img * N;
    x_logits += img * TB * N, y_logits += img * TB * N;
    const __global float *row = logits + (size_t)i * (1 + 2 * B);
    const float rl = row[0];
    roi_logits[i] = rl;
    roi[i] = rl > 0.0f ? 1 : 0;
    int xi = 0, yi = 0;
    for (int l = 0; l < B; ++l) {
        const float xl = row[1 + l], yl = row[1 + B + l];
        x_logits[(size_t)l * N + i] = xl;
        y_logits[(size_t)l * N + i] = yl;
        xi = 2 * xi + (xl > 0.0f ? 1 : 0);
        yi = 2 * yi + (yl > 0.0f ? 1 : 0);
    }
    x_id[i] = xi;
    y_id[i] = yi;
}

__kernel void ckp_bit_update(__global const float *restrict logits,
                             __global float *restrict x_logits, __global float *restrict y_logits,
                             __global int *restrict x_id, __global int *restrict y_id, const int N,
                             const int level, const int TB)
{
    const int i = (int)get_global_id(0);
    if (i >= N) return;
    const size_t img = get_global_id(1);
    logits += img * N * 2;
    x_id += img * N, y_id += img * N;
    x_logits += img * TB * N, y_logits += img * TB * N;
    const float xl = logits[2 * i], yl = logits[2 * i + 1];
    x_logits[(size_t)level * N + i] = xl;
    y_logits[(size_t)level * N + i] = yl;
    x_id[i] = 2 * x_id[i] + (xl > 0.0f ? 1 : 0);
    y_id[i] = 2 * y_id[i] + (yl > 0.0f ? 1 : 0);
}
