#define _POSIX_C_SOURCE 200809L
/*
 * cli_bop.c — `checkerpose bop-run`: a CheckerPose model over a BOP split.
 *
 *   checkerpose bop-run --dataset DIR --split test (--detections FILE | --gt-boxes)
 *                       --weights M.ckpw [--weights M2.ckpw ...] --csv out.csv
 *                       --metrics out.json
 *                       [--obj-id N] [--max-images K] [--min-score S]
 *                       [decoding and RANSAC options: `checkerpose help bop-run`]
 *
 * Several --weights (one network per object, as the official LM-O / YCB-V models) run in one
 * pass over the images, their sessions in one ckp_workspace; an object id in two files is an
 * error. Test instances (doc/network.md §4.1): every GT instance with visib_fract > 0.1 whose
 * obj_id one of the models has (only N with --obj-id). Its box: the highest-scoring detection of that
 * obj_id in the image with score >= S (default 0; both detection formats, bop_io.h), or the GT
 * bbox_obj with --gt-boxes (score 1). ckp_session_estimate_pose (official crop, decoding and
 * RANSAC-EPnP; the box is int()-truncated first) gives the pose. --mask-filter auto (the
 * default: the visible-mask filter for an object whose stored self-occlusion r_so(0.4) is
 * >= 0.5, none otherwise), none (official), visible or full; stderr names the one each object
 * gets.
 *
 * Outputs
 *   --csv      BOP19 results: scene_id,im_id,obj_id,score,R,t,time; R 9 numbers row-major and t
 *              3 numbers (mm) separated by spaces; time = seconds spent on the image (PNG
 *              decoding + every estimate in it), the same for all its rows. Only successful
 *              estimates are written (as the official writer skips instances without a box;
 *              an identity/zero pose is not a pose); failures are counted in the metrics.
 *   --metrics  JSON: per object and over all instances, ADD(-S) pass rates at 0.02/0.05/0.10
 *              of the models_info.json diameter (ADD-S when the object has symmetries_discrete
 *              or symmetries_continuous, BOP `adi`, on all PLY vertices), the 5°/5 cm rate
 *              (against the closest symmetric GT, as the LM evaluation does), mean rotation and
 *              translation errors over the estimated poses, the mean keypoint error (decoded 2D
 *              keypoint to the GT projection of its 3D keypoint, px, over the valid keypoints)
 *              and inlier ratio (RANSAC inliers / valid keypoints) over the estimated poses, and
 *              failures by status code. Every
 *              instance counts in the denominators: failures and missing detections are misses.
 *   --keypoints (optional) JSON {"instances": [...]}: per estimated instance its scene, image,
 *              object and keypoints (decoded point, RANSAC inlier flag, confidence of its code
 *              bits: ckp_keypoint_confidence), in the order of the CSV rows.
 *   stdout     the same numbers as a table; stderr: progress.
 * Exit: 0 run completed (whatever the pass rates), 1 bad input or a fatal library error
 * (message on stderr), 2 usage error.
 */
#include <math.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "bop_io.h"
#include "checkerpose/checkerpose.h"
#include "cli_common.h"
#include "cli_files.h"

#define N_FAIL_SLOTS 101 /* slot 0: no detection; slot k: status -k */

typedef struct obj_eval {
    int32_t obj_id, slot, symmetric;
    int32_t model; /* index of its weight file (--weights, in order) */
    double diameter;
    double *verts;
    int32_t n_verts;
    ckp_pose *syms;
    int32_t n_syms;
    const char *sym_source;   /* "models_info.json" or "the model file" */
    int32_t n_sym_d, n_sym_c; /* the symmetries as listed there */
    ckp_estimate_params ep;   /* the object's decoding (cli_decoding_resolve) */
    char decoding[512];       /* ... and where each setting came from */
    int32_t n_inst, n_est, pass[3], pass_55;
    double sum_re, sum_te;
    double sum_kp_err, sum_inlier_ratio; /* over estimated poses */
    int32_t fails[N_FAIL_SLOTS];
} obj_eval;

static const double kFractions[3] = {0.02, 0.05, 0.10};

static void set_err(char *buf, size_t cap, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, cap, fmt, ap);
    va_end(ap);
}

static double now_s(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

static const char *fail_name(int slot)
{
    return slot == 0 ? "NO_DETECTION" : ckp_status_name((ckp_status)(-slot));
}

/* Rotation/translation error against the closest symmetric GT (min rotation error). */
static void sym_errors(const obj_eval *o, const ckp_pose *est, const ckp_pose *gt, double *re,
                       double *te)
{
    *re = INFINITY, *te = INFINITY;
    for (int32_t k = 0; k < (o->n_syms ? o->n_syms : 1); ++k) {
        ckp_pose g = *gt;
        if (o->n_syms) {
            const ckp_pose *S = &o->syms[k];
            for (int r = 0; r < 3; ++r) {
                for (int c = 0; c < 3; ++c) {
                    double v = 0;
                    for (int q = 0; q < 3; ++q)
                        v += gt->R[3 * r + q] * S->R[3 * q + c];
                    g.R[3 * r + c] = v;
                }
                double v = gt->t[r];
                for (int q = 0; q < 3; ++q)
                    v += gt->R[3 * r + q] * S->t[q];
                g.t[r] = v;
            }
        }
        double r_deg = INFINITY, t_mm = INFINITY;
        if (ckp_rotation_error_deg(est->R, g.R, &r_deg) != CKP_OK) continue;
        if (ckp_translation_error_mm(est->t, g.t, &t_mm) != CKP_OK) continue;
        if (r_deg < *re) *re = r_deg, *te = t_mm;
    }
}

/* Mean distance (px) between the valid decoded keypoints and the GT projections of their 3D
 * keypoints, points in front of the camera only (0 when there is none; an estimate needs >= 6).
 * kp3 and err are n-point scratch arrays (3n and n doubles). */
static double keypoint_error_px(const float *kp_mm, const double *uv, const uint8_t *valid,
                                int32_t n, const ckp_pose *gt, const ckp_camera *cam, double *kp3,
                                double *err)
{
    for (int32_t i = 0; i < 3 * n; ++i)
        kp3[i] = kp_mm[i];
    ckp_reproj_stats rs;
    if (ckp_reprojection_stats(kp3, uv, valid, n, cam, gt, 1.0, &rs, NULL, err) != CKP_OK)
        return 0.0;
    double sum = 0;
    int32_t cnt = 0;
    for (int32_t i = 0; i < n; ++i)
        if (isfinite(err[i])) sum += err[i], ++cnt;
    return cnt ? sum / cnt : 0.0;
}

static void print_stats_json(FILE *f, const obj_eval *o, int indent)
{
    const double n = o->n_inst > 0 ? (double)o->n_inst : 1.0;
    fprintf(f, "%*s\"n_instances\": %d, \"n_estimated\": %d,\n", indent, "", o->n_inst, o->n_est);
    fprintf(f, "%*s\"add_pass\": {\"0.02\": %.6f, \"0.05\": %.6f, \"0.1\": %.6f},\n", indent, "",
            o->pass[0] / n, o->pass[1] / n, o->pass[2] / n);
    fprintf(f, "%*s\"pass_5deg_5cm\": %.6f,\n", indent, "", o->pass_55 / n);
    if (o->n_est > 0) {
        fprintf(f, "%*s\"mean_rotation_error_deg\": %.6f, \"mean_translation_error_mm\": %.6f,\n",
                indent, "", o->sum_re / o->n_est, o->sum_te / o->n_est);
        fprintf(f, "%*s\"mean_keypoint_error_px\": %.6f, \"mean_inlier_ratio\": %.6f,\n", indent,
                "", o->sum_kp_err / o->n_est, o->sum_inlier_ratio / o->n_est);
    } else {
        fprintf(f, "%*s\"mean_rotation_error_deg\": null, \"mean_translation_error_mm\": null,\n",
                indent, "");
        fprintf(f, "%*s\"mean_keypoint_error_px\": null, \"mean_inlier_ratio\": null,\n", indent,
                "");
    }
    fprintf(f, "%*s\"failures\": {", indent, "");
    int first = 1, total = 0;
    for (int k = 0; k < N_FAIL_SLOTS; ++k)
        if (o->fails[k]) {
            fprintf(f, "%s\"%s\": %d", first ? "" : ", ", fail_name(k), o->fails[k]);
            first = 0;
            total += o->fails[k];
        }
    fprintf(f, "}, \"n_failed\": %d", total);
}

static void print_row(const char *name, const obj_eval *o)
{
    const double n = o->n_inst > 0 ? (double)o->n_inst : 1.0;
    char re[32] = "-", te[32] = "-";
    if (o->n_est) {
        snprintf(re, sizeof re, "%.2f", o->sum_re / o->n_est);
        snprintf(te, sizeof te, "%.2f", o->sum_te / o->n_est);
    }
    printf("%-8s %-7s %6d %6d %8.2f %8.2f %8.2f %8.2f %9s %9s %7d\n", name,
           o->symmetric < 0 ? "ADD(-S)"
           : o->symmetric   ? "ADD-S"
                            : "ADD",
           o->n_inst, o->n_est, 100 * o->pass[0] / n, 100 * o->pass[1] / n, 100 * o->pass[2] / n,
           100 * o->pass_55 / n, re, te, o->n_inst - o->n_est);
}

typedef struct run_args {
    const char *dataset, *split, *detections, *csv, *metrics, *keypoints, *program_cache;
    cli_strings weights;
    cli_decoding dec; /* decoding / RANSAC; mask filter default AUTO */
    int32_t gt_boxes, direct_conv;
    int32_t obj_id, max_images; /* -1: every object / image */
    double min_score;
} run_args;

/* clang-format off */
static const cli_option k_bop_options[] = {
    {.name = "--dataset", .kind = CLI_STRING, .metavar = "DIR", .flags = CLI_REQUIRED,
     .offset = offsetof(run_args, dataset),
     .help = "The BOP dataset: models_info.json, models/obj_NNNNNN.ply and SPLIT/NNNNNN/ "
             "(scene_camera.json, scene_gt.json, scene_gt_info.json, rgb/)."},
    {.name = "--split", .kind = CLI_STRING, .metavar = "NAME", .flags = CLI_NAME,
     .offset = offsetof(run_args, split), .help = "The split directory in the dataset."},
    {.name = "--detections", .kind = CLI_STRING, .metavar = "FILE",
     .offset = offsetof(run_args, detections),
     .help = "The boxes: the highest-scoring detection of each instance's object in its image, "
             "from a CheckerPose / GDR-Net dict {\"SCENE/IMAGE\": [{\"obj_id\", \"bbox_est\", "
             "\"score\"}, ...]} or a BOP COCO-style list [{\"scene_id\", \"image_id\", "
             "\"category_id\", \"bbox\", \"score\"}, ...]. Exactly one of --detections and "
             "--gt-boxes."},
    {.name = "--gt-boxes", .kind = CLI_FLAG, .offset = offsetof(run_args, gt_boxes),
     .help = "The boxes: the ground-truth bbox_obj of each instance (score 1)."},
    {.name = "--weights", .kind = CLI_STRINGS, .metavar = "M.ckpw", .flags = CLI_REQUIRED,
     .offset = offsetof(run_args, weights),
     .help = "A weight file; one per object model (as the official LM-O and YCB-V networks, "
             "one per object), each object id taken from its file. Every model runs in one "
             "pass over the images, all sessions in one shared workspace (ckp_workspace); an "
             "object id in two files is an error."},
    {.name = "--csv", .kind = CLI_STRING, .metavar = "out.csv", .flags = CLI_REQUIRED,
     .offset = offsetof(run_args, csv),
     .help = "The BOP19 results: scene_id,im_id,obj_id,score,R,t,time; one row per successful "
             "estimate (R row-major and t in mm, space-separated; time: the seconds spent on "
             "the image)."},
    {.name = "--metrics", .kind = CLI_STRING, .metavar = "out.json", .flags = CLI_REQUIRED,
     .offset = offsetof(run_args, metrics),
     .help = "The metrics, per object and over all instances: ADD(-S) pass rates at "
             "0.02/0.05/0.1 of the diameter, the 5 deg / 5 cm rate, mean errors, mean keypoint "
             "error and inlier ratio, failures by status."},
    {.name = "--keypoints", .kind = CLI_STRING, .metavar = "out.json",
     .offset = offsetof(run_args, keypoints),
     .help = "Also write the keypoints of every estimated instance: {\"instances\": [{scene_id, "
             "im_id, obj_id, keypoints: {uv_px (null where decoding dropped it), inlier, "
             "confidence (the probability that all of its code bits are right)}}, ...]}."},
    {.name = "--obj-id", .kind = CLI_INT, .metavar = "N", .lo = 1, .hi = INT32_MAX,
     .def = "every object of the model", .offset = offsetof(run_args, obj_id),
     .help = "Evaluate this object (BOP obj_id) only."},
    {.name = "--max-images", .kind = CLI_INT, .metavar = "K", .lo = 1, .hi = 1000000000,
     .def = "all", .offset = offsetof(run_args, max_images),
     .help = "Stop after K images that have a test instance."},
    {.name = "--min-score", .kind = CLI_NUMBER, .metavar = "S",
     .offset = offsetof(run_args, min_score), .help = "Ignore detections scoring below S."},
    {.kind = CLI_INCLUDE, .sub = cli_program_cache_option,
     .offset = offsetof(run_args, program_cache)},
    {.name = "--direct-conv", .kind = CLI_FLAG, .offset = offsetof(run_args, direct_conv),
     .help = "Run 3x3 convolutions directly, not as Winograd F(2x2,3x3): the weights on the "
             "device are then the size of the files' (Winograd keeps 16 values per 9 weights of "
             "its layers), for many --weights in little memory, at a slower forward pass. "
             "Poses agree with the default's within float32 rounding."},
    {.kind = CLI_INCLUDE, .sub = cli_decoding_options, .offset = offsetof(run_args, dec)},
    {.kind = CLI_END}};
/* clang-format on */

static void init_bop(void *args)
{
    run_args *a = (run_args *)args;
    a->split = "test";
    a->obj_id = -1;
    a->max_images = -1;
    cli_decoding_init(&a->dec);
}

/* The models_info entry of object slot `slot` as the model file stores it (FORMAT.md §4.1):
 * its diameter and BOP symmetries, in the caller's arrays. 0 when the file has no diameter. */
static int bop_model_info_from_file(const ckp_model *model, int32_t slot, bop_model_info *out,
                                    double *sd, double *sa, double *so)
{
    ckp_object_info o;
    if (ckp_model_get_object(model, slot, &o) != CKP_OK || !(o.diameter_mm > 0.f)) return 0;
    memset(out, 0, sizeof *out);
    out->obj_id = o.obj_id;
    out->diameter_mm = o.diameter_mm;
    out->n_sym_discrete = o.n_sym_discrete;
    out->n_sym_continuous = o.n_sym_continuous;
    for (int32_t k = 0; k < o.n_sym_discrete; ++k)
        for (int j = 0; j < 16; ++j)
            sd[16 * k + j] = o.sym_discrete[k][j];
    for (int32_t k = 0; k < o.n_sym_continuous; ++k)
        for (int j = 0; j < 3; ++j) {
            sa[3 * k + j] = o.sym_continuous[k][j];
            so[3 * k + j] = o.sym_continuous[k][3 + j];
        }
    out->sym_discrete = sd, out->sym_axis = sa, out->sym_offset = so;
    return 1;
}

static int run_bop(void *args)
{
    const run_args a = *(const run_args *)args;
    if (!!a.gt_boxes == !!a.detections)
        return cli_usage_error("bop-run",
                               "exactly one of --detections FILE and --gt-boxes is needed");
    /* doc/bad-inputs.md F8–F9: an output must not be an input, the other output or inside the
     * dataset (by st_dev/st_ino and real paths, so ./, ../ and links are caught) */
    char err[8448];
    cli_file_arg files[4 + CLI_STRINGS_MAX] = {{"--detections", a.detections, 0},
                                               {"--csv", a.csv, 1},
                                               {"--metrics", a.metrics, 1},
                                               {"--keypoints", a.keypoints, 1}};
    const int32_t n_models = a.weights.n;
    for (int32_t i = 0; i < n_models; ++i)
        files[4 + i] = (cli_file_arg){"--weights", a.weights.v[i], 0};
    if (cli_find_alias(files, 4 + n_models, "--dataset", a.dataset, err, sizeof err))
        return cli_usage_error("bop-run", "%s", err);
    int rc = 1;
    bop_models_info mi = {0};
    bop_detections dets = {0};
    bop_scene *scenes = NULL;
    int32_t *scene_ids = NULL, n_scenes = 0;
    obj_eval *objs = NULL;
    int32_t n_objs = 0;
    ckp_context *ctx = NULL;
    ckp_model *models[CLI_STRINGS_MAX] = {0};
    ckp_session *sess[CLI_STRINGS_MAX] = {0};
    ckp_model_config *cfgs = NULL;
    ckp_workspace *ws = NULL;
    cli_output csv_out = {0}, mj_out = {0}, kp_out = {0}; /* F5–F6: renamed on success only */
    FILE *csv = NULL, *mj = NULL;
    uint8_t *inl = NULL;
    double *conf = NULL;
    long n_kp_rows = 0;
    char *rows = NULL;
    double *uv = NULL, *kp3 = NULL, *kp_err = NULL;
    uint8_t *valid = NULL;
    obj_eval all;
    memset(&all, 0, sizeof all);
    long n_images_done = 0;
    double time_total = 0;

    if (!bop_read_models_info(a.dataset, &mi, err, sizeof err)) goto input_error;
    if (a.detections && !bop_read_detections(a.detections, &dets, err, sizeof err))
        goto input_error;
    if (!bop_list_scenes(a.dataset, a.split, &scene_ids, &n_scenes, err, sizeof err))
        goto input_error;
    scenes = (bop_scene *)calloc((size_t)n_scenes, sizeof *scenes);
    if (!scenes) goto oom;
    for (int32_t i = 0; i < n_scenes; ++i)
        if (!bop_read_scene(a.dataset, a.split, scene_ids[i], &scenes[i], err, sizeof err))
            goto input_error;

    /* the models: one per --weights, their sessions in one workspace when there are several
     * (one network runs at a time, so they share one activation arena) */
    cfgs = (ckp_model_config *)calloc((size_t)n_models, sizeof *cfgs);
    if (!cfgs) goto oom;
    ckp_status st =
        cli_context_create(a.program_cache, NULL, a.direct_conv ? CKP_CTX_DIRECT_CONV : 0, &ctx);
    for (int32_t i = 0; st == CKP_OK && i < n_models; ++i) {
        st = ckp_model_load_file(ctx, a.weights.v[i], CKP_LOAD_CHECK_FINITE, &models[i]);
        if (st == CKP_OK) st = ckp_model_get_config(models[i], &cfgs[i]);
    }
    if (st == CKP_OK && n_models > 1) st = ckp_workspace_create(ctx, models, n_models, &ws);
    for (int32_t i = 0; st == CKP_OK && i < n_models; ++i)
        st = ws ? ckp_session_create_in_workspace(models[i], ws, &sess[i])
                : ckp_session_create(models[i], &sess[i]);
    if (st == CKP_OK) st = cli_fill_program_cache(ctx, sess[0], a.program_cache);
    if (st != CKP_OK) goto lib_error;
    size_t weight_bytes = 0, act_bytes = ws ? ckp_workspace_device_bytes(ws) : 0;
    for (int32_t i = 0; i < n_models; ++i) {
        weight_bytes += ckp_model_device_bytes(models[i]);
        if (!ws) act_bytes += ckp_session_device_bytes(sess[i]);
    }

    /* the objects to evaluate: the models', optionally one of them; each in one file only */
    uint32_t n_slots = 0, max_kp = 1;
    for (int32_t i = 0; i < n_models; ++i) {
        n_slots += cfgs[i].n_objects;
        max_kp = cfgs[i].n_keypoints > max_kp ? cfgs[i].n_keypoints : max_kp;
    }
    objs = (obj_eval *)calloc(n_slots ? n_slots : 1, sizeof *objs);
    if (!objs) goto oom;
    for (int32_t fi = 0; fi < n_models; ++fi)
        for (uint32_t i = 0; i < cfgs[fi].n_objects; ++i) {
            const ckp_model_config *cfg = &cfgs[fi];
            const ckp_model *model = models[fi];
            if (a.obj_id >= 0 && cfg->obj_ids[i] != a.obj_id) continue;
            for (int32_t q = 0; q < n_objs; ++q)
                if (objs[q].obj_id == (int32_t)cfg->obj_ids[i]) {
                    set_err(err, sizeof err, "object %d is in two weight files: '%s' and '%s'",
                            (int)cfg->obj_ids[i], a.weights.v[objs[q].model], a.weights.v[fi]);
                    goto input_error;
                }
            obj_eval *o = &objs[n_objs++]; /* from here on objs[] owns its allocations */
            o->obj_id = cfg->obj_ids[i];
            o->slot = (int32_t)i;
            o->model = fi;
            const bop_model_info *m = bop_models_info_find(&mi, o->obj_id);
            bop_model_info stored; /* without an entry: the diameter and symmetries of the file */
            double sd[CKP_MAX_SYM_DISCRETE * 16], sa[CKP_MAX_SYM_CONTINUOUS * 3],
                so[CKP_MAX_SYM_CONTINUOUS * 3];
            if (!m && !bop_model_info_from_file(model, (int32_t)i, &stored, sd, sa, so)) {
                set_err(err, sizeof err,
                        "models_info.json has no object %d (the model's object slot %u) and the "
                        "model file has no diameter for it",
                        o->obj_id, i);
                goto input_error;
            }
            o->sym_source = m ? "models_info.json" : "the model file";
            if (!m) m = &stored;
            o->diameter = m->diameter_mm;
            o->n_sym_d = m->n_sym_discrete, o->n_sym_c = m->n_sym_continuous;
            o->symmetric = m->n_sym_discrete > 0 || m->n_sym_continuous > 0;
            int32_t cnt = 0;
            st = ckp_bop_symmetry_count(m->n_sym_discrete, m->n_sym_continuous, 0.01, &cnt);
            if (st == CKP_OK && cnt > 0) {
                o->syms = (ckp_pose *)calloc((size_t)cnt, sizeof(ckp_pose));
                if (!o->syms) goto oom;
                st = ckp_bop_symmetries(m->sym_discrete, m->n_sym_discrete, m->sym_axis,
                                        m->sym_offset, m->n_sym_continuous, 0.01, o->syms, cnt,
                                        &o->n_syms);
            }
            if (st != CKP_OK) {
                set_err(err, sizeof err, "%s, object %d: bad symmetries: %s", o->sym_source,
                        o->obj_id, ckp_last_error_message());
                goto input_error;
            }
            cli_decoding_resolve(model, o->slot, &a.dec, &o->ep, o->decoding, sizeof o->decoding);
            char ply[4096];
            set_err(ply, sizeof ply, "%s/models/obj_%06d.ply", a.dataset, (int)o->obj_id);
            if (!bop_read_ply_vertices(ply, &o->verts, &o->n_verts, err, sizeof err))
                goto input_error;
        }
    if (n_objs == 0) {
        set_err(err, sizeof err, "no weight file has object id %d", (int)a.obj_id);
        goto input_error;
    }

    /* count the images to process, for the progress line */
    long n_target_images = 0;
    int32_t max_inst_per_image = 1;
    for (int32_t s = 0; s < n_scenes; ++s)
        for (int32_t k = 0; k < scenes[s].n_images; ++k) {
            const bop_image *im = &scenes[s].images[k];
            int32_t c = 0;
            for (int32_t j = 0; j < im->count; ++j) {
                const bop_instance *in = &scenes[s].inst[im->first + j];
                for (int32_t q = 0; q < n_objs; ++q)
                    if (objs[q].obj_id == in->obj_id && in->visib_fract > 0.1) ++c;
            }
            if (c) ++n_target_images;
            if (c > max_inst_per_image) max_inst_per_image = c;
        }
    if (a.max_images > 0 && n_target_images > a.max_images) n_target_images = a.max_images;

    if (!cli_output_open(&csv_out, a.csv, err, sizeof err)) goto input_error;
    if (a.keypoints) {
        if (!cli_output_open(&kp_out, a.keypoints, err, sizeof err)) goto input_error;
        fprintf(kp_out.f, "{\"instances\": [");
    }
    csv = csv_out.f;
    fprintf(csv, "scene_id,im_id,obj_id,score,R,t,time\n");
    const size_t row_cap = 512;
    rows = (char *)malloc((size_t)max_inst_per_image * row_cap);
    if (!rows) goto oom;

    for (int32_t q = 0; q < n_objs; ++q) {
        const ckp_model_config *cfg = &cfgs[objs[q].model];
        const float *r = cfg->self_occlusion[objs[q].slot];
        const ckp_estimate_params ep = objs[q].ep;
        fprintf(stderr, "bop-run: obj %d: decoding: %s\n", (int)objs[q].obj_id, objs[q].decoding);
        fprintf(stderr,
                "bop-run: obj %d: diameter %.9g mm, %d discrete + %d continuous "
                "symmetries (%s)\n",
                (int)objs[q].obj_id, objs[q].diameter, objs[q].n_sym_d, objs[q].n_sym_c,
                objs[q].sym_source);
        fprintf(
            stderr,
            "bop-run: obj %d: mask filter %s (%s; stored self-occlusion r_so(0.4) %.4g%s)\n",
            (int)objs[q].obj_id,
            cli_mask_filter_name(ckp_resolve_mask_filter(cfg, objs[q].slot, ep.decode.mask_filter)),
            ep.decode.mask_filter == CKP_MASK_AUTO ? "auto" : "as requested", (double)r[2],
            r[0] == 0.f && r[1] == 0.f && r[2] == 0.f ? ": not computed" : "");
    }
    if (n_models > 1)
        fprintf(stderr,
                "bop-run: %d models in one workspace: %.1f MiB of weights + %.1f MiB of "
                "activations on the device\n",
                (int)n_models, (double)weight_bytes / 1048576.0, (double)act_bytes / 1048576.0);
    uv = (double *)malloc((size_t)max_kp * 2 * sizeof *uv);
    valid = (uint8_t *)malloc(max_kp);
    kp3 = (double *)malloc((size_t)max_kp * 3 * sizeof *kp3);
    kp_err = (double *)malloc((size_t)max_kp * sizeof *kp_err);
    inl = (uint8_t *)malloc(max_kp);
    conf = (double *)malloc((size_t)max_kp * sizeof *conf);
    if (!uv || !valid || !kp3 || !kp_err || !inl || !conf) goto oom;
    for (int32_t s = 0; s < n_scenes && n_images_done < n_target_images; ++s) {
        const bop_scene *sc = &scenes[s];
        for (int32_t k = 0; k < sc->n_images && n_images_done < n_target_images; ++k) {
            const bop_image *im = &sc->images[k];
            int32_t n_here = 0;
            for (int32_t j = 0; j < im->count; ++j)
                for (int32_t q = 0; q < n_objs; ++q)
                    if (objs[q].obj_id == sc->inst[im->first + j].obj_id &&
                        sc->inst[im->first + j].visib_fract > 0.1)
                        ++n_here;
            if (!n_here) continue;
            ckp_camera cam;
            if (ckp_camera_from_matrix(im->K, &cam) != CKP_OK) {
                set_err(err, sizeof err,
                        "%s/%s/%06d/scene_camera.json, image %d: invalid cam_K: %s", a.dataset,
                        a.split, (int)sc->scene_id, (int)im->im_id, ckp_last_error_message());
                goto input_error;
            }
            const double t0 = now_s();
            char png[4096];
            set_err(png, sizeof png, "%s/%s/%06d/rgb/%06d.png", a.dataset, a.split,
                    (int)sc->scene_id, (int)im->im_id);
            ckp_image img = {0};
            st = ckp_image_load_png(png, &img);
            if (st != CKP_OK) {
                set_err(err, sizeof err, "image '%s': %s: %s", png, ckp_status_name(st),
                        ckp_last_error_message());
                goto input_error;
            }
            ckp_image_view view = {img.data, img.width, img.height, img.stride_bytes, img.format};
            int32_t n_rows = 0;
            for (int32_t j = 0; j < im->count; ++j) {
                const bop_instance *in = &sc->inst[im->first + j];
                if (!(in->visib_fract > 0.1)) continue;
                obj_eval *o = NULL;
                for (int32_t q = 0; q < n_objs; ++q)
                    if (objs[q].obj_id == in->obj_id) o = &objs[q];
                if (!o) continue;
                o->n_inst++;
                ckp_bbox box;
                double score = 1.0;
                if (a.gt_boxes) {
                    box = (ckp_bbox){in->bbox_obj[0], in->bbox_obj[1], in->bbox_obj[2],
                                     in->bbox_obj[3]};
                } else {
                    const bop_detection *d =
                        bop_best_detection(&dets, sc->scene_id, im->im_id, in->obj_id, a.min_score);
                    if (!d) {
                        o->fails[0]++;
                        continue;
                    }
                    box = (ckp_bbox){d->bbox[0], d->bbox[1], d->bbox[2], d->bbox[3]};
                    score = d->score;
                }
                ckp_estimate_result res;
                memset(&res, 0, sizeof res);
                res.uv = uv;
                res.valid = valid;
                if (a.keypoints) res.inliers = inl, res.confidence = conf;
                st = ckp_session_estimate_pose(sess[o->model], &view, &box, &cam, o->slot, &o->ep,
                                               &res);
                if (st == CKP_E_NOMEM || st == CKP_E_INTERNAL ||
                    (int)st <= (int)CKP_E_CL_NO_PLATFORM) {
                    ckp_image_free(&img);
                    goto lib_error;
                }
                if (st != CKP_OK) {
                    int slot = -(int)st;
                    o->fails[slot > 0 && slot < N_FAIL_SLOTS ? slot : N_FAIL_SLOTS - 1]++;
                    continue;
                }
                const ckp_pose *p = &res.pnp.pose;
                ckp_pose gt;
                memcpy(gt.R, in->R, sizeof gt.R);
                memcpy(gt.t, in->t, sizeof gt.t);
                double add = INFINITY, re, te;
                ckp_status ms = o->symmetric ? ckp_adds(p, &gt, o->verts, o->n_verts, &add)
                                             : ckp_add(p, &gt, o->verts, o->n_verts, &add);
                if (ms == CKP_E_NOMEM) {
                    ckp_image_free(&img);
                    goto lib_error;
                }
                if (ms != CKP_OK || !isfinite(add)) add = 10000.0; /* official: NaN -> 10000 */
                sym_errors(o, p, &gt, &re, &te);
                o->n_est++;
                for (int f = 0; f < 3; ++f)
                    if (add < kFractions[f] * o->diameter) o->pass[f]++;
                if (re < 5.0 && te < 50.0) o->pass_55++;
                if (isfinite(re) && isfinite(te)) o->sum_re += re, o->sum_te += te;
                o->sum_kp_err +=
                    keypoint_error_px(ckp_model_keypoints_mm(models[o->model], o->slot), uv, valid,
                                      (int32_t)cfgs[o->model].n_keypoints, &gt, &cam, kp3, kp_err);
                o->sum_inlier_ratio += res.pnp.inlier_ratio;
                if (a.keypoints) {
                    fprintf(kp_out.f, "%s\n{\"scene_id\": %d, \"im_id\": %d, \"obj_id\": %d",
                            n_kp_rows++ ? "," : "", (int)sc->scene_id, (int)im->im_id,
                            (int)in->obj_id);
                    cli_print_keypoints_json(kp_out.f, (int32_t)cfgs[o->model].n_keypoints, uv,
                                             valid, inl, conf);
                    fprintf(kp_out.f, "}");
                }
                snprintf(
                    rows + (size_t)n_rows * row_cap, row_cap,
                    "%d,%d,%d,%.9g,%.9g %.9g %.9g %.9g %.9g %.9g %.9g %.9g %.9g,%.9g %.9g %.9g",
                    (int)sc->scene_id, (int)im->im_id, (int)in->obj_id, score, p->R[0], p->R[1],
                    p->R[2], p->R[3], p->R[4], p->R[5], p->R[6], p->R[7], p->R[8], p->t[0], p->t[1],
                    p->t[2]);
                n_rows++;
            }
            ckp_image_free(&img);
            const double dt = now_s() - t0;
            time_total += dt;
            for (int32_t r = 0; r < n_rows; ++r)
                fprintf(csv, "%s,%.6f\n", rows + (size_t)r * row_cap, dt);
            ++n_images_done;
            if (n_images_done % 10 == 0 || n_images_done == n_target_images)
                fprintf(stderr,
                        "bop-run: %ld/%ld images (scene %d, image %d: %d instance(s), %.1f ms)\n",
                        n_images_done, n_target_images, (int)sc->scene_id, (int)im->im_id, n_here,
                        1e3 * dt);
        }
    }

    /* aggregate + outputs */
    for (int32_t q = 0; q < n_objs; ++q) {
        const obj_eval *o = &objs[q];
        all.n_inst += o->n_inst, all.n_est += o->n_est, all.pass_55 += o->pass_55;
        all.sum_re += o->sum_re, all.sum_te += o->sum_te;
        all.sum_kp_err += o->sum_kp_err, all.sum_inlier_ratio += o->sum_inlier_ratio;
        for (int f = 0; f < 3; ++f)
            all.pass[f] += o->pass[f];
        for (int k = 0; k < N_FAIL_SLOTS; ++k)
            all.fails[k] += o->fails[k];
    }
    all.symmetric = -1; /* the "all" row mixes ADD and ADD-S objects */
    if (!cli_output_open(&mj_out, a.metrics, err, sizeof err)) goto input_error;
    mj = mj_out.f;
    fprintf(mj,
            "{\n  \"split\": \"%s\", \"boxes\": \"%s\", \"n_images\": %ld, "
            "\"mean_time_s_per_image\": %.6f,\n",
            a.split, a.gt_boxes ? "gt" : "detections", n_images_done,
            n_images_done ? time_total / (double)n_images_done : 0.0);
    fprintf(mj,
            "  \"decode\": {\"cell\": \"%s\", \"cell_centre\": %s, \"mask_filter\": \"%s\", "
            "\"ransac_px\": %.9g, \"ransac_iters\": %d, \"ransac_confidence\": %.9g, "
            "\"sources\": ",
            cli_cell_name(objs[0].ep.decode.cell_centre),
            objs[0].ep.decode.cell_centre == CKP_CELL_CENTRE ? "true" : "false",
            cli_mask_filter_name(objs[0].ep.decode.mask_filter),
            objs[0].ep.ransac.reproj_threshold_px, (int)objs[0].ep.ransac.max_iterations,
            objs[0].ep.ransac.confidence);
    cli_print_json_string(mj, objs[0].decoding);
    fprintf(mj, "},\n  \"weights\": [");
    for (int32_t i = 0; i < n_models; ++i) {
        fprintf(mj, "%s", i ? ", " : "");
        cli_print_json_string(mj, a.weights.v[i]);
    }
    fprintf(mj, "],\n  \"device_bytes\": {\"weights\": %zu, \"activations\": %zu},\n", weight_bytes,
            act_bytes);
    fprintf(mj, "  \"note\": \"failures and missing detections count as misses; "
                "rotation/translation errors against the "
                "closest symmetric GT; means over estimated poses\",\n  \"objects\": [\n");
    for (int32_t q = 0; q < n_objs; ++q) {
        const obj_eval *o = &objs[q];
        fprintf(mj,
                "    {\"obj_id\": %d, \"metric\": \"%s\", \"diameter_mm\": %.9g, \"n_symmetries\": "
                "%d,\n",
                o->obj_id, o->symmetric ? "ADD-S" : "ADD", o->diameter, o->n_syms);
        fprintf(mj, "     \"symmetries_from\": \"%s\", \"decoding\": ", o->sym_source);
        cli_print_json_string(mj, o->decoding);
        fprintf(mj, ",\n");
        print_stats_json(mj, o, 5);
        fprintf(mj, "}%s\n", q + 1 < n_objs ? "," : "");
    }
    fprintf(mj, "  ],\n  \"all\": {\n");
    print_stats_json(mj, &all, 4);
    fprintf(mj, "}\n}\n");
    /* both complete: the CSV, then the metrics, replace their targets */
    if (a.keypoints) fprintf(kp_out.f, "\n]}\n");
    if (!cli_output_close(&csv_out, 1, err, sizeof err) ||
        !cli_output_close(&mj_out, 1, err, sizeof err) ||
        !cli_output_close(&kp_out, 1, err, sizeof err))
        goto input_error;
    printf(
        "bop-run: %ld images, %s boxes; pass rates in %% of all instances (failures are misses)\n",
        n_images_done, a.gt_boxes ? "GT" : "detected");
    printf("%-8s %-7s %6s %6s %8s %8s %8s %8s %9s %9s %7s\n", "obj_id", "metric", "inst", "est",
           "0.02d", "0.05d", "0.1d", "5deg5cm", "re(deg)", "te(mm)", "failed");
    for (int32_t q = 0; q < n_objs; ++q) {
        char name[16];
        snprintf(name, sizeof name, "%d", objs[q].obj_id);
        print_row(name, &objs[q]);
    }
    print_row("all", &all);
    printf("failures:");
    int any = 0;
    for (int k = 0; k < N_FAIL_SLOTS; ++k)
        if (all.fails[k]) printf(" %s %d", fail_name(k), all.fails[k]), any = 1;
    printf("%s\n", any ? "" : " none");
    rc = 0;
    goto cleanup;

oom:
    set_err(err, sizeof err, "out of memory");
input_error:
    fprintf(stderr, "checkerpose bop-run: %s\n", err);
    rc = 1;
    goto cleanup;
lib_error:
    fprintf(stderr, "checkerpose bop-run: %s: %s\n", ckp_status_name(st), ckp_last_error_message());
    rc = 1;
cleanup:
    cli_output_close(&csv_out, 0, err, sizeof err); /* (after a failure: removes them) */
    cli_output_close(&mj_out, 0, err, sizeof err);
    cli_output_close(&kp_out, 0, err, sizeof err);
    free(inl);
    free(conf);
    free(rows);
    free(uv);
    free(valid);
    free(kp3);
    free(kp_err);
    for (int32_t q = 0; q < n_objs; ++q)
        free(objs[q].verts), free(objs[q].syms);
    free(objs);
    for (int32_t i = 0; i < n_models; ++i)
        ckp_session_free(sess[i]), ckp_model_free(models[i]);
    ckp_workspace_free(ws);
    free(cfgs);
    ckp_context_free(ctx);
    for (int32_t i = 0; scenes && i < n_scenes; ++i)
        bop_scene_free(&scenes[i]);
    free(scenes);
    free(scene_ids);
    bop_detections_free(&dets);
    bop_models_info_free(&mi);
    return rc;
}

/* clang-format off */
const cli_command cli_cmd_bop_run = {
    .name = "bop-run", .summary = "a model over a BOP split: BOP19 results CSV and ADD(-S) metrics",
    .options = k_bop_options, .args_size = sizeof(run_args), .init = init_bop, .run = run_bop,
    .description = "Estimates the pose of every test instance of a BOP split: every "
                   "ground-truth instance with visib_fract > 0.1 whose object the model has "
                   "(only N with --obj-id), in its box (--detections or --gt-boxes), with the "
                   "official crop, decoding and RANSAC-EPnP. Writes the BOP19 results and the "
                   "metrics; failures and missing detections count as misses. stdout: the "
                   "metrics as a table; stderr: the mask filter each object gets, and progress.",
};
/* clang-format on */
