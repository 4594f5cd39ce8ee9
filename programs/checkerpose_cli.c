#define _POSIX_C_SOURCE 200809L
/*
 * checkerpose — command-line tool.
 *
 *   checkerpose inspect [--json] M.ckpw      header, config and tensor table of a weight file
 *   checkerpose devices                      the OpenCL platforms/devices and the automatic choice
 *   checkerpose load [--device-index I] M.ckpw  validate, create a context, upload the model
 *   checkerpose version
 *
 *   checkerpose predict --weights M --input-tensor X.f32 [--obj-id N] --out DIR   raw network outputs
 *   checkerpose bench --weights M [--runs N]   per-stage timing of the forward pass
 *
 * Exit codes: 0 success, 1 the library reported an error (its status name and message are
 * printed on stderr), 2 usage error.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "checkerpose/checkerpose.h"
#include "cli_common.h"
#include "bop_io.h"

int cli_usage(void)
{
    fprintf(stderr,
            "usage: checkerpose inspect [--json] M.ckpw\n"
            "       checkerpose load [--platform-index P] [--device-index D] [--cpu|--gpu] M.ckpw\n"
            "       checkerpose predict --weights M.ckpw --input-tensor X.f32 [--obj-id N] --out DIR [--build-options S]\n"
            "       checkerpose bench --weights M.ckpw [--runs N] [--obj-id N] [--build-options S]\n"
            "       checkerpose estimate --weights M.ckpw --image I.png --bbox x,y,w,h --K fx,fy,cx,cy [--obj-id N]\n"
            "                            [--gt-R r0,...,r8 --gt-t x,y,z] [--json out.json] [--overlay out.png]\n"
            "                            [--mask-filter auto|none|visible|full]\n"
            "       checkerpose solve-pnp --in corr.json --K fx,fy,cx,cy [--json out.json]\n"
            "       checkerpose bop-run --dataset DIR [--split test] (--detections FILE | --gt-boxes) --weights M.ckpw\n"
            "                           --csv out.csv --metrics out.json [--obj-id N] [--max-images K] [--min-score S]\n"
            "                           [--mask-filter auto|none|visible|full]\n"
            "  --mask-filter: keypoints kept by decoding; auto (default): the visible-mask filter for an object\n"
            "                 whose stored self-occlusion r_so(0.4) is >= 0.5, none otherwise (official)\n"
            "       checkerpose devices\n"
            "       checkerpose version\n");
    return 2;
}

static const struct {
    int32_t value;
    const char *name;
} k_mask_filters[] = {{CKP_MASK_AUTO, "auto"}, {CKP_MASK_NONE, "none"}, {CKP_MASK_VISIBLE, "visible"},
                      {CKP_MASK_FULL, "full"}};

int cli_parse_mask_filter(const char *s, int32_t *out)
{
    for (size_t i = 0; i < sizeof k_mask_filters / sizeof k_mask_filters[0]; ++i)
        if (!strcmp(s, k_mask_filters[i].name)) {
            *out = k_mask_filters[i].value;
            return 1;
        }
    return 0;
}

int cli_decode_option(int argc, char **argv, int *i, ckp_estimate_params *ep)
{
    const char *a = argv[*i], *v = *i + 1 < argc ? argv[*i + 1] : NULL;
    if (!strcmp(a, "--cell-centre")) {
        ep->decode.cell_centre = 1;
        return 1;
    }
    if (!strcmp(a, "--mask-filter")) {
        if (!v || !cli_parse_mask_filter(v, &ep->decode.mask_filter)) return -1;
        ++*i;
        return 1;
    }
    if (!strcmp(a, "--ransac-iters")) {
        char *end;
        const long n = v ? strtol(v, &end, 10) : 0;
        if (!v || *end || n < 1 || n > 1000000) return -1;
        ep->ransac.max_iterations = (int32_t)n;
        ++*i;
        return 1;
    }
    if (!strcmp(a, "--ransac-refine")) {
        if (!v || (strcmp(v, "0") && strcmp(v, "1"))) return -1;
        ep->ransac.refine = v[0] == '1';
        ++*i;
        return 1;
    }
    if (!strcmp(a, "--ransac-confidence")) {
        char *end;
        const double c = v ? strtod(v, &end) : 0.0;
        if (!v || *end || !(c > 0.0 && c < 1.0)) return -1;
        ep->ransac.confidence = c;
        ++*i;
        return 1;
    }
    if (!strcmp(a, "--ransac-px")) {
        char *end;
        const double px = v ? strtod(v, &end) : 0.0;
        if (!v || *end || !(px > 0.0) || px > 1e4) return -1;
        ep->ransac.reproj_threshold_px = px;
        ++*i;
        return 1;
    }
    return 0;
}

const char *cli_mask_filter_name(int32_t f)
{
    for (size_t i = 0; i < sizeof k_mask_filters / sizeof k_mask_filters[0]; ++i)
        if (k_mask_filters[i].value == f) return k_mask_filters[i].name;
    return "?";
}

static int fail(ckp_status st)
{
    fprintf(stderr, "checkerpose: %s: %s\n", ckp_status_name(st), ckp_last_error_message());
    return 1;
}

static const char *dtype_str(ckp_dtype d)
{
    return d == CKP_DTYPE_F32 ? "F32" : d == CKP_DTYPE_F16 ? "F16" : d == CKP_DTYPE_I32 ? "I32" : "?";
}

static void hex32(char *out, const uint8_t *b)
{
    for (int i = 0; i < 32; ++i) sprintf(out + 2 * i, "%02x", b[i]);
}

/* Prints a string as a JSON string literal (the library only returns printable ASCII, but
 * escape defensively). */
static void json_str(const char *s)
{
    putchar('"');
    for (; *s; ++s) {
        unsigned char c = (unsigned char)*s;
        if (c == '"' || c == '\\') printf("\\%c", c);
        else if (c < 0x20 || c >= 0x7f) printf("\\u%04x", c);
        else putchar(c);
    }
    putchar('"');
}

static void print_json(const ckp_weights *w)
{
    ckp_file_header h;
    ckp_model_config c;
    ckp_weights_header(w, &h);
    ckp_weights_config(w, &c);
    char sha[65];
    hex32(sha, c.source_sha256);
    printf("{\"header\": {\"version_major\": %u, \"version_minor\": %u, \"header_size\": %u, \"alignment\": %u, "
           "\"file_size\": %llu, \"n_tensors\": %u, \"flags\": %u, \"dir_offset\": %llu, \"dir_size\": %llu, "
           "\"config_offset\": %llu, \"config_size\": %llu, \"data_offset\": %llu, \"data_size\": %llu, "
           "\"meta_crc32c\": %u, \"header_crc32c\": %u},\n",
           h.version_major, h.version_minor, h.header_size, h.alignment, (unsigned long long)h.file_size,
           h.n_tensors, h.flags, (unsigned long long)h.dir_offset, (unsigned long long)h.dir_size,
           (unsigned long long)h.config_offset, (unsigned long long)h.config_size,
           (unsigned long long)h.data_offset, (unsigned long long)h.data_size, h.meta_crc32c, h.header_crc32c);
    printf(" \"config\": {\"config_size\": %u, \"arch\": %u, \"backbone\": \"%s\", \"backbone_width\": %u, "
           "\"n_keypoints\": %u, \"graph_k\": %u, \"init_bits\": %u, \"code_bits\": %u, \"local_k\": %u, "
           "\"num_filters\": %u, \"init_gnn_layers\": %u, \"refine_gnn_layers\": %u, \"query_dims\": [%u, %u, %u], "
           "\"input_size\": %u, \"channel_order\": \"%s\", \"n_objects\": %u, \"flags\": %u, \"edge_slope\": %.9g, "
           "\"mlp_slope\": %.9g, \"padding_ratio\": %.9g, \"mean\": [%.9g, %.9g, %.9g], \"std\": [%.9g, %.9g, %.9g], "
           "\"obj_ids\": [",
           c.config_size, c.arch, ckp_backbone_name(c.backbone), c.backbone_width, c.n_keypoints, c.graph_k,
           c.init_bits, c.code_bits, c.local_k, c.num_filters, c.init_gnn_layers, c.refine_gnn_layers,
           c.query_dims[0], c.query_dims[1], c.query_dims[2], c.input_size, c.channel_order ? "BGR" : "RGB",
           c.n_objects, c.flags, (double)c.edge_slope, (double)c.mlp_slope, (double)c.padding_ratio,
           (double)c.mean[0], (double)c.mean[1], (double)c.mean[2], (double)c.std[0], (double)c.std[1],
           (double)c.std[2]);
    for (uint32_t i = 0; i < c.n_objects; ++i) printf(i ? ", %d" : "%d", c.obj_ids[i]);
    printf("], \"diameter_mm\": [");
    for (uint32_t i = 0; i < c.n_objects; ++i) printf(i ? ", %.9g" : "%.9g", (double)c.diameter_mm[i]);
    printf("], \"self_occlusion\": [");
    for (uint32_t i = 0; i < c.n_objects; ++i)
        printf("%s[%.9g, %.9g, %.9g]", i ? ", " : "", (double)c.self_occlusion[i][0], (double)c.self_occlusion[i][1],
               (double)c.self_occlusion[i][2]);
    printf("], \"converter_version\": ");
    json_str(c.converter_version);
    printf(", \"torch_version\": ");
    json_str(c.torch_version);
    printf(", \"source_sha256\": \"%s\"},\n \"tensors\": [\n", sha);
    for (int32_t i = 0; i < ckp_weights_tensor_count(w); ++i) {
        ckp_tensor_info t;
        ckp_weights_tensor(w, i, &t);
        printf("  {\"name\": \"%s\", \"dtype\": \"%s\", \"shape\": [", t.name, dtype_str(t.dtype));
        for (int32_t d = 0; d < t.ndim; ++d) printf(d ? ", %llu" : "%llu", (unsigned long long)t.dims[d]);
        printf("], \"offset\": %llu, \"nbytes\": %llu, \"crc32c\": %u}%s\n", (unsigned long long)t.offset,
               (unsigned long long)t.nbytes, t.crc32c, i + 1 < ckp_weights_tensor_count(w) ? "," : "");
    }
    printf(" ]}\n");
}

static void print_text(const ckp_weights *w)
{
    ckp_file_header h;
    ckp_model_config c;
    ckp_weights_header(w, &h);
    ckp_weights_config(w, &c);
    printf("format      : .ckpw v%u.%u, alignment %u, %llu bytes, %u tensors\n", h.version_major, h.version_minor,
           h.alignment, (unsigned long long)h.file_size, h.n_tensors);
    printf("sections    : directory @%llu (+%llu), config @%llu (+%llu), data @%llu (+%llu)\n",
           (unsigned long long)h.dir_offset, (unsigned long long)h.dir_size, (unsigned long long)h.config_offset,
           (unsigned long long)h.config_size, (unsigned long long)h.data_offset, (unsigned long long)h.data_size);
    printf("crc32c      : header 0x%08x, directory+config 0x%08x\n", h.header_crc32c, h.meta_crc32c);
    printf("network     : CheckerPose (arch %u), backbone %s (backbone_width %u%s), input %ux%u %s\n", c.arch,
           ckp_backbone_name(c.backbone), c.backbone_width, c.backbone_width ? "" : ": official", c.input_size,
           c.input_size, c.channel_order ? "BGR" : "RGB");
    printf("keypoints   : %u per object, %u object(s), k-NN k=%u\n", c.n_keypoints, c.n_objects, c.graph_k);
    printf("codes       : %u init bits + %u refinement stages = %u bits/axis (grid %u)\n", c.init_bits,
           c.code_bits - c.init_bits, c.code_bits, 1u << c.code_bits);
    printf("layers      : filters %u, GNN layers init %u / refine %u, query dims %u/%u/%u, local_k %u\n", c.num_filters,
           c.init_gnn_layers, c.refine_gnn_layers, c.query_dims[0], c.query_dims[1], c.query_dims[2], c.local_k);
    printf("slopes      : EdgeConv %.9g, MLP %.9g; padding ratio %.9g\n", (double)c.edge_slope, (double)c.mlp_slope,
           (double)c.padding_ratio);
    printf("normalise   : mean %.9g %.9g %.9g, std %.9g %.9g %.9g\n", (double)c.mean[0], (double)c.mean[1],
           (double)c.mean[2], (double)c.std[0], (double)c.std[1], (double)c.std[2]);
    printf("objects     :");
    for (uint32_t i = 0; i < c.n_objects; ++i) printf(" id %d (diameter %.9g mm)", c.obj_ids[i], (double)c.diameter_mm[i]);
    printf("\nself-occl.  :");
    for (uint32_t i = 0; i < c.n_objects; ++i) {
        const float *r = c.self_occlusion[i];
        const int auto_visible = ckp_resolve_mask_filter(&c, (int32_t)i, CKP_MASK_AUTO) == CKP_MASK_VISIBLE;
        if (r[0] == 0.f && r[1] == 0.f && r[2] == 0.f) printf(" id %d not computed", c.obj_ids[i]);
        else printf(" id %d r_so(0.2/0.3/0.4) %.4g/%.4g/%.4g", c.obj_ids[i], (double)r[0], (double)r[1], (double)r[2]);
        printf(" (auto mask filter: %s)%s", auto_visible ? "visible" : "none", i + 1 < c.n_objects ? ";" : "");
    }
    char sha[65];
    hex32(sha, c.source_sha256);
    printf("\nprovenance  : converter %s, torch %s, source sha256 %s\n", c.converter_version, c.torch_version, sha);
    printf("%-64s %-4s %-22s %12s %12s %10s\n", "tensor", "type", "shape", "offset", "bytes", "crc32c");
    for (int32_t i = 0; i < ckp_weights_tensor_count(w); ++i) {
        ckp_tensor_info t;
        ckp_weights_tensor(w, i, &t);
        char shape[96];
        size_t o = 0;
        for (int32_t d = 0; d < t.ndim; ++d)
            o += (size_t)snprintf(shape + o, sizeof shape - o, d ? "x%llu" : "%llu", (unsigned long long)t.dims[d]);
        printf("%-64s %-4s %-22s %12llu %12llu 0x%08x\n", t.name, dtype_str(t.dtype), shape, (unsigned long long)t.offset,
               (unsigned long long)t.nbytes, t.crc32c);
    }
}

static int cmd_inspect(int argc, char **argv)
{
    int json = 0;
    const char *path = NULL;
    for (int i = 0; i < argc; ++i) {
        if (strcmp(argv[i], "--json") == 0) json = 1;
        else if (argv[i][0] == '-') return cli_usage();
        else if (!path) path = argv[i];
        else return cli_usage();
    }
    if (!path) return cli_usage();
    ckp_weights *w = NULL;
    ckp_status st = ckp_weights_open_file(path, CKP_LOAD_CHECK_FINITE, &w);
    if (st != CKP_OK) return fail(st);
    if (json) print_json(w);
    else print_text(w);
    ckp_weights_free(w);
    return 0;
}

static int parse_int(const char *s, int32_t *out)
{
    char *end;
    long v = strtol(s, &end, 10);
    if (*s == '\0' || *end != '\0' || v < -1 || v > 1000) return 0;
    *out = (int32_t)v;
    return 1;
}

static int cmd_load(int argc, char **argv)
{
    ckp_context_params p;
    ckp_context_params_init(&p);
    const char *path = NULL;
    for (int i = 0; i < argc; ++i) {
        if (strcmp(argv[i], "--platform-index") == 0 && i + 1 < argc) {
            if (!parse_int(argv[++i], &p.platform_index)) return cli_usage();
        } else if (strcmp(argv[i], "--device-index") == 0 && i + 1 < argc) {
            if (!parse_int(argv[++i], &p.device_index)) return cli_usage();
        } else if (strcmp(argv[i], "--cpu") == 0) {
            p.device_types = CKP_DEVICE_CPU;
        } else if (strcmp(argv[i], "--gpu") == 0) {
            p.device_types = CKP_DEVICE_GPU;
        } else if (argv[i][0] == '-' || path) {
            return cli_usage();
        } else {
            path = argv[i];
        }
    }
    if (!path) return cli_usage();
    ckp_context *ctx = NULL;
    ckp_model *m = NULL;
    ckp_status st = ckp_context_create(&p, &ctx);
    if (st == CKP_OK) st = ckp_model_load_file(ctx, path, CKP_LOAD_CHECK_FINITE, &m);
    if (st != CKP_OK) {
        int rc = fail(st);
        ckp_context_free(ctx);
        return rc;
    }
    char dev[300];
    ckp_context_device_name(ctx, dev, sizeof dev);
    ckp_model_config c;
    ckp_model_get_config(m, &c);
    printf("device      : %s\n", dev);
    printf("model       : %s, %u keypoints x %u object(s), %.1f MiB of weights on the device\n",
           ckp_backbone_name(c.backbone), c.n_keypoints, c.n_objects, (double)ckp_model_device_bytes(m) / 1048576.0);
    int32_t knn_diff = -1;
    st = ckp_model_knn_check(m, &knn_diff);
    if (st != CKP_OK) {
        int rc = fail(st);
        ckp_model_free(m);
        ckp_context_free(ctx);
        return rc;
    }
    const long knn_rows = (long)c.n_objects * (long)c.n_keypoints;
    printf("k-NN graph  : FLANN sets equal the stored torch top-k sets in %ld/%ld rows\n",
           knn_rows - (long)knn_diff, knn_rows);
    ckp_model_free(m);
    ckp_context_free(ctx);
    return 0;
}

/* ---- network: predict and bench -------------------------------------------------------------- */
typedef struct net_args {
    const char *weights, *input, *out_dir;
    const char *build_options; /* ckp_context_params.extra_build_options (tuning overrides) */
    int32_t obj_id;            /* -1: the first object */
    int32_t runs;
} net_args;

static int parse_net_args(int argc, char **argv, net_args *a)
{
    memset(a, 0, sizeof *a);
    a->obj_id = -1;
    a->runs = 10;
    for (int i = 0; i < argc; ++i) {
        const char *v = i + 1 < argc ? argv[i + 1] : NULL;
        if (!strcmp(argv[i], "--weights") && v) a->weights = argv[++i];
        else if (!strcmp(argv[i], "--input-tensor") && v) a->input = argv[++i];
        else if (!strcmp(argv[i], "--out") && v) a->out_dir = argv[++i];
        else if (!strcmp(argv[i], "--build-options") && v) a->build_options = argv[++i];
        else if (!strcmp(argv[i], "--obj-id") && v) {
            if (!parse_int(argv[++i], &a->obj_id) || a->obj_id < 1) return 0;
        } else if (!strcmp(argv[i], "--runs") && v) {
            if (!parse_int(argv[++i], &a->runs) || a->runs < 1) return 0;
        } else return 0;
    }
    return a->weights != NULL;
}

typedef struct net_env {
    ckp_context *ctx;
    ckp_model *model;
    ckp_session *sess;
    ckp_model_config cfg;
    int32_t obj_index;
} net_env;

static void net_close(net_env *e)
{
    ckp_session_free(e->sess);
    ckp_model_free(e->model);
    ckp_context_free(e->ctx);
}

static int net_open(const net_args *a, net_env *e)
{
    memset(e, 0, sizeof *e);
    ckp_context_params cp;
    ckp_context_params_init(&cp);
    cp.extra_build_options = a->build_options;
    ckp_status st = ckp_context_create(&cp, &e->ctx);
    if (st == CKP_OK) st = ckp_model_load_file(e->ctx, a->weights, CKP_LOAD_CHECK_FINITE, &e->model);
    if (st == CKP_OK) st = ckp_model_get_config(e->model, &e->cfg);
    if (st == CKP_OK) st = ckp_session_create(e->model, &e->sess);
    if (st != CKP_OK) {
        int rc = fail(st);
        net_close(e);
        return rc;
    }
    e->obj_index = 0;
    if (a->obj_id >= 0) {
        e->obj_index = -1;
        for (uint32_t i = 0; i < e->cfg.n_objects; ++i)
            if (e->cfg.obj_ids[i] == a->obj_id) e->obj_index = (int32_t)i;
        if (e->obj_index < 0) {
            fprintf(stderr, "checkerpose: the model has no object id %d\n", a->obj_id);
            net_close(e);
            return 1;
        }
    }
    return 0;
}

static float *read_tensor(const char *path, size_t n)
{
    FILE *f = fopen(path, "rb");
    if (!f) {
        fprintf(stderr, "checkerpose: cannot open '%s'\n", path);
        return NULL;
    }
    float *x = (float *)malloc(n * sizeof(float));
    size_t got = x ? fread(x, sizeof(float), n, f) : 0;
    int extra = fgetc(f) != EOF;
    fclose(f);
    if (!x || got != n || extra) {
        fprintf(stderr, "checkerpose: '%s' must hold exactly %zu little-endian float32 values\n", path, n);
        free(x);
        return NULL;
    }
    return x;
}

static int write_raw(const char *dir, const char *file, const void *p, size_t bytes)
{
    char path[4096];
    snprintf(path, sizeof path, "%s/%s", dir, file);
    FILE *f = fopen(path, "wb");
    if (!f || fwrite(p, 1, bytes, f) != bytes) {
        if (f) fclose(f);
        fprintf(stderr, "checkerpose: cannot write '%s'\n", path);
        return 0;
    }
    return fclose(f) == 0;
}

static int cmd_predict(int argc, char **argv)
{
    net_args a;
    if (!parse_net_args(argc, argv, &a) || !a.input || !a.out_dir) return cli_usage();
    net_env e;
    int rc = net_open(&a, &e);
    if (rc) return rc;
    const size_t S = e.cfg.input_size, N = e.cfg.n_keypoints, B = e.cfg.code_bits, G = (size_t)1 << B;
    float *x = read_tensor(a.input, 3 * S * S);
    float *roi = malloc(N * 4), *xl = malloc(B * N * 4), *yl = malloc(B * N * 4), *seg = malloc(2 * G * G * 4);
    int32_t *xi = malloc(N * 4), *yi = malloc(N * 4);
    rc = 1;
    if (x && roi && xl && yl && seg && xi && yi) {
        ckp_net_outputs o = {roi, xl, yl, seg, xi, yi};
        ckp_status st = ckp_session_run_tensor(e.sess, x, e.obj_index, &o);
        if (st != CKP_OK) {
            rc = fail(st);
        } else if (write_raw(a.out_dir, "input.f32", x, 3 * S * S * 4) && write_raw(a.out_dir, "roi_logits.f32", roi, N * 4) &&
                   write_raw(a.out_dir, "x_logits.f32", xl, B * N * 4) && write_raw(a.out_dir, "y_logits.f32", yl, B * N * 4) &&
                   write_raw(a.out_dir, "seg_logits.f32", seg, 2 * G * G * 4) && write_raw(a.out_dir, "x_id.i32", xi, N * 4) &&
                   write_raw(a.out_dir, "y_id.i32", yi, N * 4)) {
            char path[4096];
            snprintf(path, sizeof path, "%s/index.json", a.out_dir);
            FILE *f = fopen(path, "w");
            if (f) {
                fprintf(f,
                        "{\"outputs\": {\n"
                        "  \"input\": {\"file\": \"input.f32\", \"dtype\": \"float32\", \"shape\": [3, %zu, %zu]},\n"
                        "  \"roi_logits\": {\"file\": \"roi_logits.f32\", \"dtype\": \"float32\", \"shape\": [%zu]},\n"
                        "  \"x_logits\": {\"file\": \"x_logits.f32\", \"dtype\": \"float32\", \"shape\": [%zu, %zu]},\n"
                        "  \"y_logits\": {\"file\": \"y_logits.f32\", \"dtype\": \"float32\", \"shape\": [%zu, %zu]},\n"
                        "  \"seg_logits\": {\"file\": \"seg_logits.f32\", \"dtype\": \"float32\", \"shape\": [2, %zu, %zu]},\n"
                        "  \"x_id\": {\"file\": \"x_id.i32\", \"dtype\": \"int32\", \"shape\": [%zu]},\n"
                        "  \"y_id\": {\"file\": \"y_id.i32\", \"dtype\": \"int32\", \"shape\": [%zu]}\n"
                        "}}\n",
                        S, S, N, B, N, B, N, G, G, N, N);
                rc = fclose(f) == 0 ? 0 : 1;
            }
            if (rc == 0) printf("wrote %s (%zu keypoints, object slot %d)\n", path, N, e.obj_index);
        }
    } else if (x) {
        fprintf(stderr, "checkerpose: out of memory\n");
    }
    free(x), free(roi), free(xl), free(yl), free(seg), free(xi), free(yi);
    net_close(&e);
    return rc;
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

static int cmd_bench(int argc, char **argv)
{
    net_args a;
    if (!parse_net_args(argc, argv, &a)) return cli_usage();
    net_env e;
    int rc = net_open(&a, &e);
    if (rc) return rc;
    const size_t S = e.cfg.input_size;
    float *x = (float *)malloc(3 * S * S * sizeof(float));
    const int runs = a.runs;
    double *samples = (double *)malloc(sizeof(double) * (size_t)runs * 17);
    if (!x || !samples) {
        free(x), free(samples);
        net_close(&e);
        return 1;
    }
    uint32_t seed = 12345;
    for (size_t i = 0; i < 3 * S * S; ++i) {
        seed = seed * 1664525u + 1013904223u;
        x[i] = (float)((seed >> 8) & 0xffff) / 65535.0f * 4.0f - 2.0f;
    }
    ckp_profile prof;
    ckp_status st = ckp_session_profile(e.sess, x, e.obj_index, &prof); /* warm-up */
    ckp_net_outputs none = {0};
    for (int r = 0; st == CKP_OK && r < runs; ++r) {
        st = ckp_session_profile(e.sess, x, e.obj_index, &prof);
        for (int g = 0; g < prof.n_groups; ++g) samples[(size_t)g * runs + r] = prof.group_ms[g];
        samples[(size_t)16 * runs + r] = prof.total_ms;
    }
    /* untimed forward passes: the real latency without stage barriers */
    double *plain = (double *)malloc(sizeof(double) * (size_t)runs);
    for (int r = 0; st == CKP_OK && plain && r < runs; ++r) {
        struct timespec t0, t1;
        clock_gettime(CLOCK_MONOTONIC, &t0);
        st = ckp_session_run_tensor(e.sess, x, e.obj_index, &none);
        clock_gettime(CLOCK_MONOTONIC, &t1);
        plain[r] = (double)(t1.tv_sec - t0.tv_sec) * 1e3 + (double)(t1.tv_nsec - t0.tv_nsec) * 1e-6;
    }
    if (st != CKP_OK) {
        rc = fail(st);
    } else {
        char dev[300];
        ckp_context_device_name(e.ctx, dev, sizeof dev);
        printf("device: %s\nmodel: %s, input %ux%u, %u keypoints; median of %d runs after 1 warm-up\n", dev,
               ckp_backbone_name(e.cfg.backbone), e.cfg.input_size, e.cfg.input_size, e.cfg.n_keypoints, runs);
        printf("%-12s %10s %10s %10s\n", "stage", "median ms", "min ms", "max ms");
        for (int g = 0; g <= prof.n_groups; ++g) {
            int row = g < prof.n_groups ? g : 16;
            double *v = samples + (size_t)row * runs;
            if (g < prof.n_groups && v[0] == 0.0) continue;
            qsort(v, (size_t)runs, sizeof *v, cmp_double);
            printf("%-12s %10.2f %10.2f %10.2f\n", g < prof.n_groups ? prof.group_name[g] : "total (sync)",
                   v[runs / 2], v[0], v[runs - 1]);
        }
        qsort(plain, (size_t)runs, sizeof *plain, cmp_double);
        printf("%-12s %10.2f %10.2f %10.2f\n", "forward", plain[runs / 2], plain[0], plain[runs - 1]);
        printf("device memory: weights %.1f MiB, activations %.1f MiB\n",
               (double)ckp_model_device_bytes(e.model) / 1048576.0, (double)ckp_session_device_bytes(e.sess) / 1048576.0);
    }
    free(plain), free(x), free(samples);
    net_close(&e);
    return rc;
}

static int cmd_devices(void)
{
    ckp_context_params p;
    ckp_context_params_init(&p);
    ckp_context *ctx = NULL;
    ckp_status st = ckp_context_create(&p, &ctx);
    if (st != CKP_OK) return fail(st);
    char dev[300];
    ckp_context_device_name(ctx, dev, sizeof dev);
    printf("automatic choice: %s\n", dev);
    ckp_context_free(ctx);
    return 0;
}

int main(int argc, char **argv)
{
    if (argc < 2) return cli_usage();
    if (strcmp(argv[1], "inspect") == 0) return cmd_inspect(argc - 2, argv + 2);
    if (strcmp(argv[1], "load") == 0) return cmd_load(argc - 2, argv + 2);
    if (strcmp(argv[1], "devices") == 0) return cmd_devices();
    if (strcmp(argv[1], "predict") == 0) return cmd_predict(argc - 2, argv + 2);
    if (strcmp(argv[1], "bench") == 0) return cmd_bench(argc - 2, argv + 2);
    if (strcmp(argv[1], "estimate") == 0) return cli_estimate(argc - 2, argv + 2);
    if (strcmp(argv[1], "solve-pnp") == 0) return cli_solve_pnp(argc - 2, argv + 2);
    if (strcmp(argv[1], "bop-run") == 0) return cli_bop_run(argc - 2, argv + 2);
    if (strcmp(argv[1], "version") == 0) {
        printf("checkerpose %s\n", ckp_version_string());
        return 0;
    }
    return cli_usage();
}
