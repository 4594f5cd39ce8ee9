#define _POSIX_C_SOURCE 200809L
/*
 * checkerpose_multi_model_bench — many object models in one process (tests/bench/
 * multi_model_bench.py; issue 13's LM-O-like run). Not a test.
 *
 *   checkerpose_multi_model_bench [--separate] [--images K] [--program-cache DIR]
 *                                 [--build-options S] M1.ckpw ...
 *
 * Loads every file into one context, then creates one session per model: all in one
 * ckp_workspace (the default), or each with its own activation memory (--separate, the peer).
 * Every "image" runs one forward pass of every model (ckp_session_run_tensor on a pseudo-random
 * input, all outputs read back), as a frame with one detection of each object would. After one
 * warm-up image, K images (default 5) are timed. Prints one JSON object:
 *   n_models, mode, file_bytes (sum of the files), weights_device_bytes, activation_bytes
 *   (the workspace, or the sum of the sessions), rss_after_load_bytes, peak_rss_bytes (VmHWM of
 *   this process at the end), ms_per_image (median), ms_per_image_min, ms_per_forward (median
 *   image / n_models), load_ms (context, models and sessions).
 * Exit 0, or 1 with a message on stderr.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>

#include "checkerpose/checkerpose.h"

#define MAX_MODELS 64

static double now_ms(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec * 1e3 + (double)t.tv_nsec * 1e-6;
}

/* VmHWM or VmRSS of this process in bytes (0 if /proc is not there). */
static long long proc_status_bytes(const char *key)
{
    FILE *f = fopen("/proc/self/status", "r");
    if (!f) return 0;
    char line[256];
    long long kb = 0;
    const size_t n = strlen(key);
    while (fgets(line, sizeof line, f))
        if (!strncmp(line, key, n) && line[n] == ':') kb = atoll(line + n + 1);
    fclose(f);
    return kb * 1024;
}

static int cmp_double(const void *a, const void *b)
{
    const double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

static int fail(ckp_status st, const char *what)
{
    fprintf(stderr, "checkerpose_multi_model_bench: %s: %s: %s\n", what, ckp_status_name(st),
            ckp_last_error_message());
    return 1;
}

int main(int argc, char **argv)
{
    int separate = 0, direct = 0, images = 5, n = 0;
    const char *files[MAX_MODELS], *cache = NULL, *opts = NULL;
    for (int i = 1; i < argc; ++i) {
        if (!strcmp(argv[i], "--separate")) {
            separate = 1;
        } else if (!strcmp(argv[i], "--direct-conv")) {
            direct = 1; /* CKP_CTX_DIRECT_CONV: no Winograd, device weights = the files' */
        } else if (!strcmp(argv[i], "--images") && i + 1 < argc) {
            images = atoi(argv[++i]);
        } else if (!strcmp(argv[i], "--program-cache") && i + 1 < argc) {
            cache = argv[++i];
        } else if (!strcmp(argv[i], "--build-options") && i + 1 < argc) {
            opts = argv[++i]; /* ckp_context_params.extra_build_options, e.g. -DCKP_WINO=0 */
        } else if (argv[i][0] == '-' || n == MAX_MODELS) {
            fprintf(stderr, "usage: checkerpose_multi_model_bench [--separate] [--direct-conv] "
                            "[--images K] "
                            "[--program-cache DIR] [--build-options S] M1.ckpw ... (at most "
                            "64)\n");
            return 2;
        } else {
            files[n++] = argv[i];
        }
    }
    if (n == 0 || images < 1 || images > 1000) {
        fprintf(stderr, "checkerpose_multi_model_bench: need 1..64 weight files, 1..1000 images\n");
        return 2;
    }
    const double t0 = now_ms();
    ckp_context_params cp;
    ckp_context_params_init(&cp);
    cp.program_cache_dir = cache;
    cp.extra_build_options = opts;
    cp.flags = direct ? CKP_CTX_DIRECT_CONV : 0;
    ckp_context *ctx = NULL;
    ckp_model *m[MAX_MODELS] = {0};
    ckp_session *s[MAX_MODELS] = {0};
    ckp_workspace *ws = NULL;
    float *x = NULL;
    double *ms = NULL;
    int rc = 1;
    long long file_bytes = 0;
    size_t wbytes = 0, abytes = 0, max_in = 0;
    ckp_status st = ckp_context_create(&cp, &ctx);
    if (st != CKP_OK) return fail(st, "ckp_context_create");
    for (int i = 0; i < n; ++i) {
        struct stat sb;
        if (stat(files[i], &sb) == 0) file_bytes += (long long)sb.st_size;
        st = ckp_model_load_file(ctx, files[i], 0, &m[i]);
        if (st != CKP_OK) {
            rc = fail(st, files[i]);
            goto done;
        }
        ckp_model_config c;
        ckp_model_get_config(m[i], &c);
        const size_t in = 3u * c.input_size * c.input_size;
        max_in = in > max_in ? in : max_in;
        wbytes += ckp_model_device_bytes(m[i]);
    }
    if (!separate && (st = ckp_workspace_create(ctx, m, n, &ws)) != CKP_OK) {
        rc = fail(st, "ckp_workspace_create");
        goto done;
    }
    for (int i = 0; i < n; ++i) {
        st =
            ws ? ckp_session_create_in_workspace(m[i], ws, &s[i]) : ckp_session_create(m[i], &s[i]);
        if (st != CKP_OK) {
            rc = fail(st, "session");
            goto done;
        }
        if (!ws) abytes += ckp_session_device_bytes(s[i]);
    }
    if (ws) abytes = ckp_workspace_device_bytes(ws);
    const double load_ms = now_ms() - t0;
    const long long rss_loaded = proc_status_bytes("VmRSS");
    x = (float *)malloc(max_in * sizeof *x);
    ms = (double *)malloc((size_t)images * sizeof *ms);
    if (!x || !ms) {
        fprintf(stderr, "checkerpose_multi_model_bench: out of memory\n");
        goto done;
    }
    uint32_t r = 12345;
    for (size_t i = 0; i < max_in; ++i) {
        r = r * 1664525u + 1013904223u;
        x[i] = (float)((r >> 8) & 0xffff) / 65535.0f * 4.0f - 2.0f;
    }
    for (int k = -1; k < images; ++k) { /* image -1: the warm-up */
        const double a = now_ms();
        for (int i = 0; i < n; ++i) {
            ckp_net_outputs none = {0};
            if ((st = ckp_session_run_tensor(s[i], x, 0, &none)) != CKP_OK) {
                rc = fail(st, "ckp_session_run_tensor");
                goto done;
            }
        }
        if (k >= 0) ms[k] = now_ms() - a;
    }
    qsort(ms, (size_t)images, sizeof *ms, cmp_double);
    printf("{\"n_models\": %d, \"mode\": \"%s\", \"file_bytes\": %lld, \"weights_device_bytes\": "
           "%zu, \"activation_bytes\": %zu, \"rss_after_load_bytes\": %lld, \"peak_rss_bytes\": "
           "%lld, \"ms_per_image\": %.3f, \"ms_per_image_min\": %.3f, \"ms_per_forward\": %.3f, "
           "\"load_ms\": %.1f}\n",
           n, ws ? "workspace" : "separate", file_bytes, wbytes, abytes, rss_loaded,
           proc_status_bytes("VmHWM"), ms[images / 2], ms[0], ms[images / 2] / n, load_ms);
    rc = 0;
done:
    free(x);
    free(ms);
    for (int i = 0; i < n; ++i)
        ckp_session_free(s[i]), ckp_model_free(m[i]);
    ckp_workspace_free(ws);
    ckp_context_free(ctx);
    return rc;
}
