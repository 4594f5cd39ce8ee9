#define _POSIX_C_SOURCE 200809L
/*
 * pnp_bench_driver.c — runs the library's RANSAC-EPnP (ckp_solve_pnp_ransac) on a file of
 * 2D-3D correspondence cases and times each solve. Driven by tests/bench/pnp_bench.py, which
 * writes the cases and scores the poses. Not a test.
 *
 *   checkerpose_pnp_bench_driver CASES OUT [--iters N] [--threshold PX] [--conf C]
 *                                [--fixed] [--confidence] [--warmup K] [--repeat R]
 *   checkerpose_pnp_bench_driver --features
 *
 * CASES (little-endian): the 8 bytes "CKPPNPB1", int32 n_cases, int32 n_points, 4 doubles
 * fx fy cx cy; then per case n_points×3 doubles (model points, mm), n_points×2 doubles (image
 * points, px), n_points doubles (confidence in [0, 1]) and n_points bytes (valid mask).
 *
 * OUT: one text line per case,
 *
 *   case status n_inliers iterations ns r00 r01 r02 r10 r11 r12 r20 r21 r22 t0 t1 t2
 *
 * status is the ckp_status value (0 = pose found), ns the wall time of the solve alone
 * (CLOCK_MONOTONIC around the one call; with --repeat R the case is solved R times and ns is
 * the median, a guard against preemption on a shared machine; the pose is the first solve's).
 * Parameters start from ckp_ransac_params_init()
 * (150 iterations, 2 px, confidence 0.99, adaptive); --iters, --threshold, --conf change them,
 * --fixed turns the adaptive stop off. --warmup K solves the first case K times untimed first
 * (default 3). --confidence passes the per-point confidences to ckp_solve_pnp_ransac_conf()
 * with the default sampler (PROSAC); without it the solver gets none and samples uniformly.
 * --features prints "conf" (the confidence-guided solver is there). Exit 0 on success, 1 on an
 * I/O or format error, 2 on bad arguments.
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "checkerpose/checkerpose.h"

typedef struct bench_case {
    double *pts3d;  /* n×3 */
    double *pts2d;  /* n×2 */
    double *conf;   /* n   */
    uint8_t *valid; /* n   */
} bench_case;

typedef struct bench_file {
    int32_t n_cases, n_points;
    ckp_camera cam;
    double *block;  /* every case's doubles, case after case */
    uint8_t *masks; /* every case's mask bytes               */
} bench_file;

static int64_t now_ns(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (int64_t)t.tv_sec * 1000000000 + (int64_t)t.tv_nsec;
}

static int cmp_i64(const void *a, const void *b)
{
    const int64_t x = *(const int64_t *)a, y = *(const int64_t *)b;
    return (x > y) - (x < y);
}

static bench_case case_at(const bench_file *f, int32_t i)
{
    const size_t n = (size_t)f->n_points;
    double *base = f->block + (size_t)i * n * 6;
    bench_case c = {base, base + n * 3, base + n * 5, f->masks + (size_t)i * n};
    return c;
}

static int read_cases(const char *path, bench_file *f)
{
    FILE *fp = fopen(path, "rb");
    char magic[8];
    double k[4];
    if (!fp) {
        fprintf(stderr, "pnp_bench_driver: cannot open %s\n", path);
        return 1;
    }
    memset(f, 0, sizeof *f);
    if (fread(magic, 1, 8, fp) != 8 || memcmp(magic, "CKPPNPB1", 8) != 0 ||
        fread(&f->n_cases, sizeof f->n_cases, 1, fp) != 1 ||
        fread(&f->n_points, sizeof f->n_points, 1, fp) != 1 || fread(k, sizeof k[0], 4, fp) != 4 ||
        f->n_cases < 1 || f->n_points < 1 || f->n_points > CKP_GEOMETRY_MAX_POINTS) {
        fprintf(stderr, "pnp_bench_driver: %s is not a case file\n", path);
        fclose(fp);
        return 1;
    }
    f->cam.fx = k[0];
    f->cam.fy = k[1];
    f->cam.cx = k[2];
    f->cam.cy = k[3];
    f->cam.skew = 0.0;
    const size_t n = (size_t)f->n_points;
    f->block = malloc((size_t)f->n_cases * n * 6 * sizeof(double));
    f->masks = malloc((size_t)f->n_cases * n);
    if (!f->block || !f->masks) {
        fprintf(stderr, "pnp_bench_driver: out of memory\n");
        fclose(fp);
        free(f->block);
        free(f->masks);
        return 1;
    }
    for (int32_t i = 0; i < f->n_cases; i++) {
        bench_case c = case_at(f, i);
        if (fread(c.pts3d, sizeof(double), n * 6, fp) != n * 6 || fread(c.valid, 1, n, fp) != n) {
            fprintf(stderr, "pnp_bench_driver: %s ends inside case %d\n", path, (int)i);
            fclose(fp);
            free(f->block);
            free(f->masks);
            return 1;
        }
    }
    fclose(fp);
    return 0;
}

static ckp_status solve(const bench_file *f, const bench_case *c, const ckp_ransac_params *p,
                        int use_conf, ckp_pnp_result *res)
{
    if (use_conf)
        return ckp_solve_pnp_ransac_conf(c->pts3d, c->pts2d, c->valid, c->conf, f->n_points,
                                         &f->cam, p, res, NULL);
    return ckp_solve_pnp_ransac(c->pts3d, c->pts2d, c->valid, f->n_points, &f->cam, p, res, NULL);
}

static int usage(void)
{
    fprintf(stderr, "usage: checkerpose_pnp_bench_driver CASES OUT [--iters N] [--threshold PX] "
                    "[--conf C] [--fixed] [--confidence] [--warmup K] [--repeat R]\n"
                    "       checkerpose_pnp_bench_driver --features\n");
    return 2;
}

int main(int argc, char **argv)
{
    ckp_ransac_params params;
    int use_conf = 0, warmup = 3, repeat = 1;
    bench_file f;

    if (argc == 2 && strcmp(argv[1], "--features") == 0) {
        puts("conf");
        return 0;
    }
    if (argc < 3) return usage();
    ckp_ransac_params_init(&params);
    for (int i = 3; i < argc; i++) {
        const char *a = argv[i];
        const int has_value = i + 1 < argc;
        if (strcmp(a, "--iters") == 0 && has_value) {
            params.max_iterations = atoi(argv[++i]);
        } else if (strcmp(a, "--threshold") == 0 && has_value) {
            params.reproj_threshold_px = atof(argv[++i]);
        } else if (strcmp(a, "--conf") == 0 && has_value) {
            params.confidence = atof(argv[++i]);
        } else if (strcmp(a, "--warmup") == 0 && has_value) {
            warmup = atoi(argv[++i]);
        } else if (strcmp(a, "--repeat") == 0 && has_value) {
            repeat = atoi(argv[++i]);
            if (repeat < 1 || repeat > 1000) return usage();
        } else if (strcmp(a, "--fixed") == 0) {
            params.adaptive = 0;
        } else if (strcmp(a, "--confidence") == 0) {
            use_conf = 1; /* with the default sampler, CKP_SAMPLER_PROSAC */
        } else {
            return usage();
        }
    }
    if (read_cases(argv[1], &f) != 0) return 1;

    FILE *out = fopen(argv[2], "w");
    if (!out) {
        fprintf(stderr, "pnp_bench_driver: cannot write %s\n", argv[2]);
        free(f.block);
        free(f.masks);
        return 1;
    }
    ckp_pnp_result res;
    const bench_case first = case_at(&f, 0);
    for (int w = 0; w < warmup; w++)
        (void)solve(&f, &first, &params, use_conf, &res);
    int64_t *times = malloc((size_t)repeat * sizeof *times);
    if (!times) {
        fprintf(stderr, "pnp_bench_driver: out of memory\n");
        fclose(out);
        free(f.block);
        free(f.masks);
        return 1;
    }
    int rc = 0;
    for (int32_t i = 0; i < f.n_cases; i++) {
        const bench_case c = case_at(&f, i);
        ckp_status st = CKP_OK;
        for (int r = 0; r < repeat; r++) {
            ckp_pnp_result again;
            const int64_t t0 = now_ns();
            const ckp_status s = solve(&f, &c, &params, use_conf, r == 0 ? &res : &again);
            times[r] = now_ns() - t0;
            if (r == 0) st = s;
        }
        qsort(times, (size_t)repeat, sizeof *times, cmp_i64);
        if (st == CKP_E_INVALID_ARG || st == CKP_E_INTRINSICS || st == CKP_E_NOMEM) {
            fprintf(stderr, "pnp_bench_driver: case %d: %s\n", (int)i, ckp_last_error_message());
            rc = 1;
        }
        fprintf(out, "%d %d %d %d %lld", (int)i, (int)st, (int)res.n_inliers, (int)res.iterations,
                (long long)times[repeat / 2]);
        for (int k = 0; k < 9; k++)
            fprintf(out, " %.17g", res.pose.R[k]);
        for (int k = 0; k < 3; k++)
            fprintf(out, " %.17g", res.pose.t[k]);
        fputc('\n', out);
    }
    if (fclose(out) != 0) rc = 1;
    free(times);
    free(f.block);
    free(f.masks);
    return rc;
}
