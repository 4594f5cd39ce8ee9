/*
 * schema.c — the compiled-in table of tensors each supported architecture needs (R10).
 *
 * Given a validated config, this enumerates every tensor (name, dtype, exact shape) that a
 * `.ckpw` file of that architecture must hold: the official backbone keys (renamed
 * `init_net.img_backbone.` → `backbone.`, BatchNorm folded into the preceding layer as a
 * `.bias`) and the CheckerPose head, decoder and refinement stages (FORMAT.md §6.1). Also the
 * backbones' names, ResNet block counts and feature widths.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "ckp_internal.h"

typedef struct emitter {
    ckp__schema *s;
    ckp_status st;
} emitter;

/* `f16_ok`: the tensor may also be stored as F16 (float weights; FORMAT.md §6). */
static void emit(emitter *e, ckp_dtype dt, int f16_ok, int32_t ndim, const uint64_t *dims,
                 const char *fmt, ...) CKP__PRINTF(6, 7);

static void emit(emitter *e, ckp_dtype dt, int f16_ok, int32_t ndim, const uint64_t *dims,
                 const char *fmt, ...)
{
    if (e->st != CKP_OK) return;
    ckp__schema *s = e->s;
    if (ckp__grow((void **)&s->items, s->n, &s->cap, 256, sizeof *s->items) != 0) {
        e->st = ckp__fail(CKP_E_NOMEM, "schema: out of memory");
        return;
    }
    ckp__tensor_spec *t = &s->items[s->n++];
    memset(t, 0, sizeof *t);
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(t->name, sizeof t->name, fmt, ap);
    va_end(ap);
    t->dtype = dt;
    t->f16_ok = f16_ok ? 1 : 0;
    t->ndim = ndim;
    for (int32_t i = 0; i < ndim; ++i)
        t->dims[i] = dims[i];
}

/* A layer with weight [o, i, kh, kw] (or [i, o, kh, kw] for transposed) and a bias [o]. */
static void conv(emitter *e, uint64_t d0, uint64_t d1, uint64_t kh, uint64_t kw, uint64_t nbias,
                 const char *name)
{
    const uint64_t w[4] = {d0, d1, kh, kw};
    const uint64_t b[1] = {nbias};
    emit(e, CKP_DTYPE_F32, 1, 4, w, "%s.weight", name);
    emit(e, CKP_DTYPE_F32, 1, 1, b, "%s.bias", name);
}

static void linear(emitter *e, uint64_t out, uint64_t in, const char *name)
{
    const uint64_t w[2] = {out, in};
    const uint64_t b[1] = {out};
    emit(e, CKP_DTYPE_F32, 1, 2, w, "%s.weight", name);
    emit(e, CKP_DTYPE_F32, 1, 1, b, "%s.bias", name);
}

#define NAME(...) (snprintf(nm, sizeof nm, __VA_ARGS__), nm)

static void hr_module(emitter *e, const char *stage, int m, int nb, const uint32_t *ch)
{
    char nm[64];
    for (int b = 0; b < nb; ++b)
        for (int k = 0; k < 4; ++k) {
            conv(e, ch[b], ch[b], 3, 3, ch[b],
                 NAME("backbone.%s.%d.branches.%d.%d.conv1", stage, m, b, k));
            conv(e, ch[b], ch[b], 3, 3, ch[b],
                 NAME("backbone.%s.%d.branches.%d.%d.conv2", stage, m, b, k));
        }
    for (int i = 0; i < nb; ++i)
        for (int j = 0; j < nb; ++j) {
            if (j > i) {
                conv(e, ch[i], ch[j], 1, 1, ch[i],
                     NAME("backbone.%s.%d.fuse_layers.%d.%d.0", stage, m, i, j));
            } else if (j < i) {
                for (int k = 0; k < i - j; ++k) {
                    uint32_t co = (k == i - j - 1) ? ch[i] : ch[j];
                    conv(e, co, ch[j], 3, 3, co,
                         NAME("backbone.%s.%d.fuse_layers.%d.%d.%d.0", stage, m, i, j, k));
                }
            }
        }
}

static void hrnet_w18(emitter *e)
{
    char nm[64];
    static const uint32_t ch[4] = {18, 36, 72, 144};
    conv(e, 64, 3, 3, 3, 64, "backbone.conv1");
    conv(e, 64, 64, 3, 3, 64, "backbone.conv2");
    for (int b = 0; b < 4; ++b) {
        uint32_t inp = b == 0 ? 64 : 256;
        conv(e, 64, inp, 1, 1, 64, NAME("backbone.layer1.%d.conv1", b));
        conv(e, 64, 64, 3, 3, 64, NAME("backbone.layer1.%d.conv2", b));
        conv(e, 256, 64, 1, 1, 256, NAME("backbone.layer1.%d.conv3", b));
        if (b == 0) conv(e, 256, 64, 1, 1, 256, "backbone.layer1.0.downsample.0");
    }
    conv(e, 18, 256, 3, 3, 18, "backbone.transition1.0.0");
    conv(e, 36, 256, 3, 3, 36, "backbone.transition1.1.0.0");
    hr_module(e, "stage2", 0, 2, ch);
    conv(e, 72, 36, 3, 3, 72, "backbone.transition2.2.0.0");
    for (int m = 0; m < 4; ++m)
        hr_module(e, "stage3", m, 3, ch);
    conv(e, 144, 72, 3, 3, 144, "backbone.transition3.3.0.0");
    for (int m = 0; m < 3; ++m)
        hr_module(e, "stage4", m, 4, ch);
    static const uint32_t planes[4] = {32, 64, 128, 256};
    for (int b = 0; b < 4; ++b) {
        uint32_t p = planes[b];
        conv(e, p, ch[b], 1, 1, p, NAME("backbone.incre_modules.%d.0.conv1", b));
        conv(e, p, p, 3, 3, p, NAME("backbone.incre_modules.%d.0.conv2", b));
        conv(e, 4 * p, p, 1, 1, 4 * p, NAME("backbone.incre_modules.%d.0.conv3", b));
        conv(e, 4 * p, ch[b], 1, 1, 4 * p, NAME("backbone.incre_modules.%d.0.downsample.0", b));
    }
}

/* timm resnet18 / resnet34 of base width w: conv1 7x7 (+ folded bn1), then layer1..layer4 of
 * BasicBlocks with w, 2w, 4w, 8w channels; block 0 of layer2..4 has a 1x1 stride-2 downsample. */
static void resnet(emitter *e, const int blocks[4], uint32_t w)
{
    char nm[64];
    conv(e, w, 3, 7, 7, w, "backbone.conv1");
    uint32_t inp = w;
    for (int l = 0; l < 4; ++l) {
        const uint32_t ch = w << l;
        for (int b = 0; b < blocks[l]; ++b) {
            const uint32_t in_b = b == 0 ? inp : ch;
            conv(e, ch, in_b, 3, 3, ch, NAME("backbone.layer%d.%d.conv1", l + 1, b));
            conv(e, ch, ch, 3, 3, ch, NAME("backbone.layer%d.%d.conv2", l + 1, b));
            if (b == 0 && l > 0)
                conv(e, ch, in_b, 1, 1, ch, NAME("backbone.layer%d.0.downsample.0", l + 1));
        }
        inp = ch;
    }
}

const char *ckp_backbone_name(uint32_t backbone)
{
    switch (backbone) {
    case CKP_BACKBONE_HRNET_W18:
        return "hrnet_w18";
    case CKP_BACKBONE_RESNET34:
        return "resnet34";
    case CKP_BACKBONE_RESNET18:
        return "resnet18";
    default:
        return "unknown";
    }
}

/* The official base width of timm's resnet18 / resnet34 (config backbone_width 0). */
#define RESNET_OFFICIAL_WIDTH 64u

const int *ckp__resnet_blocks(uint32_t backbone)
{
    static const int r18[4] = {2, 2, 2, 2}, r34[4] = {3, 4, 6, 3};
    if (backbone == CKP_BACKBONE_RESNET18) return r18;
    if (backbone == CKP_BACKBONE_RESNET34) return r34;
    return NULL;
}

uint32_t ckp__resnet_width(const ckp_model_config *c)
{
    if (!ckp__resnet_blocks(c->backbone)) return 0;
    return c->backbone_width ? c->backbone_width : RESNET_OFFICIAL_WIDTH;
}

uint32_t ckp__backbone_channels(const ckp_model_config *c, int level)
{
    /* level 4, 3, 2: the features F4, F3, F2. */
    if (level < 2 || level > 4) return 0;
    if (c->backbone == CKP_BACKBONE_HRNET_W18) return 1024u >> (4 - level);
    return ckp__resnet_width(c) << (level - 1); /* 0 for an unknown backbone */
}

static int is_pow2(uint32_t v)
{
    return v && !(v & (v - 1));
}

static ckp_status check_config(const ckp_model_config *c)
{
#define BAD(...) return ckp__fail(CKP_E_SCHEMA, "config: " __VA_ARGS__)
    if (c->arch != 1) BAD("unknown arch %u (this library knows 1 = CheckerPose)", c->arch);
    const int resnet = ckp__resnet_blocks(c->backbone) != NULL;
    if (c->backbone != CKP_BACKBONE_HRNET_W18 && !resnet)
        BAD("unknown backbone %u (1 = hrnet_w18, 2 = resnet34, 3 = resnet18)", c->backbone);
    if (!resnet && c->backbone_width)
        BAD("backbone_width %u is not allowed for %s (must be 0)", c->backbone_width,
            ckp_backbone_name(c->backbone));
    if (c->backbone_width &&
        (c->backbone_width % 8 || c->backbone_width < 8 || c->backbone_width > 256))
        BAD("backbone_width %u is not 0 or a multiple of 8 in 8..256 (%s)", c->backbone_width,
            ckp_backbone_name(c->backbone));
    if (!is_pow2(c->n_keypoints) || c->n_keypoints < 8 || c->n_keypoints > 4096)
        BAD("n_keypoints %u is not a power of two in 8..4096", c->n_keypoints);
    if (c->graph_k < 1 || c->graph_k > 64 || c->graph_k > c->n_keypoints)
        BAD("graph_k %u is not in 1..min(64, n_keypoints)", c->graph_k);
    if (c->input_size < 64 || c->input_size > 512 || c->input_size % 32)
        BAD("input_size %u is not a multiple of 32 in 64..512", c->input_size);
    if (c->init_bits < 1 || c->init_bits > 8) BAD("init_bits %u is not in 1..8", c->init_bits);
    if (c->code_bits < c->init_bits || c->code_bits > 10)
        BAD("code_bits %u is not in init_bits..10", c->code_bits);
    uint32_t stages = c->code_bits - c->init_bits;
    if (stages < 1 || stages > 3)
        BAD("%u refinement stages (code_bits - init_bits); v1 supports 1..3", stages);
    if ((1u << c->init_bits) != c->input_size / 32)
        BAD("2^init_bits = %u must equal input_size/32 = %u", 1u << c->init_bits,
            c->input_size / 32);
    if (c->local_k != 2) BAD("local_k %u (v1 supports 2)", c->local_k);
    if (c->num_filters < 4 || c->num_filters > 4096 || c->num_filters % 4)
        BAD("num_filters %u is not a multiple of 4 in 4..4096", c->num_filters);
    if (c->init_gnn_layers > 8) BAD("init_gnn_layers %u > 8", c->init_gnn_layers);
    if (c->refine_gnn_layers > 8) BAD("refine_gnn_layers %u > 8", c->refine_gnn_layers);
    for (int i = 0; i < 3; ++i)
        if (c->query_dims[i] < 1 || c->query_dims[i] > 4096)
            BAD("query_dims[%d] = %u is not in 1..4096", i, c->query_dims[i]);
    if (c->query_dims[0] != c->num_filters)
        BAD("query_dims[0] = %u must equal num_filters = %u", c->query_dims[0], c->num_filters);
    if (c->channel_order > 1) BAD("channel_order %u (0 = RGB, 1 = BGR)", c->channel_order);
    if (c->n_objects < 1 || c->n_objects > CKP_MAX_OBJECTS)
        BAD("n_objects %u is not in 1..%d", c->n_objects, CKP_MAX_OBJECTS);
    if (c->flags) BAD("reserved flags 0x%x are not zero", c->flags);
    if (!isfinite(c->edge_slope) || c->edge_slope < 0.f || c->edge_slope >= 1.f)
        BAD("edge_slope is not a finite value in [0, 1)");
    if (!isfinite(c->mlp_slope) || c->mlp_slope < 0.f || c->mlp_slope >= 1.f)
        BAD("mlp_slope is not a finite value in [0, 1)");
    if (!isfinite(c->padding_ratio) || c->padding_ratio < 1.f || c->padding_ratio > 4.f)
        BAD("padding_ratio is not a finite value in [1, 4]");
    for (int i = 0; i < 3; ++i) {
        if (!isfinite(c->mean[i])) BAD("mean[%d] is not finite", i);
        if (!isfinite(c->std[i]) || !(c->std[i] > 0.f)) BAD("std[%d] is not finite and > 0", i);
    }
    for (uint32_t i = 0; i < CKP_MAX_OBJECTS; ++i) {
        if (i < c->n_objects) {
            if (c->obj_ids[i] < 1) BAD("obj_ids[%u] = %d is not >= 1", i, c->obj_ids[i]);
            for (uint32_t j = 0; j < i; ++j)
                if (c->obj_ids[j] == c->obj_ids[i])
                    BAD("obj_ids[%u] = %d repeats", i, c->obj_ids[i]);
            if (!isfinite(c->diameter_mm[i]) || c->diameter_mm[i] < 0.f)
                BAD("diameter_mm[%u] is not finite and >= 0", i);
        } else if (c->obj_ids[i] != 0 || c->diameter_mm[i] != 0.f) {
            BAD("obj_ids/diameter_mm[%u] beyond n_objects must be 0", i);
        }
    }
    /* r_so at τ = 0.2, 0.3, 0.4: fractions, so non-decreasing in τ; all 0 = not computed */
    for (uint32_t i = 0; i < CKP_MAX_OBJECTS; ++i)
        for (int j = 0; j < 3; ++j) {
            const float v = c->self_occlusion[i][j];
            if (i >= c->n_objects) {
                if (v != 0.f) BAD("self_occlusion[%u][%d] beyond n_objects must be 0", i, j);
            } else if (!isfinite(v) || v < 0.f || v > 1.f) {
                BAD("self_occlusion[%u][%d] = %g is not a finite value in [0, 1]", i, j, (double)v);
            } else if (j > 0 && v < c->self_occlusion[i][j - 1]) {
                BAD("self_occlusion[%u][%d] = %g is below self_occlusion[%u][%d] = %g (must not "
                    "decrease "
                    "with the threshold)",
                    i, j, (double)v, i, j - 1, (double)c->self_occlusion[i][j - 1]);
            }
        }
#undef BAD
    return CKP_OK;
}

ckp_status ckp__schema_build(const ckp_model_config *c, ckp__schema *out)
{
    ckp_status st = check_config(c);
    if (st != CKP_OK) return st;
    emitter e = {out, CKP_OK};
    char nm[64];
    const uint64_t F = c->num_filters, N = c->n_keypoints, P = c->num_filters / 4;
    const uint64_t side0 = c->input_size / 32, D0 = side0 * side0;
    const uint32_t S = c->code_bits - c->init_bits;
    const uint64_t C4 = ckp__backbone_channels(c, 4);
    const int *blocks = ckp__resnet_blocks(c->backbone);

    if (blocks)
        resnet(&e, blocks, ckp__resnet_width(c));
    else
        hrnet_w18(&e);

    conv(&e, N, C4, 1, 1, N, "init_net.conv1x1");
    for (uint32_t l = 0; l < c->init_gnn_layers; ++l)
        conv(&e, D0, 2 * D0, 1, 1, D0, NAME("init_net.pre_query_block.%u.conv.0", l));
    linear(&e, 1 + 2 * (uint64_t)c->init_bits, D0, "init_net.mlp");

    conv(&e, C4, F, 3, 3, F, "up_net.0.0");
    conv(&e, F, F, 3, 3, F, "up_net.0.3");
    conv(&e, F, F, 3, 3, F, "up_net.0.6");
    for (uint32_t s = 1; s < S; ++s) {
        const uint64_t skip = ckp__backbone_channels(c, 4 - (int)s);
        conv(&e, F, F + skip, 3, 3, F, NAME("up_net.%u.1", s));
        conv(&e, F, F, 3, 3, F, NAME("up_net.%u.4", s));
    }
    for (uint32_t s = 0; s < S; ++s) {
        const uint64_t G = s == 0 ? D0 : F;
        conv(&e, P, F, 2, 2, P, NAME("refine_net.%u.local_feat_ext_block.patch_generator", s));
        linear(&e, F, 4 * P + G, NAME("refine_net.%u.pre_graph_module.0", s));
        linear(&e, F, F, NAME("refine_net.%u.pre_graph_module.2", s));
        for (uint32_t l = 0; l < c->refine_gnn_layers; ++l)
            conv(&e, F, 2 * F, 1, 1, F, NAME("refine_net.%u.pre_query_block.%u.conv.0", s, l));
        linear(&e, c->query_dims[1], c->query_dims[0], NAME("refine_net.%u.query_block.mlps.0", s));
        linear(&e, c->query_dims[2], c->query_dims[1], NAME("refine_net.%u.query_block.mlps.2", s));
        linear(&e, 2, c->query_dims[2], NAME("refine_net.%u.query_block.mlps.4", s));
    }
    conv(&e, 2, F, 1, 1, 2, "seg_block");

    const uint64_t kp[3] = {c->n_objects, N, 3};
    const uint64_t kn[3] = {c->n_objects, N, c->graph_k};
    emit(&e, CKP_DTYPE_F32, 0, 3, kp, "keypoints.mm");
    emit(&e, CKP_DTYPE_F32, 0, 3, kp, "keypoints.normalized");
    emit(&e, CKP_DTYPE_I32, 0, 3, kn, "keypoints.knn");
    if (e.st != CKP_OK) ckp__schema_free(out);
    return e.st;
}

void ckp__schema_free(ckp__schema *s)
{
    if (!s) return;
    ckp__free(s->items);
    s->items = NULL;
    s->n = s->cap = 0;
}
