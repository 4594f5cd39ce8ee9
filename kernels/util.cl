/*
 * util.cl — elementwise utility kernels (buffer fill and copy).
 *
 * NDRange: 1-D, global = ceil(n / CKP_UTIL_VEC); each work-item handles CKP_UTIL_VEC
 * consecutive floats (the tail work-item handles fewer). Local size: any (host picks).
 * Layout: flat float32 arrays.
 * Tuning macros: CKP_UTIL_VEC (from ckp_common.cl).
 */
__kernel void ckp_fill_f32(__global float *dst, const uint n, const float value)
{
    const uint base = (uint)get_global_id(0) * CKP_UTIL_VEC;
    for (uint k = 0; k < CKP_UTIL_VEC; ++k) {
        const uint i = base + k;
        if (i < n) dst[i] = value;
    }
}

__kernel void ckp_copy_f32(__global float *dst, __global const float *src, const uint n)
{
    const uint base = (uint)get_global_id(0) * CKP_UTIL_VEC;
    for (uint k = 0; k < CKP_UTIL_VEC; ++k) {
        const uint i = base + k;
        if (i < n) dst[i] = src[i];
    }
}

/*
 * ckp_copy_cols — copies a [N][C] point-major block into columns [off, off+C) of a [N][ldd]
 * buffer (used to place a graph feature next to the patch features before pre_graph_module).
 * NDRange: 2-D, global = (N, ceil(C / CKP_UTIL_VEC)).
 */
__kernel void ckp_copy_cols(__global float *dst, const int ldd, const int off, __global const float *src,
                            const int lds, const int N, const int C)
{
    const int n = (int)get_global_id(0);
    const int c0 = (int)get_global_id(1) * CKP_UTIL_VEC;
    if (n >= N) return;
    for (int k = 0; k < CKP_UTIL_VEC; ++k) {
        const int c = c0 + k;
        if (c < C) dst[(size_t)n * ldd + off + c] = src[(size_t)n * lds + c];
    }
}
