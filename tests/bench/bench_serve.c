#define _POSIX_C_SOURCE 200809L
/*
 * checkerpose_bench_serve — a forward-pass server for the peer benchmark
 * (tests/bench/peer_bench.py).
 *
 *   checkerpose_bench_serve --weights M.ckpw --input X.f32 [--obj-index I]
 *                           [--image I.png --bbox x,y,w,h --K fx,fy,cx,cy] [--build-options STR]
 *
 * Loads the model, creates one session and reads the input tensor (CHW float32 [3][S][S], raw
 * little-endian, already normalised). With --image (all three of --image, --bbox, --K together)
 * it also decodes that PNG once (ckp_image_load_png, RGB8) for the `estimate` command; the box is
 * a detection in full-image pixels (top-left corner and size), K the pinhole intrinsics in pixels
 * (no skew). --build-options is passed as ckp_context_params.extra_build_options (appended last
 * to the kernel build options, e.g. to override a tuning macro). Then it prints one line
 *
 *   ready ctx_ms=<context+program build> model_ms=<weights+upload> session_ms=<session>
 *         load_ms=<sum> model_bytes=<ckp_model_device_bytes>
 *         session_bytes=<ckp_session_device_bytes> input_size=<S> n_keypoints=<N>
 *         code_bits=<B> backbone=<name>
 *
 * and answers commands on stdin, one per line, each with one line on stdout:
 *
 *   run         one forward pass (ckp_session_run_tensor, all outputs read back) -> "ok <ms>"
 *               (<ms>: CLOCK_MONOTONIC around the call, 3 decimals)
 *   dump DIR    one forward pass, outputs written to DIR/{roi,x,y,seg}_logits.f32 and
 *               DIR/{x,y}_id.i32                                               -> "ok <ms>"
 *   estimate    one ckp_session_estimate_pose on the --image view with --bbox and --K and the
 *               default ckp_estimate_params (int()-truncated box, official crop + resize,
 *               normalisation, network, decoding, RANSAC-EPnP: 150 iterations, 2 px, confidence
 *               0.99) -> "ok <ms> status=<S> crop=<x1>,<y1>,<x2>,<y2> n_valid=<V> n_inliers=<I>
 *               iterations=<T>". <ms> times the whole call. A solver outcome (CKP_OK,
 *               CKP_E_PNP_TOO_FEW / _DEGENERATE / _NO_CONSENSUS) is a completed estimate and
 *               replies "ok" with that status (the pose counts are 0 unless CKP_OK); any other
 *               failure replies "err".
 *   quit        exit 0 (no reply)
 *
 * Errors: a failed command replies "err <status>: <message>"; a start-up failure prints
 * "fail ..." and exits 1; usage errors exit 2. stdout is line-buffered.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "checkerpose/checkerpose.h"

static double now_ms(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec * 1e3 + (double)t.tv_nsec * 1e-6;
}

static int usage(void)
{
    fprintf(stderr,
            "usage: checkerpose_bench_serve --weights M.ckpw --input X.f32 [--obj-index I]\n"
            "       [--image I.png --bbox x,y,w,h --K fx,fy,cx,cy] [--build-options STR]\n");
    return 2;
}

/* Parses exactly n comma-separated finite numbers. */
static int parse_list(const char *s, double *v, int n)
{
    for (int i = 0; i < n; ++i) {
        char *end = NULL;
        v[i] = strtod(s, &end);
        if (end == s || !isfinite(v[i])) return 0;
        s = end;
        if (i + 1 < n) {
            if (*s != ',') return 0;
            ++s;
        }
    }
    return *s == '\0';
}

static int is_solver_outcome(ckp_status st)
{
    return st == CKP_OK || st == CKP_E_PNP_TOO_FEW || st == CKP_E_PNP_DEGENERATE ||
           st == CKP_E_PNP_NO_CONSENSUS;
}

static int write_file(const char *dir, const char *name, const void *p, size_t bytes)
{
    char path[4096];
    snprintf(path, sizeof path, "%s/%s", dir, name);
    FILE *f = fopen(path, "wb");
    if (!f) return 0;
    int ok = fwrite(p, 1, bytes, f) == bytes;
    return fclose(f) == 0 && ok;
}

int main(int argc, char **argv)
{
    const char *weights = NULL, *input = NULL, *image = NULL, *bbox_s = NULL, *k_s = NULL,
               *build_opts = NULL;
    int32_t obj_index = 0;
    for (int i = 1; i < argc; ++i) {
        const char *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (!strcmp(argv[i], "--weights") && v)
            weights = argv[++i];
        else if (!strcmp(argv[i], "--input") && v)
            input = argv[++i];
        else if (!strcmp(argv[i], "--obj-index") && v)
            obj_index = atoi(argv[++i]);
        else if (!strcmp(argv[i], "--image") && v)
            image = argv[++i];
        else if (!strcmp(argv[i], "--bbox") && v)
            bbox_s = argv[++i];
        else if (!strcmp(argv[i], "--K") && v)
            k_s = argv[++i];
        else if (!strcmp(argv[i], "--build-options") && v)
            build_opts = argv[++i];
        else
            return usage();
    }
    if (!weights || !input || obj_index < 0) return usage();
    double bb[4] = {0}, kk[4] = {0};
    if ((image || bbox_s || k_s) &&
        !(image && bbox_s && k_s && parse_list(bbox_s, bb, 4) && parse_list(k_s, kk, 4))) {
        fprintf(
            stderr,
            "--image, --bbox x,y,w,h and --K fx,fy,cx,cy go together (numbers, comma-separated)\n");
        return usage();
    }
    const ckp_bbox det = {bb[0], bb[1], bb[2], bb[3]};
    const ckp_camera cam = {kk[0], kk[1], kk[2], kk[3], 0.0};
    setvbuf(stdout, NULL, _IOLBF, 0);

    ckp_context *ctx = NULL;
    ckp_model *model = NULL;
    ckp_session *sess = NULL;
    ckp_model_config cfg;
    ckp_image img = {0};
    ckp_context_params cp;
    ckp_context_params_init(&cp);
    cp.extra_build_options = build_opts;
    const double t0 = now_ms();
    ckp_status st = ckp_context_create(&cp, &ctx);
    const double t1 = now_ms();
    if (st == CKP_OK) st = ckp_model_load_file(ctx, weights, CKP_LOAD_CHECK_FINITE, &model);
    const double t2 = now_ms();
    if (st == CKP_OK) st = ckp_model_get_config(model, &cfg);
    if (st == CKP_OK) st = ckp_session_create(model, &sess);
    const double t3 = now_ms();
    if (st != CKP_OK) {
        printf("fail %s: %s\n", ckp_status_name(st), ckp_last_error_message());
        ckp_session_free(sess), ckp_model_free(model), ckp_context_free(ctx);
        return 1;
    }
    if ((uint32_t)obj_index >= cfg.n_objects) {
        printf("fail obj-index %d out of range (model has %u objects)\n", obj_index, cfg.n_objects);
        ckp_session_free(sess), ckp_model_free(model), ckp_context_free(ctx);
        return 1;
    }
    if (image && (st = ckp_image_load_png(image, &img)) != CKP_OK) {
        printf("fail %s: %s\n", ckp_status_name(st), ckp_last_error_message());
        ckp_session_free(sess), ckp_model_free(model), ckp_context_free(ctx);
        return 1;
    }
    const ckp_image_view view = {img.data, img.width, img.height, img.stride_bytes, img.format};

    const size_t S = cfg.input_size, N = cfg.n_keypoints, B = cfg.code_bits, G = (size_t)1 << B;
    const size_t nx = 3 * S * S;
    float *x = malloc(nx * sizeof(float));
    float *roi = malloc(N * 4), *xl = malloc(B * N * 4), *yl = malloc(B * N * 4),
          *seg = malloc(2 * G * G * 4);
    int32_t *xi = malloc(N * 4), *yi = malloc(N * 4);
    int rc = 1;
    FILE *f = fopen(input, "rb");
    if (!x || !roi || !xl || !yl || !seg || !xi || !yi || !f) {
        printf("fail cannot read '%s' or out of memory\n", input);
        goto done;
    }
    size_t got = fread(x, sizeof(float), nx, f);
    int extra = fgetc(f) != EOF;
    if (got != nx || extra) {
        printf("fail '%s' must hold exactly %zu float32 values\n", input, nx);
        goto done;
    }
    printf("ready ctx_ms=%.3f model_ms=%.3f session_ms=%.3f load_ms=%.3f model_bytes=%zu "
           "session_bytes=%zu "
           "input_size=%zu n_keypoints=%zu code_bits=%zu backbone=%s\n",
           t1 - t0, t2 - t1, t3 - t2, t3 - t0, ckp_model_device_bytes(model),
           ckp_session_device_bytes(sess), S, N, B, ckp_backbone_name(cfg.backbone));

    ckp_net_outputs out = {roi, xl, yl, seg, xi, yi};
    char line[4200];
    rc = 0;
    while (fgets(line, sizeof line, stdin)) {
        line[strcspn(line, "\r\n")] = '\0';
        if (!strcmp(line, "quit")) break;
        if (!strcmp(line, "estimate")) {
            if (!image) {
                printf("err estimate needs --image, --bbox and --K\n");
                continue;
            }
            ckp_estimate_result res;
            memset(&res, 0, sizeof res);
            const double a = now_ms();
            st = ckp_session_estimate_pose(sess, &view, &det, &cam, obj_index, NULL, &res);
            const double b = now_ms();
            if (!is_solver_outcome(st)) {
                printf("err %s: %s\n", ckp_status_name(st), ckp_last_error_message());
                continue;
            }
            printf("ok %.3f status=%s crop=%d,%d,%d,%d n_valid=%d n_inliers=%d iterations=%d\n",
                   b - a, ckp_status_name(st), (int)res.crop.x1, (int)res.crop.y1, (int)res.crop.x2,
                   (int)res.crop.y2, (int)res.n_valid, (int)res.pnp.n_inliers,
                   (int)res.pnp.iterations);
            continue;
        }
        const int dump = !strncmp(line, "dump ", 5);
        if (strcmp(line, "run") != 0 && !dump) {
            printf("err unknown command '%s'\n", line);
            continue;
        }
        const double a = now_ms();
        st = ckp_session_run_tensor(sess, x, obj_index, &out);
        const double b = now_ms();
        if (st != CKP_OK) {
            printf("err %s: %s\n", ckp_status_name(st), ckp_last_error_message());
            continue;
        }
        if (dump) {
            const char *dir = line + 5;
            if (!(write_file(dir, "roi_logits.f32", roi, N * 4) &&
                  write_file(dir, "x_logits.f32", xl, B * N * 4) &&
                  write_file(dir, "y_logits.f32", yl, B * N * 4) &&
                  write_file(dir, "seg_logits.f32", seg, 2 * G * G * 4) &&
                  write_file(dir, "x_id.i32", xi, N * 4) &&
                  write_file(dir, "y_id.i32", yi, N * 4))) {
                printf("err cannot write outputs to '%s'\n", dir);
                continue;
            }
        }
        printf("ok %.3f\n", b - a);
    }
done:
    if (f) fclose(f);
    free(x), free(roi), free(xl), free(yl), free(seg), free(xi), free(yi);
    ckp_image_free(&img);
    ckp_session_free(sess);
    ckp_model_free(model);
    ckp_context_free(ctx);
    return rc;
}
