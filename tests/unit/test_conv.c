/*
 * test_conv.c — ckp_conv2d_nhwc (kernels/conv2d.cl, lib/conv.c) against a naive C reference
 * (plain loops, double accumulation) on random tensors, on the real OpenCL platform (PoCL in CI).
 *
 * Tolerance: |gpu - ref| <= 1e-5 * max|ref| + 1e-5 for every output element. Weights are scaled
 * by 1/sqrt(fan_in) so outputs are O(1); float32 accumulation error is ~1e-6 there.
 *
 * Usage: test_conv               the suite
 *        test_conv bench [reps]  time 3x3 256->256 @ 32x32 (and a few trunk shapes), GFLOP/s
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
#include "conv.h"
#include "test_timing.h"
#include "test_util.h"

typedef struct fixture {
    ckp_context *ctx;
    cl_command_queue q;
    cl_kernel k;
} fixture;

static fixture g_fx;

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
    if (err != CL_SUCCESS) return -1;
    g_fx.k = clCreateKernel(g_fx.ctx->program, "ckp_conv2d_nhwc", &err);
    if (err != CL_SUCCESS) return -1;
    *state = &g_fx;
    return 0;
}

static int teardown(void **state)
{
    (void)state;
    if (g_fx.k) clReleaseKernel(g_fx.k);
    if (g_fx.q) clReleaseCommandQueue(g_fx.q);
    ckp_context_free(g_fx.ctx);
    memset(&g_fx, 0, sizeof g_fx);
    return 0;
}

/* xorshift32 in [-1, 1) */
static uint32_t g_rng = 0x12345678u;
static float frand(void)
{
    g_rng ^= g_rng << 13;
    g_rng ^= g_rng >> 17;
    g_rng ^= g_rng << 5;
    return (float)((g_rng >> 8) * (1.0 / 8388608.0) - 1.0);
}

static float *rand_buf(size_t n, float scale)
{
    float *p = (float *)malloc(n * sizeof(float));
    assert_non_null(p);
    for (size_t i = 0; i < n; ++i)
        p[i] = frand() * scale;
    return p;
}

/* Naive reference: NHWC in, OIHW weights, double accumulation. */
static void ref_conv(const ckp__conv_desc *d, const float *in, const float *oihw, const float *bias,
                     const float *res, float *out)
{
    for (int oy = 0; oy < d->oh; ++oy)
        for (int ox = 0; ox < d->ow; ++ox)
            for (int o = 0; o < d->co; ++o) {
                double s = bias[o];
                for (int ky = 0; ky < d->kh; ++ky)
                    for (int kx = 0; kx < d->kw; ++kx) {
                        const int iy = oy * d->stride - d->pad_top + ky;
                        const int ix = ox * d->stride - d->pad_left + kx;
                        if (iy < 0 || iy >= d->h || ix < 0 || ix >= d->w) continue;
                        for (int c = 0; c < d->ci; ++c)
                            s += (double)in[((size_t)iy * d->w + ix) * d->ci + c] *
                                 (double)oihw[(((size_t)o * d->ci + c) * d->kh + ky) * d->kw + kx];
                    }
                const size_t oi = ((size_t)oy * d->ow + ox) * d->co + o;
                if (res) s += res[oi];
                if (d->act == CKP__ACT_RELU && s < 0) s = 0;
                if (d->act == CKP__ACT_LEAKY && s < 0) s *= d->slope;
                out[oi] = (float)s;
            }
}

static cl_mem make_buf(cl_context cl, const float *host, size_t n)
{
    cl_int err;
    cl_mem m = clCreateBuffer(cl, CL_MEM_READ_WRITE | (host ? CL_MEM_COPY_HOST_PTR : 0),
                              n * sizeof(float), (void *)host, &err);
    if (err != CL_SUCCESS) fail_msg("clCreateBuffer: %d", err);
    return m;
}

/* The Winograd F(2x2, 3x3) path (conv.h) of one eligible shape: ckp_wino_in, the batched 1x1
 * product (ckp_conv2d_nhwc with per-row weights), ckp_wino_out; writes the output to bo. */
/* The Winograd path on the device, in bands of `band` tile rows (ceil(h/2): one band). */
static void run_wino(const ckp__conv_desc *d, const float *wt, cl_mem bin, cl_mem bb, cl_mem br,
                     cl_mem bo, int32_t band)
{
    cl_int err;
    cl_kernel kin = clCreateKernel(g_fx.ctx->program, "ckp_wino_in", &err);
    assert_int_equal(err, CL_SUCCESS);
    cl_kernel kout = clCreateKernel(g_fx.ctx->program, "ckp_wino_out", &err);
    assert_int_equal(err, CL_SUCCESS);
    const int32_t th = (d->h + 1) / 2, tw = (d->w + 1) / 2, T = band * tw;
    float *u = NULL;
    size_t nu = 0;
    int32_t rs = 0;
    assert_int_equal(
        ckp__wino_pack_weights(wt, d->co, d->ci, g_fx.ctx->tuning.conv_co, &u, &nu, &rs), CKP_OK);
    assert_int_equal(nu, 16 * (size_t)rs);
    float *zeros = (float *)calloc((size_t)d->co, sizeof(float));
    assert_non_null(zeros);
    cl_context cl = g_fx.ctx->cl;
    cl_mem bu = make_buf(cl, u, nu), bz = make_buf(cl, zeros, (size_t)d->co);
    cl_mem bv = make_buf(cl, NULL, (size_t)16 * T * d->ci),
           bm = make_buf(cl, NULL, (size_t)16 * T * d->co);
    ckp__conv_desc g = {.h = 16,
                        .w = T,
                        .ci = d->ci,
                        .oh = 16,
                        .ow = T,
                        .co = d->co,
                        .kh = 1,
                        .kw = 1,
                        .stride = 1,
                        .act = CKP__ACT_NONE,
                        .w_row_stride = rs};
    ckp_status st = CKP_OK;
    for (int32_t ty0 = 0; ty0 < th && st == CKP_OK; ty0 += band) {
        const int32_t rows = band < th - ty0 ? band : th - ty0;
        g.w = g.ow = rows * tw;
        st = ckp__wino_in_enqueue(g_fx.q, kin, d->h, d->w, d->ci, ty0, rows, bin, bv, 1);
        if (st == CKP_OK) st = ckp__conv_enqueue(NULL, g_fx.q, g_fx.k, &g, bv, bu, bz, NULL, bm, 1);
        if (st == CKP_OK)
            st = ckp__wino_out_enqueue(g_fx.q, kout, d->oh, d->ow, d->co, ty0, rows, bm, bb, br, bo,
                                       d->act, d->slope, 1);
    }
    if (st != CKP_OK)
        fail_msg("winograd enqueue: %s: %s", ckp_status_name(st), ckp_last_error_message());
    assert_int_equal(clFinish(g_fx.q), CL_SUCCESS);
    clReleaseMemObject(bu), clReleaseMemObject(bz), clReleaseMemObject(bv), clReleaseMemObject(bm);
    clReleaseKernel(kin), clReleaseKernel(kout);
    ckp__free(u);
    free(zeros);
}

/* Runs one shape on the device (the direct kernel, or with `wino` the Winograd path) and
 * against the float64 reference: |got - ref| <= 1e-5 * max|ref| + 1e-5 everywhere. */
static void check_shape_algo(const ckp__conv_desc *d, int with_res, int wino)
{
    const size_t nin = (size_t)d->h * d->w * d->ci, nout = (size_t)d->oh * d->ow * d->co;
    const size_t nw = (size_t)d->co * d->ci * d->kh * d->kw;
    const float wscale = 1.0f / sqrtf((float)(d->ci * d->kh * d->kw));
    float *in = rand_buf(nin, 1.0f), *wt = rand_buf(nw, wscale),
          *bias = rand_buf((size_t)d->co, 0.5f);
    float *res = with_res ? rand_buf(nout, 1.0f) : NULL;
    float *ref = (float *)malloc(nout * sizeof(float)),
          *got = (float *)malloc(nout * sizeof(float));
    assert_non_null(ref);
    assert_non_null(got);
    ref_conv(d, in, wt, bias, res, ref);

    float *packed = NULL;
    size_t np = 0;
    assert_int_equal(ckp__conv_pack_weights_block(wt, d->co, d->ci, d->kh, d->kw,
                                                  g_fx.ctx->tuning.conv_co, &packed, &np),
                     CKP_OK);
    /* no padding channels: the weights, then one block of zeros the vector loads may reach */
    assert_int_equal(np, (size_t)d->co * d->ci * d->kh * d->kw + g_fx.ctx->tuning.conv_co);

    cl_context cl = g_fx.ctx->cl;
    cl_mem bin = make_buf(cl, in, nin), bw = make_buf(cl, packed, np),
           bb = make_buf(cl, bias, (size_t)d->co);
    cl_mem br = res ? make_buf(cl, res, nout) : NULL, bo = make_buf(cl, NULL, nout);
    const float nanf_ = NAN;
    assert_int_equal(clEnqueueFillBuffer(g_fx.q, bo, &nanf_, sizeof nanf_, 0, nout * sizeof(float),
                                         0, NULL, NULL),
                     CL_SUCCESS);
    if (wino) {
        run_wino(d, wt, bin, bb, br, bo, (d->h + 1) / 2);
    } else {
        ckp_status st = ckp__conv_enqueue(NULL, g_fx.q, g_fx.k, d, bin, bw, bb, br, bo, 1);
        if (st != CKP_OK)
            fail_msg("enqueue: %s: %s", ckp_status_name(st), ckp_last_error_message());
    }
    assert_int_equal(
        clEnqueueReadBuffer(g_fx.q, bo, CL_TRUE, 0, nout * sizeof(float), got, 0, NULL, NULL),
        CL_SUCCESS);

    double maxref = 0, maxerr = 0;
    for (size_t i = 0; i < nout; ++i)
        maxref = fmax(maxref, fabs(ref[i]));
    const double tol = 1e-5 * maxref + 1e-5;
    size_t bad = 0, first = 0;
    for (size_t i = 0; i < nout; ++i) {
        const double e = fabs((double)got[i] - (double)ref[i]);
        if (!(e <= tol)) {
            if (!bad) first = i;
            ++bad;
        }
        if (e > maxerr || e != e) maxerr = e;
    }
    if (bad)
        fail_msg("%sk%dx%d s%d pad %d,%d in %dx%dx%d out %dx%dx%d act %d res %d: %zu bad, first at "
                 "%zu: got %g ref %g "
                 "(tol %g, max err %g)",
                 wino ? "winograd " : "", d->kh, d->kw, d->stride, d->pad_top, d->pad_left, d->h,
                 d->w, d->ci, d->oh, d->ow, d->co, (int)d->act, with_res, bad, first,
                 (double)got[first], (double)ref[first], tol, maxerr);

    if (wino) { /* in bands of a third of the tile rows (and of one row): bit-identical */
        float *banded = (float *)malloc(nout * sizeof(float));
        assert_non_null(banded);
        const int32_t th = (d->h + 1) / 2, bands[2] = {th / 3 > 0 ? th / 3 : 1, 1};
        for (int k = 0; k < 2; ++k) {
            assert_int_equal(clEnqueueFillBuffer(g_fx.q, bo, &nanf_, sizeof nanf_, 0,
                                                 nout * sizeof(float), 0, NULL, NULL),
                             CL_SUCCESS);
            run_wino(d, wt, bin, bb, br, bo, bands[k]);
            assert_int_equal(clEnqueueReadBuffer(g_fx.q, bo, CL_TRUE, 0, nout * sizeof(float),
                                                 banded, 0, NULL, NULL),
                             CL_SUCCESS);
            if (memcmp(banded, got, nout * sizeof(float)) != 0)
                fail_msg("winograd in bands of %d tile rows differs from one band (in %dx%dx%d)",
                         bands[k], d->h, d->w, d->ci);
        }
        free(banded);
    }
    clReleaseMemObject(bin);
    clReleaseMemObject(bw);
    clReleaseMemObject(bb);
    if (br) clReleaseMemObject(br);
    clReleaseMemObject(bo);
    ckp__free(packed);
    free(in);
    free(wt);
    free(bias);
    free(res);
    free(ref);
    free(got);
}

static void check_shape(const ckp__conv_desc *d, int with_res)
{
    check_shape_algo(d, with_res, 0);
}

static ckp__conv_desc mk(int h, int w, int ci, int co, int k, int s, int pad, ckp__conv_act act,
                         float slope)
{
    ckp__conv_desc d;
    memset(&d, 0, sizeof d);
    d.h = h, d.w = w, d.ci = ci, d.co = co, d.kh = k, d.kw = k, d.stride = s, d.pad_top = pad,
    d.pad_left = pad;
    d.oh = ckp__conv_out_size(h, k, s, pad);
    d.ow = ckp__conv_out_size(w, k, s, pad);
    d.act = act;
    d.slope = slope;
    return d;
}

/* Winograd F(2x2, 3x3): odd sizes (partial edge tiles), residual, every activation, one and
 * several channel blocks; the eligibility rule; and that the direct kernel gives the same
 * figures on the same shapes. */
static void test_conv_winograd(void **state)
{
    (void)state;
    static const int shapes[][5] = {
        {17, 15, 32, 48, 0}, {16, 16, 64, 16, 1}, {9, 31, 48, 32, 2}, {32, 32, 128, 64, 1}};
    for (size_t i = 0; i < sizeof shapes / sizeof shapes[0]; ++i) {
        const ckp__conv_act act = (ckp__conv_act)shapes[i][4];
        ckp__conv_desc d =
            mk(shapes[i][0], shapes[i][1], shapes[i][2], shapes[i][3], 3, 1, 1, act, 0.1f);
        assert_true(ckp__wino_eligible(&d));
        check_shape_algo(&d, (int)(i % 2), 1);
        check_shape_algo(&d, (int)(i % 2), 0);
    }
    ckp__conv_desc d = mk(16, 16, 18, 32, 3, 1, 1, CKP__ACT_NONE, 0);
    assert_false(ckp__wino_eligible(&d)); /* ci not a multiple of 16 */
    d = mk(16, 16, 32, 32, 3, 2, 1, CKP__ACT_NONE, 0);
    assert_false(ckp__wino_eligible(&d)); /* stride 2 */
    d = mk(8, 8, 32, 32, 3, 1, 1, CKP__ACT_NONE, 0);
    assert_false(ckp__wino_eligible(&d)); /* 16 tiles < 64 */
    d = mk(16, 16, 32, 32, 1, 1, 0, CKP__ACT_NONE, 0);
    assert_false(ckp__wino_eligible(&d)); /* 1x1 */
    float *p = (float *)1;
    size_t n = 7;
    int32_t rs = 3;
    expect(ckp__wino_pack_weights(NULL, 16, 16, 16, &p, &n, &rs), CKP_E_INVALID_ARG, "wino");
    assert_null(p);
    assert_int_equal(n, 0);
    assert_int_equal(rs, 0);
}

static void test_conv_1x1(void **state)
{
    (void)state;
    ckp__conv_desc d = mk(9, 13, 36, 18, 1, 1, 0, CKP__ACT_NONE, 0);
    check_shape(&d, 0);
    d = mk(8, 8, 72, 256, 1, 1, 0, CKP__ACT_LEAKY,
           0.01f); /* full channel blocks, vector epilogue */
    check_shape(&d, 1);
    d = mk(5, 3, 7, 2, 1, 1, 0, CKP__ACT_RELU, 0); /* seg-head-like co=2, W < tile */
    check_shape(&d, 1);
    d = mk(13, 13, 36, 72, 1, 2, 0, CKP__ACT_NONE, 0); /* 1x1 stride-2 downsample */
    check_shape(&d, 1);
}

static void test_conv_2x2_patch(void **state)
{
    (void)state;
    /* patch generator: k2 pad 1 -> output (H+1) x (W+1) */
    ckp__conv_desc d = mk(7, 13, 18, 36, 2, 1, 1, CKP__ACT_NONE, 0);
    assert_int_equal(d.oh, 8);
    assert_int_equal(d.ow, 14);
    check_shape(&d, 0);
    d = mk(8, 8, 64, 64, 2, 1, 1, CKP__ACT_LEAKY, 0.2f);
    check_shape(&d, 1);
}

static void test_conv_3x3(void **state)
{
    (void)state;
    ckp__conv_desc d = mk(13, 11, 3, 72, 3, 1, 1, CKP__ACT_RELU, 0);
    check_shape(&d, 1);
    d = mk(13, 13, 36, 72, 3, 2, 1, CKP__ACT_LEAKY, 0.2f);
    check_shape(&d, 0);
    d = mk(16, 16, 18, 18, 3, 1, 1, CKP__ACT_NONE, 0);
    check_shape(&d, 1);
    d = mk(17, 10, 64, 36, 3, 2, 1, CKP__ACT_RELU, 0);
    check_shape(&d, 1);
    d = mk(32, 32, 32, 64, 3, 1, 1, CKP__ACT_RELU, 0); /* interior fast path dominates */
    check_shape(&d, 0);
}

static void test_conv_7x7(void **state)
{
    (void)state;
    ckp__conv_desc d = mk(29, 29, 3, 64, 7, 2, 3, CKP__ACT_RELU, 0);
    check_shape(&d, 0);
    d = mk(20, 13, 5, 18, 7, 2, 3, CKP__ACT_NONE, 0);
    check_shape(&d, 1);
}

/* The convolutions of the small resnet18 config (backbone_width 32: 32/64/128/256 channels,
 * input 128; decoder width 64, patch channels 16), with their real activations and residuals. */
static void test_conv_resnet18_w32(void **state)
{
    (void)state;
    ckp__conv_desc d =
        mk(128, 128, 3, 32, 7, 2, 3, CKP__ACT_RELU, 0); /* stem: 3 -> 32 @ 128 -> 64 */
    assert_int_equal(d.oh, 64);
    check_shape(&d, 0);
    d = mk(32, 32, 32, 32, 3, 1, 1, CKP__ACT_RELU, 0); /* layer1 conv2 + identity residual */
    check_shape(&d, 1);
    d = mk(32, 32, 32, 64, 3, 2, 1, CKP__ACT_RELU, 0); /* layer2.0 conv1, stride 2 */
    check_shape(&d, 0);
    d = mk(32, 32, 32, 64, 1, 2, 0, CKP__ACT_NONE, 0); /* layer2.0 downsample */
    check_shape(&d, 0);
    d = mk(8, 8, 128, 256, 3, 2, 1, CKP__ACT_RELU, 0); /* layer4.0 conv1: 8x8 -> 4x4 */
    check_shape(&d, 0);
    d = mk(4, 4, 256, 64, 1, 1, 0, CKP__ACT_NONE, 0); /* init_net.conv1x1 (N = 64) */
    check_shape(&d, 0);
    d = mk(16, 16, 64 + 128, 64, 3, 1, 1, CKP__ACT_RELU, 0); /* up_net.1.1: decoder + F3 skip */
    check_shape(&d, 0);
    d = mk(32, 32, 64, 16, 2, 1, 1, CKP__ACT_NONE,
           0); /* patch generator: 16 channels (< one block) */
    check_shape(&d, 0);
    d = mk(32, 32, 64, 2, 1, 1, 0, CKP__ACT_NONE, 0); /* seg head on the 32x32 grid */
    check_shape(&d, 0);
}

/* Top/left padding different from bottom/right, given through the explicit output size. */
static void test_conv_asymmetric_pad(void **state)
{
    (void)state;
    ckp__conv_desc d = mk(12, 13, 9, 20, 3, 2, 1, CKP__ACT_LEAKY, 0.1f);
    d.pad_top = 0;  /* rows: pad 0 top, 1 bottom */
    d.oh = 6;       /* (12 + 0 + 1 - 3) / 2 + 1 */
    d.pad_left = 2; /* cols: pad 2 left, 0 right */
    d.ow = 7;       /* (13 + 2 + 0 - 3) / 2 + 1 */
    check_shape(&d, 1);
    d = mk(6, 9, 4, 40, 2, 1, 0, CKP__ACT_NONE, 0);
    d.oh = 6; /* k2 with bottom pad only */
    d.ow = 9;
    check_shape(&d, 0);
}

static void test_conv_bad_args(void **state)
{
    (void)state;
    float w[4] = {1, 2, 3, 4};
    float *p = (float *)1;
    size_t n = 7;
    expect(ckp__conv_pack_weights_block(NULL, 1, 1, 2, 2, CKP__CONV_CO, &p, &n), CKP_E_INVALID_ARG,
           "NULL");
    assert_null(p);
    assert_int_equal(n, 0);
    expect(ckp__conv_pack_weights_block(w, 0, 1, 2, 2, CKP__CONV_CO, &p, &n), CKP_E_INVALID_ARG,
           "shape");
    ckp__alloc_count = 0;
    ckp__alloc_fail_after = 0;
    expect(ckp__conv_pack_weights_block(w, 1, 1, 2, 2, CKP__CONV_CO, &p, &n), CKP_E_NOMEM, NULL);
    ckp__alloc_fail_after = -1;
    assert_null(p);

    /* packed layout: co=1, ci=1, 2x2 -> one panel [ky][kx][ci][1] of width 1, then
     * CKP__CONV_CO zeros */
    assert_int_equal(ckp__conv_pack_weights_block(w, 1, 1, 2, 2, CKP__CONV_CO, &p, &n), CKP_OK);
    assert_int_equal(n, 4 + CKP__CONV_CO);
    for (int i = 0; i < 4; ++i)
        assert_true(p[i] == w[i]);
    for (int j = 4; j < 4 + CKP__CONV_CO; ++j)
        assert_true(p[j] == 0.0f);
    ckp__free(p);

    cl_int err;
    cl_mem b = clCreateBuffer(g_fx.ctx->cl, CL_MEM_READ_WRITE, 4096, NULL, &err);
    assert_int_equal(err, CL_SUCCESS);
    ckp__conv_desc d = mk(8, 8, 4, 4, 3, 1, 1, CKP__ACT_NONE, 0);
    d.stride = 3;
    expect(ckp__conv_enqueue(NULL, g_fx.q, g_fx.k, &d, b, b, b, NULL, b, 1), CKP_E_INVALID_ARG,
           "descriptor");
    d = mk(8, 8, 4, 4, 3, 1, 1, CKP__ACT_NONE, 0);
    d.oh = 12;
    expect(ckp__conv_enqueue(NULL, g_fx.q, g_fx.k, &d, b, b, b, NULL, b, 1), CKP_E_INVALID_ARG,
           "too large");
    d = mk(8, 8, 4, 4, 3, 1, 1, (ckp__conv_act)7, 0);
    expect(ckp__conv_enqueue(NULL, g_fx.q, g_fx.k, &d, b, b, b, NULL, b, 1), CKP_E_INVALID_ARG,
           "activation");
    d = mk(8, 8, 4, 4, 3, 1, 1, CKP__ACT_NONE, 0);
    expect(ckp__conv_enqueue(NULL, g_fx.q, g_fx.k, &d, b, NULL, b, NULL, b, 1), CKP_E_INVALID_ARG,
           "NULL");
    expect(ckp__conv_enqueue(NULL, g_fx.q, g_fx.k, NULL, b, b, b, NULL, b, 1), CKP_E_INVALID_ARG,
           "NULL");
    clReleaseMemObject(b);
}

/* Times a few shapes; prints median ms and GFLOP/s (2*MAC). Not part of ctest. */
static int bench(int reps)
{
    if (setup(&(void *){NULL}) != 0) return 1;
    const int shapes[][5] = {{32, 256, 256, 3, 1}, {64, 64, 64, 3, 1},  {32, 128, 128, 3, 1},
                             {16, 256, 256, 3, 1}, {8, 512, 512, 3, 1}, {32, 256, 256, 1, 1}};
    for (size_t s = 0; s < sizeof shapes / sizeof shapes[0]; ++s) {
        const int hw = shapes[s][0], ci = shapes[s][1], co = shapes[s][2], k = shapes[s][3];
        ckp__conv_desc d = mk(hw, hw, ci, co, k, shapes[s][4], k / 2, CKP__ACT_RELU, 0);
        const size_t nin = (size_t)hw * hw * ci, nout = (size_t)d.oh * d.ow * co,
                     nw = (size_t)co * ci * k * k;
        float *in = rand_buf(nin, 1), *wt = rand_buf(nw, 0.05f), *bias = rand_buf((size_t)co, 0.1f),
              *packed = NULL;
        size_t np = 0;
        if (ckp__conv_pack_weights_block(wt, co, ci, k, k, g_fx.ctx->tuning.conv_co, &packed,
                                         &np) != CKP_OK)
            return 1;
        cl_mem bin = make_buf(g_fx.ctx->cl, in, nin), bw = make_buf(g_fx.ctx->cl, packed, np);
        cl_mem bb = make_buf(g_fx.ctx->cl, bias, (size_t)co),
               bo = make_buf(g_fx.ctx->cl, NULL, nout);
        double t[64];
        const int n = reps < 64 ? reps : 64;
        for (int i = -3; i < n; ++i) {
            const double t0 = now_s();
            if (ckp__conv_enqueue(NULL, g_fx.q, g_fx.k, &d, bin, bw, bb, NULL, bo, 1) != CKP_OK)
                return 1;
            clFinish(g_fx.q);
            if (i >= 0) t[i] = now_s() - t0;
        }
        qsort(t, (size_t)n, sizeof t[0], cmp_d);
        const double flop = 2.0 * (double)nout * ci * k * k;
        printf("conv %dx%d s%d %d->%d @ %dx%d: median %.3f ms, %.1f GFLOP/s (best %.1f)\n", k, k,
               d.stride, ci, co, hw, hw, t[n / 2] * 1e3, flop / t[n / 2] * 1e-9,
               flop / t[0] * 1e-9);
        clReleaseMemObject(bin);
        clReleaseMemObject(bw);
        clReleaseMemObject(bb);
        clReleaseMemObject(bo);
        ckp__free(packed);
        free(in);
        free(wt);
        free(bias);
    }
    teardown(NULL);
    return 0;
}

int main(int argc, char **argv)
{
    if (argc > 1 && strcmp(argv[1], "bench") == 0) return bench(argc > 2 ? atoi(argv[2]) : 20);
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_conv_1x1),
        cmocka_unit_test(test_conv_2x2_patch),
        cmocka_unit_test(test_conv_3x3),
        cmocka_unit_test(test_conv_winograd),
        cmocka_unit_test(test_conv_7x7),
        cmocka_unit_test(test_conv_resnet18_w32),
        cmocka_unit_test(test_conv_asymmetric_pad),
        cmocka_unit_test(test_conv_bad_args),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
