/*
 * checkerpose — command-line tool.
 *
 *   checkerpose inspect [--json] M.ckpw      header, config and tensor table of a weight file
 *   checkerpose devices                      the OpenCL platforms/devices and the automatic choice
 *   checkerpose load [--device-index I] M.ckpw  validate, create a context, upload the model
 *   checkerpose version
 *
 * Exit codes: 0 success, 1 the library reported an error (its status name and message are
 * printed on stderr), 2 usage error.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "checkerpose/checkerpose.h"

static int usage(void)
{
    fprintf(stderr,
            "usage: checkerpose inspect [--json] M.ckpw\n"
            "       checkerpose load [--platform-index P] [--device-index D] [--cpu|--gpu] M.ckpw\n"
            "       checkerpose devices\n"
            "       checkerpose version\n");
    return 2;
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
    printf(" \"config\": {\"config_size\": %u, \"arch\": %u, \"backbone\": \"%s\", \"n_keypoints\": %u, \"graph_k\": %u, "
           "\"init_bits\": %u, \"code_bits\": %u, \"local_k\": %u, \"num_filters\": %u, \"init_gnn_layers\": %u, "
           "\"refine_gnn_layers\": %u, \"query_dims\": [%u, %u, %u], \"input_size\": %u, \"channel_order\": \"%s\", "
           "\"n_objects\": %u, \"flags\": %u, \"edge_slope\": %.9g, \"mlp_slope\": %.9g, \"padding_ratio\": %.9g, "
           "\"mean\": [%.9g, %.9g, %.9g], \"std\": [%.9g, %.9g, %.9g], \"obj_ids\": [",
           c.config_size, c.arch, ckp_backbone_name(c.backbone), c.n_keypoints, c.graph_k, c.init_bits, c.code_bits,
           c.local_k, c.num_filters, c.init_gnn_layers, c.refine_gnn_layers, c.query_dims[0], c.query_dims[1],
           c.query_dims[2], c.input_size, c.channel_order ? "BGR" : "RGB", c.n_objects, c.flags, (double)c.edge_slope,
           (double)c.mlp_slope, (double)c.padding_ratio, (double)c.mean[0], (double)c.mean[1], (double)c.mean[2],
           (double)c.std[0], (double)c.std[1], (double)c.std[2]);
    for (uint32_t i = 0; i < c.n_objects; ++i) printf(i ? ", %d" : "%d", c.obj_ids[i]);
    printf("], \"diameter_mm\": [");
    for (uint32_t i = 0; i < c.n_objects; ++i) printf(i ? ", %.9g" : "%.9g", (double)c.diameter_mm[i]);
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
    printf("network     : CheckerPose (arch %u), backbone %s, input %ux%u %s\n", c.arch, ckp_backbone_name(c.backbone),
           c.input_size, c.input_size, c.channel_order ? "BGR" : "RGB");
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
        else if (argv[i][0] == '-') return usage();
        else if (!path) path = argv[i];
        else return usage();
    }
    if (!path) return usage();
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
            if (!parse_int(argv[++i], &p.platform_index)) return usage();
        } else if (strcmp(argv[i], "--device-index") == 0 && i + 1 < argc) {
            if (!parse_int(argv[++i], &p.device_index)) return usage();
        } else if (strcmp(argv[i], "--cpu") == 0) {
            p.device_types = CKP_DEVICE_CPU;
        } else if (strcmp(argv[i], "--gpu") == 0) {
            p.device_types = CKP_DEVICE_GPU;
        } else if (argv[i][0] == '-' || path) {
            return usage();
        } else {
            path = argv[i];
        }
    }
    if (!path) return usage();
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
    ckp_model_free(m);
    ckp_context_free(ctx);
    return 0;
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
    if (argc < 2) return usage();
    if (strcmp(argv[1], "inspect") == 0) return cmd_inspect(argc - 2, argv + 2);
    if (strcmp(argv[1], "load") == 0) return cmd_load(argc - 2, argv + 2);
    if (strcmp(argv[1], "devices") == 0) return cmd_devices();
    if (strcmp(argv[1], "version") == 0) {
        printf("checkerpose %s\n", ckp_version_string());
        return 0;
    }
    return usage();
}
