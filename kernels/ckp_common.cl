/*
 * ckp_common.cl — prologue prepended by the host to every checkerpose program.
 *
 * Holds shared macros only, no kernels. Tuning macros have in-kernel defaults (#ifndef; they are
 * the CPU row of the host's table, lib/tuning.c). The host always passes its per-device-class
 * row as -D build options, then the caller's extra_build_options, and mirrors the values it
 * ends up with (NDRanges, weight packing).
 *
 * Layouts used across kernels: activations are float32, a batch of RoIs one after another
 * ([NB][...], each kernel says how its NDRange covers the batch); convolution activations NHWC
 * (channel fastest); graph tensors point-major [N][C].
 */

/* Clang (PoCL's compiler) warns, on a CPU without AVX-512, at every builtin called with a
 * 16-wide vector (fma, vload16, max on float16): passing such a vector by value "changes the
 * ABI" (-Wpsabi). That concerns calls between separately compiled objects of different target
 * features; here the program and PoCL's builtin library are compiled together for the one
 * device and the builtins are inlined, so there is no such boundary. The 16-wide types are
 * deliberate (a 16-channel register tile is two 8-lane registers on AVX2 or NEON). */
#if defined(__clang__)
#pragma clang diagnostic ignored "-Wpsabi"
#endif
#ifndef CKP_LEAKY
#define CKP_LEAKY(x, s) ((x) > 0.0f ? (x) : (x) * (s))
#endif

/* Number of floats (columns) copied by one work-item of ckp_copy_cols (util.cl). */
#ifndef CKP_UTIL_VEC
#define CKP_UTIL_VEC 16
#endif
