/*
 * cli_estimate.c — `checkerpose estimate --weights M --image I.png --bbox x,y,w,h
 *   --K fx,fy,cx,cy [--obj-id N] [--gt-R r0,..,r8 --gt-t x,y,z] [--json out.json] [--overlay out.png]
 *   [--mask-filter auto|none|visible|full] [--cell-centre] [--ransac-px P] [--ransac-iters N]`
 * One image -> pose (decoding with --mask-filter, default auto: the visible-mask filter for a
 * severely self-occluded object, see ckp_resolve_mask_filter); optionally prints the errors
 * against a ground-truth pose and writes an overlay (decoded keypoints: inliers green, other
 * valid red; the crop square yellow; the estimated model axes red/green/blue and, with
 * --gt-R/--gt-t, the ground-truth axes white).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "checkerpose/checkerpose.h"
#include "cli_common.h"

static int parse_list(const char *s, double *v, int n)
{
    char *end;
    const char *p = s;
    for (int i = 0; i < n; ++i) {
        v[i] = strtod(p, &end);
        if (end == p || (i < n - 1 && *end != ',') || (i == n - 1 && *end != '\0')) return 0;
        p = end + 1;
    }
    return 1;
}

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
        for (int dx = -r; dx <= r; ++dx) put_px(im, (int)lround(u) + dx, (int)lround(v) + dy, c);
}

static void line(ckp_image *im, double u0, double v0, double u1, double v1, const uint8_t c[3])
{
    double len = hypot(u1 - u0, v1 - v0);
    if (!isfinite(len) || len > 1e5) return;
    int n = (int)len + 1;
    for (int i = 0; i <= n; ++i) dot(im, u0 + (u1 - u0) * i / n, v0 + (v1 - v0) * i / n, 1, c);
}

static int project(const ckp_camera *k, const ckp_pose *p, const double X[3], double *u, double *v)
{
    double c[3];
    for (int r = 0; r < 3; ++r) c[r] = p->R[3 * r] * X[0] + p->R[3 * r + 1] * X[1] + p->R[3 * r + 2] * X[2] + p->t[r];
    if (c[2] <= 1e-6) return 0;
    *u = k->fx * c[0] / c[2] + k->skew * c[1] / c[2] + k->cx;
    *v = k->fy * c[1] / c[2] + k->cy;
    return 1;
}

/* The model axes x (red), y (green), z (blue) of length L mm at the origin of pose p. */
static void draw_axes(ckp_image *im, const ckp_camera *cam, const ckp_pose *p, double L, const uint8_t c[3][3])
{
    const double o[3] = {0, 0, 0};
    double u0, v0, u1, v1;
    for (int a = 0; a < 3; ++a) {
        double e[3] = {0, 0, 0};
        e[a] = L;
        if (project(cam, p, o, &u0, &v0) && project(cam, p, e, &u1, &v1)) line(im, u0, v0, u1, v1, c[a]);
    }
}

int cli_estimate(int argc, char **argv)
{
    const char *weights = NULL, *image = NULL, *bbox_s = NULL, *K = NULL, *json_out = NULL, *overlay = NULL;
    const char *gtR_s = NULL, *gtt_s = NULL;
    long obj_id = -1;
    ckp_estimate_params ep;
    ckp_estimate_params_init(&ep);
    for (int i = 0; i < argc; ++i) {
        const int d = cli_decode_option(argc, argv, &i, &ep);
        if (d < 0) return cli_usage();
        if (d > 0) continue;
        const char *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (!v) return cli_usage();
        if (!strcmp(argv[i], "--weights")) weights = argv[++i];
        else if (!strcmp(argv[i], "--image")) image = argv[++i];
        else if (!strcmp(argv[i], "--bbox")) bbox_s = argv[++i];
        else if (!strcmp(argv[i], "--K")) K = argv[++i];
        else if (!strcmp(argv[i], "--json")) json_out = argv[++i];
        else if (!strcmp(argv[i], "--overlay")) overlay = argv[++i];
        else if (!strcmp(argv[i], "--gt-R")) gtR_s = argv[++i];
        else if (!strcmp(argv[i], "--gt-t")) gtt_s = argv[++i];
        else if (!strcmp(argv[i], "--obj-id")) obj_id = strtol(argv[++i], NULL, 10);
        else return cli_usage();
    }
    double bb[4];
    ckp_camera cam;
    ckp_pose gt;
    if (!weights || !image || !bbox_s || !K) return cli_usage();
    if (!parse_list(bbox_s, bb, 4) || !cli_parse_K(K, &cam)) {
        fprintf(stderr, "checkerpose: --bbox must be x,y,w,h and --K fx,fy,cx,cy\n");
        return 2;
    }
    const int have_gt = gtR_s && gtt_s;
    if ((gtR_s || gtt_s) && (!have_gt || !parse_list(gtR_s, gt.R, 9) || !parse_list(gtt_s, gt.t, 3))) {
        fprintf(stderr, "checkerpose: --gt-R takes 9 numbers and --gt-t 3\n");
        return 2;
    }
    ckp_context *ctx = NULL;
    ckp_model *m = NULL;
    ckp_session *s = NULL;
    ckp_image img = {0};
    ckp_status st = ckp_context_create(NULL, &ctx);
    if (st == CKP_OK) st = ckp_model_load_file(ctx, weights, CKP_LOAD_CHECK_FINITE, &m);
    if (st == CKP_OK) st = ckp_session_create(m, &s);
    if (st == CKP_OK) st = ckp_image_load_png(image, &img);
    ckp_model_config cfg;
    int32_t obj_index = 0;
    if (st == CKP_OK) {
        ckp_model_get_config(m, &cfg);
        if (obj_id >= 0) {
            obj_index = -1;
            for (uint32_t i = 0; i < cfg.n_objects; ++i)
                if (cfg.obj_ids[i] == obj_id) obj_index = (int32_t)i;
            if (obj_index < 0) {
                fprintf(stderr, "checkerpose: the model has no object id %ld\n", obj_id);
                st = CKP_E_INVALID_ARG;
            }
        }
    }
    int rc = 1;
    const int32_t N = st == CKP_OK ? (int32_t)cfg.n_keypoints : 0;
    double *uv = N ? (double *)calloc((size_t)N * 2, sizeof(double)) : NULL;
    uint8_t *valid = N ? (uint8_t *)calloc((size_t)N, 1) : NULL, *inl = N ? (uint8_t *)calloc((size_t)N, 1) : NULL;
    ckp_estimate_result res;
    memset(&res, 0, sizeof res);
    if (st == CKP_OK) {
        ckp_image_view view = {img.data, img.width, img.height, img.stride_bytes, img.format};
        ckp_bbox det = {bb[0], bb[1], bb[2], bb[3]};
        res.uv = uv, res.valid = valid, res.inliers = inl;
        st = ckp_session_estimate_pose(s, &view, &det, &cam, obj_index, &ep, &res);
        if (st == CKP_OK) {
            const ckp_pose *p = &res.pnp.pose;
            printf("pose (model -> camera):\n  R = [%9.6f %9.6f %9.6f; %9.6f %9.6f %9.6f; %9.6f %9.6f %9.6f]\n"
                   "  t = [%.2f %.2f %.2f] mm\n",
                   p->R[0], p->R[1], p->R[2], p->R[3], p->R[4], p->R[5], p->R[6], p->R[7], p->R[8], p->t[0], p->t[1],
                   p->t[2]);
            printf("correspondences: %d valid of %d keypoints, %d inliers, reprojection RMSE %.2f px; crop [%d, %d, %d, %d]\n",
                   res.n_valid, N, res.pnp.n_inliers, res.pnp.reproj_rmse_px, res.crop.x1, res.crop.y1,
                   res.crop.x2 - res.crop.x1, res.crop.y2 - res.crop.y1);
            printf("mask filter: %s%s\n", cli_mask_filter_name(res.mask_filter),
                   ep.decode.mask_filter == CKP_MASK_AUTO ? " (auto: from the stored self-occlusion)" : "");
            rc = 0;
            if (have_gt) {
                double re = 0, te = 0;
                ckp_rotation_error_deg(p->R, gt.R, &re);
                ckp_translation_error_mm(p->t, gt.t, &te);
                printf("ground truth:\n  R = [%9.6f %9.6f %9.6f; %9.6f %9.6f %9.6f; %9.6f %9.6f %9.6f]\n"
                       "  t = [%.2f %.2f %.2f] mm\nerrors: rotation %.2f deg, translation %.2f mm",
                       gt.R[0], gt.R[1], gt.R[2], gt.R[3], gt.R[4], gt.R[5], gt.R[6], gt.R[7], gt.R[8], gt.t[0],
                       gt.t[1], gt.t[2], re, te);
                if (cfg.diameter_mm[obj_index] > 0)
                    printf(" (%.1f %% of the %.1f mm diameter)", 100.0 * te / cfg.diameter_mm[obj_index],
                           (double)cfg.diameter_mm[obj_index]);
                printf("\n");
            }
        } else {
            printf("%s\n", ckp_status_name(st));
        }
    }
    if (st != CKP_OK) fprintf(stderr, "checkerpose: %s: %s\n", ckp_status_name(st), ckp_last_error_message());
    if (json_out && N) {
        FILE *f = fopen(json_out, "w");
        if (f) {
            fprintf(f, "{\"status\": \"%s\", ", ckp_status_name(st));
            cli_print_pose_json(f, &res.pnp.pose);
            fprintf(f, ", \"n_valid\": %d, \"n_inliers\": %d, \"reproj_rmse_px\": %.9g, \"crop\": [%d, %d, %d, %d]}\n",
                    res.n_valid, res.pnp.n_inliers, res.pnp.reproj_rmse_px, res.crop.x1, res.crop.y1, res.crop.x2,
                    res.crop.y2);
            fclose(f);
        } else {
            fprintf(stderr, "checkerpose: cannot write '%s'\n", json_out);
            rc = 1;
        }
    }
    if (overlay && img.data) {
        static const uint8_t green[3] = {0, 230, 0}, red[3] = {230, 0, 0}, yellow[3] = {255, 220, 0};
        static const uint8_t axis_c[3][3] = {{255, 0, 0}, {0, 255, 0}, {0, 80, 255}};
        for (int32_t i = 0; i < N; ++i)
            if (valid[i]) dot(&img, uv[2 * i], uv[2 * i + 1], 1, inl[i] ? green : red);
        for (int k = 0; k < 4; ++k) { /* the crop square */
            int x0 = res.crop.x1, y0 = res.crop.y1, x1 = res.crop.x2, y1 = res.crop.y2;
            const double c[4][4] = {{x0, y0, x1, y0}, {x1, y0, x1, y1}, {x1, y1, x0, y1}, {x0, y1, x0, y0}};
            if (x1 > x0) line(&img, c[k][0], c[k][1], c[k][2], c[k][3], yellow);
        }
        const double L = N && cfg.diameter_mm[obj_index] > 0 ? 0.5 * cfg.diameter_mm[obj_index] : 50.0;
        static const uint8_t white[3][3] = {{255, 255, 255}, {255, 255, 255}, {255, 255, 255}};
        if (have_gt) draw_axes(&img, &cam, &gt, L * 1.15, white); /* GT axes (white, longer), under */
        if (st == CKP_OK) draw_axes(&img, &cam, &res.pnp.pose, L, axis_c);
        ckp_image_view ov = {img.data, img.width, img.height, img.stride_bytes, img.format};
        if (ckp_image_save_png(overlay, &ov) != CKP_OK) {
            fprintf(stderr, "checkerpose: cannot write the overlay: %s\n", ckp_last_error_message());
            rc = 1;
        } else {
            printf("overlay: %s\n", overlay);
        }
    }
    free(uv), free(valid), free(inl);
    ckp_image_free(&img);
    ckp_session_free(s);
    ckp_model_free(m);
    ckp_context_free(ctx);
    return rc;
}
