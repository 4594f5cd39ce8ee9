/*
 * test_graph_ops.c — the point-major graph kernels (kernels/graph.cl, lib/graph_ops.c) against
 * naive C references (plain loops, double accumulation) on random data, on the real OpenCL
 * platform (PoCL in CI), plus a literal EdgeConv (concat [x_j - x_i, x_i], 1x1 conv, BN,
 * LeakyReLU 0.2, max over a brute-force kNN) against the folded/factorised device path.
 *
 * Tolerance: |gpu - ref| <= 1e-5 * max|ref| + 1e-5 for every output element. Weights are scaled by
 * 1/sqrt(fan_in) so outputs are O(1). Outputs are written into wider, pre-filled buffers: every
 * column the op must not touch is checked to still hold the fill value exactly.
 *
 * Usage: test_graph_ops               the suite
 *        test_graph_ops bench [reps]  time ckp_linear_pm / ckp_edgeconv_max on the model's shapes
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
#include "graph_ops.h"
#include "test_timing.h"
#include "test_util.h"

#define FILL 777.25f /* pre-fill of output buffers; columns an op must not write keep it */

typedef struct fixture {
    ckp_context *ctx;
    cl_command_queue q;
    cl_kernel lin, ec, patch, tr, dec, upd;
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
    const char *names[] = {"ckp_linear_pm", "ckp_edgeconv_max", "ckp_patch_gather",
                           "ckp_transpose", "ckp_init_decode",  "ckp_bit_update"};
    cl_kernel *ks[] = {&g_fx.lin, &g_fx.ec, &g_fx.patch, &g_fx.tr, &g_fx.dec, &g_fx.upd};
    for (size_t i = 0; i < 6; ++i) {
        *ks[i] = clCreateKernel(g_fx.ctx->program, names[i], &err);
        if (err != CL_SUCCESS) {
            fprintf(stderr, "clCreateKernel(%s): %d\n", names[i], err);
            return -1;
        }
    }
    if (state) *state = &g_fx;
    return 0;
}

static int teardown(void **state)
{
    (void)state;
    cl_kernel ks[] = {g_fx.lin, g_fx.ec, g_fx.patch, g_fx.tr, g_fx.dec, g_fx.upd};
    for (size_t i = 0; i < 6; ++i)
        if (ks[i]) clReleaseKernel(ks[i]);
    if (g_fx.q) clReleaseCommandQueue(g_fx.q);
    ckp_context_free(g_fx.ctx);
    memset(&g_fx, 0, sizeof g_fx);
    return 0;
}

/* xorshift32 in [-1, 1) */
static uint32_t g_rng = 0x2468ace1u;
static float frand(void)
{
    g_rng ^= g_rng << 13;
    g_rng ^= g_rng >> 17;
    g_rng ^= g_rng << 5;
    return (float)((g_rng >> 8) * (1.0 / 8388608.0) - 1.0);
}

static int irand(int n)
{
    g_rng ^= g_rng << 13;
    g_rng ^= g_rng >> 17;
    g_rng ^= g_rng << 5;
    return (int)(g_rng % (uint32_t)n);
}

static float *rand_buf(size_t n, float scale)
{
    float *p = (float *)malloc(n * sizeof(float));
    assert_non_null(p);
    for (size_t i = 0; i < n; ++i)
        p[i] = frand() * scale;
    return p;
}

static float *fill_buf(size_t n, float v)
{
    float *p = (float *)malloc(n * sizeof(float));
    assert_non_null(p);
    for (size_t i = 0; i < n; ++i)
        p[i] = v;
    return p;
}

static cl_mem make_buf(const void *host, size_t bytes)
{
    cl_int err;
    cl_mem m = clCreateBuffer(g_fx.ctx->cl, CL_MEM_READ_WRITE | (host ? CL_MEM_COPY_HOST_PTR : 0),
                              bytes, (void *)host, &err);
    if (err != CL_SUCCESS) fail_msg("clCreateBuffer: %d", err);
    return m;
}

static void read_buf(cl_mem m, void *host, size_t bytes)
{
    assert_int_equal(clEnqueueReadBuffer(g_fx.q, m, CL_TRUE, 0, bytes, host, 0, NULL, NULL),
                     CL_SUCCESS);
}

static void ok(ckp_status st)
{
    if (st != CKP_OK) fail_msg("enqueue: %s: %s", ckp_status_name(st), ckp_last_error_message());
}

static double act_d(double v, ckp__conv_act act, double slope)
{
    if (act == CKP__ACT_RELU && v < 0) return 0;
    if (act == CKP__ACT_LEAKY && v < 0) return v * slope;
    return v;
}

/* Compares a [rows][ld] buffer: columns [off, off+w) against ref [rows][w] with the tolerance,
 * every other column against FILL exactly. */
static void check_strided(const char *what, const float *got, const float *ref, int rows, int ld,
                          int off, int w)
{
    double maxref = 0;
    for (size_t i = 0; i < (size_t)rows * w; ++i)
        maxref = fmax(maxref, fabs(ref[i]));
    const double tol = 1e-5 * maxref + 1e-5;
    size_t bad = 0;
    int br = 0, bc = 0;
    double maxerr = 0;
    for (int r = 0; r < rows; ++r)
        for (int c = 0; c < ld; ++c) {
            const float g = got[(size_t)r * ld + c];
            int fail;
            if (c >= off && c < off + w) {
                const double e = fabs((double)g - (double)ref[(size_t)r * w + (c - off)]);
                fail = !(e <= tol);
                if (e > maxerr || e != e) maxerr = e;
            } else {
                fail = g != FILL;
            }
            if (fail && !bad++) br = r, bc = c;
        }
    if (bad) {
        const int in_range = bc >= off && bc < off + w;
        fail_msg("%s: %zu bad, first at row %d col %d: got %.9g want %.9g (tol %g, max err %g)",
                 what, bad, br, bc, (double)got[(size_t)br * ld + bc],
                 in_range ? (double)ref[(size_t)br * w + (bc - off)] : (double)FILL, tol, maxerr);
    }
}

/* ---- Linear --------------------------------------------------------------------------------- */

static void ref_linear(int n, int ci, int co, const float *x, int ldx, const float *w,
                       const float *b, ckp__conv_act act, float slope, float *out)
{
    for (int i = 0; i < n; ++i)
        for (int o = 0; o < co; ++o) {
            double s = b ? b[o] : 0.0;
            for (int c = 0; c < ci; ++c)
                s += (double)x[(size_t)i * ldx + c] * (double)w[(size_t)o * ci + c];
            out[(size_t)i * co + o] = (float)act_d(s, act, slope);
        }
}

static void check_linear(int n, int ci, int co, int xpad, int out_off, int opad, int with_bias,
                         ckp__conv_act act, float slope)
{
    const int ldx = ci + xpad, ldo = out_off + co + opad;
    float *x = rand_buf((size_t)n * ldx, 1.0f),
          *w = rand_buf((size_t)co * ci, 1.0f / sqrtf((float)ci));
    float *b = with_bias ? rand_buf((size_t)co, 0.5f) : NULL;
    float *ref = (float *)malloc((size_t)n * co * sizeof(float)),
          *got = fill_buf((size_t)n * ldo, FILL);
    assert_non_null(ref);
    ref_linear(n, ci, co, x, ldx, w, b, act, slope, ref);

    float *packed = NULL;
    size_t np = 0;
    ok(ckp__linear_pack_weights_block(w, co, ci, g_fx.ctx->tuning.lin_co, &packed, &np));
    assert_int_equal(np, (size_t)(co + g_fx.ctx->tuning.lin_co - 1) / g_fx.ctx->tuning.lin_co *
                             g_fx.ctx->tuning.lin_co * ci);
    cl_mem bx = make_buf(x, (size_t)n * ldx * sizeof(float)),
           bw = make_buf(packed, np * sizeof(float));
    cl_mem bb = b ? make_buf(b, (size_t)co * sizeof(float)) : NULL;
    cl_mem bo = make_buf(got, (size_t)n * ldo * sizeof(float));
    ok(ckp__linear_enqueue(NULL, g_fx.q, g_fx.lin, n, ci, co, bx, ldx, bw, bb, bo, ldo, out_off,
                           act, slope));
    read_buf(bo, got, (size_t)n * ldo * sizeof(float));
    char what[160];
    snprintf(what, sizeof what, "linear n %d ci %d co %d ldx %d ldo %d off %d bias %d act %d", n,
             ci, co, ldx, ldo, out_off, with_bias, (int)act);
    check_strided(what, got, ref, n, ldo, out_off, co);

    clReleaseMemObject(bx);
    clReleaseMemObject(bw);
    if (bb) clReleaseMemObject(bb);
    clReleaseMemObject(bo);
    ckp__free(packed);
    free(x);
    free(w);
    free(b);
    free(ref);
    free(got);
}

static void test_linear_shapes(void **state)
{
    (void)state;
    /* n, ci, co, xpad, out_off, opad, bias, act, slope */
    check_linear(8, 3, 2, 0, 0, 0, 1, CKP__ACT_NONE, 0);
    check_linear(8, 64, 7, 5, 3, 4, 0, CKP__ACT_RELU, 0);
    check_linear(37, 3, 64, 1, 0, 0, 1, CKP__ACT_LEAKY, 0.01f);
    check_linear(37, 64, 7, 0, 0, 0, 1, CKP__ACT_NONE, 0); /* init head 64 -> 7 */
    check_linear(37, 320, 256, 0, 64, 0, 1, CKP__ACT_LEAKY, 0.01f);
    check_linear(37, 320, 2, 3, 1, 2, 1, CKP__ACT_NONE, 0);
    check_linear(512, 64, 64, 0, 0, 0, 0, CKP__ACT_NONE, 0);
    check_linear(512, 256, 512, 0, 0, 0, 0, CKP__ACT_NONE, 0); /* EdgeConv projection */
    check_linear(512, 320, 256, 0, 256, 17, 1, CKP__ACT_LEAKY, 0.01f);
    check_linear(512, 64, 2, 0, 0, 0, 1, CKP__ACT_NONE, 0); /* query head 64 -> 2 */
    check_linear(13, 64, 320, 7, 9, 11, 1, CKP__ACT_RELU, 0);
    check_linear(1, 5, 33, 0, 0, 0, 1, CKP__ACT_LEAKY, 0.2f);
    /* the small resnet18 head (N = 64, D0 = 16, F = 64, P = 16, query dims 64/64/32) */
    check_linear(64, 16, 5, 0, 0, 0, 1, CKP__ACT_NONE, 0);  /* init mlp 16 -> 1 + 2*2 */
    check_linear(64, 16, 32, 0, 0, 0, 0, CKP__ACT_NONE, 0); /* init EdgeConv projection */
    check_linear(64, 4 * 16 + 16, 64, 0, 0, 0, 1, CKP__ACT_LEAKY, 0.01f); /* pre_graph_module.0 */
    check_linear(64, 64, 32, 0, 0, 0, 1, CKP__ACT_LEAKY, 0.01f);          /* query mlps.2 */
    check_linear(64, 32, 2, 0, 0, 0, 1, CKP__ACT_NONE, 0);                /* query mlps.4 */
}

static void test_linear_pack_and_args(void **state)
{
    (void)state;
    /* co = 33, ci = 2: two blocks; W[o][c] = o*10 + c lands at [o/32][c][o%32] */
    float w[33 * 2];
    for (int o = 0; o < 33; ++o)
        for (int c = 0; c < 2; ++c)
            w[o * 2 + c] = (float)(o * 10 + c);
    float *p = (float *)1;
    size_t n = 7;
    assert_int_equal(ckp__linear_pack_weights_block(w, 33, 2, CKP__LIN_CO, &p, &n), CKP_OK);
    assert_int_equal(n, 2 * 2 * CKP__LIN_CO);
    for (int b = 0; b < 2; ++b)
        for (int c = 0; c < 2; ++c)
            for (int j = 0; j < CKP__LIN_CO; ++j) {
                const int o = b * CKP__LIN_CO + j;
                const float want = o < 33 ? (float)(o * 10 + c) : 0.0f;
                assert_true(p[(b * 2 + c) * CKP__LIN_CO + j] == want);
            }
    ckp__free(p);
    expect(ckp__linear_pack_weights_block(NULL, 1, 1, CKP__LIN_CO, &p, &n), CKP_E_INVALID_ARG,
           "NULL");
    assert_null(p);
    assert_int_equal(n, 0);
    expect(ckp__linear_pack_weights_block(w, 0, 1, CKP__LIN_CO, &p, &n), CKP_E_INVALID_ARG,
           "shape");
    ckp__alloc_count = 0;
    ckp__alloc_fail_after = 0;
    expect(ckp__linear_pack_weights_block(w, 1, 1, CKP__LIN_CO, &p, &n), CKP_E_NOMEM, NULL);
    ckp__alloc_count = 0;
    expect(ckp__edgeconv_split_weights(w, 1, 1, &p), CKP_E_NOMEM, NULL);
    ckp__alloc_fail_after = -1;
    expect(ckp__edgeconv_split_weights(NULL, 1, 1, &p), CKP_E_INVALID_ARG, "NULL");
    expect(ckp__edgeconv_split_weights(w, 1, 0, &p), CKP_E_INVALID_ARG, "shape");

    cl_int err;
    cl_mem b = clCreateBuffer(g_fx.ctx->cl, CL_MEM_READ_WRITE, 4096, NULL, &err);
    assert_int_equal(err, CL_SUCCESS);
    expect(ckp__linear_enqueue(NULL, g_fx.q, g_fx.lin, 4, 8, 4, b, 7, b, NULL, b, 4, 0,
                               CKP__ACT_NONE, 0),
           CKP_E_INVALID_ARG, "ldx");
    expect(ckp__linear_enqueue(NULL, g_fx.q, g_fx.lin, 4, 8, 4, b, 8, b, NULL, b, 4, 1,
                               CKP__ACT_NONE, 0),
           CKP_E_INVALID_ARG, "out_off");
    expect(ckp__linear_enqueue(NULL, g_fx.q, g_fx.lin, 4, 8, 4, b, 8, b, NULL, b, 4, 0,
                               (ckp__conv_act)9, 0),
           CKP_E_INVALID_ARG, "activation");
    expect(ckp__linear_enqueue(NULL, g_fx.q, g_fx.lin, 4, 8, 4, NULL, 8, b, NULL, b, 4, 0,
                               CKP__ACT_NONE, 0),
           CKP_E_INVALID_ARG, "NULL");
    expect(ckp__edgeconv_max_enqueue(NULL, g_fx.q, g_fx.ec, 4, 8, 0, b, b, NULL, 0.2f, b, 8, 0, 1),
           CKP_E_INVALID_ARG, "shape");
    expect(ckp__edgeconv_max_enqueue(NULL, g_fx.q, g_fx.ec, 4, 8, 2, b, b, NULL, 0.2f, b, 8, 1, 1),
           CKP_E_INVALID_ARG, "shape");
    expect(ckp__patch_gather_enqueue(NULL, g_fx.q, g_fx.patch, 4, 5, 2, b, b, b, b, b, 8, 1),
           CKP_E_INVALID_ARG, "grid");
    expect(ckp__patch_gather_enqueue(NULL, g_fx.q, g_fx.patch, 4, 4, 2, b, b, b, b, b, 7, 1),
           CKP_E_INVALID_ARG, "ldo");
    expect(ckp__transpose_enqueue(NULL, g_fx.q, g_fx.tr, 0, 4, b, b, 1), CKP_E_INVALID_ARG,
           "shape");
    expect(ckp__init_decode_enqueue(NULL, g_fx.q, g_fx.dec, 4, 0, 4, b, b, b, b, b, b, b, 1),
           CKP_E_INVALID_ARG, "b 0");
    expect(ckp__bit_update_enqueue(NULL, g_fx.q, g_fx.upd, 4, -1, 6, b, b, b, b, b, 1),
           CKP_E_INVALID_ARG, "level");
    clReleaseMemObject(b);
}

/* ---- EdgeConv max ---------------------------------------------------------------------------- */

static void check_edgeconv_max(int n, int c, int kk, int out_off, int opad, int with_bias,
                               float slope)
{
    const int ldo = out_off + c + opad;
    float *ab = rand_buf((size_t)n * 2 * c, 2.0f),
          *b = with_bias ? rand_buf((size_t)c, 0.5f) : NULL;
    int32_t *knn = (int32_t *)malloc((size_t)n * kk * sizeof(int32_t));
    float *ref = (float *)malloc((size_t)n * c * sizeof(float)),
          *got = fill_buf((size_t)n * ldo, FILL);
    assert_non_null(knn);
    assert_non_null(ref);
    for (int i = 0; i < n; ++i)
        for (int k = 0; k < kk; ++k)
            knn[(size_t)i * kk + k] = k == kk / 2 ? i : irand(n); /* self somewhere in the middle */
    for (int i = 0; i < n; ++i)
        for (int ch = 0; ch < c; ++ch) {
            double m = -INFINITY;
            for (int k = 0; k < kk; ++k)
                m = fmax(m, ab[(size_t)knn[(size_t)i * kk + k] * 2 * c + ch]);
            const double v = m + ab[(size_t)i * 2 * c + c + ch] + (b ? b[ch] : 0.0);
            ref[(size_t)i * c + ch] = (float)act_d(v, CKP__ACT_LEAKY, slope);
        }
    cl_mem bab = make_buf(ab, (size_t)n * 2 * c * sizeof(float)),
           bk = make_buf(knn, (size_t)n * kk * sizeof(int32_t));
    cl_mem bb = b ? make_buf(b, (size_t)c * sizeof(float)) : NULL,
           bo = make_buf(got, (size_t)n * ldo * sizeof(float));
    ok(ckp__edgeconv_max_enqueue(NULL, g_fx.q, g_fx.ec, n, c, kk, bab, bk, bb, slope, bo, ldo,
                                 out_off, 1));
    read_buf(bo, got, (size_t)n * ldo * sizeof(float));
    char what[128];
    snprintf(what, sizeof what, "edgeconv max n %d c %d k %d ldo %d off %d bias %d", n, c, kk, ldo,
             out_off, with_bias);
    check_strided(what, got, ref, n, ldo, out_off, c);
    clReleaseMemObject(bab);
    clReleaseMemObject(bk);
    if (bb) clReleaseMemObject(bb);
    clReleaseMemObject(bo);
    free(ab);
    free(b);
    free(knn);
    free(ref);
    free(got);
}

static void test_edgeconv_max(void **state)
{
    (void)state;
    check_edgeconv_max(512, 64, 20, 0, 0, 1, 0.2f);
    check_edgeconv_max(512, 256, 20, 256, 0, 1, 0.2f);
    check_edgeconv_max(37, 7, 3, 5, 2, 0, 0.2f);
    check_edgeconv_max(37, 53, 20, 0, 3, 1, 0.1f); /* one full 32-block + scalar tail */
    check_edgeconv_max(8, 16, 1, 1, 1, 1, 0.2f);
    check_edgeconv_max(8, 3, 8, 0, 0, 1, 0.0f);
    check_edgeconv_max(64, 16, 12, 0, 0, 1, 0.2f); /* resnet18 small: init GNN on D0 = 16, k = 12 */
    check_edgeconv_max(64, 64, 12, 0, 0, 1, 0.2f); /* refine GNN, F = 64 */
}

/* Literal EdgeConv on a brute-force kNN graph of random 3-D points vs the folded device path. */
static void check_edgeconv_literal(int n, int ci, int co, int kk, int out_off, int opad)
{
    const double eps = 1e-5, slope = 0.2;
    float *pts = rand_buf((size_t)n * 3, 1.0f), *x = rand_buf((size_t)n * ci, 1.0f);
    float *w = rand_buf((size_t)co * 2 * ci, 1.0f / sqrtf((float)(2 * ci)));
    float *gam = rand_buf((size_t)co, 1.5f), *bet = rand_buf((size_t)co, 0.5f),
          *mu = rand_buf((size_t)co, 0.3f);
    float *var = rand_buf((size_t)co, 0.5f);
    for (int o = 0; o < co; ++o)
        var[o] = 0.25f + fabsf(var[o]);
    gam[0] = -fabsf(gam[0]) - 0.1f; /* make sure negative BN scales are present */
    if (co > 1) gam[1] = fabsf(gam[1]) + 0.1f;

    /* brute-force kNN (double distances), self included */
    int32_t *knn = (int32_t *)malloc((size_t)n * kk * sizeof(int32_t));
    double *d = (double *)malloc((size_t)n * sizeof(double));
    int *used = (int *)malloc((size_t)n * sizeof(int));
    assert_non_null(knn);
    assert_non_null(d);
    assert_non_null(used);
    for (int i = 0; i < n; ++i) {
        for (int j = 0; j < n; ++j) {
            double s = 0;
            for (int t = 0; t < 3; ++t) {
                const double e = (double)pts[i * 3 + t] - (double)pts[j * 3 + t];
                s += e * e;
            }
            d[j] = s;
            used[j] = 0;
        }
        for (int k = 0; k < kk; ++k) {
            int best = -1;
            for (int j = 0; j < n; ++j)
                if (!used[j] && (best < 0 || d[j] < d[best])) best = j;
            used[best] = 1;
            knn[(size_t)i * kk + k] = best;
        }
        assert_int_equal(knn[(size_t)i * kk], i); /* the nearest is the point itself */
    }

    /* literal reference */
    float *ref = (float *)malloc((size_t)n * co * sizeof(float));
    double *e = (double *)malloc((size_t)2 * ci * sizeof(double));
    assert_non_null(ref);
    assert_non_null(e);
    for (int i = 0; i < n; ++i) {
        for (int o = 0; o < co; ++o)
            ref[(size_t)i * co + o] = -INFINITY;
        for (int k = 0; k < kk; ++k) {
            const int j = knn[(size_t)i * kk + k];
            for (int c = 0; c < ci; ++c) {
                e[c] = (double)x[(size_t)j * ci + c] - (double)x[(size_t)i * ci + c];
                e[ci + c] = x[(size_t)i * ci + c];
            }
            for (int o = 0; o < co; ++o) {
                double y = 0;
                for (int c = 0; c < 2 * ci; ++c)
                    y += (double)w[(size_t)o * 2 * ci + c] * e[c];
                y = (y - mu[o]) / sqrt((double)var[o] + eps) * gam[o] + bet[o];
                y = y > 0 ? y : y * slope;
                if (y > ref[(size_t)i * co + o]) ref[(size_t)i * co + o] = (float)y;
            }
        }
    }

    /* device path: fold BN, split, project, gather-max */
    float *wf = (float *)malloc((size_t)co * 2 * ci * sizeof(float)),
          *bf = (float *)malloc((size_t)co * sizeof(float));
    assert_non_null(wf);
    assert_non_null(bf);
    for (int o = 0; o < co; ++o) {
        const double s = gam[o] / sqrt((double)var[o] + eps);
        for (int c = 0; c < 2 * ci; ++c)
            wf[(size_t)o * 2 * ci + c] = (float)(s * w[(size_t)o * 2 * ci + c]);
        bf[o] = (float)(bet[o] - s * mu[o]);
    }
    float *wl = NULL, *packed = NULL;
    size_t np = 0;
    ok(ckp__edgeconv_split_weights(wf, co, ci, &wl));
    for (int c = 0; c < ci; ++c) { /* layout spot check: [Wa ; Wb - Wa] */
        assert_true(wl[c] == wf[c]);
        assert_true(wl[(size_t)co * ci + c] == wf[ci + c] - wf[c]);
    }
    ok(ckp__linear_pack_weights_block(wl, 2 * co, ci, g_fx.ctx->tuning.lin_co, &packed, &np));
    const int ldo = out_off + co + opad;
    float *got = fill_buf((size_t)n * ldo, FILL);
    cl_mem bx = make_buf(x, (size_t)n * ci * sizeof(float)),
           bw = make_buf(packed, np * sizeof(float));
    cl_mem bab = make_buf(NULL, (size_t)n * 2 * co * sizeof(float));
    cl_mem bk = make_buf(knn, (size_t)n * kk * sizeof(int32_t)),
           bb = make_buf(bf, (size_t)co * sizeof(float));
    cl_mem bo = make_buf(got, (size_t)n * ldo * sizeof(float));
    ok(ckp__linear_enqueue(NULL, g_fx.q, g_fx.lin, n, ci, 2 * co, bx, ci, bw, NULL, bab, 2 * co, 0,
                           CKP__ACT_NONE, 0));
    ok(ckp__edgeconv_max_enqueue(NULL, g_fx.q, g_fx.ec, n, co, kk, bab, bk, bb, (float)slope, bo,
                                 ldo, out_off, 1));
    read_buf(bo, got, (size_t)n * ldo * sizeof(float));
    char what[128];
    snprintf(what, sizeof what, "literal edgeconv n %d ci %d co %d k %d", n, ci, co, kk);
    check_strided(what, got, ref, n, ldo, out_off, co);

    clReleaseMemObject(bx);
    clReleaseMemObject(bw);
    clReleaseMemObject(bab);
    clReleaseMemObject(bk);
    clReleaseMemObject(bb);
    clReleaseMemObject(bo);
    ckp__free(wl);
    ckp__free(packed);
    free(pts);
    free(x);
    free(w);
    free(gam);
    free(bet);
    free(mu);
    free(var);
    free(knn);
    free(d);
    free(used);
    free(ref);
    free(e);
    free(wf);
    free(bf);
    free(got);
}

static void test_edgeconv_literal(void **state)
{
    (void)state;
    check_edgeconv_literal(64, 64, 64, 20, 0, 0);  /* init blocks: 64 -> 64 */
    check_edgeconv_literal(100, 24, 37, 20, 5, 3); /* odd widths, strided output */
    check_edgeconv_literal(40, 3, 7, 20, 0, 1);
    check_edgeconv_literal(64, 16, 16, 12, 0, 0); /* resnet18 small init blocks: 16 -> 16, k = 12 */
}

/* ---- patch gather ---------------------------------------------------------------------------- */

/* pmap value encoding its position, so any mix-up of Y, X, c or the quadrant order is visible */
static float pm_val(int Y, int X, int c)
{
    return (float)(Y * 1000 + X * 10) + (float)c * 0.001f;
}

static void run_patch(int n, int grid, int p, const int32_t *xi, const int32_t *yi,
                      const int32_t *roi, int ldo, float *got)
{
    const int g1 = grid + 1;
    float *pm = (float *)malloc((size_t)g1 * g1 * p * sizeof(float));
    assert_non_null(pm);
    for (int Y = 0; Y < g1; ++Y)
        for (int X = 0; X < g1; ++X)
            for (int c = 0; c < p; ++c)
                pm[((size_t)Y * g1 + X) * p + c] = pm_val(Y, X, c);
    for (size_t i = 0; i < (size_t)n * ldo; ++i)
        got[i] = FILL;
    const size_t ib = (size_t)n * sizeof(int32_t);
    cl_mem bp = make_buf(pm, (size_t)g1 * g1 * p * sizeof(float)), bxi = make_buf(xi, ib),
           byi = make_buf(yi, ib);
    cl_mem br = make_buf(roi, ib), bo = make_buf(got, (size_t)n * ldo * sizeof(float));
    ok(ckp__patch_gather_enqueue(NULL, g_fx.q, g_fx.patch, n, grid, p, bp, bxi, byi, br, bo, ldo,
                                 1));
    read_buf(bo, got, (size_t)n * ldo * sizeof(float));
    clReleaseMemObject(bp);
    clReleaseMemObject(bxi);
    clReleaseMemObject(byi);
    clReleaseMemObject(br);
    clReleaseMemObject(bo);
    free(pm);
}

static void test_patch_gather_hand(void **state)
{
    (void)state;
    /* grid 4 (pmap 5x5), p = 2, ldo = 9 (one spare column). Keypoint 0: (x, y) = (1, 0);
     * keypoint 1: (0, 1); keypoint 2: (1, 1) with roi 0. */
    const int32_t xi[3] = {1, 0, 1}, yi[3] = {0, 1, 1}, roi[3] = {1, 1, 0};
    float got[3 * 9];
    run_patch(3, 4, 2, xi, yi, roi, 9, got);
    /* (Y, X) per quadrant, written out by hand: TL, BL, TR, BR */
    const int want[2][4][2] = {{{0, 2}, {2, 2}, {0, 4}, {2, 4}}, {{2, 0}, {4, 0}, {2, 2}, {4, 2}}};
    for (int i = 0; i < 2; ++i) {
        for (int qd = 0; qd < 4; ++qd)
            for (int c = 0; c < 2; ++c) {
                const float g = got[i * 9 + qd * 2 + c],
                            w = pm_val(want[i][qd][0], want[i][qd][1], c);
                if (g != w)
                    fail_msg("patch kp %d quadrant %d ch %d: got %g want %g", i, qd, c, (double)g,
                             (double)w);
            }
        assert_true(got[i * 9 + 8] == FILL);
    }
    for (int c = 0; c < 8; ++c)
        assert_true(got[2 * 9 + c] == 0.0f); /* roi 0 zeroes the patch */
    assert_true(got[2 * 9 + 8] == FILL);
}

static void test_patch_gather_random(void **state)
{
    (void)state;
    const int shapes[][4] = {{37, 16, 64, 256 + 64},
                             {512, 64, 64, 256},
                             {8, 8, 21, 90},
                             {37, 2, 5, 20},
                             {64, 32, 16, 4 * 16 + 64}}; /* last: resnet18 small, stage 2 */
    for (size_t s = 0; s < sizeof shapes / sizeof shapes[0]; ++s) {
        const int n = shapes[s][0], grid = shapes[s][1], p = shapes[s][2], ldo = shapes[s][3];
        int32_t *xi = (int32_t *)malloc((size_t)n * 4), *yi = (int32_t *)malloc((size_t)n * 4);
        int32_t *roi = (int32_t *)malloc((size_t)n * 4);
        float *got = (float *)malloc((size_t)n * ldo * sizeof(float));
        assert_true(xi && yi && roi && got);
        for (int i = 0; i < n; ++i) {
            xi[i] = irand(grid / 2);
            yi[i] = irand(grid / 2);
            roi[i] = i % 3 != 1;
        }
        xi[0] = yi[0] = grid / 2 - 1; /* the far corner: reads index grid */
        roi[0] = 1;
        run_patch(n, grid, p, xi, yi, roi, ldo, got);
        for (int i = 0; i < n; ++i)
            for (int col = 0; col < ldo; ++col) {
                float w = FILL;
                if (col < 4 * p) {
                    const int qd = col / p, c = col % p;
                    const int Y = 2 * yi[i] + (qd == 1 || qd == 3 ? 2 : 0),
                              X = 2 * xi[i] + (qd >= 2 ? 2 : 0);
                    w = roi[i] ? pm_val(Y, X, c) : 0.0f;
                }
                if (got[(size_t)i * ldo + col] != w)
                    fail_msg("patch n %d grid %d p %d: kp %d col %d got %g want %g", n, grid, p, i,
                             col, (double)got[(size_t)i * ldo + col], (double)w);
            }
        free(xi);
        free(yi);
        free(roi);
        free(got);
    }
}

/* ---- transpose, decode ----------------------------------------------------------------------- */

static void test_transpose(void **state)
{
    (void)state;
    const int shapes[][2] = {{64, 512}, {37, 5}, {5, 3}, {1, 17}, {16, 1}};
    for (size_t s = 0; s < sizeof shapes / sizeof shapes[0]; ++s) {
        const int rows = shapes[s][0], cols = shapes[s][1];
        const size_t nb = (size_t)rows * cols * sizeof(float);
        float *in = rand_buf((size_t)rows * cols, 1.0f), *got = (float *)malloc(nb);
        assert_non_null(got);
        cl_mem bi = make_buf(in, nb), bo = make_buf(NULL, nb);
        ok(ckp__transpose_enqueue(NULL, g_fx.q, g_fx.tr, rows, cols, bi, bo, 1));
        read_buf(bo, got, nb);
        for (int r = 0; r < rows; ++r)
            for (int c = 0; c < cols; ++c)
                if (got[(size_t)c * rows + r] != in[(size_t)r * cols + c])
                    fail_msg("transpose %dx%d: r %d c %d", rows, cols, r, c);
        clReleaseMemObject(bi);
        clReleaseMemObject(bo);
        free(in);
        free(got);
    }
}

static void check_init_decode(int n, int b, const float *logits_in)
{
    const int w = 1 + 2 * b, total = b + 3; /* x/y logit buffers hold more levels than written */
    float *lg = logits_in ? NULL : rand_buf((size_t)n * w, 1.0f);
    const float *logits = logits_in ? logits_in : lg;
    float *rl = fill_buf((size_t)n, FILL), *xl = fill_buf((size_t)total * n, FILL),
          *yl = fill_buf((size_t)total * n, FILL);
    int32_t *xi = (int32_t *)malloc((size_t)n * 4), *yi = (int32_t *)malloc((size_t)n * 4);
    int32_t *roi = (int32_t *)malloc((size_t)n * 4);
    assert_true(xi && yi && roi);
    const size_t fb = (size_t)total * n * sizeof(float), ib = (size_t)n * sizeof(int32_t);
    cl_mem bl = make_buf(logits, (size_t)n * w * sizeof(float)),
           brl = make_buf(rl, (size_t)n * sizeof(float));
    cl_mem bxl = make_buf(xl, fb), byl = make_buf(yl, fb);
    cl_mem bxi = make_buf(NULL, ib), byi = make_buf(NULL, ib), br = make_buf(NULL, ib);
    ok(ckp__init_decode_enqueue(NULL, g_fx.q, g_fx.dec, n, b, total, bl, brl, bxl, byl, bxi, byi,
                                br, 1));
    read_buf(brl, rl, (size_t)n * sizeof(float));
    read_buf(bxl, xl, fb);
    read_buf(byl, yl, fb);
    read_buf(bxi, xi, ib);
    read_buf(byi, yi, ib);
    read_buf(br, roi, ib);
    for (int i = 0; i < n; ++i) {
        const float *row = logits + (size_t)i * w;
        int wx = 0, wy = 0;
        for (int l = 0; l < b; ++l) {
            wx |= (row[1 + l] > 0) << (b - 1 - l);
            wy |= (row[1 + b + l] > 0) << (b - 1 - l);
            assert_true(xl[(size_t)l * n + i] == row[1 + l]);
            assert_true(yl[(size_t)l * n + i] == row[1 + b + l]);
        }
        for (int l = b; l < total; ++l)
            assert_true(xl[(size_t)l * n + i] == FILL && yl[(size_t)l * n + i] == FILL);
        assert_true(rl[i] == row[0]);
        assert_int_equal(roi[i], row[0] > 0);
        assert_int_equal(xi[i], wx);
        assert_int_equal(yi[i], wy);
    }
    clReleaseMemObject(bl);
    clReleaseMemObject(brl);
    clReleaseMemObject(bxl);
    clReleaseMemObject(byl);
    clReleaseMemObject(bxi);
    clReleaseMemObject(byi);
    clReleaseMemObject(br);
    free(lg);
    free(rl);
    free(xl);
    free(yl);
    free(xi);
    free(yi);
    free(roi);
}

static void test_init_decode(void **state)
{
    (void)state;
    /* hand case, b = 3: x bits (+,-,+) -> 5, y bits (-,-,+) -> 1; a zero logit counts as 0 */
    const float hand[2 * 7] = {0.5f, 2, -1, 0.1f, -3, -0.2f, 4,  /* roi 1, x 5, y 1 */
                               0.0f, 0, 1,  1,    1,  1,     0}; /* roi 0, x 3, y 6 */
    check_init_decode(2, 3, hand);
    check_init_decode(512, 3, NULL);
    check_init_decode(37, 5, NULL);
    check_init_decode(8, 1, NULL);
}

static void test_bit_update(void **state)
{
    (void)state;
    const int sizes[] = {37, 512, 8};
    for (size_t s = 0; s < 3; ++s) {
        const int n = sizes[s], total = 6, level = 3 + (int)s % 3;
        float *lg = rand_buf((size_t)n * 2, 1.0f);
        lg[0] = 0.0f; /* exact zero: bit 0 */
        float *xl = fill_buf((size_t)total * n, FILL), *yl = fill_buf((size_t)total * n, FILL);
        int32_t *xi = (int32_t *)malloc((size_t)n * 4), *yi = (int32_t *)malloc((size_t)n * 4);
        int32_t *x0 = (int32_t *)malloc((size_t)n * 4), *y0 = (int32_t *)malloc((size_t)n * 4);
        assert_true(xi && yi && x0 && y0);
        for (int i = 0; i < n; ++i)
            x0[i] = irand(32), y0[i] = irand(32);
        const size_t fb = (size_t)total * n * sizeof(float), ib = (size_t)n * sizeof(int32_t);
        cl_mem bl = make_buf(lg, (size_t)n * 2 * sizeof(float)), bxl = make_buf(xl, fb),
               byl = make_buf(yl, fb);
        cl_mem bxi = make_buf(x0, ib), byi = make_buf(y0, ib);
        ok(ckp__bit_update_enqueue(NULL, g_fx.q, g_fx.upd, n, level, total, bl, bxl, byl, bxi, byi,
                                   1));
        read_buf(bxl, xl, fb);
        read_buf(byl, yl, fb);
        read_buf(bxi, xi, ib);
        read_buf(byi, yi, ib);
        for (int i = 0; i < n; ++i) {
            assert_int_equal(xi[i], 2 * x0[i] + (lg[2 * i] > 0));
            assert_int_equal(yi[i], 2 * y0[i] + (lg[2 * i + 1] > 0));
            for (int l = 0; l < total; ++l) {
                assert_true(xl[(size_t)l * n + i] == (l == level ? lg[2 * i] : FILL));
                assert_true(yl[(size_t)l * n + i] == (l == level ? lg[2 * i + 1] : FILL));
            }
        }
        assert_int_equal(xi[0], 2 * x0[0]);
        clReleaseMemObject(bl);
        clReleaseMemObject(bxl);
        clReleaseMemObject(byl);
        clReleaseMemObject(bxi);
        clReleaseMemObject(byi);
        free(lg);
        free(xl);
        free(yl);
        free(xi);
        free(yi);
        free(x0);
        free(y0);
    }
}

/* ---- bench ----------------------------------------------------------------------------------- */

/* Times ckp_linear_pm on the model's shapes and ckp_edgeconv_max; not part of ctest. */
static int bench(int reps)
{
    if (setup(NULL) != 0) return 1;
    const int shapes[][3] = {
        {512, 256, 512}, {512, 512, 256}, {512, 320, 256}, {512, 256, 256}, {512, 64, 128}};
    const int nrep = reps < 1 ? 1 : reps > 64 ? 64 : reps;
    double t[64];
    for (size_t s = 0; s < sizeof shapes / sizeof shapes[0]; ++s) {
        const int n = shapes[s][0], ci = shapes[s][1], co = shapes[s][2];
        float *x = rand_buf((size_t)n * ci, 1), *w = rand_buf((size_t)co * ci, 0.05f),
              *packed = NULL;
        size_t np = 0;
        if (ckp__linear_pack_weights_block(w, co, ci, g_fx.ctx->tuning.lin_co, &packed, &np) !=
            CKP_OK)
            return 1;
        cl_mem bx = make_buf(x, (size_t)n * ci * 4), bw = make_buf(packed, np * 4);
        cl_mem bo = make_buf(NULL, (size_t)n * co * 4);
        for (int i = -3; i < nrep; ++i) {
            const double t0 = now_s();
            if (ckp__linear_enqueue(NULL, g_fx.q, g_fx.lin, n, ci, co, bx, ci, bw, NULL, bo, co, 0,
                                    CKP__ACT_NONE, 0) != CKP_OK)
                return 1;
            clFinish(g_fx.q);
            if (i >= 0) t[i] = now_s() - t0;
        }
        qsort(t, (size_t)nrep, sizeof t[0], cmp_d);
        const double flop = 2.0 * n * ci * co;
        printf("linear n %d ci %d co %d: median %.3f ms, %.1f GFLOP/s (best %.1f)\n", n, ci, co,
               t[nrep / 2] * 1e3, flop / t[nrep / 2] * 1e-9, flop / t[0] * 1e-9);
        clReleaseMemObject(bx);
        clReleaseMemObject(bw);
        clReleaseMemObject(bo);
        ckp__free(packed);
        free(x);
        free(w);
    }
    {
        const int n = 512, c = 256, kk = 20;
        float *ab = rand_buf((size_t)n * 2 * c, 1);
        int32_t *knn = (int32_t *)malloc((size_t)n * kk * 4);
        if (!knn) return 1;
        for (int i = 0; i < n * kk; ++i)
            knn[i] = irand(n);
        cl_mem bab = make_buf(ab, (size_t)n * 2 * c * 4), bk = make_buf(knn, (size_t)n * kk * 4);
        cl_mem bo = make_buf(NULL, (size_t)n * c * 4);
        for (int i = -3; i < nrep; ++i) {
            const double t0 = now_s();
            if (ckp__edgeconv_max_enqueue(NULL, g_fx.q, g_fx.ec, n, c, kk, bab, bk, NULL, 0.2f, bo,
                                          c, 0, 1) != CKP_OK)
                return 1;
            clFinish(g_fx.q);
            if (i >= 0) t[i] = now_s() - t0;
        }
        qsort(t, (size_t)nrep, sizeof t[0], cmp_d);
        printf("edgeconv max n %d c %d k %d: median %.3f ms (best %.3f)\n", n, c, kk,
               t[nrep / 2] * 1e3, t[0] * 1e3);
        clReleaseMemObject(bab);
        clReleaseMemObject(bk);
        clReleaseMemObject(bo);
        free(ab);
        free(knn);
    }
    teardown(NULL);
    return 0;
}

int main(int argc, char **argv)
{
    if (argc > 1 && strcmp(argv[1], "bench") == 0) return bench(argc > 2 ? atoi(argv[2]) : 20);
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_linear_shapes),     cmocka_unit_test(test_linear_pack_and_args),
        cmocka_unit_test(test_edgeconv_max),      cmocka_unit_test(test_edgeconv_literal),
        cmocka_unit_test(test_patch_gather_hand), cmocka_unit_test(test_patch_gather_random),
        cmocka_unit_test(test_transpose),         cmocka_unit_test(test_init_decode),
        cmocka_unit_test(test_bit_update),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
