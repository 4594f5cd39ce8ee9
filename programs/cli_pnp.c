#define _POSIX_C_SOURCE 200809L
/*
 * cli_pnp.c — `checkerpose solve-pnp --in corr.json --K fx,fy,cx,cy [--json out.json] [RANSAC
 * options]`: RANSAC-EPnP on correspondences from elsewhere. corr.json =
 * {"points3d_mm": [[x,y,z],...], "points2d_px": [[u,v],...]}. Also the --K option shared with
 * estimate.
 */
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "checkerpose/checkerpose.h"
#include "cli_common.h"
#include "cli_files.h"
#include "json.h"

#define MAX_CORR 1000000

/* clang-format off */
const cli_option cli_camera_option[] = {
    {.name = "--K", .kind = CLI_LIST, .metavar = "fx,fy,cx,cy", .count = 4, .unit = "px",
     .flags = CLI_REQUIRED,
     .help = "The camera intrinsics: focal lengths and principal point (skew 0)."},
    {.kind = CLI_END}};
/* clang-format on */

void cli_camera_from_list(const cli_list *K, ckp_camera *cam)
{
    memset(cam, 0, sizeof *cam);
    cam->fx = K->v[0], cam->fy = K->v[1], cam->cx = K->v[2], cam->cy = K->v[3];
}

void cli_print_json_status(FILE *f, ckp_status st, const char *msg, int more)
{
    fprintf(f, "{\"status\": \"%s\", ", ckp_status_name(st));
    if (st == CKP_OK) return; /* (a success always has more fields) */
    fprintf(f, "\"message\": ");
    cli_print_json_string(f, msg);
    fprintf(f, more ? ", " : "}\n");
}

void cli_print_pose_json(FILE *f, const ckp_pose *pose)
{
    fprintf(f, "\"R\": [");
    for (int i = 0; i < 9; ++i)
        fprintf(f, i ? ", %.17g" : "%.17g", pose->R[i]);
    fprintf(f, "], \"t_mm\": [%.17g, %.17g, %.17g]", pose->t[0], pose->t[1], pose->t[2]);
}

/* arr as n points of dim numbers into a malloc block; 0 with the reason in msg. */
static int read_points(const json_value *arr, size_t dim, double **out, size_t *n,
                       const char *field, char *msg, size_t cap)
{
    *out = NULL;
    if (!arr || arr->type != JSON_ARRAY)
        return snprintf(msg, cap, "corr.json: '%s' must be an array", field), 0;
    if (arr->n > MAX_CORR) /* (the reader already stops at MAX_CORR elements, F12) */
        return snprintf(msg, cap, "corr.json: '%s' has %zu points, the limit is %d", field, arr->n,
                        MAX_CORR),
               0;
    *out = (double *)malloc(sizeof(double) * dim * (arr->n ? arr->n : 1));
    if (!*out) return snprintf(msg, cap, "out of memory"), 0;
    for (size_t i = 0; i < arr->n; ++i)
        if (!json_numbers(&arr->items[i], *out + dim * i, dim)) {
            snprintf(msg, cap, "corr.json: %s[%zu] is not an array of %zu numbers", field, i, dim);
            free(*out);
            *out = NULL;
            return 0;
        }
    *n = arr->n;
    return 1;
}

typedef struct pnp_args {
    const char *in, *json_out;
    cli_list K;
    ckp_ransac_params rp;
} pnp_args;

/* clang-format off */
static const cli_option k_pnp_options[] = {
    {.name = "--in", .kind = CLI_STRING, .metavar = "corr.json", .flags = CLI_REQUIRED,
     .offset = offsetof(pnp_args, in),
     .help = "The correspondences: {\"points3d_mm\": [[x, y, z], ...], \"points2d_px\": [[u, "
             "v], ...]} (at most 1000000 pairs), optionally with \"confidence\": [c, ...], one "
             "number in [0, 1] per pair (see --ransac-sampler)."},
    {.kind = CLI_INCLUDE, .sub = cli_camera_option, .offset = offsetof(pnp_args, K)},
    {.name = "--json", .kind = CLI_STRING, .metavar = "out.json",
     .offset = offsetof(pnp_args, json_out),
     .help = "Also write the result to this file: status, message (on failure), R, t_mm, "
             "n_valid, n_inliers, reproj_rmse_px, iterations, time_ms."},
    {.kind = CLI_INCLUDE, .sub = cli_ransac_options, .offset = offsetof(pnp_args, rp)},
    {.kind = CLI_END}};
/* clang-format on */

static void init_pnp(void *args)
{
    ckp_ransac_params_init(&((pnp_args *)args)->rp);
}

static double now_ms(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec * 1e3 + (double)t.tv_nsec * 1e-6;
}

/* --json (F7: a failure is recorded too; F5–F6: written atomically); 0 when it cannot be. */
static int write_result(const char *path, ckp_status st, const char *msg, const ckp_pnp_result *res,
                        double solve_ms)
{
    cli_output o;
    char err[4352];
    if (cli_output_open(&o, path, err, sizeof err)) {
        cli_print_json_status(o.f, st, msg, res != NULL);
        if (res) {
            cli_print_pose_json(o.f, &res->pose);
            fprintf(o.f,
                    ", \"n_valid\": %d, \"n_inliers\": %d, \"reproj_rmse_px\": %.9g, "
                    "\"iterations\": %d, "
                    "\"time_ms\": %.6f}\n",
                    res->n_valid, res->n_inliers, res->reproj_rmse_px, res->iterations, solve_ms);
        }
        if (cli_output_close(&o, 1, err, sizeof err)) return 1;
    }
    fprintf(stderr, "checkerpose: %s\n", err);
    return 0;
}

static int run_solve_pnp(void *args)
{
    const pnp_args *a = (const pnp_args *)args;
    const cli_file_arg files[2] = {{"--in", a->in, 0}, {"--json", a->json_out, 1}};
    char msg[8448];
    if (cli_find_alias(files, 2, NULL, NULL, msg, sizeof msg)) /* F8, before any work */
        return cli_usage_error("solve-pnp", "%s", msg);
    ckp_camera cam;
    cli_camera_from_list(&a->K, &cam);
    char *text = NULL;
    size_t len = 0;
    json_value *root = NULL;
    double *p3 = NULL, *p2 = NULL;
    size_t n3 = 0, n2 = 0;
    ckp_status st = CKP_E_IO; /* the status of a failure before the solver: IO, then FORMAT */
    if (cli_read_file(a->in, JSON_MAX_BYTES, &text, &len, msg, sizeof msg)) {
        st = CKP_E_FORMAT;
        root = json_parse_limited(text, len, MAX_CORR, msg, sizeof msg);
    }
    free(text);
    int ok =
        root &&
        read_points(json_get(root, "points3d_mm"), 3, &p3, &n3, "points3d_mm", msg, sizeof msg) &&
        read_points(json_get(root, "points2d_px"), 2, &p2, &n2, "points2d_px", msg, sizeof msg);
    if (ok && n3 != n2)
        ok = 0, snprintf(msg, sizeof msg, "corr.json: %zu 3D points but %zu 2D points", n3, n2);
    const json_value *cj = ok ? json_get(root, "confidence") : NULL;
    double *conf = NULL; /* optional: one number per correspondence, for the PROSAC order */
    if (cj &&
        (cj->type != JSON_ARRAY || cj->n != n3 ||
         !(conf = (double *)malloc(sizeof(double) * (n3 ? n3 : 1))) || !json_numbers(cj, conf, n3)))
        ok = 0, snprintf(msg, sizeof msg,
                         "corr.json: 'confidence' must be a list of %zu finite numbers (one per "
                         "correspondence)",
                         n3);
    int rc = 1;
    if (!ok) {
        fprintf(stderr, "checkerpose: %s\n", msg);
        if (a->json_out) write_result(a->json_out, st, msg, NULL, 0);
    } else {
        ckp_pnp_result res;
        const double t0 = now_ms();
        st = ckp_solve_pnp_ransac_conf(p3, p2, NULL, conf, (int32_t)n3, &cam, &a->rp, &res, NULL);
        const double solve_ms = now_ms() - t0;
        if (st != CKP_OK) {
            printf("%s\n", ckp_status_name(st));
            fprintf(stderr, "checkerpose: %s: %s\n", ckp_status_name(st), ckp_last_error_message());
        } else {
            printf("CKP_OK: %d of %d correspondences are inliers, reprojection RMSE %.3f px\n",
                   res.n_inliers, res.n_valid, res.reproj_rmse_px);
            printf("R = [%.6f %.6f %.6f; %.6f %.6f %.6f; %.6f %.6f %.6f]\nt = [%.3f %.3f %.3f] "
                   "mm\n",
                   res.pose.R[0], res.pose.R[1], res.pose.R[2], res.pose.R[3], res.pose.R[4],
                   res.pose.R[5], res.pose.R[6], res.pose.R[7], res.pose.R[8], res.pose.t[0],
                   res.pose.t[1], res.pose.t[2]);
            rc = 0;
        }
        if (a->json_out && !write_result(a->json_out, st, ckp_last_error_message(), &res, solve_ms))
            rc = 1;
    }
    free(p3);
    free(p2);
    free(conf);
    json_free(root);
    return rc;
}

/* clang-format off */
const cli_command cli_cmd_solve_pnp = {
    .name = "solve-pnp", .summary = "RANSAC-EPnP on your own 2D-3D correspondences",
    .options = k_pnp_options, .args_size = sizeof(pnp_args), .init = init_pnp,
    .run = run_solve_pnp,
    .description = "Estimates the pose (model -> camera) from 2D-3D correspondences with the "
                   "library's RANSAC-EPnP (at least 6 usable points; a final pose must explain "
                   "at least 10 % of them) and prints it with the inlier count and "
                   "reprojection RMSE; a failure prints its status name.",
};
/* clang-format on */
