/*
 * winograd.cl — the two transforms of a Winograd F(2x2, 3x3) convolution (3x3, stride 1, pad 1),
 * NHWC, a batch of NB images. The product in between is ckp_conv2d_nhwc run as a batched 1x1
 * convolution over the tiles of all NB images.
 *
 * With d the 4x4 input patch of a 2x2 output tile (rows 2ty-1 .. 2ty+2, columns 2tx-1 .. 2tx+2,
 * zero outside the input), g a 3x3 filter and
 *   B^T = [1 0 -1 0; 0 1 1 0; 0 -1 1 0; 0 1 0 -1],  G = [1 0 0; .5 .5 .5; .5 -.5 .5; 0 0 1],
 *   A^T = [1 1 1 0; 0 1 -1 -1],
 * the tile's output is Y = A^T [ (G g G^T) ⊙ (B^T d B) ] A. Summed over input channels, the 16
 * products per tile are 16 matrix products V[xi] (T x CI) x U[xi] (CI x CO), xi = 4a + b:
 *   ckp_wino_in    in -> V       V[xi][t][c] = (B^T d_t,c B)[a][b]       (t = ty*TW + tx)
 *   ckp_conv2d_nhwc, H = 16, W = T, 1x1, per-row weights U[xi] (host: ckp__wino_pack_weights,
 *                  G g G^T in float64, rounded to float32, packed as 16 1x1 layers): M[xi][t][o]
 *   ckp_wino_out   M -> out      out = act(bias + residual + A^T M_t,o A), cropped to OH x OW
 *
 * Bands: a launch covers the TH tile rows ty0 .. ty0 + TH - 1 of the map (all of them: ty0 = 0,
 *   TH = ceil(H/2)); V and M then hold only those tiles (T = TH*TW), so that a large layer can run
 *   as several bands through a smaller V / M (the host's CKP_WINO_BAND). Every tile is computed
 *   alike whatever the band, so banded results equal unbanded ones bit for bit.
 * NDRange (both): 3-D, global = (TW, NB * TH, C / 16) with C = CI (in) or CO (out), local = the
 *   runtime's choice. Work-item (tx, n*TH + ty, cb) handles tile (ty0 + ty, tx) of image n and 16
 *   consecutive channels (float16); C must be a multiple of 16 (the host only plans eligible
 *   layers). NB is get_global_size(1) / TH.
 *
 * Layouts:
 *   in        NHWC [NB][H][W][CI]
 *   V         [16][NB][T][CI], T = TH*TW (the band's tiles of one image), TW = ceil(W/2)
 *   M         [16][NB][T][CO]
 *   bias      [CO]; residual NHWC [NB][OH][OW][CO] (read only when has_res != 0);
 *   out       NHWC [NB][OH][OW][CO]
 *   act(v) = max(v,0) + slope*min(v,0) as in ckp_conv2d_nhwc.
 * No tuning macros: the work per work-item is fixed by the transform.
 */

__kernel void ckp_wino_in(__global const float *restrict in, __global float *restrict v,
                          const int H, const int W, const int C, const int TH, const int TW,
                          const int ty0)
{
    const int tx = (int)get_global_id(0);
    const int img = (int)get_global_id(1) / TH, nb = (int)get_global_size(1) / TH;
    const int ty = (int)get_global_id(1) - img * TH;
    const int c0 = (int)get_global_id(2) * 16;
    if (tx >= TW) return;
    in += (size_t)img * H * W * C;

    float16 d[4][4];
#pragma unroll
    for (int r = 0; r < 4; ++r) {
        const int iy = 2 * (ty0 + ty) - 1 + r;
#pragma unroll
        for (int s = 0; s < 4; ++s) {
            const int ix = 2 * tx - 1 + s;
            d[r][s] = (iy >= 0 && iy < H && ix >= 0 && ix < W)
                          ? vload16(0, in + ((size_t)iy * W + ix) * C + c0)
                          : (float16)(0.0f);
        }
    }
    /* t = B^T d (rows) */
    float16 t[4][4];
#pragma unroll
    for (int s = 0; s < 4; ++s) {
        t[0][s] = d[0][s] - d[2][s];
        t[1][s] = d[1][s] + d[2][s];
        t[2][s] = d[2][s] - d[1][s];
        t[3][s] = d[1][s] - d[3][s];
    }
    /* V = t B (columns), stored at xi = 4a + b */
    const size_t T = (size_t)TH * TW, tile = img * T + (size_t)ty * TW + tx,
                 step = nb * T * (size_t)C;
    __global float *vp = v + tile * C + c0;
#pragma unroll
    for (int a = 0; a < 4; ++a) {
        vstore16(t[a][0] - t[a][2], 0, vp + (size_t)(4 * a + 0) * step);
        vstore16(t[a][1] + t[a][2], 0, vp + (size_t)(4 * a + 1) * step);
        vstore16(t[a][2] - t[a][1], 0, vp + (size_t)(4 * a + 2) * step);
        vstore16(t[a][1] - t[a][3], 0, vp + (size_t)(4 * a + 3) * step);
    }
}

__kernel void ckp_wino_out(__global const float *restrict m, __global const float *restrict bias,
                           __global const float *restrict residual, __global float *restrict out,
                           const int OH, const int OW, const int CO, const int TH, const int TW,
                           const int ty0, const int has_res, const float slope)
{
    const int tx = (int)get_global_id(0);
    const int img = (int)get_global_id(1) / TH, nb = (int)get_global_size(1) / TH;
    const int ty = (int)get_global_id(1) - img * TH;
    const int o0 = (int)get_global_id(2) * 16;
    if (tx >= TW) return;
    out += (size_t)img * OH * OW * CO;
    if (has_res) residual += (size_t)img * OH * OW * CO;

    const size_t T = (size_t)TH * TW, tile = img * T + (size_t)ty * TW + tx,
                 step = nb * T * (size_t)CO;
    const __global float *mp = m + tile * CO + o0;
    /* u = A^T M (rows a -> 2), one column b at a time */
    float16 u[2][4];
#pragma unroll
    for (int b = 0; b < 4; ++b) {
        const float16 m0 = vload16(0, mp + (size_t)(0 + b) * step);
        const float16 m1 = vload16(0, mp + (size_t)(4 + b) * step);
        const float16 m2 = vload16(0, mp + (size_t)(8 + b) * step);
        const float16 m3 = vload16(0, mp + (size_t)(12 + b) * step);
        u[0][b] = m0 + m1 + m2;
        u[1][b] = m1 - m2 - m3;
    }
    const float16 bv = vload16(0, bias + o0);
#pragma unroll
    for (int i = 0; i < 2; ++i) {
        const int oy = 2 * (ty0 + ty) + i;
        if (oy >= OH) continue;
        float16 y[2];
        y[0] = u[i][0] + u[i][1] + u[i][2]; /* (u A) */
        y[1] = u[i][1] - u[i][2] - u[i][3];
#pragma unroll
        for (int j = 0; j < 2; ++j) {
            const int ox = 2 * tx + j;
            if (ox >= OW) continue;
            const size_t o = ((size_t)oy * OW + ox) * CO + o0;
            float16 r = y[j] + bv;
            if (has_res) r += vload16(0, residual + o);
            r = fmax(r, (float16)(0.0f)) + slope * fmin(r, (float16)(0.0f));
            vstore16(r, 0, out + o);
        }
    }
}
