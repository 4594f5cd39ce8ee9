/*
 * util.cl — utility kernels: ckp_copy_cols, a column-block copy between point-major buffers.
 *
 * Kernel: ckp_copy_cols
 *   dst[n*ldd + off + c] = src[n*lds + c] for n < N, c < C: places a [N][C] point-major block in
 *   columns [off, off+C) of a [N][ldd] buffer (in each refinement stage, the graph feature next
 *   to the patch features, before pre_graph_module).
 * NDRange: 2-D, global = (round_up(N, lx), ceil(C / CKP_UTIL_VEC)); work-item (n, cb) copies the
 *   CKP_UTIL_VEC consecutive columns cb*CKP_UTIL_VEC ... of row n (the tail work-item fewer); rows
 *   past N return. Local size (lx, 1) from the host's tuning row (CKP_WG_UTIL; 0 = the runtime's
 *   choice); no __local, no barriers, so any grouping is valid.
 * Layout: flat float32 arrays with explicit row strides ldd, lds (in floats).
 * Tuning macros: CKP_UTIL_VEC (from ckp_common.cl).
 */
__kernel void ckp_copy_cols(__global float *dst, const int ldd, const int off,
                            __global const float *src, const int lds, const int N, const int C)
{
    const int n = (int)get_global_id(0);
    const int c0 = (int)get_global_id(1) * CKP_UTIL_VEC;
    if (n >= N) return;
    for (int k = 0; k < CKP_UTIL_VEC; ++k) {
        const int c = c0 + k;
        if (c < C) dst[(size_t)n * ldd + off + c] = src[(size_t)n * lds + c];
    }
}
