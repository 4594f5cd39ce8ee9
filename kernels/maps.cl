/*
 * maps.cl — feature-map operators around the convolutions, NHWC float32, a batch of NB maps:
 * transposed convolution (decoder), max-pool (ResNet stem), HRNet fuse add with nearest
 * upsampling, bilinear x2 upsampling fused with the skip concat, and CHW <-> HWC reorders.
 * All kernels: no __local, no barriers; one work-item loops over channels (or a register tile)
 * inside; work-items past the end of the NDRange return. Local size: small and explicit (host).
 * The batch: every tensor is [NB][...] of the single-map layout given below, and the NDRange has
 * one more dimension for it (dim 2 of the 2-D kernels; ckp_convt3s2 folds it into dim 1, NB * 2H
 * rows), so work-item n of that dimension reads map n and writes output n.
 *
 * ---------------------------------------------------------------------------------------------
 * Kernel: ckp_convt3s2 — ConvTranspose2d(k3, stride 2, pad 1, output_padding 1)
 *   out[oy][ox][o] = act( bias[o] + sum_{iy,ix,ky,kx,c : oy = 2iy-1+ky, ox = 2ix-1+kx}
 *                                   in[iy][ix][c] * W[c][o][ky][kx] ),  OH = 2H, OW = 2W.
 *   Gathered per output parity (sub-pixel form, no zero-stuffing, no wasted FLOPs):
 *     even row oy = 2m:   ky = 1 at iy = m
 *     odd row  oy = 2m+1: ky = 2 at iy = m, and ky = 0 at iy = m+1 (if m+1 < H)
 *     and the same along x: even ox = 2n takes kx = 1 at ix = n; odd ox = 2n+1 takes kx = 2 at
 *     ix = n and kx = 0 at ix = n+1 (if n+1 < W).
 *   act(v) = max(v,0) + slope*min(v,0): slope 1 = none, 0 = ReLU, s = LeakyReLU(s).
 * NDRange: 3-D, global = (round_up(ceil(W / CKP_CONVT_PX), lx), NB * 2H, ceil(CO / CKP_CONVT_CO)).
 *   Work-item (bx, oy, cb) computes output row oy, the 2*CKP_CONVT_PX output columns
 *   2*n0 .. 2*n0 + 2*CKP_CONVT_PX - 1 (n0 = bx*CKP_CONVT_PX) times CKP_CONVT_CO channels, in
 *   float16 accumulators (even and odd columns separately); loops over row taps and ci inside.
 * Layouts:
 *   in    NHWC [H][W][CI]
 *   w     packed [CO_pad/CKP_CONVT_CO][ky 3][CI][kx 3][CKP_CONVT_CO], channels past CO are zero
 *         (host: ckp__convt_pack_weights_block)
 *   bias  [CO], read only when has_bias != 0
 *   out   NHWC [2H][2W][CO]
 * Tuning macros: CKP_CONVT_PX (input columns per work-item, default 8), CKP_CONVT_CO (output
 *   channels per work-item, a multiple of 16, default 16). Defaults = the CPU row of lib/tuning.c;
 *   the host passes its row as -D and sizes the NDRange and the packing from the same row.
 *
 * ---------------------------------------------------------------------------------------------
 * Kernel: ckp_maxpool3s2 — max-pool 3x3, stride 2, pad 1 (padding never wins)
 *   out[oy][ox][c] = max_{ky,kx in 0..2, inside} in[2oy-1+ky][2ox-1+kx][c], OH = (H-1)/2+1.
 * NDRange: 3-D, global = (round_up(OW, lx), OH, NB); work-item = one output pixel, all channels.
 *
 * Kernel: ckp_add_upsample — HRNet fuse term with nearest upsampling by 2^shift
 *   out[y][x][c] = base[y][x][c] + src[y >> shift][x >> shift][c], then ReLU if relu != 0.
 *   out may alias base: every element is read and then written by the same work-item.
 * NDRange: 3-D, global = (round_up(ceil(W / CKP_MAPS_PX), lx), H, NB); work-item = CKP_MAPS_PX
 *   pixels.
 *
 * Kernel: ckp_upsample_bilinear_concat — bilinear x2, align_corners=True, of concat[a, b]
 *   out[oy][ox][0:CA] = bilinear(a), out[oy][ox][CA:CA+CB] = bilinear(b), OH = 2H, OW = 2W,
 *   source coordinate sy = oy * (H-1)/(2H-1) (0 when H = 1), same along x; corner rows
 *   y0 = floor(sy), y1 = min(y0+1, H-1), weight fy = sy - y0 (PyTorch's formula).
 * NDRange: 3-D, global = (round_up(OW, lx), OH, NB); work-item = one output pixel, all channels.
 *
 * Kernel: ckp_chw_to_hwc / ckp_hwc_to_chw — reorders [C][H][W] <-> [H][W][C]
 * NDRange: 3-D, global = (round_up(ceil(W / 16), lx), H, NB); work-item = 16 pixels of a row.
 *
 * Tuning macros: CKP_MAPS_PX (pixels per work-item in ckp_add_upsample, default 4; the host's
 *   row of lib/tuning.c decides, as for every tuning macro).
 */
#ifndef CKP_CONVT_PX
#define CKP_CONVT_PX 8
#endif
#ifndef CKP_CONVT_CO
#define CKP_CONVT_CO 16
#endif
#define CKP_CONVT_NV (CKP_CONVT_CO / 16)
#ifndef CKP_MAPS_PX
#define CKP_MAPS_PX 4
#endif

/* One row tap of ckp_convt3s2: accumulates input row `irow` with the packed weights of one ky
 * (`wk`, [CI][3][CKP_CONVT_CO]). a[q] is input column n0+q times msk[q]. */
#define CKP__CONVT_TAP(LOADA)                                                                      \
    for (int c = 0; c < CI; ++c) {                                                                 \
        const __global float *wc = wk + c * 3 * CKP_CONVT_CO;                                      \
        float16 w0[CKP_CONVT_NV], w1[CKP_CONVT_NV], w2[CKP_CONVT_NV];                              \
        _Pragma("unroll") for (int v = 0; v < CKP_CONVT_NV; ++v)                                   \
        {                                                                                          \
            w0[v] = vload16(0, wc + v * 16);                                                       \
            w1[v] = vload16(0, wc + CKP_CONVT_CO + v * 16);                                        \
            w2[v] = vload16(0, wc + 2 * CKP_CONVT_CO + v * 16);                                    \
        }                                                                                          \
        float acur = LOADA(0);                                                                     \
        _Pragma("unroll") for (int p = 0; p < CKP_CONVT_PX; ++p)                                   \
        {                                                                                          \
            const float anext = LOADA(p + 1);                                                      \
            const float16 a = (float16)(acur), an = (float16)(anext);                              \
            _Pragma("unroll") for (int v = 0; v < CKP_CONVT_NV; ++v)                               \
            {                                                                                      \
                ae[p][v] = fma(a, w1[v], ae[p][v]);                                                \
                ao[p][v] = fma(a, w2[v], ao[p][v]);                                                \
                ao[p][v] = fma(an, w0[v], ao[p][v]);                                               \
            }                                                                                      \
            acur = anext;                                                                          \
        }                                                                                          \
    }

__kernel void ckp_convt3s2(__global const float *restrict in, __global const float *restrict w,
                           __global const float *restrict bias, __global float *restrict out,
                           const int H, const int W, const int CI, const int CO, const int has_bias,
                           const float slope)
{
    const int bx = (int)get_global_id(0);
    const int img = (int)get_global_id(1) / (2 * H); /* the batch: NB * 2H rows along dim 1 */
    const int oy = (int)get_global_id(1) - img * 2 * H;
    const int cb = (int)get_global_id(2);
    const int n0 = bx * CKP_CONVT_PX;
    if (n0 >= W) return;
    in += (size_t)img * H * W * CI;
    out += (size_t)img * 4 * H * W * CO;

    float16 ae[CKP_CONVT_PX][CKP_CONVT_NV], ao[CKP_CONVT_PX][CKP_CONVT_NV];
#pragma unroll
    for (int p = 0; p < CKP_CONVT_PX; ++p)
#pragma unroll
        for (int v = 0; v < CKP_CONVT_NV; ++v)
            ae[p][v] = ao[p][v] = (float16)(0.0f);

    /* row taps of this output row */
    const int m = oy >> 1;
    int ntap = 1, tky0 = 1, tiy0 = m, tky1 = 0, tiy1 = 0;
    if (oy & 1) {
        tky0 = 2;
        if (m + 1 < H) ntap = 2, tky1 = 0, tiy1 = m + 1;
    }
    /* input columns n0 .. n0+PX; those at or past W read as zero */
    const int lim = W - n0; /* valid columns from n0 */
    int off[CKP_CONVT_PX + 1];
    float msk[CKP_CONVT_PX + 1];
#pragma unroll
    for (int q = 0; q <= CKP_CONVT_PX; ++q) {
        const int ok = q < lim;
        off[q] = (ok ? n0 + q : W - 1) * CI;
        msk[q] = ok ? 1.0f : 0.0f;
    }
    const __global float *wcb = w + (size_t)cb * 3 * CI * 3 * CKP_CONVT_CO;

    for (int t = 0; t < ntap; ++t) {
        const int ky = t ? tky1 : tky0, iy = t ? tiy1 : tiy0;
        const __global float *irow = in + (size_t)iy * W * CI;
        const __global float *wk = wcb + ky * CI * 3 * CKP_CONVT_CO;
        if (lim >= CKP_CONVT_PX) {
            /* full tile: only column n0+PX may be past the edge */
            const float mlast = msk[CKP_CONVT_PX];
            const __global float *ip = irow + n0 * CI, *il = irow + off[CKP_CONVT_PX];
#define CKP__LOAD_FULL(q) ((q) < CKP_CONVT_PX ? ip[(q)*CI + c] : il[c] * mlast)
            CKP__CONVT_TAP(CKP__LOAD_FULL)
#undef CKP__LOAD_FULL
        } else {
#define CKP__LOAD_MASKED(q) (irow[off[(q)] + c] * msk[(q)])
            CKP__CONVT_TAP(CKP__LOAD_MASKED)
#undef CKP__LOAD_MASKED
        }
    }

    /* epilogue: + bias, activation, store the 2*PX output columns of the valid input columns */
    const int co0 = cb * CKP_CONVT_CO;
    const int OW = 2 * W;
    const int np = lim < CKP_CONVT_PX ? lim : CKP_CONVT_PX;
    const size_t orow = (size_t)oy * OW;
    if (co0 + CKP_CONVT_CO <= CO) {
        float16 bv[CKP_CONVT_NV];
#pragma unroll
        for (int v = 0; v < CKP_CONVT_NV; ++v)
            bv[v] = has_bias ? vload16(0, bias + co0 + v * 16) : (float16)(0.0f);
#pragma unroll
        for (int p = 0; p < CKP_CONVT_PX; ++p) {
            if (p < np) {
                const size_t oe = (orow + 2 * (n0 + p)) * CO + co0, oo = oe + CO;
#pragma unroll
                for (int v = 0; v < CKP_CONVT_NV; ++v) {
                    float16 re = ae[p][v] + bv[v], ro = ao[p][v] + bv[v];
                    re = fmax(re, (float16)(0.0f)) + slope * fmin(re, (float16)(0.0f));
                    ro = fmax(ro, (float16)(0.0f)) + slope * fmin(ro, (float16)(0.0f));
                    vstore16(re, 0, out + oe + v * 16);
                    vstore16(ro, 0, out + oo + v * 16);
                }
            }
        }
    } else {
        /* channel tail: scalar stores of the CO - co0 valid channels */
        const int nc = CO - co0;
#pragma unroll
        for (int p = 0; p < CKP_CONVT_PX; ++p) {
            if (p < np) {
                const size_t oe = (orow + 2 * (n0 + p)) * CO + co0, oo = oe + CO;
                float te[CKP_CONVT_CO], to[CKP_CONVT_CO];
#pragma unroll
                for (int v = 0; v < CKP_CONVT_NV; ++v) {
                    vstore16(ae[p][v], 0, te + v * 16);
                    vstore16(ao[p][v], 0, to + v * 16);
                }
                for (int j = 0; j < nc; ++j) {
                    const float b = has_bias ? bias[co0 + j] : 0.0f;
                    const float re = te[j] + b, ro = to[j] + b;
                    out[oe + j] = fmax(re, 0.0f) + slope * fmin(re, 0.0f);
                    out[oo + j] = fmax(ro, 0.0f) + slope * fmin(ro, 0.0f);
                }
            }
        }
    }
}
#undef CKP__CONVT_TAP

__kernel void ckp_maxpool3s2(__global const float *restrict in, __global float *restrict out,
                             const int H, const int W, const int C, const int OH, const int OW)
{
    const int ox = (int)get_global_id(0);
    const int oy = (int)get_global_id(1);
    if (ox >= OW || oy >= OH) return;
    in += (size_t)get_global_id(2) * H * W * C;
    out += (size_t)get_global_id(2) * OH * OW * C;
    const int y0 = max(2 * oy - 1, 0), y1 = min(2 * oy + 1, H - 1);
    const int x0 = max(2 * ox - 1, 0), x1 = min(2 * ox + 1, W - 1);
    __global float *o = out + ((size_t)oy * OW + ox) * C;
    int c = 0;
    for (; c + 16 <= C; c += 16) {
        float16 m = (float16)(-INFINITY);
        for (int y = y0; y <= y1; ++y)
            for (int x = x0; x <= x1; ++x)
                m = fmax(m, vload16(0, in + ((size_t)y * W + x) * C + c));
        vstore16(m, 0, o + c);
    }
    for (; c + 4 <= C; c += 4) {
        float4 m = (float4)(-INFINITY);
        for (int y = y0; y <= y1; ++y)
            for (int x = x0; x <= x1; ++x)
                m = fmax(m, vload4(0, in + ((size_t)y * W + x) * C + c));
        vstore4(m, 0, o + c);
    }
    for (; c < C; ++c) {
        float m = -INFINITY;
        for (int y = y0; y <= y1; ++y)
            for (int x = x0; x <= x1; ++x)
                m = fmax(m, in[((size_t)y * W + x) * C + c]);
        o[c] = m;
    }
}

/* base and out may be the same buffer: no restrict on them. */
__kernel void ckp_add_upsample(__global const float *base, __global const float *restrict src,
                               __global float *out, const int H, const int W, const int C,
                               const int shift, const int relu)
{
    const int x0 = (int)get_global_id(0) * CKP_MAPS_PX;
    const int y = (int)get_global_id(1);
    if (x0 >= W || y >= H) return;
    const int SW = W >> shift;
    const size_t img = get_global_id(2);
    base += img * H * W * C;
    out += img * H * W * C;
    src += img * (H >> shift) * SW * C;
    const float lo = relu ? 0.0f : -INFINITY;
    const int xe = min(x0 + CKP_MAPS_PX, W);
    for (int x = x0; x < xe; ++x) {
        const size_t o = ((size_t)y * W + x) * C;
        const __global float *s = src + ((size_t)(y >> shift) * SW + (x >> shift)) * C;
        int c = 0;
        for (; c + 16 <= C; c += 16)
            vstore16(fmax(vload16(0, base + o + c) + vload16(0, s + c), (float16)(lo)), 0,
                     out + o + c);
        for (; c + 4 <= C; c += 4)
            vstore4(fmax(vload4(0, base + o + c) + vload4(0, s + c), (float4)(lo)), 0, out + o + c);
        for (; c < C; ++c)
            out[o + c] = fmax(base[o + c] + s[c], lo);
    }
}

/* One source of the bilinear concat: channels [0, CS) of `s` ([H][W][CS]) into o[0 .. CS). */
#define CKP__BILIN_COPY(s, CS, o)                                                                  \
    {                                                                                              \
        const __global float *p00 = (s) + ((size_t)y0 * W + x0) * (CS);                            \
        const __global float *p01 = (s) + ((size_t)y0 * W + x1) * (CS);                            \
        const __global float *p10 = (s) + ((size_t)y1 * W + x0) * (CS);                            \
        const __global float *p11 = (s) + ((size_t)y1 * W + x1) * (CS);                            \
        int c = 0;                                                                                 \
        for (; c + 16 <= (CS); c += 16) {                                                          \
            const float16 top = gx0 * vload16(0, p00 + c) + gx1 * vload16(0, p01 + c);             \
            const float16 bot = gx0 * vload16(0, p10 + c) + gx1 * vload16(0, p11 + c);             \
            vstore16(gy0 *top + gy1 * bot, 0, (o) + c);                                            \
        }                                                                                          \
        for (; c + 4 <= (CS); c += 4) {                                                            \
            const float4 top = gx0 * vload4(0, p00 + c) + gx1 * vload4(0, p01 + c);                \
            const float4 bot = gx0 * vload4(0, p10 + c) + gx1 * vload4(0, p11 + c);                \
            vstore4(gy0 *top + gy1 * bot, 0, (o) + c);                                             \
        }                                                                                          \
        for (; c < (CS); ++c) {                                                                    \
            const float top = gx0 * p00[c] + gx1 * p01[c];                                         \
            const float bot = gx0 * p10[c] + gx1 * p11[c];                                         \
            (o)[c] = gy0 * top + gy1 * bot;                                                        \
        }                                                                                          \
    }

__kernel void ckp_upsample_bilinear_concat(__global const float *restrict a,
                                           __global const float *restrict b,
                                           __global float *restrict out, const int H, const int W,
                                           const int CA, const int CB)
{
    const int ox = (int)get_global_id(0);
    const int oy = (int)get_global_id(1);
    const int OH = 2 * H, OW = 2 * W;
    if (ox >= OW || oy >= OH) return;
    const size_t img = get_global_id(2);
    a += img * H * W * CA;
    b += img * H * W * CB;
    out += img * OH * OW * (CA + CB);
    /* align_corners=True: src = dst * (in - 1) / (out - 1) */
    const float sh = H > 1 ? (float)(H - 1) / (float)(OH - 1) : 0.0f;
    const float sw = W > 1 ? (float)(W - 1) / (float)(OW - 1) : 0.0f;
    const float sy = sh * (float)oy, sx = sw * (float)ox;
    const int y0 = min((int)sy, H - 1), x0 = min((int)sx, W - 1);
    const int y1 = min(y0 + 1, H - 1), x1 = min(x0 + 1, W - 1);
    const float gy1 = sy - (float)y0, gx1 = sx - (float)x0;
    const float gy0 = 1.0f - gy1, gx0 = 1.0f - gx1;
    __global float *o = out + ((size_t)oy * OW + ox) * (CA + CB);
    CKP__BILIN_COPY(a, CA, o)
    CKP__BILIN_COPY(b, CB, o + CA)
}
#undef CKP__BILIN_COPY

__kernel void ckp_chw_to_hwc(__global const float *restrict in, __global float *restrict out,
                             const int C, const int H, const int W)
{
    const int x0 = (int)get_global_id(0) * 16;
    const int y = (int)get_global_id(1);
    if (x0 >= W || y >= H) return;
    in += (size_t)get_global_id(2) * C * H * W;
    out += (size_t)get_global_id(2) * C * H * W;
    __global float *o = out + ((size_t)y * W + x0) * C;
    if (x0 + 16 <= W) {
        for (int k = 0; k < C; ++k) {
            float t[16];
            vstore16(vload16(0, in + ((size_t)k * H + y) * W + x0), 0, t);
#pragma unroll
            for (int p = 0; p < 16; ++p)
                o[p * C + k] = t[p];
        }
    } else {
        const int n = W - x0;
        for (int k = 0; k < C; ++k) {
            const __global float *i = in + ((size_t)k * H + y) * W + x0;
            for (int p = 0; p < n; ++p)
                o[p * C + k] = i[p];
        }
    }
}

__kernel void ckp_hwc_to_chw(__global const float *restrict in, __global float *restrict out,
                             const int C, const int H, const int W)
{
    const int x0 = (int)get_global_id(0) * 16;
    const int y = (int)get_global_id(1);
    if (x0 >= W || y >= H) return;
    in += (size_t)get_global_id(2) * C * H * W;
    out += (size_t)get_global_id(2) * C * H * W;
    const __global float *i = in + ((size_t)y * W + x0) * C;
    if (x0 + 16 <= W) {
        for (int k = 0; k < C; ++k) {
            float t[16];
#pragma unroll
            for (int p = 0; p < 16; ++p)
                t[p] = i[p * C + k];
            vstore16(vload16(0, t), 0, out + ((size_t)k * H + y) * W + x0);
        }
    } else {
        const int n = W - x0;
        for (int k = 0; k < C; ++k) {
            __global float *o = out + ((size_t)k * H + y) * W + x0;
            for (int p = 0; p < n; ++p)
                o[p] = i[p * C + k];
        }
    }
}
