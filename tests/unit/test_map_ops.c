/*
 * test_map_ops.c — the feature-map kernels of kernels/maps.cl (lib/map_ops.c) against naive C
 * references written from the literal formulas (double accumulation), on random tensors, on the
 * real OpenCL platform (PoCL in CI):
 *   ckp_convt3s2                  scatter form
 *                                 out[o, 2iy-1+ky, 2ix-1+kx] += in[i,iy,ix] * W[i,o,ky,kx]
 *   ckp_maxpool3s2                max over the in-range 3x3 window (2oy-1.., 2ox-1..)
 *   ckp_add_upsample              base + src[y >> s][x >> s], optional ReLU, also in place
 *   ckp_upsample_bilinear_concat  tent-function weights max(0, 1 - |dst*(h-1)/(2h-1) - i|) per axis
 *   ckp_chw_to_hwc / ckp_hwc_to_chw  exact reorders
 *
 * Tolerance: |gpu - ref| <= 1e-5 * max|ref| + 1e-5 for every output element (exact for the
 * max-pool and the reorders). Outputs are pre-filled with NaN so unwritten elements fail.
 *
 * Usage: test_map_ops               the suite
 *        test_map_ops bench [reps]  time the decoder transposed convs, GFLOP/s
 */
#define _GNU_SOURCE
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
/* cmocka.h needs the four headers above first */
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "ckp_cl.h"
#include "map_ops.h"
#include "test_timing.h"
#include "test_util.h"

enum { K_CONVT, K_MAXPOOL, K_ADDUP, K_BILIN, K_CHW2HWC, K_HWC2CHW, K_COUNT };
static const char *const k_names[K_COUNT] = {"ckp_convt3s2",     "ckp_maxpool3s2",
                                             "ckp_add_upsample", "ckp_upsample_bilinear_concat",
                                             "ckp_chw_to_hwc",   "ckp_hwc_to_chw"};

typedef struct fixture {
    ckp_context *ctx;
    cl_command_queue q;
    cl_kernel k[K_COUNT];
} fixture;

static fixture g_fx;

static int teardown(void **state)
{
    (void)state;
    for (int i = 0; i < K_COUNT; ++i)
        if (g_fx.k[i]) clReleaseKernel(g_fx.k[i]);
    if (g_fx.q) clReleaseCommandQueue(g_fx.q);
    if (g_fx.ctx) ckp_context_free(g_fx.ctx);
    memset(&g_fx, 0, sizeof g_fx);
    return 0;
}

static int setup(void **state)
{
    ckp_status st = ckp_context_create(NULL, &g_fx.ctx);
    if (st != CKP_OK) {
        fprintf(stderr, "no OpenCL context: %s: %s\n", ckp_status_name(st),
                ckp_last_error_message());
        return -1;
    }
    cl_int err;
    g_fx.q = clCreateCommandQueue(g_fx.ctx->cl, g_fx.ctx->device, 0, &err);
    if (err != CL_SUCCESS) return teardown(NULL), -1;
    for (int i = 0; i < K_COUNT; ++i) {
        g_fx.k[i] = clCreateKernel(g_fx.ctx->program, k_names[i], &err);
        if (err != CL_SUCCESS) {
            fprintf(stderr, "clCreateKernel(%s): %d\n", k_names[i], err);
            return teardown(NULL), -1;
        }
    }
    if (state) *state = &g_fx;
    return 0;
}

/* xorshift32 in [-1, 1) */
static uint32_t g_rng = 0x9e3779b9u;
static float frand(void)
{
    g_rng ^= g_rng << 13;
    g_rng ^= g_rng >> 17;
    g_rng ^= g_rng << 5;
    return (float)((g_rng >> 8) * (1.0 / 8388608.0) - 1.0);
}

static float *rand_buf(size_t n, float scale, float offset)
{
    float *p = (float *)malloc((n ? n : 1) * sizeof(float));
    assert_non_null(p);
    for (size_t i = 0; i < n; ++i)
        p[i] = frand() * scale + offset;
    return p;
}

static float *alloc_f(size_t n)
{
    float *p = (float *)malloc((n ? n : 1) * sizeof(float));
    assert_non_null(p);
    return p;
}

static cl_mem make_buf(const float *host, size_t n)
{
    cl_int err;
    cl_mem m = clCreateBuffer(g_fx.ctx->cl, CL_MEM_READ_WRITE | (host ? CL_MEM_COPY_HOST_PTR : 0),
                              n * sizeof(float), (void *)host, &err);
    if (err != CL_SUCCESS) fail_msg("clCreateBuffer: %d", err);
    return m;
}

/* A device buffer of n floats, all NaN. */
static cl_mem make_nan_buf(size_t n)
{
    cl_mem m = make_buf(NULL, n);
    const float v = NAN;
    assert_int_equal(
        clEnqueueFillBuffer(g_fx.q, m, &v, sizeof v, 0, n * sizeof(float), 0, NULL, NULL),
        CL_SUCCESS);
    return m;
}

static void read_buf(cl_mem m, float *host, size_t n)
{
    assert_int_equal(
        clEnqueueReadBuffer(g_fx.q, m, CL_TRUE, 0, n * sizeof(float), host, 0, NULL, NULL),
        CL_SUCCESS);
}

static void ok(ckp_status st, const char *what)
{
    if (st != CKP_OK) fail_msg("%s: %s: %s", what, ckp_status_name(st), ckp_last_error_message());
}

/* Fails unless every |got - ref| <= rel * max|ref| + abs (NaN fails). */
static void compare(const float *got, const float *ref, size_t n, double rel, double abs_tol,
                    const char *label)
{
    double maxref = 0, maxerr = 0;
    for (size_t i = 0; i < n; ++i)
        maxref = fmax(maxref, fabs(ref[i]));
    const double tol = rel * maxref + abs_tol;
    size_t bad = 0, first = 0;
    for (size_t i = 0; i < n; ++i) {
        const double e = fabs((double)got[i] - (double)ref[i]);
        if (!(e <= tol)) {
            if (!bad) first = i;
            ++bad;
        }
        if (e > maxerr || e != e) maxerr = e;
    }
    if (bad)
        fail_msg("%s: %zu of %zu bad, first at %zu: got %.9g ref %.9g (tol %g, max err %g)", label,
                 bad, n, first, (double)got[first], (double)ref[first], tol, maxerr);
}

/* ---- transposed conv ------------------------------------------------------------------------ */

/* Literal scatter form; W is PyTorch [ci][co][3][3]. */
static void ref_convt(int h, int w, int ci, int co, const float *in, const float *wt,
                      const float *bias, ckp__conv_act act, float slope, float *out)
{
    const int oh = 2 * h, ow = 2 * w;
    double *acc = (double *)calloc((size_t)oh * ow * co, sizeof(double));
    assert_non_null(acc);
    for (int iy = 0; iy < h; ++iy)
        for (int ix = 0; ix < w; ++ix)
            for (int i = 0; i < ci; ++i) {
                const double a = in[((size_t)iy * w + ix) * ci + i];
                for (int ky = 0; ky < 3; ++ky)
                    for (int kx = 0; kx < 3; ++kx) {
                        const int oy = 2 * iy - 1 + ky, ox = 2 * ix - 1 + kx;
                        if (oy < 0 || oy >= oh || ox < 0 || ox >= ow) continue;
                        double *o = acc + ((size_t)oy * ow + ox) * co;
                        for (int c = 0; c < co; ++c)
                            o[c] += a * wt[(((size_t)i * co + c) * 3 + ky) * 3 + kx];
                    }
            }
    for (size_t p = 0; p < (size_t)oh * ow; ++p)
        for (int c = 0; c < co; ++c) {
            double s = acc[p * co + c] + (bias ? bias[c] : 0.0);
            if (act == CKP__ACT_RELU && s < 0) s = 0;
            if (act == CKP__ACT_LEAKY && s < 0) s *= slope;
            out[p * co + c] = (float)s;
        }
    free(acc);
}

static void check_convt(int h, int w, int ci, int co, int with_bias, ckp__conv_act act, float slope)
{
    const size_t nin = (size_t)h * w * ci, nout = (size_t)4 * h * w * co, nw = (size_t)ci * co * 9;
    float *in = rand_buf(nin, 1, 0), *wt = rand_buf(nw, 1.0f / sqrtf((float)ci * 2.25f), 0);
    float *bias = with_bias ? rand_buf((size_t)co, 0.5f, 0) : NULL;
    float *ref = alloc_f(nout), *got = alloc_f(nout);
    ref_convt(h, w, ci, co, in, wt, bias, act, slope, ref);

    float *packed = NULL;
    size_t np = 0;
    ok(ckp__convt_pack_weights_block(wt, ci, co, g_fx.ctx->tuning.convt_co, &packed, &np),
       "convt pack");
    assert_int_equal(np, (size_t)(co + g_fx.ctx->tuning.convt_co - 1) / g_fx.ctx->tuning.convt_co *
                             g_fx.ctx->tuning.convt_co * ci * 9);
    cl_mem bin = make_buf(in, nin), bw = make_buf(packed, np), bo = make_nan_buf(nout);
    cl_mem bb = bias ? make_buf(bias, (size_t)co) : NULL;
    ok(ckp__convt_enqueue(NULL, g_fx.q, g_fx.k[K_CONVT], h, w, ci, co, bin, bw, bb, bo, act, slope,
                          1),
       "convt enqueue");
    read_buf(bo, got, nout);
    char label[128];
    snprintf(label, sizeof label, "convt %dx%dx%d -> %d bias %d act %d", h, w, ci, co, with_bias,
             (int)act);
    compare(got, ref, nout, 1e-5, 1e-5, label);

    clReleaseMemObject(bin);
    clReleaseMemObject(bw);
    clReleaseMemObject(bo);
    if (bb) clReleaseMemObject(bb);
    ckp__free(packed);
    free(in);
    free(wt);
    free(bias);
    free(ref);
    free(got);
}

static void test_convt(void **state)
{
    (void)state;
    check_convt(1, 1, 5, 3, 1, CKP__ACT_NONE, 0);    /* 1x1 input: only the ky,kx = 1,2 taps land */
    check_convt(5, 7, 18, 36, 1, CKP__ACT_RELU, 0);  /* partial column tile, channel tail */
    check_convt(3, 4, 72, 144, 0, CKP__ACT_NONE, 0); /* no bias */
    check_convt(2, 9, 3, 18, 1, CKP__ACT_LEAKY,
                0.1f); /* W > tile: a full tile then a 1-column one */
    check_convt(4, 17, 36, 16, 1, CKP__ACT_NONE,
                0); /* full tiles with a next column, then a tail */
    check_convt(8, 8, 256, 256, 1, CKP__ACT_RELU, 0);  /* decoder-like, full channel blocks */
    check_convt(8, 8, 1024, 256, 0, CKP__ACT_NONE, 0); /* the up_net.0 shape */
    check_convt(4, 4, 256, 64, 1, CKP__ACT_RELU, 0);   /* up_net.0 of resnet18 w32 @ 128 */
}

/* ---- max-pool ------------------------------------------------------------------------------- */

static void check_maxpool(int h, int w, int c, float offset)
{
    const int oh = (h - 1) / 2 + 1, ow = (w - 1) / 2 + 1;
    const size_t nin = (size_t)h * w * c, nout = (size_t)oh * ow * c;
    float *in = rand_buf(nin, 1, offset), *ref = alloc_f(nout), *got = alloc_f(nout);
    for (int oy = 0; oy < oh; ++oy)
        for (int ox = 0; ox < ow; ++ox)
            for (int k = 0; k < c; ++k) {
                double m = -INFINITY;
                for (int ky = 0; ky < 3; ++ky)
                    for (int kx = 0; kx < 3; ++kx) {
                        const int y = 2 * oy - 1 + ky, x = 2 * ox - 1 + kx;
                        if (y >= 0 && y < h && x >= 0 && x < w)
                            m = fmax(m, in[((size_t)y * w + x) * c + k]);
                    }
                ref[((size_t)oy * ow + ox) * c + k] = (float)m;
            }
    cl_mem bin = make_buf(in, nin), bo = make_nan_buf(nout);
    ok(ckp__maxpool3s2_enqueue(NULL, g_fx.q, g_fx.k[K_MAXPOOL], h, w, c, bin, bo, 1),
       "maxpool enqueue");
    read_buf(bo, got, nout);
    char label[96];
    snprintf(label, sizeof label, "maxpool %dx%dx%d", h, w, c);
    compare(got, ref, nout, 0, 0, label);
    clReleaseMemObject(bin);
    clReleaseMemObject(bo);
    free(in);
    free(ref);
    free(got);
}

static void test_maxpool(void **state)
{
    (void)state;
    check_maxpool(5, 7, 3, 0);
    check_maxpool(8, 8, 64, 0);
    check_maxpool(9, 6, 18, -2.0f); /* all negative: zero padding would win at the borders */
    check_maxpool(1, 1, 5, -2.0f);
    check_maxpool(2, 3, 37, -2.0f); /* 16 + 16 + 4 + 1 channel chunks */
    check_maxpool(32, 32, 64, 0);
    check_maxpool(64, 64, 32, 0); /* resnet18 w32 stem @ 128 */
}

/* ---- HRNet fuse add -------------------------------------------------------------------------- */

static void check_add_upsample(int h, int w, int c, int shift, int relu, int in_place)
{
    const int sh = h >> shift, sw = w >> shift;
    const size_t n = (size_t)h * w * c, ns = (size_t)sh * sw * c;
    float *base = rand_buf(n, 1, 0), *src = rand_buf(ns, 1, 0), *ref = alloc_f(n),
          *got = alloc_f(n);
    for (int y = 0; y < h; ++y)
        for (int x = 0; x < w; ++x)
            for (int k = 0; k < c; ++k) {
                const size_t i = ((size_t)y * w + x) * c + k;
                double v =
                    (double)base[i] + src[((size_t)(y >> shift) * sw + (x >> shift)) * c + k];
                if (relu && v < 0) v = 0;
                ref[i] = (float)v;
            }
    cl_mem bb = make_buf(base, n), bs = make_buf(src, ns), bo = in_place ? bb : make_nan_buf(n);
    ok(ckp__add_upsample_enqueue(NULL, g_fx.q, g_fx.k[K_ADDUP], h, w, c, shift, bb, bs, bo, relu,
                                 1),
       "add_upsample enqueue");
    read_buf(bo, got, n);
    char label[128];
    snprintf(label, sizeof label, "add_upsample %dx%dx%d shift %d relu %d in_place %d", h, w, c,
             shift, relu, in_place);
    compare(got, ref, n, 1e-6, 1e-6, label);
    /* the source (and, out of place, the base) are left alone */
    float *chk = alloc_f(n);
    read_buf(bs, chk, ns);
    assert_memory_equal(chk, src, ns * sizeof(float));
    if (!in_place) {
        read_buf(bb, chk, n);
        assert_memory_equal(chk, base, n * sizeof(float));
        clReleaseMemObject(bo);
    }
    free(chk);
    clReleaseMemObject(bb);
    clReleaseMemObject(bs);
    free(base);
    free(src);
    free(ref);
    free(got);
}

static void test_add_upsample(void **state)
{
    (void)state;
    for (int s = 0; s <= 3; ++s) {
        check_add_upsample(8, 8, 18, s, 0, 0);
        check_add_upsample(16, 8, 36, s, 1, 1);
        check_add_upsample(8, 24, 3, s, 1, 0);
    }
    check_add_upsample(4, 4, 3, 2, 0, 1); /* 1x1 source */
    check_add_upsample(8, 16, 144, 1, 1, 0);
    check_add_upsample(6, 10, 72, 1, 0, 1);  /* W not a multiple of the pixel tile */
    check_add_upsample(5, 7, 256, 0, 1, 1);  /* plain add, odd sizes */
    check_add_upsample(64, 64, 18, 3, 1, 1); /* the HRNet branch-0 shape */
}

/* ---- bilinear x2 + concat -------------------------------------------------------------------- */

/* Interpolation matrix R[o][i] for one axis, n -> 2n, align_corners=True: the tent function
 * max(0, 1 - |o*(n-1)/(2n-1) - i|). */
static double *interp_matrix(int n)
{
    double *r = (double *)calloc((size_t)2 * n * n, sizeof(double));
    assert_non_null(r);
    for (int o = 0; o < 2 * n; ++o) {
        const double s = n > 1 ? (double)o * (n - 1) / (2.0 * n - 1) : 0.0;
        for (int i = 0; i < n; ++i)
            r[(size_t)o * n + i] = fmax(0.0, 1.0 - fabs(s - i));
    }
    return r;
}

static void check_bilinear(int h, int w, int ca, int cb)
{
    const int ct = ca + cb, oh = 2 * h, ow = 2 * w;
    const size_t na = (size_t)h * w * ca, nb = (size_t)h * w * cb, nout = (size_t)oh * ow * ct;
    float *a = rand_buf(na, 1, 0), *b = rand_buf(nb, 1, 0), *ref = alloc_f(nout),
          *got = alloc_f(nout);
    double *ry = interp_matrix(h), *rx = interp_matrix(w);
    for (int oy = 0; oy < oh; ++oy)
        for (int ox = 0; ox < ow; ++ox)
            for (int k = 0; k < ct; ++k) {
                double s = 0;
                for (int y = 0; y < h; ++y)
                    for (int x = 0; x < w; ++x) {
                        const double g = ry[(size_t)oy * h + y] * rx[(size_t)ox * w + x];
                        if (g == 0) continue;
                        const float v = k < ca ? a[((size_t)y * w + x) * ca + k]
                                               : b[((size_t)y * w + x) * cb + k - ca];
                        s += g * v;
                    }
                ref[((size_t)oy * ow + ox) * ct + k] = (float)s;
            }
    /* align_corners=True: the corner outputs are the corner inputs */
    for (int k = 0; k < ca; ++k) {
        assert_true(ref[k] == a[k]);
        assert_true(ref[((size_t)(oh - 1) * ow + ow - 1) * ct + k] ==
                    a[((size_t)(h - 1) * w + w - 1) * ca + k]);
    }
    cl_mem ba = make_buf(a, na), bbuf = cb ? make_buf(b, nb) : NULL, bo = make_nan_buf(nout);
    ok(ckp__upsample_bilinear_concat_enqueue(NULL, g_fx.q, g_fx.k[K_BILIN], h, w, ca, cb, ba, bbuf,
                                             bo, 1),
       "bilinear enqueue");
    read_buf(bo, got, nout);
    char label[96];
    snprintf(label, sizeof label, "bilinear concat %dx%d ca %d cb %d", h, w, ca, cb);
    compare(got, ref, nout, 1e-5, 1e-5, label);
    clReleaseMemObject(ba);
    if (bbuf) clReleaseMemObject(bbuf);
    clReleaseMemObject(bo);
    free(ry);
    free(rx);
    free(a);
    free(b);
    free(ref);
    free(got);
}

static void test_upsample_bilinear_concat(void **state)
{
    (void)state;
    check_bilinear(1, 1, 3, 5); /* 1x1: a constant 2x2 copy */
    check_bilinear(5, 7, 18, 36);
    check_bilinear(3, 1, 7, 9); /* W = 1 */
    check_bilinear(4, 6, 144, 3);
    check_bilinear(2, 3, 72, 0);    /* no second source */
    check_bilinear(8, 8, 256, 512); /* up_net.1 shape */
    check_bilinear(8, 8, 64, 128);  /* resnet18 w32: decoder 64 + F3 128 */
    check_bilinear(16, 16, 64, 64); /* and + F2 64 */
}

/* ---- reorders
 * -------------------------------------------------------------------------------------- */

static void check_reorder(int c, int h, int w)
{
    const size_t n = (size_t)c * h * w;
    float *chw = rand_buf(n, 1, 0), *hwc = alloc_f(n), *got = alloc_f(n);
    for (int k = 0; k < c; ++k)
        for (int y = 0; y < h; ++y)
            for (int x = 0; x < w; ++x)
                hwc[((size_t)y * w + x) * c + k] = chw[((size_t)k * h + y) * w + x];
    cl_mem bchw = make_buf(chw, n), bhwc = make_nan_buf(n), bback = make_nan_buf(n);
    ok(ckp__chw_to_hwc_enqueue(NULL, g_fx.q, g_fx.k[K_CHW2HWC], c, h, w, bchw, bhwc, 1),
       "chw_to_hwc enqueue");
    read_buf(bhwc, got, n);
    char label[96];
    snprintf(label, sizeof label, "chw_to_hwc %dx%dx%d", c, h, w);
    compare(got, hwc, n, 0, 0, label);
    ok(ckp__hwc_to_chw_enqueue(NULL, g_fx.q, g_fx.k[K_HWC2CHW], c, h, w, bhwc, bback, 1),
       "hwc_to_chw enqueue");
    read_buf(bback, got, n);
    snprintf(label, sizeof label, "hwc_to_chw %dx%dx%d", c, h, w);
    compare(got, chw, n, 0, 0, label);
    clReleaseMemObject(bchw);
    clReleaseMemObject(bhwc);
    clReleaseMemObject(bback);
    free(chw);
    free(hwc);
    free(got);
}

static void test_reorder(void **state)
{
    (void)state;
    check_reorder(3, 5, 7);
    check_reorder(1, 1, 1);
    check_reorder(2, 17, 33); /* 16-pixel runs plus a 1-pixel tail */
    check_reorder(18, 16, 16);
    check_reorder(3, 256, 256);
}

/* ---- argument checks and the packed layout
 * ---------------------------------------------------------- */

static void test_bad_args(void **state)
{
    (void)state;
    float wt[9] = {1, 2, 3, 4, 5, 6, 7, 8, 9};
    float *p = (float *)1;
    size_t n = 7;
    expect(ckp__convt_pack_weights_block(NULL, 1, 1, CKP__CONVT_CO, &p, &n), CKP_E_INVALID_ARG,
           "NULL");
    assert_null(p);
    assert_int_equal(n, 0);
    expect(ckp__convt_pack_weights_block(wt, 0, 1, CKP__CONVT_CO, &p, &n), CKP_E_INVALID_ARG,
           "shape");
    ckp__alloc_count = 0;
    ckp__alloc_fail_after = 0;
    expect(ckp__convt_pack_weights_block(wt, 1, 1, CKP__CONVT_CO, &p, &n), CKP_E_NOMEM, NULL);
    ckp__alloc_fail_after = -1;
    assert_null(p);

    /* packed layout: ci=1, co=1 -> one block [ky][ci][kx][CKP__CONVT_CO], lane 0 */
    assert_int_equal(ckp__convt_pack_weights_block(wt, 1, 1, CKP__CONVT_CO, &p, &n), CKP_OK);
    assert_int_equal(n, 9 * CKP__CONVT_CO);
    for (int i = 0; i < 9; ++i) {
        assert_true(p[i * CKP__CONVT_CO] == wt[i]);
        for (int j = 1; j < CKP__CONVT_CO; ++j)
            assert_true(p[i * CKP__CONVT_CO + j] == 0.0f);
    }
    ckp__free(p);

    cl_int err;
    cl_mem b = clCreateBuffer(g_fx.ctx->cl, CL_MEM_READ_WRITE, 4096, NULL, &err);
    assert_int_equal(err, CL_SUCCESS);
    cl_command_queue q = g_fx.q;
    expect(ckp__convt_enqueue(NULL, q, g_fx.k[K_CONVT], 2, 2, 4, 4, b, NULL, b, b, CKP__ACT_NONE, 0,
                              1),
           CKP_E_INVALID_ARG, "NULL");
    expect(
        ckp__convt_enqueue(NULL, q, g_fx.k[K_CONVT], 0, 2, 4, 4, b, b, b, b, CKP__ACT_NONE, 0, 1),
        CKP_E_INVALID_ARG, "shape");
    expect(ckp__convt_enqueue(NULL, q, g_fx.k[K_CONVT], 2, 2, 4, 4, b, b, b, b, (ckp__conv_act)9, 0,
                              1),
           CKP_E_INVALID_ARG, "activation");
    expect(ckp__convt_enqueue(NULL, q, g_fx.k[K_CONVT], 65536, 65536, 4, 4, b, b, b, b,
                              CKP__ACT_NONE, 0, 1),
           CKP_E_LIMIT, NULL);
    expect(ckp__maxpool3s2_enqueue(NULL, q, NULL, 2, 2, 4, b, b, 1), CKP_E_INVALID_ARG, "NULL");
    expect(ckp__maxpool3s2_enqueue(NULL, q, g_fx.k[K_MAXPOOL], 2, -1, 4, b, b, 1),
           CKP_E_INVALID_ARG, "shape");
    expect(ckp__add_upsample_enqueue(NULL, q, g_fx.k[K_ADDUP], 8, 6, 4, 2, b, b, b, 0, 1),
           CKP_E_INVALID_ARG, "multiple");
    expect(ckp__add_upsample_enqueue(NULL, q, g_fx.k[K_ADDUP], 8, 8, 4, -1, b, b, b, 0, 1),
           CKP_E_INVALID_ARG, "shift");
    expect(ckp__add_upsample_enqueue(NULL, q, g_fx.k[K_ADDUP], 8, 8, 4, 0, b, NULL, b, 0, 1),
           CKP_E_INVALID_ARG, "NULL");
    expect(
        ckp__upsample_bilinear_concat_enqueue(NULL, q, g_fx.k[K_BILIN], 2, 2, 4, 4, b, NULL, b, 1),
        CKP_E_INVALID_ARG, "NULL");
    expect(ckp__upsample_bilinear_concat_enqueue(NULL, q, g_fx.k[K_BILIN], 2, 2, 0, 4, b, b, b, 1),
           CKP_E_INVALID_ARG, "shape");
    expect(ckp__chw_to_hwc_enqueue(NULL, q, g_fx.k[K_CHW2HWC], 3, 0, 2, b, b, 1), CKP_E_INVALID_ARG,
           "shape");
    expect(ckp__hwc_to_chw_enqueue(NULL, NULL, g_fx.k[K_HWC2CHW], 3, 2, 2, b, b, 1),
           CKP_E_INVALID_ARG, "NULL");
    clReleaseMemObject(b);
}

/* ---- bench (not part of ctest)
 * ---------------------------------------------------------------------- */

static int bench(int reps)
{
    if (setup(NULL) != 0) return 1;
    const int shapes[][3] = {{8, 1024, 256}, {8, 512, 256}, {16, 256, 256}};
    for (size_t s = 0; s < sizeof shapes / sizeof shapes[0]; ++s) {
        const int hw = shapes[s][0], ci = shapes[s][1], co = shapes[s][2];
        const size_t nin = (size_t)hw * hw * ci, nout = (size_t)4 * hw * hw * co;
        float *in = rand_buf(nin, 1, 0), *wt = rand_buf((size_t)ci * co * 9, 0.02f, 0),
              *packed = NULL;
        size_t np = 0;
        if (ckp__convt_pack_weights_block(wt, ci, co, g_fx.ctx->tuning.convt_co, &packed, &np) !=
            CKP_OK)
            return 1;
        cl_mem bin = make_buf(in, nin), bw = make_buf(packed, np), bo = make_buf(NULL, nout);
        double t[256];
        const int n = reps < 256 ? (reps > 0 ? reps : 1) : 256;
        for (int i = -3; i < n; ++i) {
            const double t0 = now_s();
            if (ckp__convt_enqueue(NULL, g_fx.q, g_fx.k[K_CONVT], hw, hw, ci, co, bin, bw, NULL, bo,
                                   CKP__ACT_RELU, 0, 1) != CKP_OK)
                return 1;
            clFinish(g_fx.q);
            if (i >= 0) t[i] = now_s() - t0;
        }
        qsort(t, (size_t)n, sizeof t[0], cmp_d);
        const double flop = 2.0 * 9 * ci * co * (double)hw * hw; /* useful MACs only */
        printf("convt3s2 %d->%d @ %dx%d -> %dx%d: median %.3f ms, %.1f GFLOP/s (best %.1f)\n", ci,
               co, hw, hw, 2 * hw, 2 * hw, t[n / 2] * 1e3, flop / t[n / 2] * 1e-9,
               flop / t[0] * 1e-9);
        clReleaseMemObject(bin);
        clReleaseMemObject(bw);
        clReleaseMemObject(bo);
        ckp__free(packed);
        free(in);
        free(wt);
    }
    teardown(NULL);
    return 0;
}

int main(int argc, char **argv)
{
    if (argc > 1 && strcmp(argv[1], "bench") == 0) return bench(argc > 2 ? atoi(argv[2]) : 50);
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_convt),        cmocka_unit_test(test_maxpool),
        cmocka_unit_test(test_add_upsample), cmocka_unit_test(test_upsample_bilinear_concat),
        cmocka_unit_test(test_reorder),      cmocka_unit_test(test_bad_args),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
