/*
 * conv2d.cl — direct float32 2-D convolution, NHWC, a batch of NB images, with a fused epilogue.
 *
 * Kernel: ckp_conv2d_nhwc
 *   out[oy][ox][o] = act( bias[o] + residual[oy][ox][o]
 *       + sum_{ky,kx,c} in[oy*S - pad_top + ky][ox*S - pad_left + kx][c] * W[o][c][ky][kx] )
 *   Input positions outside [0,H)x[0,W) read as zero (zero padding). The output size OH x OW is
 *   an argument, so the bottom/right padding is implied and may differ from top/left.
 *   act(v) = max(v,0) + slope*min(v,0): slope 1 = none, 0 = ReLU, s = LeakyReLU(s).
 *
 * NDRange: 3-D, global = (round_up(ceil(OW / CKP_CONV_PX), lx), NB * OH, ceil(CO / CKP_CONV_CO)).
 *   Dim 1 walks the output rows of image 0, then of image 1, ...: work-item (bx, n*OH + oy, cb)
 *   reads image n and writes its output. Work-item (bx, oy, cb) of an image computes a register
 *   tile of CKP_CONV_PX consecutive output pixels of row oy (ox = bx*CKP_CONV_PX ...) times
 *   CKP_CONV_CO output channels (cb*CKP_CONV_CO ...), held in float16 accumulators; it loops over
 *   ky, kx, c inside. Work-items past the row end return.
 *   Local size: explicit, (lx, 1, 1), lx from the host's tuning row (CPU: <= 4; no barriers, no
 *   __local, so any lx is valid).
 *
 * Layouts:
 *   in        NHWC  [NB][H][W][CI]            float32
 *   w         packed (host: ckp__conv_pack_weights_block), one panel per channel block cb:
 *             [KH][KW][CI][BW] at w + cb*KH*KW*CI*CKP_CONV_CO, BW = min(CKP_CONV_CO,
 *             CO - cb*CKP_CONV_CO): no padding channels. The host appends CKP_CONV_CO zeros, which
 *             the vector loads of a narrow last panel may reach; those lanes land in accumulators
 *             that are never stored.
 *             wrow != 0: output row oy uses its own packed weights at w + oy*wrow (the batched
 *             1x1 product of a Winograd convolution, winograd.cl, run with NB = 1); 0 for a
 *             convolution. The weights are shared by the NB images.
 *   bias      [CO]
 *   residual  NHWC [NB][OH][OW][CO], read only when has_res != 0 (may be a NULL buffer otherwise)
 *   out       NHWC [NB][OH][OW][CO]
 *
 * Tuning macros (defaults here = the CPU row; the host passes its per-device-class row of
 * lib/tuning.c as -D and sizes the NDRange and the weight packing from the same row):
 *   CKP_CONV_PX  output pixels per work-item along W (default 8)
 *   CKP_CONV_CO  output channels per work-item = packed block width, a multiple of 16 (default 32)
 */
#ifndef CKP_CONV_PX
#define CKP_CONV_PX 8
#endif
#ifndef CKP_CONV_CO
#define CKP_CONV_CO 32
#endif
#define CKP_CONV_NV (CKP_CONV_CO / 16)

__kernel void ckp_conv2d_nhwc(__global const float *restrict in, __global const float *restrict w,
                              __global const float *restrict bias,
                              __global const float *restrict residual, __global float *restrict out,
                              const int H, const int W, const int CI, const int OH, const int OW,
                              const int CO, const int KH, const int KW, const int S,
                              const int pad_top, const int pad_left, const int has_res,
                              const int wrow, const float slope)
{
    const int bx = (int)get_global_id(0);
    const int img = (int)get_global_id(1) / OH; /* the batch: NB * OH rows along dim 1 */
    const int oy = (int)get_global_id(1) - img * OH;
    const int cb = (int)get_global_id(2);
    const int ox0 = bx * CKP_CONV_PX;
    if (ox0 >= OW) return;
    in += (size_t)img * H * W * CI;
    out += (size_t)img * OH * OW * CO;
    if (has_res) residual += (size_t)img * OH * OW * CO;

    float16 acc[CKP_CONV_PX][CKP_CONV_NV];
#pragma unroll
    for (int p = 0; p < CKP_CONV_PX; ++p)
#pragma unroll
        for (int v = 0; v < CKP_CONV_NV; ++v)
            acc[p][v] = (float16)(0.0f);

    const int ix0 = ox0 * S - pad_left;          /* input x of pixel 0 at kx = 0 */
    const int ixl = ix0 + (CKP_CONV_PX - 1) * S; /* input x of the last pixel at kx = 0 */
    const int pstep = S * CI; /* input stride between neighbouring output pixels */
    const int bw = min(CKP_CONV_CO, CO - cb * CKP_CONV_CO); /* this panel's width */
    const int wpix = CI * bw;                               /* packed weights per (ky, kx) */
    const __global float *wcb = w + (size_t)oy * wrow + (size_t)cb * KH * KW * CI * CKP_CONV_CO;

    for (int ky = 0; ky < KH; ++ky) {
        const int iy = oy * S - pad_top + ky;
        if (iy < 0 || iy >= H) continue; /* a zero row contributes nothing */
        const __global float *irow = in + (size_t)iy * W * CI;
        for (int kx = 0; kx < KW; ++kx) {
            const __global float *wp = wcb + (ky * KW + kx) * wpix;
            if (ix0 + kx >= 0 && ixl + kx < W) {
                /* interior: every pixel of the tile reads a valid input column */
                const __global float *ip = irow + (ix0 + kx) * CI;
                for (int c = 0; c < CI; ++c) {
                    float16 wv[CKP_CONV_NV];
#pragma unroll
                    for (int v = 0; v < CKP_CONV_NV; ++v)
                        wv[v] = vload16(0, wp + c * bw + v * 16);
#pragma unroll
                    for (int p = 0; p < CKP_CONV_PX; ++p) {
                        const float16 a = (float16)(ip[p * pstep + c]);
#pragma unroll
                        for (int v = 0; v < CKP_CONV_NV; ++v)
                            acc[p][v] = fma(a, wv[v], acc[p][v]);
                    }
                }
            } else {
                /* border: clamp each pixel's column into range and zero it with a 0/1 mask */
                int off[CKP_CONV_PX];
                float msk[CKP_CONV_PX];
#pragma unroll
                for (int p = 0; p < CKP_CONV_PX; ++p) {
                    const int ix = ix0 + kx + p * S;
                    const int ok = ix >= 0 && ix < W;
                    off[p] = (ok ? ix : 0) * CI;
                    msk[p] = ok ? 1.0f : 0.0f;
                }
                for (int c = 0; c < CI; ++c) {
                    float16 wv[CKP_CONV_NV];
#pragma unroll
                    for (int v = 0; v < CKP_CONV_NV; ++v)
                        wv[v] = vload16(0, wp + c * bw + v * 16);
#pragma unroll
                    for (int p = 0; p < CKP_CONV_PX; ++p) {
                        const float16 a = (float16)(irow[off[p] + c] * msk[p]);
#pragma unroll
                        for (int v = 0; v < CKP_CONV_NV; ++v)
                            acc[p][v] = fma(a, wv[v], acc[p][v]);
                    }
                }
            }
        }
    }

    /* epilogue: + bias, + residual, activation, store (vector path for full channel blocks) */
    const int co0 = cb * CKP_CONV_CO;
    if (co0 + CKP_CONV_CO <= CO) {
        float16 bv[CKP_CONV_NV];
#pragma unroll
        for (int v = 0; v < CKP_CONV_NV; ++v)
            bv[v] = vload16(0, bias + co0 + v * 16);
#pragma unroll
        for (int p = 0; p < CKP_CONV_PX; ++p) {
            const int ox = ox0 + p;
            if (ox < OW) {
                const size_t o = ((size_t)oy * OW + ox) * CO + co0;
#pragma unroll
                for (int v = 0; v < CKP_CONV_NV; ++v) {
                    float16 r = acc[p][v] + bv[v];
                    if (has_res) r += vload16(0, residual + o + v * 16);
                    r = fmax(r, (float16)(0.0f)) + slope * fmin(r, (float16)(0.0f));
                    vstore16(r, 0, out + o + v * 16);
                }
            }
        }
    } else {
        /* channel tail: scalar stores of the CO - co0 valid channels */
        const int nc = CO - co0;
#pragma unroll
        for (int p = 0; p < CKP_CONV_PX; ++p) {
            const int ox = ox0 + p;
            if (ox < OW) {
                const size_t o = ((size_t)oy * OW + ox) * CO + co0;
                float tmp[CKP_CONV_CO];
#pragma unroll
                for (int v = 0; v < CKP_CONV_NV; ++v)
                    vstore16(acc[p][v], 0, tmp + v * 16);
                for (int j = 0; j < nc; ++j) {
                    float r = tmp[j] + bias[co0 + j];
                    if (has_res) r += residual[o + j];
                    r = fmax(r, 0.0f) + slope * fmin(r, 0.0f);
                    out[o + j] = r;
                }
            }
        }
    }
}
