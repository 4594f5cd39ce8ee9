/*
 * cli_estimate.c — `checkerpose estimate --weights M --image I.png --bbox x,y,w,h
 *   --K fx,fy,cx,cy [--obj-id N] [--gt-R r0,..,r8 --gt-t x,y,z] [--json out.json] [--overlay
 * out.png] [decoding and RANSAC options]` One image -> pose (decoding with --mask-filter, default
 * auto: the visible-mask filter for a severely self-occluded object, see ckp_resolve_mask_filter);
 * optionally prints the errors against a ground-truth pose and writes an overlay (decoded
 * keypoints: inliers green, other valid red; the crop square yellow; the estimated model axes
 * red/green/blue and, with
 * --gt-R/--gt-t, the ground-truth axes white).
 */
#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "checkerpose/checkerpose.h"
#include "bop_io.h"
#include "cli_common.h"
#include "cli_files.h"

static void put_px(ckp_image *im, int x, int y, const uint8_t c[3])
{
    if (x < 0 || y < 0 || x >= im->width || y >= im->height) return;
    uint8_t *p = im->data + (size_t)y * im->stride_bytes + 3 * (size_t)x;
    p[0] = c[0], p[1] = c[1], p[2] = c[2];
}

static void dot(ckp_image *im, double u, double v, int r, const uint8_t c[3])
{
    if (!isfinite(u) || !isfinite(v) || fabs(u) > 1e6 || fabs(v) > 1e6) return;
    for (int dy = -r; dy <= r; ++dy)
        for (int dx = -r; dx <= r; ++dx)
            put_px(im, (int)lround(u) + dx, (int)lround(v) + dy, c);
}

static void line(ckp_image *im, double u0, double v0, double u1, double v1, const uint8_t c[3])
{
    double len = hypot(u1 - u0, v1 - v0);
    if (!isfinite(len) || len > 1e5) return;
    int n = (int)len + 1;
    for (int i = 0; i <= n; ++i)
        dot(im, u0 + (u1 - u0) * i / n, v0 + (v1 - v0) * i / n, 1, c);
}

static int project(const ckp_camera *k, const ckp_pose *p, const double X[3], double *u, double *v)
{
    double c[3];
    for (int r = 0; r < 3; ++r)
        c[r] = p->R[3 * r] * X[0] + p->R[3 * r + 1] * X[1] + p->R[3 * r + 2] * X[2] + p->t[r];
    if (c[2] <= 1e-6) return 0;
    *u = k->fx * c[0] / c[2] + k->skew * c[1] / c[2] + k->cx;
    *v = k->fy * c[1] / c[2] + k->cy;
    return 1;
}

/* The model axes x (red), y (green), z (blue) of length L mm at the origin of pose p. */
static void draw_axes(ckp_image *im, const ckp_camera *cam, const ckp_pose *p, double L,
                      const uint8_t c[3][3])
{
    const double o[3] = {0, 0, 0};
    double u0, v0, u1, v1;
    for (int a = 0; a < 3; ++a) {
        double e[3] = {0, 0, 0};
        e[a] = L;
        if (project(cam, p, o, &u0, &v0) && project(cam, p, e, &u1, &v1))
            line(im, u0, v0, u1, v1, c[a]);
    }
}

typedef struct est_args {
    cli_model_arg model;
    const char *image, *json_out, *overlay, *program_cache;
    cli_list bbox, K, gt_R, gt_t;
    cli_decoding dec; /* decoding / RANSAC; mask filter default AUTO */
} est_args;

/* clang-format off */
static const cli_option k_estimate_options[] = {
    {.kind = CLI_INCLUDE, .sub = cli_model_options, .offset = offsetof(est_args, model)},
    {.kind = CLI_INCLUDE, .sub = cli_program_cache_option,
     .offset = offsetof(est_args, program_cache)},
    {.name = "--image", .kind = CLI_STRING, .metavar = "I.png", .flags = CLI_REQUIRED,
     .offset = offsetof(est_args, image), .help = "The image (PNG)."},
    {.name = "--bbox", .kind = CLI_LIST, .metavar = "x,y,w,h", .count = 4, .unit = "px",
     .flags = CLI_REQUIRED, .offset = offsetof(est_args, bbox),
     .help = "The detection box: top-left corner, width and height (int()-truncated first, as "
             "the official detection reader does)."},
    {.kind = CLI_INCLUDE, .sub = cli_camera_option, .offset = offsetof(est_args, K)},
    {.name = "--gt-R", .kind = CLI_LIST, .metavar = "r0,...,r8", .count = 9,
     .offset = offsetof(est_args, gt_R),
     .help = "The ground-truth rotation (model -> camera, row-major), with --gt-t: prints the "
             "errors of the estimate and draws the ground-truth axes on the overlay."},
    {.name = "--gt-t", .kind = CLI_LIST, .metavar = "x,y,z", .count = 3, .unit = "mm",
     .offset = offsetof(est_args, gt_t), .help = "The ground-truth translation, with --gt-R."},
    {.name = "--json", .kind = CLI_STRING, .metavar = "out.json",
     .offset = offsetof(est_args, json_out),
     .help = "Also write the result to this file: status, R, t_mm, n_valid, n_inliers, "
             "reproj_rmse_px, crop, keypoints (uv_px, inlier, confidence: one per keypoint)."},
    {.name = "--overlay", .kind = CLI_STRING, .metavar = "out.png",
     .offset = offsetof(est_args, overlay),
     .help = "Write the image with the decoded keypoints (RANSAC inliers green, other valid "
             "ones red), the crop square (yellow) and the model axes (estimated: "
             "red/green/blue; ground truth: white)."},
    {.kind = CLI_INCLUDE, .sub = cli_decoding_options, .offset = offsetof(est_args, dec)},
    {.kind = CLI_END}};
/* clang-format on */

static void init_estimate(void *args)
{
    est_args *a = (est_args *)args;
    a->model.obj_id = -1;
    cli_decoding_init(&a->dec);
}

static int run_estimate(void *args)
{
    const est_args *a = (const est_args *)args;
    ckp_estimate_params ep = a->dec.ep; /* resolved against the model below */
    const double *bb = a->bbox.v;
    const int32_t obj_id = a->model.obj_id;
    const char *json_out = a->json_out, *overlay = a->overlay;
    ckp_camera cam;
    ckp_pose gt;
    if (a->gt_R.given != a->gt_t.given)
        return cli_usage_error("estimate", a->gt_R.given ? "--gt-R needs --gt-t too"
                                                         : "--gt-t needs --gt-R too");
    const int have_gt = a->gt_R.given;
    cli_camera_from_list(&a->K, &cam);
    memcpy(gt.R, a->gt_R.v, sizeof gt.R);
    memcpy(gt.t, a->gt_t.v, sizeof gt.t);
    char why[8448]; /* doc/bad-inputs.md F11: the ground truth is a rotation and a finite t */
    if (have_gt && bop_rotation_problem(gt.R, why, sizeof why))
        return cli_usage_error("estimate", "--gt-R %s", why);
    if (have_gt && !(isfinite(gt.t[0]) && isfinite(gt.t[1]) && isfinite(gt.t[2])))
        return cli_usage_error("estimate", "--gt-t must be 3 finite numbers");
    const cli_file_arg files[4] = {{"--weights", a->model.weights, 0},
                                   {"--image", a->image, 0},
                                   {"--json", json_out, 1},
                                   {"--overlay", overlay, 1}};
    if (cli_find_alias(files, 4, NULL, NULL, why, sizeof why)) /* F8, before any work */
        return cli_usage_error("estimate", "%s", why);
    ckp_context *ctx = NULL;
    ckp_model *m = NULL;
    ckp_session *s = NULL;
    ckp_image img = {0};
    ckp_status st = ckp_image_load_png(a->image, &img); /* first: a bad image fails at once */
    if (st == CKP_OK) st = cli_context_create(a->program_cache, NULL, 0, &ctx);
    if (st == CKP_OK) st = ckp_model_load_file(ctx, a->model.weights, CKP_LOAD_CHECK_FINITE, &m);
    if (st == CKP_OK) st = ckp_session_create(m, &s);
    if (st == CKP_OK) st = cli_fill_program_cache(ctx, s, a->program_cache);
    ckp_model_config cfg;
    int32_t obj_index = 0;
    if (st == CKP_OK) {
        ckp_model_get_config(m, &cfg);
        obj_index = cli_object_slot("estimate", a->model.weights, &cfg, obj_id);
        if (obj_index < 0) st = CKP_E_INVALID_ARG;
    }
    char decoding[512] = "";
    if (st == CKP_OK) cli_decoding_resolve(m, obj_index, &a->dec, &ep, decoding, sizeof decoding);
    int rc = 1;
    const int32_t N = st == CKP_OK ? (int32_t)cfg.n_keypoints : 0;
    double *uv = N ? (double *)calloc((size_t)N * 2, sizeof(double)) : NULL;
    double *conf = N ? (double *)calloc((size_t)N, sizeof(double)) : NULL;
    uint8_t *valid = N ? (uint8_t *)calloc((size_t)N, 1) : NULL,
            *inl = N ? (uint8_t *)calloc((size_t)N, 1) : NULL;
    if (N && (!uv || !conf || !valid || !inl)) {
        fprintf(stderr, "checkerpose: out of memory for %d keypoints\n", (int)N);
        goto done; /* rc is 1 */
    }
    ckp_estimate_result res;
    memset(&res, 0, sizeof res);
    if (st == CKP_OK) {
        ckp_image_view view = {img.data, img.width, img.height, img.stride_bytes, img.format};
        ckp_bbox det = {bb[0], bb[1], bb[2], bb[3]};
        res.uv = uv, res.valid = valid, res.inliers = inl, res.confidence = conf;
        st = ckp_session_estimate_pose(s, &view, &det, &cam, obj_index, &ep, &res);
        if (st == CKP_OK) {
            const ckp_pose *p = &res.pnp.pose;
            printf("pose (model -> camera):\n  R = [%9.6f %9.6f %9.6f; %9.6f %9.6f %9.6f; %9.6f "
                   "%9.6f %9.6f]\n"
                   "  t = [%.2f %.2f %.2f] mm\n",
                   p->R[0], p->R[1], p->R[2], p->R[3], p->R[4], p->R[5], p->R[6], p->R[7], p->R[8],
                   p->t[0], p->t[1], p->t[2]);
            printf(
                "correspondences: %d valid of %d keypoints, %d inliers, reprojection RMSE %.2f px; "
                "crop [%d, %d, %d, %d]\n",
                res.n_valid, N, res.pnp.n_inliers, res.pnp.reproj_rmse_px, res.crop.x1, res.crop.y1,
                res.crop.x2 - res.crop.x1, res.crop.y2 - res.crop.y1);
            printf("decoding: %s\n", decoding);
            printf("mask filter: %s%s\n", cli_mask_filter_name(res.mask_filter),
                   ep.decode.mask_filter == CKP_MASK_AUTO
                       ? " (auto: from the stored self-occlusion)"
                       : "");
            rc = 0;
            if (have_gt) {
                double re = 0, te = 0;
                ckp_rotation_error_deg(p->R, gt.R, &re);
                ckp_translation_error_mm(p->t, gt.t, &te);
                printf("ground truth:\n  R = [%9.6f %9.6f %9.6f; %9.6f %9.6f %9.6f; %9.6f %9.6f "
                       "%9.6f]\n"
                       "  t = [%.2f %.2f %.2f] mm\nerrors: rotation %.2f deg, translation %.2f mm",
                       gt.R[0], gt.R[1], gt.R[2], gt.R[3], gt.R[4], gt.R[5], gt.R[6], gt.R[7],
                       gt.R[8], gt.t[0], gt.t[1], gt.t[2], re, te);
                if (cfg.diameter_mm[obj_index] > 0)
                    printf(" (%.1f %% of the %.1f mm diameter)",
                           100.0 * te / cfg.diameter_mm[obj_index],
                           (double)cfg.diameter_mm[obj_index]);
                printf("\n");
            }
        } else {
            printf("%s\n", ckp_status_name(st));
        }
    }
    char msg[1024] = "";                  /* the failure, for --json (F7) */
    if (st != CKP_OK && obj_index >= 0) { /* (a bad --obj-id has its own message) */
        fprintf(stderr, "checkerpose: %s: %s\n", ckp_status_name(st), ckp_last_error_message());
        snprintf(msg, sizeof msg, "%s", ckp_last_error_message());
    } else if (st != CKP_OK) {
        snprintf(msg, sizeof msg, "--obj-id: the model file has no such object (see stderr)");
    }
    ckp_status out_st = st;
    if (overlay && img.data) {
        static const uint8_t green[3] = {0, 230, 0}, red[3] = {230, 0, 0},
                             yellow[3] = {255, 220, 0};
        static const uint8_t axis_c[3][3] = {{255, 0, 0}, {0, 255, 0}, {0, 80, 255}};
        for (int32_t i = 0; i < N; ++i)
            if (valid[i]) dot(&img, uv[2 * i], uv[2 * i + 1], 1, inl[i] ? green : red);
        for (int k = 0; k < 4; ++k) { /* the crop square */
            int x0 = res.crop.x1, y0 = res.crop.y1, x1 = res.crop.x2, y1 = res.crop.y2;
            const double c[4][4] = {
                {x0, y0, x1, y0}, {x1, y0, x1, y1}, {x1, y1, x0, y1}, {x0, y1, x0, y0}};
            if (x1 > x0) line(&img, c[k][0], c[k][1], c[k][2], c[k][3], yellow);
        }
        const double L =
            N && cfg.diameter_mm[obj_index] > 0 ? 0.5 * cfg.diameter_mm[obj_index] : 50.0;
        static const uint8_t white[3][3] = {{255, 255, 255}, {255, 255, 255}, {255, 255, 255}};
        if (have_gt)
            draw_axes(&img, &cam, &gt, L * 1.15, white); /* GT axes (white, longer), under */
        if (st == CKP_OK) draw_axes(&img, &cam, &res.pnp.pose, L, axis_c);
        ckp_image_view ov = {img.data, img.width, img.height, img.stride_bytes, img.format};
        if ((out_st = ckp_image_save_png(overlay, &ov)) != CKP_OK) {
            fprintf(stderr, "checkerpose: cannot write the overlay: %s\n",
                    ckp_last_error_message());
            snprintf(msg, sizeof msg, "cannot write the overlay: %s", ckp_last_error_message());
            rc = 1;
        } else {
            printf("overlay: %s\n", overlay);
            out_st = st;
        }
    }
    if (json_out) { /* last, so that it records any failure (F7); written atomically (F5–F6) */
        cli_output o;
        char err[4352];
        int ok = cli_output_open(&o, json_out, err, sizeof err);
        if (ok) {
            cli_print_json_status(o.f, out_st, msg, N > 0);
            if (N) {
                cli_print_pose_json(o.f, &res.pnp.pose);
                fprintf(o.f,
                        ", \"n_valid\": %d, \"n_inliers\": %d, \"reproj_rmse_px\": %.9g, "
                        "\"crop\": [%d, %d, %d, %d]",
                        res.n_valid, res.pnp.n_inliers, res.pnp.reproj_rmse_px, res.crop.x1,
                        res.crop.y1, res.crop.x2, res.crop.y2);
                cli_print_keypoints_json(o.f, N, uv, valid, inl, conf);
                fprintf(o.f, "}\n");
            }
            ok = cli_output_close(&o, 1, err, sizeof err);
        }
        if (!ok) {
            fprintf(stderr, "checkerpose: %s\n", err);
            rc = 1;
        }
    }
done:
    free(uv), free(conf), free(valid), free(inl);
    ckp_image_free(&img);
    ckp_session_free(s);
    ckp_model_free(m);
    ckp_context_free(ctx);
    return rc;
}

/* clang-format off */
const cli_command cli_cmd_estimate = {
    .name = "estimate", .summary = "one image + detection box + camera -> pose",
    .options = k_estimate_options, .args_size = sizeof(est_args), .init = init_estimate,
    .run = run_estimate,
    .description = "Estimates the pose (model -> camera) of one object in one image: the "
                   "official square crop around the box, the network, decoding and RANSAC-EPnP "
                   "with the model's 3D keypoints. Prints the pose, the correspondence counts, "
                   "the crop, the decoding settings used (each from its option, else from the "
                   "model file's recommendation, else the official default) and the mask filter; "
                   "with --gt-R/--gt-t also the rotation "
                   "and translation errors.",
};
/* clang-format on */
