#define _POSIX_C_SOURCE 200809L
/*
 * conv_micro.c — GFLOP/s of the library's convolution kernel (ckp_conv2d_nhwc, the one every
 * conv of the network runs through) on given layer shapes. Driven by tests/bench/peer_bench.py,
 * which compares it with torch conv2d and torch SGEMM on the same shapes. Not a test.
 *
 *   checkerpose_conv_micro REPS CI:CO:H:W:K[:STRIDE] ...
 *
 * For each shape (NHWC input H x W x CI, CO output channels, KxK kernel, pad K/2, ReLU epilogue,
 * batch 1; random data) it runs 3 warm-up launches, then REPS launches each timed from enqueue to
 * clFinish, then REPS launches back to back with one clFinish, and prints one line:
 *
 *   conv ci=.. co=.. h=.. w=.. k=.. stride=.. gflop=.. median_ms=.. min_ms=.. max_ms=..
 *        pipelined_ms=.. gflops=.. best_gflops=.. max_rel_err=..
 *
 * GFLOP = 2 * OH*OW*CO*CI*K*K * 1e-9; gflops uses the median. max_rel_err compares 256 sampled
 * outputs with a double-precision reference (|err| / max|ref|). Exit 1 on an error or if
 * max_rel_err > 1e-4.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "ckp_cl.h"
#include "conv.h"

static double now_ms(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec * 1e3 + (double)t.tv_nsec * 1e-6;
}

static uint32_t g_rng = 0x9e3779b9u;
static float urand(void) /* [-1, 1) */
{
    g_rng ^= g_rng << 13;
    g_rng ^= g_rng >> 17;
    g_rng ^= g_rng << 5;
    return (float)((double)(g_rng >> 8) / 8388608.0 - 1.0);
}

static int cmp_d(const void *a, const void *b)
{
    const double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static cl_mem upload(cl_context c, const float *p, size_t n)
{
    cl_int err;
    cl_mem m = clCreateBuffer(c, CL_MEM_READ_WRITE | (p ? CL_MEM_COPY_HOST_PTR : 0),
                              n * sizeof(float), (void *)p, &err);
    return err == CL_SUCCESS ? m : NULL;
}

static int run_shape(ckp_context *ctx, cl_command_queue q, cl_kernel k, int reps, int ci, int co,
                     int h, int w, int ks, int stride)
{
    ckp__conv_desc d;
    memset(&d, 0, sizeof d);
    d.h = h, d.w = w, d.ci = ci, d.co = co, d.kh = ks, d.kw = ks, d.stride = stride;
    d.pad_top = d.pad_left = ks / 2;
    d.oh = ckp__conv_out_size(h, ks, stride, ks / 2);
    d.ow = ckp__conv_out_size(w, ks, stride, ks / 2);
    d.act = CKP__ACT_RELU;
    const size_t nin = (size_t)h * w * ci, nout = (size_t)d.oh * d.ow * co,
                 nw = (size_t)co * ci * ks * ks;
    float *in = malloc(nin * 4), *wt = malloc(nw * 4), *bias = malloc((size_t)co * 4),
          *res = malloc(nout * 4);
    double *t = malloc((size_t)reps * sizeof(double));
    float *packed = NULL;
    size_t np = 0;
    int rc = 1;
    cl_mem bin = NULL, bw = NULL, bb = NULL, bo = NULL;
    if (!in || !wt || !bias || !res || !t) goto out;
    const float ws = 1.0f / sqrtf((float)(ci * ks * ks));
    for (size_t i = 0; i < nin; ++i)
        in[i] = urand();
    for (size_t i = 0; i < nw; ++i)
        wt[i] = urand() * ws;
    for (int i = 0; i < co; ++i)
        bias[i] = urand() * 0.1f;
    if (ckp__conv_pack_weights_block(wt, co, ci, ks, ks, ctx->tuning.conv_co, &packed, &np) !=
        CKP_OK)
        goto out;
    bin = upload(ctx->cl, in, nin), bw = upload(ctx->cl, packed, np),
    bb = upload(ctx->cl, bias, (size_t)co);
    bo = upload(ctx->cl, NULL, nout);
    if (!bin || !bw || !bb || !bo) goto out;
    for (int i = -3; i < reps; ++i) {
        const double a = now_ms();
        if (ckp__conv_enqueue(&ctx->tuning, q, k, &d, bin, bw, bb, NULL, bo, 1) != CKP_OK ||
            clFinish(q) != CL_SUCCESS)
            goto out;
        if (i >= 0) t[i] = now_ms() - a;
    }
    const double p0 = now_ms();
    for (int i = 0; i < reps; ++i)
        if (ckp__conv_enqueue(&ctx->tuning, q, k, &d, bin, bw, bb, NULL, bo, 1) != CKP_OK) goto out;
    if (clFinish(q) != CL_SUCCESS) goto out;
    const double pipelined = (now_ms() - p0) / reps;
    if (clEnqueueReadBuffer(q, bo, CL_TRUE, 0, nout * 4, res, 0, NULL, NULL) != CL_SUCCESS)
        goto out;

    /* sampled double-precision check */
    double max_err = 0.0, max_ref = 0.0;
    for (int s = 0; s < 256; ++s) {
        g_rng ^= g_rng << 13, g_rng ^= g_rng >> 17, g_rng ^= g_rng << 5;
        const size_t idx = g_rng % nout;
        const int o = (int)(idx % (size_t)co), ox = (int)(idx / (size_t)co % (size_t)d.ow),
                  oy = (int)(idx / (size_t)co / (size_t)d.ow);
        double acc = bias[o];
        for (int ky = 0; ky < ks; ++ky)
            for (int kx = 0; kx < ks; ++kx) {
                const int iy = oy * stride - d.pad_top + ky, ix = ox * stride - d.pad_left + kx;
                if (iy < 0 || iy >= h || ix < 0 || ix >= w) continue;
                const float *px = in + ((size_t)iy * w + ix) * ci;
                for (int c = 0; c < ci; ++c)
                    acc += (double)px[c] * wt[(((size_t)o * ci + c) * ks + ky) * ks + kx];
            }
        if (acc < 0) acc = 0;
        const double e = fabs(acc - res[idx]);
        if (e > max_err) max_err = e;
        if (fabs(acc) > max_ref) max_ref = fabs(acc);
    }
    const double rel = max_err / (max_ref > 0 ? max_ref : 1.0);
    qsort(t, (size_t)reps, sizeof *t, cmp_d);
    const double gflop = 2.0 * (double)nout * ci * ks * ks * 1e-9;
    printf("conv ci=%d co=%d h=%d w=%d k=%d stride=%d gflop=%.6f median_ms=%.4f min_ms=%.4f "
           "max_ms=%.4f "
           "pipelined_ms=%.4f gflops=%.2f best_gflops=%.2f max_rel_err=%.3g\n",
           ci, co, h, w, ks, stride, gflop, t[reps / 2], t[0], t[reps - 1], pipelined,
           gflop / t[reps / 2] * 1e3, gflop / t[0] * 1e3, rel);
    rc = rel > 1e-4;
out:
    if (rc && !t)
        fprintf(stderr, "conv_micro: out of memory\n");
    else if (rc)
        fprintf(stderr, "conv_micro: shape %d:%d:%d:%d:%d failed: %s\n", ci, co, h, w, ks,
                ckp_last_error_message());
    if (bin) clReleaseMemObject(bin);
    if (bw) clReleaseMemObject(bw);
    if (bb) clReleaseMemObject(bb);
    if (bo) clReleaseMemObject(bo);
    ckp__free(packed);
    free(in), free(wt), free(bias), free(res), free(t);
    return rc;
}

int main(int argc, char **argv)
{
    if (argc < 3) {
        fprintf(stderr, "usage: checkerpose_conv_micro REPS CI:CO:H:W:K[:STRIDE] ...\n");
        return 2;
    }
    const int reps = atoi(argv[1]);
    if (reps < 1 || reps > 100000) return 2;
    setvbuf(stdout, NULL, _IOLBF, 0);
    ckp_context *ctx = NULL;
    ckp_context_params cp;
    ckp_context_params_init(&cp);
    cp.extra_build_options =
        getenv("CKP_BUILD_OPTIONS"); /* e.g. "-DCKP_CONV_PX=6 -DCKP_CONV_CO=16" */
    ckp_status st = ckp_context_create(&cp, &ctx);
    if (st != CKP_OK) {
        fprintf(stderr, "conv_micro: %s: %s\n", ckp_status_name(st), ckp_last_error_message());
        return 1;
    }
    cl_int err;
    cl_command_queue q = clCreateCommandQueue(ctx->cl, ctx->device, 0, &err);
    cl_kernel k = err == CL_SUCCESS ? clCreateKernel(ctx->program, "ckp_conv2d_nhwc", &err) : NULL;
    int rc = err != CL_SUCCESS;
    if (rc) fprintf(stderr, "conv_micro: OpenCL queue/kernel creation failed (%d)\n", (int)err);
    for (int i = 2; i < argc && !rc; ++i) {
        int ci, co, h, w, ks, stride = 1;
        const int n = sscanf(argv[i], "%d:%d:%d:%d:%d:%d", &ci, &co, &h, &w, &ks, &stride);
        if (n < 5 || ci < 1 || co < 1 || h < 1 || w < 1 || ks < 1 || (stride != 1 && stride != 2)) {
            fprintf(stderr, "conv_micro: bad shape '%s'\n", argv[i]);
            rc = 2;
            break;
        }
        rc = run_shape(ctx, q, k, reps, ci, co, h, w, ks, stride);
    }
    if (k) clReleaseKernel(k);
    if (q) clReleaseCommandQueue(q);
    ckp_context_free(ctx);
    return rc;
}
