#define _POSIX_C_SOURCE 200809L
/*
 * checkerpose — command-line tool: the dispatcher, the shared decoding / RANSAC option tables,
 * and the commands that need no file of their own (the option parser and help generator are in
 * cli_options.c):
 *
 *   checkerpose inspect [--json] M.ckpw      header, config and tensor table of a weight file
 *   checkerpose devices                      the automatic OpenCL device choice
 *   checkerpose load [--platform-index P] [--device-index D] [--cpu|--gpu] M.ckpw
 *                                            validate, create a context, upload the model
 *   checkerpose version
 *   checkerpose predict --weights M --input-tensor X.f32 [--obj-id N] --out DIR   raw network
 * outputs checkerpose bench --weights M [--runs N]   per-stage timing of the forward pass
 *   checkerpose help [CMD | --man]           the usage (of one command), or a manual page (roff)
 *
 * estimate (cli_estimate.c), solve-pnp (cli_pnp.c) and bop-run (cli_bop.c) have their own files.
 * Exit codes: 0 success, 1 the library reported an error (its status name and message are
 * printed on stderr) or an input/output file is unusable, 2 usage error.
 */
#include <errno.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>

#include "checkerpose/checkerpose.h"
#include "cli_common.h"
#include "cli_files.h"

/* ==== shared tables and helpers (cli_common.h) =================================================
 */

static const cli_choice k_mask_filters[] = {{"auto", CKP_MASK_AUTO},
                                            {"none", CKP_MASK_NONE},
                                            {"visible", CKP_MASK_VISIBLE},
                                            {"full", CKP_MASK_FULL},
                                            {NULL, 0}};
static const cli_choice k_zero_one[] = {{"0", 0}, {"1", 1}, {NULL, 0}};
static const cli_choice k_samplers[] = {
    {"uniform", CKP_SAMPLER_UNIFORM}, {"prosac", CKP_SAMPLER_PROSAC}, {NULL, 0}};
static const cli_choice k_cells[] = {{"corner", CKP_CELL_CORNER},
                                     {"centre", CKP_CELL_CENTRE},
                                     {"subcell", CKP_CELL_SUBCELL},
                                     {NULL, 0}};

/* clang-format off */
const cli_option cli_decode_options[] = {
    {.name = "--cell-centre", .kind = CLI_FLAG, .offset = offsetof(ckp_decode_params, cell_centre),
     .help = "Decode a keypoint to the centre of its cell instead of the official top-left "
             "corner (--cell centre)."},
    {.name = "--cell", .kind = CLI_CHOICE, .metavar = "R", .choices = k_cells,
     .offset = offsetof(ckp_decode_params, cell_centre),
     .help = "Cell point: corner (official top-left), centre, or subcell (bit-probability mean)."},
    {.name = "--mask-filter", .kind = CLI_CHOICE, .metavar = "F", .choices = k_mask_filters,
     .offset = offsetof(ckp_decode_params, mask_filter),
     .help = "The keypoints decoding keeps. none (official): every keypoint whose roi bit is "
             "set; visible / full: also require the visible / full mask logit > 0 at the "
             "keypoint's cell; auto: visible for an object whose stored self-occlusion "
             "r_so(0.4) is >= 0.5 (see inspect), none otherwise."},
    {.kind = CLI_END}};
/* clang-format on */

/* clang-format off */
const cli_option cli_ransac_options[] = {
    {.name = "--ransac-px", .kind = CLI_NUMBER, .metavar = "P", .unit = "px", .lo = 0, .hi = 1e4,
     .flags = CLI_GT_LO | CLI_LE_HI, .offset = offsetof(ckp_ransac_params, reproj_threshold_px),
     .help = "RANSAC inlier threshold: a correspondence is an inlier when its reprojection "
             "error is below P."},
    {.name = "--ransac-iters", .kind = CLI_INT, .metavar = "N", .lo = 1, .hi = 1000000,
     .offset = offsetof(ckp_ransac_params, max_iterations),
     .help = "The most RANSAC iterations (the adaptive rule stops earlier once "
             "--ransac-confidence is reached)."},
    {.name = "--ransac-confidence", .kind = CLI_NUMBER, .metavar = "C", .lo = 0, .hi = 1,
     .flags = CLI_GT_LO | CLI_LT_HI, .offset = offsetof(ckp_ransac_params, confidence),
     .help = "RANSAC stops when an outlier-free sample has been drawn with this probability."},
    {.name = "--ransac-refine", .kind = CLI_CHOICE, .metavar = "0|1", .choices = k_zero_one,
     .offset = offsetof(ckp_ransac_params, refine),
     .help = "1: refine the pose on the inliers (Levenberg-Marquardt); 0: EPnP on the inliers "
             "only."},
    {.name = "--ransac-sampler", .kind = CLI_CHOICE, .metavar = "S", .choices = k_samplers,
     .offset = offsetof(ckp_ransac_params, sampler),
     .help = "RANSAC samples: uniform (official) or prosac (the most confident points first)."},
    {.kind = CLI_END}};
/* clang-format on */

/* clang-format off */
const cli_option cli_decoding_options[] = {
    {.kind = CLI_INCLUDE, .sub = cli_decode_options, .offset = offsetof(cli_decoding, ep.decode)},
    {.kind = CLI_INCLUDE, .sub = cli_ransac_options, .offset = offsetof(cli_decoding, ep.ransac)},
    {.name = "--official-decoding", .kind = CLI_FLAG, .offset = offsetof(cli_decoding, official),
     .help = "Ignore the decoding settings the model file recommends (see inspect): every "
             "decoding and RANSAC setting not given as an option takes the official default "
             "(corner cells, mask filter auto, 2 px, 150 iterations, confidence 0.99). Without "
             "it, each setting not given comes from the model when it has one."},
    {.kind = CLI_END}};
/* clang-format on */

void cli_decoding_init(cli_decoding *d)
{
    ckp_estimate_params_init(&d->ep);
    d->official = 0;
}

/* clang-format off */
const cli_option cli_model_options[] = {
    {.name = "--weights", .kind = CLI_STRING, .metavar = "M.ckpw", .flags = CLI_REQUIRED,
     .offset = offsetof(cli_model_arg, weights), .help = "The weight file."},
    {.name = "--obj-id", .kind = CLI_INT, .metavar = "N", .lo = 1, .hi = INT32_MAX,
     .def = "the only object of a single-object file", .offset = offsetof(cli_model_arg, obj_id),
     .help = "The object (BOP obj_id) to run; required when the file holds several objects."},
    {.kind = CLI_END}};
/* clang-format on */

/* clang-format off */
const cli_option cli_program_cache_option[] = {
    {.name = "--program-cache", .kind = CLI_STRING, .metavar = "DIR",
     .help = "An existing directory, writable by this user only, where the compiled OpenCL "
             "program is kept (one ckp-program-<hash>.bin per library, kernel sources, build "
             "options, device and driver): a run on the same device loads it instead of "
             "compiling. `checkerpose warmup` writes it after its warm-up pass; on PoCL it then "
             "holds the generated code of every kernel too. When the program was not loaded from "
             "DIR, one warm-up pass (ckp_session_warmup) writes it."},
        {.kind = CLI_END}};
/* clang-format on */

ckp_status cli_context_create(const char *program_cache, const char *build_options, uint32_t flags,
                              ckp_context **out)
{
    ckp_context_params cp;
    ckp_context_params_init(&cp);
    cp.flags = flags;
    cp.program_cache_dir = program_cache;
    cp.extra_build_options = build_options;
    return ckp_context_create(&cp, out);
}

ckp_status cli_fill_program_cache(ckp_context *ctx, ckp_session *s, const char *program_cache)
{
    if (!program_cache || ckp_context_program_from_cache(ctx)) return CKP_OK;
    return ckp_session_warmup(s);
}

static const char *choice_name(const cli_choice *choices, int32_t v)
{
    for (const cli_choice *c = choices; c->name; ++c)
        if (c->value == v) return c->name;
    return "?";
}

const char *cli_mask_filter_name(int32_t f)
{
    return choice_name(k_mask_filters, f);
}

const char *cli_cell_name(int32_t cell_centre)
{
    return choice_name(k_cells, cell_centre);
}

int32_t cli_object_slot(const char *cmd, const char *path, const ckp_model_config *cfg,
                        int32_t obj_id)
{
    char ids[CKP_MAX_OBJECTS * 12 + 1] = "";
    size_t o = 0;
    for (uint32_t i = 0; i < cfg->n_objects && i < CKP_MAX_OBJECTS; ++i) {
        if (obj_id >= 0 && cfg->obj_ids[i] == obj_id) return (int32_t)i;
        o += (size_t)snprintf(ids + o, sizeof ids - o, "%s%d", i ? ", " : "", (int)cfg->obj_ids[i]);
    }
    if (obj_id < 0 && cfg->n_objects == 1) return 0;
    if (obj_id < 0)
        fprintf(stderr, "checkerpose %s: %s holds %u objects (ids %s): name one with --obj-id\n",
                cmd, cli_quote(path), cfg->n_objects, ids);
    else
        fprintf(stderr, "checkerpose %s: %s has no object id %d (its ids: %s)\n", cmd,
                cli_quote(path), (int)obj_id, ids);
    return -1;
}

void cli_decoding_resolve(const ckp_model *m, int32_t obj_index, const cli_decoding *cmdline,
                          ckp_estimate_params *out, char *report, size_t cap)
{
    ckp_estimate_params mp;
    uint32_t set = 0;
    if (cmdline->official ||
        ckp_estimate_params_init_for_model(m, obj_index, &mp, &set) != CKP_OK) {
        ckp_estimate_params_init(&mp);
        set = 0;
    }
    *out = cmdline->ep; /* the options given, the init defaults elsewhere */
    const int given[5] = {cli_option_given("--cell-centre") || cli_option_given("--cell"),
                          cli_option_given("--mask-filter"), cli_option_given("--ransac-px"),
                          cli_option_given("--ransac-iters"),
                          cli_option_given("--ransac-confidence")};
    static const uint32_t bits[5] = {CKP_DECODE_SET_CELL_MODE, CKP_DECODE_SET_MASK_FILTER,
                                     CKP_DECODE_SET_RANSAC_PX, CKP_DECODE_SET_RANSAC_ITERATIONS,
                                     CKP_DECODE_SET_RANSAC_CONFIDENCE};
    if (!given[0]) out->decode.cell_centre = mp.decode.cell_centre;
    if (!given[1]) out->decode.mask_filter = mp.decode.mask_filter;
    if (!given[2]) out->ransac.reproj_threshold_px = mp.ransac.reproj_threshold_px;
    if (!given[3]) out->ransac.max_iterations = mp.ransac.max_iterations;
    if (!given[4]) out->ransac.confidence = mp.ransac.confidence;
    const char *from[5];
    for (int i = 0; i < 5; ++i)
        from[i] = given[i] ? "flag" : (set & bits[i]) ? "model" : "official default";
    snprintf(report, cap,
             "cell %s (%s), mask filter %s (%s), RANSAC %.9g px (%s), %d iterations (%s), "
             "confidence %.9g (%s)",
             cli_cell_name(out->decode.cell_centre), from[0],
             cli_mask_filter_name(out->decode.mask_filter), from[1],
             out->ransac.reproj_threshold_px, from[2], (int)out->ransac.max_iterations, from[3],
             out->ransac.confidence, from[4]);
    if (cli_option_given("--ransac-sampler")) { /* the official uniform one otherwise */
        const size_t at = strlen(report);
        snprintf(report + at, cap > at ? cap - at : 0, ", sampler %s (flag)",
                 choice_name(k_samplers, out->ransac.sampler));
    }
}

/* The per-keypoint outputs as parallel lists (index = keypoint): the decoded point (null when
 * decoding dropped it), RANSAC inlier flag and the confidence of its code bits. */
void cli_print_keypoints_json(FILE *f, int32_t n, const double *uv, const uint8_t *valid,
                              const uint8_t *inl, const double *conf)
{
    fprintf(f, ",\n \"keypoints\": {\"uv_px\": [");
    for (int32_t i = 0; i < n; ++i) {
        if (valid[i])
            fprintf(f, "%s[%.9g, %.9g]", i ? ", " : "", uv[2 * i], uv[2 * i + 1]);
        else
            fprintf(f, "%snull", i ? ", " : "");
    }
    fprintf(f, "],\n  \"inlier\": [");
    for (int32_t i = 0; i < n; ++i)
        fprintf(f, "%s%d", i ? ", " : "", inl[i] ? 1 : 0);
    fprintf(f, "],\n  \"confidence\": [");
    for (int32_t i = 0; i < n; ++i)
        fprintf(f, "%s%.6g", i ? ", " : "", conf[i]);
    fprintf(f, "]}");
}

double cli_now_ms(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec * 1e3 + (double)t.tv_nsec * 1e-6;
}

int cli_fail(ckp_status st)
{
    fprintf(stderr, "checkerpose: %s: %s\n", ckp_status_name(st), ckp_last_error_message());
    return 1;
}

void cli_print_json_string(FILE *f, const char *s)
{
    fputc('"', f);
    for (; *s; ++s) {
        const unsigned char c = (unsigned char)*s;
        if (c == '"' || c == '\\')
            fprintf(f, "\\%c", c);
        else if (c < 0x20 || c >= 0x7f)
            fprintf(f, "\\u%04x", c);
        else
            fputc(c, f);
    }
    fputc('"', f);
}

/* ==== inspect ==================================================================================
 */

static const char *dtype_str(ckp_dtype d)
{
    return d == CKP_DTYPE_F32   ? "F32"
           : d == CKP_DTYPE_F16 ? "F16"
           : d == CKP_DTYPE_I32 ? "I32"
                                : "?";
}

static void hex32(char *out, const uint8_t *b)
{
    for (int i = 0; i < 32; ++i)
        sprintf(out + 2 * i, "%02x", b[i]);
}

/* config.objects of `inspect --json` (FORMAT.md §4.1; the keys of the Python inspector). */
static void print_json_objects(const ckp_weights *w, uint32_t n_objects)
{
    printf(", \"objects\": [");
    for (uint32_t i = 0; i < n_objects; ++i) {
        ckp_object_info o;
        ckp_weights_object(w, (int32_t)i, &o);
        printf("%s{\"name\": ", i ? ", " : "");
        cli_print_json_string(stdout, o.name);
        printf(", \"decode\": {");
        const char *sep = "";
        if (o.decode_set & CKP_DECODE_SET_CELL_MODE) {
            printf("\"cell_mode\": \"%s\"", cli_cell_name(o.cell_centre));
            sep = ", ";
        }
        if (o.decode_set & CKP_DECODE_SET_MASK_FILTER) {
            printf("%s\"mask_filter\": \"%s\"", sep, cli_mask_filter_name(o.mask_filter));
            sep = ", ";
        }
        if (o.decode_set & CKP_DECODE_SET_RANSAC_PX) {
            printf("%s\"ransac_px\": %.17g", sep, o.ransac_px);
            sep = ", ";
        }
        if (o.decode_set & CKP_DECODE_SET_RANSAC_ITERATIONS) {
            printf("%s\"ransac_iterations\": %d", sep, o.ransac_iterations);
            sep = ", ";
        }
        if (o.decode_set & CKP_DECODE_SET_RANSAC_CONFIDENCE)
            printf("%s\"ransac_confidence\": %.17g", sep, o.ransac_confidence);
        printf("}, \"symmetries_discrete\": [");
        for (int32_t k = 0; k < o.n_sym_discrete; ++k)
            for (int j = 0; j < 16; ++j)
                printf("%s%.9g%s",
                       j   ? ", "
                       : k ? ", ["
                           : "[",
                       (double)o.sym_discrete[k][j], j == 15 ? "]" : "");
        printf("], \"symmetries_continuous\": [");
        for (int32_t k = 0; k < o.n_sym_continuous; ++k) {
            const float *v = o.sym_continuous[k];
            printf("%s{\"axis\": [%.9g, %.9g, %.9g], \"offset\": [%.9g, %.9g, %.9g]}",
                   k ? ", " : "", (double)v[0], (double)v[1], (double)v[2], (double)v[3],
                   (double)v[4], (double)v[5]);
        }
        printf("]}");
    }
    printf("]");
}

/* The object lines of plain `inspect`: name, symmetries, recommended decoding. */
static void print_text_objects(const ckp_weights *w, uint32_t n_objects)
{
    for (uint32_t i = 0; i < n_objects; ++i) {
        ckp_object_info o;
        ckp_weights_object(w, (int32_t)i, &o);
        printf("object %-4u : id %d, name %s%s%s, symmetries: %d discrete, %d continuous", i,
               o.obj_id, o.name[0] ? "\"" : "", o.name[0] ? o.name : "(none)",
               o.name[0] ? "\"" : "", o.n_sym_discrete, o.n_sym_continuous);
        for (int32_t k = 0; k < o.n_sym_continuous; ++k)
            printf(" (axis %.4g %.4g %.4g)", (double)o.sym_continuous[k][0],
                   (double)o.sym_continuous[k][1], (double)o.sym_continuous[k][2]);
        printf("\n  decoding  : %s", o.decode_set ? "" : "official defaults (none recommended)");
        if (o.decode_set & CKP_DECODE_SET_CELL_MODE)
            printf("cell %s; ", cli_cell_name(o.cell_centre));
        if (o.decode_set & CKP_DECODE_SET_MASK_FILTER)
            printf("mask filter %s; ", cli_mask_filter_name(o.mask_filter));
        if (o.decode_set & CKP_DECODE_SET_RANSAC_PX) printf("RANSAC %.9g px; ", o.ransac_px);
        if (o.decode_set & CKP_DECODE_SET_RANSAC_ITERATIONS)
            printf("%d iterations; ", o.ransac_iterations);
        if (o.decode_set & CKP_DECODE_SET_RANSAC_CONFIDENCE)
            printf("confidence %.9g; ", o.ransac_confidence);
        if (o.decode_set && o.decode_set != CKP_DECODE_SET_ALL) printf("the rest official");
        printf("\n");
    }
}

static void print_json(const ckp_weights *w, const ckp_file_header *hp, const ckp_model_config *cp,
                       const char *sha)
{
    const ckp_file_header h = *hp;
    const ckp_model_config c = *cp;
    printf("{\"header\": {\"version_major\": %u, \"version_minor\": %u, \"header_size\": %u, "
           "\"alignment\": %u, "
           "\"file_size\": %llu, \"n_tensors\": %u, \"flags\": %u, \"dir_offset\": %llu, "
           "\"dir_size\": %llu, "
           "\"config_offset\": %llu, \"config_size\": %llu, \"data_offset\": %llu, \"data_size\": "
           "%llu, "
           "\"meta_crc32c\": %u, \"header_crc32c\": %u},\n",
           h.version_major, h.version_minor, h.header_size, h.alignment,
           (unsigned long long)h.file_size, h.n_tensors, h.flags, (unsigned long long)h.dir_offset,
           (unsigned long long)h.dir_size, (unsigned long long)h.config_offset,
           (unsigned long long)h.config_size, (unsigned long long)h.data_offset,
           (unsigned long long)h.data_size, h.meta_crc32c, h.header_crc32c);
    printf(" \"config\": {\"config_size\": %u, \"arch\": %u, \"backbone\": \"%s\", "
           "\"backbone_width\": %u, "
           "\"n_keypoints\": %u, \"graph_k\": %u, \"init_bits\": %u, \"code_bits\": %u, "
           "\"local_k\": %u, "
           "\"num_filters\": %u, \"init_gnn_layers\": %u, \"refine_gnn_layers\": %u, "
           "\"query_dims\": [%u, %u, %u], "
           "\"input_size\": %u, \"channel_order\": \"%s\", \"n_objects\": %u, \"flags\": %u, "
           "\"edge_slope\": %.9g, "
           "\"mlp_slope\": %.9g, \"padding_ratio\": %.9g, \"mean\": [%.9g, %.9g, %.9g], \"std\": "
           "[%.9g, %.9g, %.9g], "
           "\"obj_ids\": [",
           c.config_size, c.arch, ckp_backbone_name(c.backbone), c.backbone_width, c.n_keypoints,
           c.graph_k, c.init_bits, c.code_bits, c.local_k, c.num_filters, c.init_gnn_layers,
           c.refine_gnn_layers, c.query_dims[0], c.query_dims[1], c.query_dims[2], c.input_size,
           c.channel_order ? "BGR" : "RGB", c.n_objects, c.flags, (double)c.edge_slope,
           (double)c.mlp_slope, (double)c.padding_ratio, (double)c.mean[0], (double)c.mean[1],
           (double)c.mean[2], (double)c.std[0], (double)c.std[1], (double)c.std[2]);
    for (uint32_t i = 0; i < c.n_objects; ++i)
        printf(i ? ", %d" : "%d", c.obj_ids[i]);
    printf("], \"diameter_mm\": [");
    for (uint32_t i = 0; i < c.n_objects; ++i)
        printf(i ? ", %.9g" : "%.9g", (double)c.diameter_mm[i]);
    printf("], \"self_occlusion\": [");
    for (uint32_t i = 0; i < c.n_objects; ++i)
        printf("%s[%.9g, %.9g, %.9g]", i ? ", " : "", (double)c.self_occlusion[i][0],
               (double)c.self_occlusion[i][1], (double)c.self_occlusion[i][2]);
    printf("], \"converter_version\": ");
    cli_print_json_string(stdout, c.converter_version);
    printf(", \"torch_version\": ");
    cli_print_json_string(stdout, c.torch_version);
    printf(", \"source_sha256\": \"%s\"", sha);
    print_json_objects(w, c.n_objects);
    printf("},\n \"tensors\": [\n");
    for (int32_t i = 0; i < ckp_weights_tensor_count(w); ++i) {
        ckp_tensor_info t;
        ckp_weights_tensor(w, i, &t);
        printf("  {\"name\": \"%s\", \"dtype\": \"%s\", \"shape\": [", t.name, dtype_str(t.dtype));
        for (int32_t d = 0; d < t.ndim; ++d)
            printf(d ? ", %llu" : "%llu", (unsigned long long)t.dims[d]);
        printf("], \"offset\": %llu, \"nbytes\": %llu, \"crc32c\": %u}%s\n",
               (unsigned long long)t.offset, (unsigned long long)t.nbytes, t.crc32c,
               i + 1 < ckp_weights_tensor_count(w) ? "," : "");
    }
    printf(" ]}\n");
}

static void print_text(const ckp_weights *w, const ckp_file_header *hp, const ckp_model_config *cp,
                       const char *sha)
{
    const ckp_file_header h = *hp;
    const ckp_model_config c = *cp;
    printf("format      : .ckpw v%u.%u, alignment %u, %llu bytes, %u tensors\n", h.version_major,
           h.version_minor, h.alignment, (unsigned long long)h.file_size, h.n_tensors);
    printf("sections    : directory @%llu (+%llu), config @%llu (+%llu), data @%llu (+%llu)\n",
           (unsigned long long)h.dir_offset, (unsigned long long)h.dir_size,
           (unsigned long long)h.config_offset, (unsigned long long)h.config_size,
           (unsigned long long)h.data_offset, (unsigned long long)h.data_size);
    printf("crc32c      : header 0x%08x, directory+config 0x%08x\n", h.header_crc32c,
           h.meta_crc32c);
    printf(
        "network     : CheckerPose (arch %u), backbone %s (backbone_width %u%s), input %ux%u %s\n",
        c.arch, ckp_backbone_name(c.backbone), c.backbone_width,
        c.backbone_width ? "" : ": official", c.input_size, c.input_size,
        c.channel_order ? "BGR" : "RGB");
    printf("keypoints   : %u per object, %u object(s), k-NN k=%u\n", c.n_keypoints, c.n_objects,
           c.graph_k);
    printf("codes       : %u init bits + %u refinement stages = %u bits/axis (grid %u)\n",
           c.init_bits, c.code_bits - c.init_bits, c.code_bits, 1u << c.code_bits);
    printf("layers      : filters %u, GNN layers init %u / refine %u, query dims %u/%u/%u, local_k "
           "%u\n",
           c.num_filters, c.init_gnn_layers, c.refine_gnn_layers, c.query_dims[0], c.query_dims[1],
           c.query_dims[2], c.local_k);
    printf("slopes      : EdgeConv %.9g, MLP %.9g; padding ratio %.9g\n", (double)c.edge_slope,
           (double)c.mlp_slope, (double)c.padding_ratio);
    printf("normalise   : mean %.9g %.9g %.9g, std %.9g %.9g %.9g\n", (double)c.mean[0],
           (double)c.mean[1], (double)c.mean[2], (double)c.std[0], (double)c.std[1],
           (double)c.std[2]);
    printf("objects     :");
    for (uint32_t i = 0; i < c.n_objects; ++i)
        printf(" id %d (diameter %.9g mm)", c.obj_ids[i], (double)c.diameter_mm[i]);
    printf("\nself-occl.  :");
    for (uint32_t i = 0; i < c.n_objects; ++i) {
        const float *r = c.self_occlusion[i];
        const int auto_visible =
            ckp_resolve_mask_filter(&c, (int32_t)i, CKP_MASK_AUTO) == CKP_MASK_VISIBLE;
        if (r[0] == 0.f && r[1] == 0.f && r[2] == 0.f)
            printf(" id %d not computed", c.obj_ids[i]);
        else
            printf(" id %d r_so(0.2/0.3/0.4) %.4g/%.4g/%.4g", c.obj_ids[i], (double)r[0],
                   (double)r[1], (double)r[2]);
        printf(" (auto mask filter: %s)%s", auto_visible ? "visible" : "none",
               i + 1 < c.n_objects ? ";" : "");
    }
    printf("\nprovenance  : converter %s, torch %s, source sha256 %s\n", c.converter_version,
           c.torch_version, sha);
    print_text_objects(w, c.n_objects);
    printf("%-64s %-4s %-22s %12s %12s %10s\n", "tensor", "type", "shape", "offset", "bytes",
           "crc32c");
    for (int32_t i = 0; i < ckp_weights_tensor_count(w); ++i) {
        ckp_tensor_info t;
        ckp_weights_tensor(w, i, &t);
        char shape[96];
        size_t o = 0;
        for (int32_t d = 0; d < t.ndim; ++d)
            o += (size_t)snprintf(shape + o, sizeof shape - o, d ? "x%llu" : "%llu",
                                  (unsigned long long)t.dims[d]);
        printf("%-64s %-4s %-22s %12llu %12llu 0x%08x\n", t.name, dtype_str(t.dtype), shape,
               (unsigned long long)t.offset, (unsigned long long)t.nbytes, t.crc32c);
    }
}

typedef struct inspect_args {
    int32_t json;
    const char *path;
} inspect_args;

/* clang-format off */
static const cli_option k_inspect_options[] = {
    {.name = "--json", .kind = CLI_FLAG, .offset = offsetof(inspect_args, json),
     .help = "Print the same as one JSON document (the keys of `python -m checkerpose_weights "
             "inspect --json`)."},
    {.kind = CLI_END}};
/* clang-format on */

static int run_inspect(void *args)
{
    const inspect_args *a = (const inspect_args *)args;
    ckp_weights *w = NULL;
    ckp_status st = ckp_weights_open_file(a->path, CKP_LOAD_CHECK_FINITE, &w);
    if (st != CKP_OK) return cli_fail(st);
    /* Both views print the same fields: read them once. */
    ckp_file_header h;
    ckp_model_config c;
    ckp_weights_header(w, &h);
    ckp_weights_config(w, &c);
    char sha[65];
    hex32(sha, c.source_sha256);
    (a->json ? print_json : print_text)(w, &h, &c, sha);
    ckp_weights_free(w);
    return 0;
}

/* clang-format off */
const cli_command cli_cmd_inspect = {
    .name = "inspect", .summary = "header, config and tensor table of a weight file",
    .options = k_inspect_options, .operand = "M.ckpw", .operand_help = "The weight file.",
    .operand_offset = offsetof(inspect_args, path), .args_size = sizeof(inspect_args),
    .run = run_inspect,
    .description = "Reads a .ckpw weight file, checks it (checksums, every value finite) and "
                   "prints its header, model config (network, keypoints, objects, "
                   "self-occlusion and the mask filter auto gives each object, provenance) and "
                   "tensor table.",
};
/* clang-format on */

/* ==== load =====================================================================================
 */

typedef struct load_args {
    ckp_context_params cp;
    int32_t cpu, gpu;
    const char *path;
} load_args;

/* clang-format off */
static const cli_option k_load_options[] = {
    {.name = "--platform-index", .kind = CLI_INT, .metavar = "P", .lo = -1, .hi = 1000,
     .offset = offsetof(load_args, cp.platform_index),
     .help = "The OpenCL platform, by its index in the platform list; -1: the automatic choice."},
    {.name = "--device-index", .kind = CLI_INT, .metavar = "D", .lo = -1, .hi = 1000,
     .offset = offsetof(load_args, cp.device_index),
     .help = "The device, by its index among the platform's devices of the allowed kinds (see "
             "--cpu, --gpu); -1: the automatic choice (a GPU first, then a CPU)."},
    {.name = "--cpu", .kind = CLI_FLAG, .offset = offsetof(load_args, cpu),
     .help = "Allow CPU devices only."},
    {.name = "--gpu", .kind = CLI_FLAG, .offset = offsetof(load_args, gpu),
     .help = "Allow GPU devices only."},
    {.kind = CLI_END}};
/* clang-format on */

static void init_load(void *args)
{
    ckp_context_params_init(&((load_args *)args)->cp);
}

static int run_load(void *args)
{
    load_args *a = (load_args *)args;
    if (a->cpu && a->gpu) return cli_usage_error("load", "--cpu and --gpu exclude each other");
    if (a->cpu) a->cp.device_types = CKP_DEVICE_CPU;
    if (a->gpu) a->cp.device_types = CKP_DEVICE_GPU;
    ckp_context *ctx = NULL;
    ckp_model *m = NULL;
    ckp_status st = ckp_context_create(&a->cp, &ctx);
    if (st == CKP_OK) st = ckp_model_load_file(ctx, a->path, CKP_LOAD_CHECK_FINITE, &m);
    if (st != CKP_OK) {
        int rc = cli_fail(st);
        ckp_context_free(ctx);
        return rc;
    }
    char dev[300];
    ckp_context_device_name(ctx, dev, sizeof dev);
    ckp_model_config c;
    ckp_model_get_config(m, &c);
    printf("device      : %s\n", dev);
    printf("model       : %s, %u keypoints x %u object(s), %.1f MiB of weights on the device\n",
           ckp_backbone_name(c.backbone), c.n_keypoints, c.n_objects,
           (double)ckp_model_device_bytes(m) / 1048576.0);
    size_t act = 0, act_lb = 0;
    ckp_model_activation_bytes(m, &act, &act_lb);
    printf("activations : %.1f MiB per session (planned; lower bound %.1f MiB)\n",
           (double)act / 1048576.0, (double)act_lb / 1048576.0);
    int32_t knn_diff = -1;
    st = ckp_model_knn_check(m, &knn_diff);
    if (st != CKP_OK) {
        int rc = cli_fail(st);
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

/* clang-format off */
const cli_command cli_cmd_load = {
    .name = "load",
    .summary = "validate a weight file, create an OpenCL context and upload the model",
    .options = k_load_options, .operand = "M.ckpw", .operand_help = "The weight file.",
    .operand_offset = offsetof(load_args, path), .args_size = sizeof(load_args), .init = init_load,
    .run = run_load,
    .description = "Creates an OpenCL context on the chosen device, uploads the model and "
                   "checks its k-NN graph (the FLANN neighbour sets against the stored torch "
                   "top-k sets).",
};
/* clang-format on */

/* ==== network: predict and bench ===============================================================
 */

typedef struct net_args {
    cli_model_arg model;
    const char *input, *out_dir;
    const char *build_options; /* appended to the OpenCL build options (tuning overrides) */
    const char *program_cache; /* ckp_context_params.program_cache_dir */
    int32_t runs;
    int32_t batch;   /* bench --batch: RoIs per batched pass (0: none) */
    const char *cmd; /* "predict" or "bench", for messages */
} net_args;

/* clang-format off */
static const cli_option k_net_options[] = {
    {.kind = CLI_INCLUDE, .sub = cli_model_options, .offset = offsetof(net_args, model)},
    {.name = "--build-options", .kind = CLI_STRING, .metavar = "S",
     .offset = offsetof(net_args, build_options),
     .help = "Appended to the OpenCL kernel build options: -D overrides of the tuning values, "
             "e.g. '-DCKP_WINO=0' (direct 3x3 convolutions instead of Winograd) or "
             "'-DCKP_CONV_PX=4'."},
    {.kind = CLI_INCLUDE, .sub = cli_program_cache_option,
     .offset = offsetof(net_args, program_cache)},
    {.kind = CLI_END}};
/* clang-format on */

static void init_net(void *args)
{
    net_args *a = (net_args *)args;
    a->model.obj_id = -1;
    a->runs = 10;
}

static void init_predict(void *args)
{
    init_net(args);
    ((net_args *)args)->cmd = "predict";
}

static void init_bench(void *args)
{
    init_net(args);
    ((net_args *)args)->cmd = "bench";
}

static void init_warmup(void *args)
{
    init_net(args);
    ((net_args *)args)->cmd = "warmup";
}

typedef struct net_env {
    ckp_context *ctx;
    ckp_model *model;
    ckp_session *sess;
    ckp_model_config cfg;
    int32_t obj_index;
    double context_ms, model_ms, session_ms; /* how long each step of net_open took */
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
    const double t0 = cli_now_ms();
    ckp_status st = cli_context_create(a->program_cache, a->build_options, 0, &e->ctx);
    const double t1 = cli_now_ms();
    if (st == CKP_OK)
        st = ckp_model_load_file(e->ctx, a->model.weights, CKP_LOAD_CHECK_FINITE, &e->model);
    const double t2 = cli_now_ms();
    if (st == CKP_OK) st = ckp_model_get_config(e->model, &e->cfg);
    if (st == CKP_OK) st = ckp_session_create(e->model, &e->sess);
    e->context_ms = t1 - t0, e->model_ms = t2 - t1, e->session_ms = cli_now_ms() - t2;
    if (st != CKP_OK) {
        int rc = cli_fail(st);
        net_close(e);
        return rc;
    }
    e->obj_index = cli_object_slot(a->cmd, a->model.weights, &e->cfg, a->model.obj_id);
    if (e->obj_index < 0) {
        net_close(e);
        return 1;
    }
    return 0;
}

static float *read_tensor(const char *path, size_t n)
{
    char *x = NULL, err[512]; /* doc/bad-inputs.md F1–F3 */
    size_t len = 0;
    if (!cli_read_file(path, n * sizeof(float) + 1, &x, &len, err, sizeof err)) {
        fprintf(stderr, "checkerpose: %s\n", err);
        if (!strstr(err, "larger than")) return NULL;
    } else if (len == n * sizeof(float)) {
        return (float *)(void *)x;
    }
    fprintf(stderr, "checkerpose: '%s' must hold exactly %zu little-endian float32 values\n", path,
            n);
    free(x);
    return NULL;
}

static const char *const k_predict_files[8] = {"input.f32",    "roi_logits.f32", "x_logits.f32",
                                               "y_logits.f32", "seg_logits.f32", "x_id.i32",
                                               "y_id.i32",     "index.json"};

/* F8: predict's outputs must not be its inputs (checked before any work). */
static int predict_aliases(const net_args *a)
{
    cli_file_arg f[10] = {{"--weights", a->model.weights, 0}, {"--input-tensor", a->input, 0}};
    char path[8][4096], err[8448];
    for (int k = 0; k < 8; ++k) {
        snprintf(path[k], sizeof path[k], "%s/%s", a->out_dir, k_predict_files[k]);
        f[2 + k] = (cli_file_arg){"--out", path[k], 1};
    }
    if (!cli_find_alias(f, 10, NULL, NULL, err, sizeof err)) return 0;
    return cli_usage_error("predict", "%s", err);
}

/* mkdir -p for predict --out: creates dir and its missing parents (mode 0777 & ~umask); 0, with
 * a message, when that fails or dir exists and is not a directory. */
static int make_dirs(const char *dir)
{
    struct stat sb;
    if (stat(dir, &sb) == 0 && !S_ISDIR(sb.st_mode)) {
        fprintf(stderr, "checkerpose predict: --out: %s exists and is not a directory\n",
                cli_quote(dir));
        return 0;
    }
    char *p = strdup(dir);
    if (!p) {
        fprintf(stderr, "checkerpose: out of memory\n");
        return 0;
    }
    for (char *s = p;; ++s) {
        if ((*s == '/' && s > p) || !*s) {
            const char c = *s;
            *s = '\0';
            if (mkdir(p, 0777) != 0 && errno != EEXIST) {
                fprintf(stderr, "checkerpose predict: --out: cannot create the directory %s: %s\n",
                        cli_quote(p), strerror(errno));
                free(p);
                return 0;
            }
            *s = c;
            if (!c) break;
        }
    }
    free(p);
    if (stat(dir, &sb) != 0 || !S_ISDIR(sb.st_mode)) {
        fprintf(stderr, "checkerpose predict: --out: %s exists and is not a directory\n",
                cli_quote(dir));
        return 0;
    }
    return 1;
}

static int run_predict(void *args)
{
    const net_args *a = (const net_args *)args;
    const char *d = a->out_dir;
    if (predict_aliases(a)) return 2;
    net_env e;
    int rc = net_open(a, &e);
    if (rc) return rc;
    const size_t S = e.cfg.input_size, N = e.cfg.n_keypoints, B = e.cfg.code_bits,
                 G = (size_t)1 << B;
    float *x = read_tensor(a->input, 3 * S * S);
    if (x && !make_dirs(a->out_dir)) free(x), x = NULL;
    float *roi = malloc(N * 4), *xl = malloc(B * N * 4), *yl = malloc(B * N * 4),
          *seg = malloc(2 * G * G * 4);
    int32_t *xi = malloc(N * 4), *yi = malloc(N * 4);
    rc = 1;
    if (x && roi && xl && yl && seg && xi && yi) {
        ckp_net_outputs o = {roi, xl, yl, seg, xi, yi};
        ckp_status st = ckp_session_run_tensor(e.sess, x, e.obj_index, &o);
        if (st != CKP_OK) {
            rc = cli_fail(st);
        } else {
            /* F5–F6: every output goes to a temporary file first, all are flushed and checked,
             * and only then renamed one by one, so a failed write leaves the directory as it was */
            const void *data[7] = {x, roi, xl, yl, seg, xi, yi};
            const size_t bytes[7] = {3 * S * S * 4, N * 4, B * N * 4, B * N * 4,
                                     2 * G * G * 4, N * 4, N * 4};
            cli_output out[8];
            char path[4096], err[4352] = "";
            int ok = 1, n_open = 0;
            for (int k = 0; k < 8 && ok; ++k) {
                snprintf(path, sizeof path, "%s/%s", d, k_predict_files[k]);
                if (!(ok = cli_output_open(&out[k], path, err, sizeof err))) break;
                ++n_open;
                if (k < 7) ok = fwrite(data[k], 1, bytes[k], out[k].f) == bytes[k];
            }
            if (ok)
                ok = fprintf(
                         out[7].f,
                         "{\"outputs\": {\n"
                         "  \"input\": {\"file\": \"input.f32\", \"dtype\": \"float32\", "
                         "\"shape\": [3, "
                         "%zu, %zu]},\n"
                         "  \"roi_logits\": {\"file\": \"roi_logits.f32\", \"dtype\": \"float32\", "
                         "\"shape\": [%zu]},\n"
                         "  \"x_logits\": {\"file\": \"x_logits.f32\", \"dtype\": \"float32\", "
                         "\"shape\": [%zu, %zu]},\n"
                         "  \"y_logits\": {\"file\": \"y_logits.f32\", \"dtype\": \"float32\", "
                         "\"shape\": [%zu, %zu]},\n"
                         "  \"seg_logits\": {\"file\": \"seg_logits.f32\", \"dtype\": \"float32\", "
                         "\"shape\": [2, %zu, %zu]},\n"
                         "  \"x_id\": {\"file\": \"x_id.i32\", \"dtype\": \"int32\", \"shape\": "
                         "[%zu]},\n"
                         "  \"y_id\": {\"file\": \"y_id.i32\", \"dtype\": \"int32\", \"shape\": "
                         "[%zu]}\n"
                         "}}\n",
                         S, S, N, B, N, B, N, G, G, N, N) > 0;
            for (int k = 0; k < n_open && ok; ++k) /* ENOSPC shows here, before any rename */
                if (fflush(out[k].f) != 0 || ferror(out[k].f)) {
                    snprintf(err, sizeof err, "cannot write '%s/%s'", d, k_predict_files[k]);
                    ok = 0;
                }
            for (int k = 0; k < n_open; ++k)
                if (!cli_output_close(&out[k], ok, err, sizeof err)) ok = 0;
            if (!ok) {
                fprintf(stderr, "checkerpose predict: %s\n",
                        err[0] ? err : "cannot write the outputs");
            } else {
                rc = 0;
                printf("wrote %s (%zu keypoints, object slot %d)\n", path, N, e.obj_index);
            }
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

/* bench --batch n: per-RoI time of one batched pass of n RoIs (ckp_session_run_tensors) against
 * n single-RoI passes, alternated `runs` times after one warm-up of each; prints the medians and
 * the median of the per-round ratios. x: one input, perturbed per RoI. */
static int bench_batch(const net_env *e, const float *x, int32_t n, int runs)
{
    const size_t nin = 3 * (size_t)e->cfg.input_size * e->cfg.input_size;
    ckp_session *bs = NULL;
    ckp_status st = ckp_session_create_batched(e->model, n, &bs);
    if (st != CKP_OK) return cli_fail(st);
    float *xb = (float *)malloc(sizeof(float) * nin * (size_t)n);
    double *t = (double *)malloc(sizeof(double) * 3 * (size_t)runs);
    if (!xb || !t) {
        free(xb), free(t);
        ckp_session_free(bs);
        fprintf(stderr, "checkerpose: out of memory\n");
        return 1;
    }
    for (int32_t j = 0; j < n; ++j)
        for (size_t i = 0; i < nin; ++i)
            xb[(size_t)j * nin + i] = x[(i + 7919u * (size_t)j) % nin];
    ckp_net_outputs none = {0};
    double *tb = t, *ts = t + runs, *ratio = t + 2 * runs;
    st = ckp_session_run_tensors(bs, xb, n, e->obj_index, &none);
    for (int32_t j = 0; st == CKP_OK && j < n; ++j)
        st = ckp_session_run_tensor(e->sess, xb + (size_t)j * nin, e->obj_index, &none);
    for (int r = 0; st == CKP_OK && r < runs; ++r) {
        double t0 = cli_now_ms();
        st = ckp_session_run_tensors(bs, xb, n, e->obj_index, &none);
        tb[r] = (cli_now_ms() - t0) / n;
        t0 = cli_now_ms();
        for (int32_t j = 0; st == CKP_OK && j < n; ++j)
            st = ckp_session_run_tensor(e->sess, xb + (size_t)j * nin, e->obj_index, &none);
        ts[r] = (cli_now_ms() - t0) / n;
        ratio[r] = tb[r] / ts[r];
    }
    int rc = 0;
    if (st != CKP_OK) {
        rc = cli_fail(st);
    } else {
        qsort(tb, (size_t)runs, sizeof *tb, cmp_double);
        qsort(ts, (size_t)runs, sizeof *ts, cmp_double);
        qsort(ratio, (size_t)runs, sizeof *ratio, cmp_double);
        printf("batch of %d: per RoI %.2f ms batched, %.2f ms in single passes; batched / single "
               "%.3f (median of %d alternated rounds); activations %.1f MiB\n",
               (int)n, tb[runs / 2], ts[runs / 2], ratio[runs / 2], runs,
               (double)ckp_session_device_bytes(bs) / 1048576.0);
    }
    free(xb), free(t);
    ckp_session_free(bs);
    return rc;
}

static int run_bench(void *args)
{
    const net_args *a = (const net_args *)args;
    net_env e;
    int rc = net_open(a, &e);
    if (rc) return rc;
    const size_t S = e.cfg.input_size;
    float *x = (float *)malloc(3 * S * S * sizeof(float));
    const int runs = a->runs;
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
        for (int g = 0; g < prof.n_groups; ++g)
            samples[(size_t)g * runs + r] = prof.group_ms[g];
        samples[(size_t)16 * runs + r] = prof.total_ms;
    }
    /* untimed forward passes: the real latency without stage barriers */
    double *plain = (double *)malloc(sizeof(double) * (size_t)runs);
    for (int r = 0; st == CKP_OK && plain && r < runs; ++r) {
        const double t0 = cli_now_ms();
        st = ckp_session_run_tensor(e.sess, x, e.obj_index, &none);
        plain[r] = cli_now_ms() - t0;
    }
    if (st != CKP_OK) {
        rc = cli_fail(st);
    } else {
        char dev[300];
        ckp_context_device_name(e.ctx, dev, sizeof dev);
        printf(
            "device: %s\nmodel: %s, input %ux%u, %u keypoints; median of %d runs after 1 warm-up\n",
            dev, ckp_backbone_name(e.cfg.backbone), e.cfg.input_size, e.cfg.input_size,
            e.cfg.n_keypoints, runs);
        printf("%-12s %10s %10s %10s\n", "stage", "median ms", "min ms", "max ms");
        for (int g = 0; g <= prof.n_groups; ++g) {
            int row = g < prof.n_groups ? g : 16;
            double *v = samples + (size_t)row * runs;
            if (g < prof.n_groups && v[0] == 0.0) continue;
            qsort(v, (size_t)runs, sizeof *v, cmp_double);
            printf("%-12s %10.2f %10.2f %10.2f\n",
                   g < prof.n_groups ? prof.group_name[g] : "total (sync)", v[runs / 2], v[0],
                   v[runs - 1]);
        }
        qsort(plain, (size_t)runs, sizeof *plain, cmp_double);
        printf("%-12s %10.2f %10.2f %10.2f\n", "forward", plain[runs / 2], plain[0],
               plain[runs - 1]);
        size_t act_lb = 0;
        ckp_model_activation_bytes(e.model, NULL, &act_lb);
        printf("device memory: weights %.1f MiB, activations %.1f MiB (lower bound %.1f MiB)\n",
               (double)ckp_model_device_bytes(e.model) / 1048576.0,
               (double)ckp_session_device_bytes(e.sess) / 1048576.0, (double)act_lb / 1048576.0);
        if (a->batch > 0) rc = bench_batch(&e, x, a->batch, runs);
    }
    free(plain), free(x), free(samples);
    net_close(&e);
    return rc;
}

/* clang-format off */
static const cli_option k_predict_options[] = {
    {.kind = CLI_INCLUDE, .sub = k_net_options},
    {.name = "--input-tensor", .kind = CLI_STRING, .metavar = "X.f32", .flags = CLI_REQUIRED,
     .offset = offsetof(net_args, input),
     .help = "The network input: 3 x S x S little-endian float32 values (channel-major; S, the "
             "channel order and the normalisation as `checkerpose inspect` shows them)."},
    {.name = "--out", .kind = CLI_STRING, .metavar = "DIR", .flags = CLI_REQUIRED,
     .offset = offsetof(net_args, out_dir),
     .help = "Directory for the outputs (created, with missing parents, when it does not "
             "exist): input.f32, roi_logits.f32, x_logits.f32, y_logits.f32, seg_logits.f32, "
             "x_id.i32, y_id.i32 and index.json (their dtypes and shapes)."},
    {.kind = CLI_END}};
/* clang-format on */

/* clang-format off */
const cli_command cli_cmd_predict = {
    .name = "predict", .summary = "raw network outputs for one input tensor",
    .options = k_predict_options, .args_size = sizeof(net_args), .init = init_predict,
    .run = run_predict,
    .description = "Runs the network on one prepared input tensor and writes its raw outputs "
                   "(logits and decoded code ids) as binary files, e.g. to compare them with "
                   "the PyTorch reference (`python -m checkerpose_weights compare`).",
};
/* clang-format on */

/* clang-format off */
static const cli_option k_bench_options[] = {
    {.kind = CLI_INCLUDE, .sub = k_net_options},
    {.name = "--runs", .kind = CLI_INT, .metavar = "N", .lo = 1, .hi = 1000,
     .offset = offsetof(net_args, runs),
     .help = "Timed forward passes (after one warm-up); the median, minimum and maximum are "
             "printed."},
    {.name = "--batch", .kind = CLI_INT, .metavar = "N", .lo = 1, .hi = CKP_MAX_BATCH,
     .offset = offsetof(net_args, batch),
     .help = "Also time batched passes of N RoIs (ckp_session_run_tensors) against N single "
             "passes, alternated --runs times: per-RoI milliseconds of each and their ratio."},
    {.kind = CLI_END}};
/* clang-format on */

/* clang-format off */
const cli_command cli_cmd_bench = {
    .name = "bench", .summary = "per-stage timing of the forward pass", .options = k_bench_options,
    .args_size = sizeof(net_args), .init = init_bench, .run = run_bench,
    .description = "Times the forward pass on a pseudo-random input: per stage (with a barrier "
                   "after each) and whole (without), and prints the device memory the model "
                   "and a session use.",
};
/* clang-format on */

/* The start-up of a process, step by step: context (program build, or its cache entry), model
 * upload, session, the warm-up pass (ckp_session_warmup) and then one more forward pass. */
static int run_warmup(void *args)
{
    const net_args *a = (const net_args *)args;
    net_env e;
    int rc = net_open(a, &e);
    if (rc) return rc;
    const double t0 = cli_now_ms();
    ckp_status st = ckp_session_warmup(e.sess);
    const double t1 = cli_now_ms();
    if (st == CKP_OK) st = ckp_session_warmup(e.sess); /* the same pass, warm */
    const double t2 = cli_now_ms();
    if (st != CKP_OK) {
        rc = cli_fail(st);
    } else {
        char dev[300];
        ckp_context_device_name(e.ctx, dev, sizeof dev);
        printf("device      : %s\n", dev);
        printf("program     : %s\n",
               ckp_context_program_from_cache(e.ctx) ? "loaded from the program cache"
               : a->program_cache
                   ? "built from source (written to the program cache after the warm-up)"
                   : "built from source (no --program-cache)");
        printf("context     : %9.1f ms\n", e.context_ms);
        printf("model load  : %9.1f ms\n", e.model_ms);
        printf("session     : %9.1f ms\n", e.session_ms);
        printf("warm-up pass: %9.1f ms (first forward pass)\n", t1 - t0);
        printf("next pass   : %9.1f ms\n", t2 - t1);
        printf("first frame : %9.1f ms (start of the process to the end of the first pass)\n",
               e.context_ms + e.model_ms + e.session_ms + (t1 - t0));
    }
    net_close(&e);
    return rc;
}

/* clang-format off */
const cli_command cli_cmd_warmup = {
    .name = "warmup", .summary = "compile and cache everything a forward pass needs, timed",
    .options = k_net_options, .args_size = sizeof(net_args), .init = init_warmup,
    .run = run_warmup,
    .description = "Creates the context, uploads the model and runs one warm-up forward pass "
                   "(ckp_session_warmup), then one more, and prints how long each step took: "
                   "the cold start of a process, which is mostly OpenCL code generation on "
                   "PoCL. With --program-cache DIR the compiled program is stored in DIR after "
                   "the warm-up, and a later run (of any command given the same directory) "
                   "loads it: run it once on a newly installed device.",
};
/* clang-format on */

/* ==== devices, version =========================================================================
 */

static const cli_option k_no_options[] = {{.kind = CLI_END}};

static int run_devices(void *args)
{
    (void)args;
    ckp_context_params p;
    ckp_context_params_init(&p);
    ckp_context *ctx = NULL;
    ckp_status st = ckp_context_create(&p, &ctx);
    if (st != CKP_OK) return cli_fail(st);
    char dev[300];
    ckp_context_device_name(ctx, dev, sizeof dev);
    printf("automatic choice: %s\n", dev);
    printf("tuning row: %s\n", ckp_context_tuning_row(ctx));
    ckp_context_free(ctx);
    return 0;
}

/* clang-format off */
const cli_command cli_cmd_devices = {
    .name = "devices", .summary = "the OpenCL device the library chooses automatically",
    .options = k_no_options, .run = run_devices,
    .description = "Creates an OpenCL context with the automatic choice (a GPU first, then a "
                   "CPU, among the devices with OpenCL C 1.2 and an online compiler) and "
                   "prints its platform and device name.",
};
/* clang-format on */

static int run_version(void *args)
{
    (void)args;
    printf("checkerpose %s\n", ckp_version_string());
    return 0;
}

/* clang-format off */
const cli_command cli_cmd_version = {
    .name = "version", .summary = "the library version", .options = k_no_options,
    .run = run_version,
    .description = "Prints the version of the checkerpose library the tool runs on.",
};
/* clang-format on */

/* ==== the command table ======================================================================= */

static const cli_command *const k_commands[] = {
    &cli_cmd_inspect, &cli_cmd_devices, &cli_cmd_load,     &cli_cmd_version,   &cli_cmd_predict,
    &cli_cmd_bench,   &cli_cmd_warmup,  &cli_cmd_estimate, &cli_cmd_solve_pnp, &cli_cmd_bop_run};
#define N_COMMANDS (sizeof k_commands / sizeof k_commands[0])

int main(int argc, char **argv)
{
    return cli_dispatch(k_commands, N_COMMANDS, argc, argv);
}
