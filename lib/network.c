/*
 * network.c — builds the execution plan of the CheckerPose network (hrnet_w18, or a timm
 * resnet18 / resnet34 of any validated width) from a validated weight file: the layer sequence
 * of doc/network.md §2, with every weight packed for its kernel and uploaded once. The
 * plan is immutable and shared by sessions.
 *
 * Layouts: conv maps NHWC, graph tensors point-major [N][C] (see the kernel banners).
 */
#include <stdio.h>
#include <string.h>

#include "graph_ops.h"
#include "map_ops.h"
#include "network.h"

#define CKP__OP_KERNEL(KIND, member, params, kernel) kernel,
const char *const ckp__op_kernel_names[CKP__OP_COUNT] = {CKP__OP_KINDS(CKP__OP_KERNEL)};
#undef CKP__OP_KERNEL

#define CKP__G_NAME(GROUP, name) name,
const char *const ckp__op_group_names[CKP__G_COUNT] = {CKP__OP_GROUPS(CKP__G_NAME)};
#undef CKP__G_NAME

typedef struct builder {
    ckp_context *ctx;
    const ckp_weights *w;
    const ckp_model_config *cfg;
    ckp__plan *p;
    int group;
    ckp_status st;
    int wino_v, wino_m; /* the storage ids of the Winograd scratch (scratch_buf), -1 = none */
} builder;

/* ---- plan storage ---------------------------------------------------------------------------- */
static int new_buf(builder *b, size_t floats)
{
    ckp__plan *p = b->p;
    if (b->st != CKP_OK) return -1;
    if (ckp__grow((void **)&p->buf_bytes, p->n_bufs, &p->cap_bufs, 256, sizeof *p->buf_bytes) !=
            0 ||
        ckp__grow((void **)&p->buf_share, p->n_bufs, &p->cap_share, 256, sizeof *p->buf_share) !=
            0) {
        b->st = ckp__fail(CKP_E_NOMEM, "plan: out of memory");
        return -1;
    }
    p->buf_bytes[p->n_bufs] = floats * sizeof(float);
    p->buf_share[p->n_bufs] = p->n_bufs;
    return p->n_bufs++;
}

/* A scratch buffer of one layer (the Winograd V and M): a buffer of its own for the planner,
 * which gives it memory only over its layer, and, without the planner, a view of the one
 * storage id *root that every layer's scratch of that kind shares (referenced by no op; created
 * on first use, grown to the largest request), as they are used one after another. */
static int scratch_buf(builder *b, int *root, size_t floats)
{
    if (b->st != CKP_OK) return -1;
    if (*root < 0) *root = new_buf(b, floats);
    if (*root < 0) return -1;
    ckp__plan *p = b->p;
    if (p->buf_bytes[*root] < floats * sizeof(float)) p->buf_bytes[*root] = floats * sizeof(float);
    const int id = new_buf(b, floats);
    if (id >= 0) p->buf_share[id] = *root;
    return id;
}

/* The buffers of an op (network.h): the ids of the struct, then the fixed ids a kind's kernel
 * takes from the session (enqueue_patch, enqueue_initdec, enqueue_bitupd in session.c). */
int ckp__op_buffers(const ckp__op *o, int32_t ids[CKP__OP_MAX_BUFS])
{
    static const int32_t k_patch[] = {CKP__B_X_ID, CKP__B_Y_ID, CKP__B_ROI};
    static const int32_t k_initdec[] = {CKP__B_ROI_LOGITS, CKP__B_X_LOGITS, CKP__B_Y_LOGITS,
                                        CKP__B_X_ID,       CKP__B_Y_ID,     CKP__B_ROI};
    static const int32_t k_bitupd[] = {CKP__B_X_LOGITS, CKP__B_Y_LOGITS, CKP__B_X_ID, CKP__B_Y_ID};
    const int32_t *fixed = NULL;
    size_t n_fixed = 0;
    if (o->kind == CKP__OP_PATCH) fixed = k_patch, n_fixed = CKP__COUNT(k_patch);
    if (o->kind == CKP__OP_INITDEC) fixed = k_initdec, n_fixed = CKP__COUNT(k_initdec);
    if (o->kind == CKP__OP_BITUPD) fixed = k_bitupd, n_fixed = CKP__COUNT(k_bitupd);
    const int32_t own[4] = {o->in, o->in2, o->out, o->res};
    int n = 0;
    for (int i = 0; i < 4; ++i)
        if (own[i] >= 0) ids[n++] = own[i];
    for (size_t i = 0; i < n_fixed; ++i)
        ids[n++] = fixed[i];
    return n;
}

static ckp__op *new_op(builder *b, int kind)
{
    ckp__plan *p = b->p;
    if (b->st != CKP_OK) return NULL;
    if (ckp__grow((void **)&p->ops, p->n_ops, &p->cap_ops, 512, sizeof *p->ops) != 0) {
        b->st = ckp__fail(CKP_E_NOMEM, "plan: out of memory");
        return NULL;
    }
    ckp__op *o = &p->ops[p->n_ops++];
    memset(o, 0, sizeof *o);
    o->kind = (uint8_t)kind;
    o->group = (uint8_t)b->group;
    o->in = o->in2 = o->out = o->res = -1;
    return o;
}

static const float *tensor(builder *b, const char *name, int32_t ndim, uint64_t *dims)
{
    if (b->st != CKP_OK) return NULL;
    int32_t i = ckp_weights_find(b->w, name);
    ckp_tensor_info t;
    if (i < 0 || ckp_weights_tensor(b->w, i, &t) != CKP_OK || t.ndim != ndim) {
        b->st = ckp__fail(CKP_E_INTERNAL, "plan: tensor '%s' missing after validation", name);
        return NULL;
    }
    for (int32_t d = 0; d < ndim; ++d)
        dims[d] = t.dims[d];
    const float *data = ckp__weights_tensor_f32(b->w, i); /* F16 tensors come expanded */
    if (!data) b->st = ckp__fail(CKP_E_INTERNAL, "plan: tensor '%s' read after its release", name);
    return data;
}

/* The tensor `name` has been packed or uploaded and is not read again (ckp__weights_release). */
static void consumed(builder *b, const char *name)
{
    ckp__weights_release(b->w, ckp_weights_find(b->w, name));
}

static cl_mem upload(builder *b, const void *data, size_t bytes, const char *what)
{
    if (b->st != CKP_OK) return NULL;
    if (bytes > b->ctx->max_alloc) {
        b->st =
            ckp__fail(CKP_E_CL_RESOURCES, "'%s' needs %.1f MiB, device max allocation is %.1f MiB",
                      what, (double)bytes / 1048576.0, (double)b->ctx->max_alloc / 1048576.0);
        return NULL;
    }
    cl_int err;
    cl_mem m = clCreateBuffer(b->ctx->cl, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, bytes,
                              (void *)data, &err);
    if (err != CL_SUCCESS) {
        b->st = ckp__cl_fail(err, "clCreateBuffer");
        ckp__error_prefix("uploading '%s'", what);
        return NULL;
    }
    b->p->weight_bytes += bytes;
    return m;
}

/* Uploads the layer's bias tensor (`layer`.bias, nbias entries) as o->b. */
static void attach_bias(builder *b, ckp__op *o, const char *layer, int32_t nbias)
{
    char nm[80];
    uint64_t bd[1];
    if (!o || b->st != CKP_OK) return;
    snprintf(nm, sizeof nm, "%s.bias", layer);
    const float *bias = tensor(b, nm, 1, bd);
    if (bias && bd[0] != (uint64_t)nbias)
        b->st =
            ckp__fail(CKP_E_INTERNAL, "plan: '%s' has %llu entries", nm, (unsigned long long)bd[0]);
    if (bias) o->b = upload(b, bias, (size_t)nbias * sizeof(float), nm);
    consumed(b, nm);
}

/* Attaches a weight/bias pair to an op: `packed` (ckp__malloc'ed, freed here) and the bias tensor
 * (none when nbias is 0). */
static void attach(builder *b, ckp__op *o, float *packed, size_t n_floats, const char *layer,
                   int32_t nbias)
{
    char nm[80];
    if (!o || b->st != CKP_OK) {
        ckp__free(packed);
        return;
    }
    snprintf(nm, sizeof nm, "%s.weight", layer);
    o->w = upload(b, packed, n_floats * sizeof(float), nm);
    ckp__free(packed);
    if (nbias > 0) attach_bias(b, o, layer, nbias);
}

/* ---- layer builders
 * ------------------------------------------------------------------------------ */
typedef struct map {
    int id;
    int32_t h, w, c;
} map;

/* A second reference to a weight buffer that several ops share (the plan releases each op's). */
static cl_mem share(builder *b, cl_mem m)
{
    if (b->st != CKP_OK || !m) return NULL;
    cl_int err = clRetainMemObject(m);
    if (err != CL_SUCCESS) {
        b->st = ckp__cl_fail(err, "clRetainMemObject");
        return NULL;
    }
    return m;
}

/* Tile rows per Winograd band: as many as keep V + M (16 * rows * ceil(w/2) * (ci + co) floats)
 * within the tuning row's CKP_WINO_BAND MiB, at least one; all of them when it is 0. */
static int32_t wino_band_rows(const builder *b, const ckp__conv_desc *d)
{
    const int32_t th = (d->h + 1) / 2, tw = (d->w + 1) / 2;
    if (b->ctx->tuning.wino_band <= 0) return th;
    const double per_row = 16.0 * tw * (d->ci + d->co) * sizeof(float);
    const double budget = (double)b->ctx->tuning.wino_band * 1048576.0;
    const int32_t rows = (int32_t)(budget / per_row);
    return rows < 1 ? 1 : rows > th ? th : rows;
}

/* A 3x3 stride-1 conv (descriptor d) as Winograd F(2x2, 3x3) (conv.h), per band of tile rows
 * (wino_band_rows): a WINO_IN op, the batched 1x1 product (a CONV op with per-row weights, zero
 * bias, no activation) and a WINO_OUT op that adds the bias and the residual and applies the
 * activation. The bands share one V and one M scratch buffer and the layer's weight buffers. */
static map wino_conv(builder *b, const char *layer, const float *w, const ckp__conv_desc *d, map in,
                     int res_id)
{
    map out = {-1, 0, 0, 0};
    const int32_t th = (d->h + 1) / 2, tw = (d->w + 1) / 2, band = wino_band_rows(b, d);
    const int v_id = scratch_buf(b, &b->wino_v, (size_t)16 * band * tw * d->ci);
    const int m_id = scratch_buf(b, &b->wino_m, (size_t)16 * band * tw * d->co);
    float *packed = NULL;
    size_t n = 0;
    int32_t rs = 0;
    ckp_status st =
        ckp__wino_pack_weights(w, d->co, d->ci, b->ctx->tuning.conv_co, &packed, &n, &rs);
    if (st != CKP_OK) {
        b->st = st;
        return out;
    }
    out = (map){new_buf(b, (size_t)d->oh * d->ow * d->co), d->oh, d->ow, d->co};
    cl_mem u = NULL, zero_bias = NULL, bias = NULL; /* the first band's, shared by the others */
    for (int32_t ty0 = 0; ty0 < th && b->st == CKP_OK; ty0 += band) {
        const int32_t rows = band < th - ty0 ? band : th - ty0;
        ckp__op *o = new_op(b, CKP__OP_WINO_IN);
        if (!o) break;
        o->in = in.id, o->out = v_id;
        o->wino_in = (ckp__wino_in_op){.h = d->h, .w = d->w, .c = d->ci, .ty0 = ty0, .rows = rows};
        if (!(o = new_op(b, CKP__OP_CONV))) break;
        o->conv = (ckp__conv_desc){.h = 16,
                                   .w = rows * tw,
                                   .ci = d->ci,
                                   .oh = 16,
                                   .ow = rows * tw,
                                   .co = d->co,
                                   .kh = 1,
                                   .kw = 1,
                                   .stride = 1,
                                   .act = CKP__ACT_NONE,
                                   .w_row_stride = rs};
        o->in = v_id, o->out = m_id;
        if (!u) {
            attach(b, o, packed, n, layer, 0); /* frees packed */
            packed = NULL;
            u = o->w;
            float *zeros = (float *)ckp__calloc((size_t)d->co, sizeof(float));
            if (!zeros)
                b->st = ckp__fail(CKP_E_NOMEM, "plan: out of memory");
            else
                o->b = zero_bias =
                    upload(b, zeros, (size_t)d->co * sizeof(float), "Winograd zero bias");
            ckp__free(zeros);
        } else {
            o->w = share(b, u), o->b = share(b, zero_bias);
        }
        if (b->st != CKP_OK || !(o = new_op(b, CKP__OP_WINO_OUT))) break;
        o->in = m_id, o->res = res_id, o->out = out.id;
        o->wino_out = (ckp__wino_out_op){.oh = d->oh,
                                         .ow = d->ow,
                                         .co = d->co,
                                         .ty0 = ty0,
                                         .rows = rows,
                                         .act = d->act,
                                         .slope = d->slope};
        if (!bias) {
            attach_bias(b, o, layer, d->co);
            bias = o->b;
        } else {
            o->b = share(b, bias);
        }
    }
    ckp__free(packed);
    return out;
}

/* conv with folded BN: k from the weight shape; pad = k/2 except the 2x2 patch conv (pad 1, +1
 * output). */
static map conv(builder *b, const char *layer, map in, int32_t stride, ckp__conv_act act,
                int res_id)
{
    char nm[80];
    uint64_t d[4];
    map out = {-1, 0, 0, 0};
    snprintf(nm, sizeof nm, "%s.weight", layer);
    const float *w = tensor(b, nm, 4, d);
    if (!w) return out;
    if (d[1] != (uint64_t)in.c) {
        b->st = ckp__fail(CKP_E_INTERNAL, "plan: '%s' expects %llu input channels, map has %d", nm,
                          (unsigned long long)d[1], in.c);
        return out;
    }
    ckp__conv_desc dc = {.h = in.h,
                         .w = in.w,
                         .ci = in.c,
                         .co = (int32_t)d[0],
                         .kh = (int32_t)d[2],
                         .kw = (int32_t)d[3],
                         .stride = stride,
                         .act = act};
    ckp__conv_desc *c = &dc;
    if (c->kh == 2) {
        c->pad_top = c->pad_left = 1;
        c->oh = in.h + 1, c->ow = in.w + 1;
    } else {
        c->pad_top = c->pad_left = c->kh / 2;
        c->oh = ckp__conv_out_size(in.h, c->kh, stride, c->kh / 2);
        c->ow = ckp__conv_out_size(in.w, c->kw, stride, c->kw / 2);
    }
    if (b->ctx->tuning.wino && ckp__wino_eligible(c)) {
        const map r = wino_conv(b, layer, w, c, in, res_id); /* packs w */
        consumed(b, nm);
        return r;
    }
    ckp__op *o = new_op(b, CKP__OP_CONV);
    if (!o) return out;
    o->conv = dc;
    o->in = in.id;
    o->res = res_id;
    float *packed = NULL;
    size_t n = 0;
    ckp_status st = ckp__conv_pack_weights_block(w, c->co, c->ci, c->kh, c->kw,
                                                 b->ctx->tuning.conv_co, &packed, &n);
    consumed(b, nm);
    if (st != CKP_OK) {
        b->st = st;
        return out;
    }
    attach(b, o, packed, n, layer, c->co);
    out.h = c->oh, out.w = c->ow, out.c = c->co;
    out.id = new_buf(b, (size_t)out.h * out.w * out.c);
    o->out = out.id;
    return out;
}

static map add_up(builder *b, map base, map src, int shift, int relu, int out_id)
{
    ckp__op *o = new_op(b, CKP__OP_ADDUP);
    map out = base;
    if (!o) return out;
    o->in = base.id, o->in2 = src.id;
    o->addup = (ckp__addup_op){.h = base.h, .w = base.w, .c = base.c, .shift = shift, .relu = relu};
    out.id = out_id >= 0 ? out_id : new_buf(b, (size_t)base.h * base.w * base.c);
    o->out = out.id;
    return out;
}

/* ConvTranspose2d k3 s2 p1 + ReLU: in [h][w][ci] -> new [2h][2w][co] (co from the weight shape
 * [ci][co][3][3]). */
static map convt(builder *b, const char *layer, map in)
{
    char nm[80];
    uint64_t d[4];
    map out = {-1, 0, 0, 0};
    snprintf(nm, sizeof nm, "%s.weight", layer);
    const float *w = tensor(b, nm, 4, d);
    ckp__op *o = new_op(b, CKP__OP_CONVT);
    if (!w || !o) return out;
    const int32_t co = (int32_t)d[1];
    float *packed = NULL;
    size_t nf = 0;
    ckp_status st =
        ckp__convt_pack_weights_block(w, (int32_t)d[0], co, b->ctx->tuning.convt_co, &packed, &nf);
    consumed(b, nm);
    if (st != CKP_OK) {
        b->st = st;
        return out;
    }
    o->in = in.id;
    o->convt = (ckp__convt_op){.h = in.h, .w = in.w, .ci = in.c, .co = co, .act = CKP__ACT_RELU};
    attach(b, o, packed, nf, layer, co);
    out = (map){new_buf(b, (size_t)4 * in.h * in.w * co), 2 * in.h, 2 * in.w, co};
    o->out = out.id;
    return out;
}

/* Bilinear x2 upsampling of concat[x, skip] along channels: new [2h][2w][x.c + skip.c]. */
static map upsample_concat(builder *b, map x, map skip)
{
    ckp__op *o = new_op(b, CKP__OP_BILINEAR);
    map out = {-1, 2 * x.h, 2 * x.w, x.c + skip.c};
    if (!o) return out;
    o->in = x.id, o->in2 = skip.id;
    o->bilinear = (ckp__bilinear_op){.h = x.h, .w = x.w, .ca = x.c, .cb = skip.c};
    out.id = o->out = new_buf(b, (size_t)out.h * out.w * out.c);
    return out;
}

/* Point-major linear layer: x [N][ci] (row stride ldx) -> new [N][co]; weights [co][ci] from
 * `layer` or given. */
static int linear_w(builder *b, const float *wt, int32_t co, int32_t ci, const char *layer,
                    int has_bias, int in_id, int32_t ldx, int32_t n, ckp__conv_act act, float slope)
{
    ckp__op *o = new_op(b, CKP__OP_LINEAR);
    if (!o) return -1;
    o->in = in_id;
    o->linear =
        (ckp__linear_op){.n = n, .ci = ci, .co = co, .ldx = ldx, .act = act, .slope = slope};
    float *packed = NULL;
    size_t nf = 0;
    ckp_status st = ckp__linear_pack_weights_block(wt, co, ci, b->ctx->tuning.lin_co, &packed, &nf);
    if (st != CKP_OK) {
        b->st = st;
        return -1;
    }
    attach(b, o, packed, nf, layer, has_bias ? co : 0);
    o->out = new_buf(b, (size_t)n * co);
    return o->out;
}

static int linear(builder *b, const char *layer, int in_id, int32_t ldx, int32_t n,
                  ckp__conv_act act, float slope, int32_t *co_out)
{
    char nm[80];
    uint64_t d[2];
    snprintf(nm, sizeof nm, "%s.weight", layer);
    const float *w = tensor(b, nm, 2, d);
    if (!w) return -1;
    *co_out = (int32_t)d[0];
    const int id =
        linear_w(b, w, (int32_t)d[0], (int32_t)d[1], layer, 1, in_id, ldx, n, act, slope);
    consumed(b, nm);
    return id;
}

/* EdgeConv on the static graph: g [N][c] -> new [N][c'] (factorised: one linear to [N][2c'],
 * gather-max). */
static int edgeconv(builder *b, const char *layer, int g_id, int32_t n, int32_t c, int32_t *c_out)
{
    char nm[80];
    uint64_t d[4];
    snprintf(nm, sizeof nm, "%s.weight", layer);
    const float *w = tensor(b, nm, 4, d);
    if (!w) return -1;
    const int32_t co = (int32_t)d[0];
    if (d[1] != 2 * (uint64_t)c) {
        b->st = ckp__fail(CKP_E_INTERNAL, "plan: '%s' input width mismatch", nm);
        return -1;
    }
    float *split = NULL;
    ckp_status st = ckp__edgeconv_split_weights(w, co, c, &split);
    consumed(b, nm);
    if (st != CKP_OK) {
        b->st = st;
        return -1;
    }
    int ab = linear_w(b, split, 2 * co, c, layer, 0, g_id, c, n, CKP__ACT_NONE, 0.f);
    ckp__free(split);
    ckp__op *o = new_op(b, CKP__OP_EDGE);
    if (!o) return -1;
    o->in = ab;
    o->in2 = CKP__B_KNN;
    o->edgeconv = (ckp__edgeconv_op){
        .n = n, .c = co, .k = (int32_t)b->cfg->graph_k, .slope = b->cfg->edge_slope};
    uint64_t bd[1];
    snprintf(nm, sizeof nm, "%s.bias", layer);
    const float *bias = tensor(b, nm, 1, bd);
    if (bias) o->b = upload(b, bias, (size_t)co * sizeof(float), nm);
    consumed(b, nm);
    o->out = new_buf(b, (size_t)n * co);
    *c_out = co;
    return o->out;
}

/* ---- backbones
 * ------------------------------------------------------------------------------------- */
static map basic_block(builder *b, const char *pfx, map x, int32_t stride, int has_ds)
{
    char n1[80], n2[80], nd[80];
    snprintf(n1, sizeof n1, "%s.conv1", pfx);
    snprintf(n2, sizeof n2, "%s.conv2", pfx);
    map t = conv(b, n1, x, stride, CKP__ACT_RELU, -1);
    int res = x.id;
    if (has_ds) {
        snprintf(nd, sizeof nd, "%s.downsample.0", pfx);
        res = conv(b, nd, x, stride, CKP__ACT_NONE, -1).id;
    }
    return conv(b, n2, t, 1, CKP__ACT_RELU, res);
}

static map bottleneck(builder *b, const char *pfx, map x, int has_ds)
{
    char n[80];
    snprintf(n, sizeof n, "%s.conv1", pfx);
    map t = conv(b, n, x, 1, CKP__ACT_RELU, -1);
    snprintf(n, sizeof n, "%s.conv2", pfx);
    t = conv(b, n, t, 1, CKP__ACT_RELU, -1);
    int res = x.id;
    if (has_ds) {
        snprintf(n, sizeof n, "%s.downsample.0", pfx);
        res = conv(b, n, x, 1, CKP__ACT_NONE, -1).id;
    }
    snprintf(n, sizeof n, "%s.conv3", pfx);
    return conv(b, n, t, 1, CKP__ACT_RELU, res);
}

/* timm resnet18 / resnet34 (`blocks` BasicBlocks per stage); the widths come from the weight
 * shapes, which the schema has checked against the config's backbone_width. */
static void resnet(builder *b, const int blocks[4], map x, map feats[5])
{
    char pfx[80];
    x = conv(b, "backbone.conv1", x, 2, CKP__ACT_RELU, -1);
    ckp__op *o = new_op(b, CKP__OP_MAXPOOL);
    if (!o) return;
    o->in = x.id;
    o->maxpool = (ckp__map_op){.h = x.h, .w = x.w, .c = x.c};
    x.h = (x.h - 1) / 2 + 1, x.w = (x.w - 1) / 2 + 1;
    x.id = new_buf(b, (size_t)x.h * x.w * x.c);
    o->out = x.id;
    for (int l = 0; l < 4; ++l) {
        for (int k = 0; k < blocks[l]; ++k) {
            snprintf(pfx, sizeof pfx, "backbone.layer%d.%d", l + 1, k);
            x = basic_block(b, pfx, x, (k == 0 && l > 0) ? 2 : 1, k == 0 && l > 0);
        }
        feats[l + 1] = x;
    }
}

static void hr_stage(builder *b, const char *stage, int n_modules, int nb, map *xs)
{
    char nm[80];
    for (int m = 0; m < n_modules; ++m) {
        for (int br = 0; br < nb; ++br)
            for (int k = 0; k < 4; ++k) {
                snprintf(nm, sizeof nm, "backbone.%s.%d.branches.%d.%d", stage, m, br, k);
                xs[br] = basic_block(b, nm, xs[br], 1, 0);
            }
        map ys[4];
        for (int i = 0; i < nb; ++i) {
            map cur = {-1, 0, 0, 0};
            int acc = -1;
            for (int j = 0; j < nb; ++j) {
                const int last = j == nb - 1;
                map term;
                int shift = 0;
                if (j == i) {
                    term = xs[j];
                } else if (j > i) {
                    snprintf(nm, sizeof nm, "backbone.%s.%d.fuse_layers.%d.%d.0", stage, m, i, j);
                    term = conv(b, nm, xs[j], 1, CKP__ACT_NONE, -1);
                    shift = j - i;
                } else {
                    term = xs[j];
                    for (int k = 0; k < i - j; ++k) {
                        snprintf(nm, sizeof nm, "backbone.%s.%d.fuse_layers.%d.%d.%d.0", stage, m,
                                 i, j, k);
                        term =
                            conv(b, nm, term, 2, k < i - j - 1 ? CKP__ACT_RELU : CKP__ACT_NONE, -1);
                    }
                }
                if (j == 0) {
                    cur = term; /* j = 0 never needs an upsample: i >= 0 = j */
                    continue;
                }
                if (acc < 0) acc = new_buf(b, (size_t)xs[i].h * xs[i].w * xs[i].c);
                cur = add_up(b, cur, term, shift, last, acc);
            }
            ys[i] = cur;
        }
        for (int i = 0; i < nb; ++i)
            xs[i] = ys[i];
    }
}

static void hrnet_w18(builder *b, map x, map feats[5])
{
    char nm[80];
    x = conv(b, "backbone.conv1", x, 2, CKP__ACT_RELU, -1);
    x = conv(b, "backbone.conv2", x, 2, CKP__ACT_RELU, -1);
    for (int k = 0; k < 4; ++k) {
        snprintf(nm, sizeof nm, "backbone.layer1.%d", k);
        x = bottleneck(b, nm, x, k == 0);
    }
    map xs[4];
    xs[0] = conv(b, "backbone.transition1.0.0", x, 1, CKP__ACT_RELU, -1);
    xs[1] = conv(b, "backbone.transition1.1.0.0", x, 2, CKP__ACT_RELU, -1);
    hr_stage(b, "stage2", 1, 2, xs);
    xs[2] = conv(b, "backbone.transition2.2.0.0", xs[1], 2, CKP__ACT_RELU, -1);
    hr_stage(b, "stage3", 4, 3, xs);
    xs[3] = conv(b, "backbone.transition3.3.0.0", xs[2], 2, CKP__ACT_RELU, -1);
    hr_stage(b, "stage4", 3, 4, xs);
    for (int br = 0; br < 4; ++br) {
        snprintf(nm, sizeof nm, "backbone.incre_modules.%d.0", br);
        feats[br + 1] = bottleneck(b, nm, xs[br], 1);
    }
}

/* ---- the CheckerPose heads (doc/network.md §2.1, §2.4, §2.5, §2.7)
 * ------------------------------------- */
/* A point-major graph tensor [N][c]: one node per keypoint. */
typedef struct graph {
    int id;
    int32_t c;
} graph;

/* Init head (init_net): the 1x1 conv on the stride-32 map f4 turned into the graph G0 [N][D0]
 * (D0 = the pixels of f4), EdgeConvs and init_net.mlp, decoded into the roi bit and the first
 * init_bits of each code. Returns the graph features. */
static graph init_head(builder *b, map f4)
{
    const ckp_model_config *c = b->cfg;
    const int32_t N = (int32_t)c->n_keypoints, D0 = f4.h * f4.w;
    char nm[96];
    graph g = {-1, D0};
    b->group = CKP__G_INIT;
    map e = conv(b, "init_net.conv1x1", f4, 1, CKP__ACT_NONE, -1);
    ckp__op *o = new_op(b, CKP__OP_TRANSPOSE);
    if (!o) return g;
    o->in = e.id;
    o->transpose = (ckp__transpose_op){.rows = D0, .cols = N};
    g.id = o->out = new_buf(b, (size_t)N * D0);
    for (uint32_t l = 0; l < c->init_gnn_layers; ++l) {
        snprintf(nm, sizeof nm, "init_net.pre_query_block.%u.conv.0", l);
        g.id = edgeconv(b, nm, g.id, N, g.c, &g.c);
    }
    int32_t n_logits;
    const int lg = linear(b, "init_net.mlp", g.id, g.c, N, CKP__ACT_NONE, 0.f, &n_logits);
    o = new_op(b, CKP__OP_INITDEC);
    if (!o) return g;
    o->in = lg;
    o->initdec = (ckp__initdec_op){.n = N, .bits = (int32_t)c->init_bits};
    return g;
}

/* Decoder stage s (up_net.s) on the decoder map `dec` (stage 0: the stride-32 map f4): stage 0
 * upsamples with the transposed conv, stage s > 0 concatenates the backbone skip feats[4 - s]
 * and upsamples bilinearly; then two 3x3 convs. Returns the map of twice the grid. */
static map decoder_stage(builder *b, int32_t s, map dec, const map feats[5])
{
    char nm[96];
    b->group = CKP__G_DEC0 + s; /* s < 3: the schema allows 1..3 stages */
    map x = s == 0 ? convt(b, "up_net.0.0", dec) : upsample_concat(b, dec, feats[4 - s]);
    snprintf(nm, sizeof nm, "up_net.%d.%d", s, s == 0 ? 3 : 1);
    x = conv(b, nm, x, 1, CKP__ACT_RELU, -1);
    snprintf(nm, sizeof nm, "up_net.%d.%d", s, s == 0 ? 6 : 4);
    return conv(b, nm, x, 1, CKP__ACT_RELU, -1);
}

/* Refinement stage s (refine_net.s) on the decoder map `dec` of grid dec.h: the 2x2 patch conv,
 * each keypoint's four patches at its current cell next to its graph features g,
 * pre_graph_module, EdgeConvs and query_block, decoded into one more bit of each code. Returns
 * the new graph features. */
static graph refinement_stage(builder *b, int32_t s, map dec, graph g)
{
    const ckp_model_config *c = b->cfg;
    const int32_t N = (int32_t)c->n_keypoints, P = (int32_t)c->num_filters / 4, ldc = 4 * P + g.c;
    char nm[96];
    b->group = CKP__G_REF0 + s;
    snprintf(nm, sizeof nm, "refine_net.%d.local_feat_ext_block.patch_generator", s);
    map pm = conv(b, nm, dec, 1, CKP__ACT_NONE, -1);
    const int cat = new_buf(b, (size_t)N * ldc);
    ckp__op *o = new_op(b, CKP__OP_PATCH);
    if (!o) return g;
    o->in = pm.id;
    o->out = cat;
    o->patch = (ckp__patch_op){.n = N, .grid = dec.h, .p = P, .ldo = ldc};
    o = new_op(b, CKP__OP_COPYCOLS);
    if (!o) return g;
    o->in = g.id;
    o->out = cat;
    o->copycols = (ckp__copycols_op){.n = N, .c = g.c, .ldd = ldc, .off = 4 * P};
    int32_t w1 = 0, w2 = 0;
    snprintf(nm, sizeof nm, "refine_net.%d.pre_graph_module.0", s);
    g.id = linear(b, nm, cat, ldc, N, CKP__ACT_LEAKY, c->mlp_slope, &w1);
    snprintf(nm, sizeof nm, "refine_net.%d.pre_graph_module.2", s);
    g.id = linear(b, nm, g.id, w1, N, CKP__ACT_LEAKY, c->mlp_slope, &g.c);
    for (uint32_t l = 0; l < c->refine_gnn_layers; ++l) {
        snprintf(nm, sizeof nm, "refine_net.%d.pre_query_block.%u.conv.0", s, l);
        g.id = edgeconv(b, nm, g.id, N, g.c, &g.c);
    }
    snprintf(nm, sizeof nm, "refine_net.%d.query_block.mlps.0", s);
    int q = linear(b, nm, g.id, g.c, N, CKP__ACT_LEAKY, c->mlp_slope, &w1);
    snprintf(nm, sizeof nm, "refine_net.%d.query_block.mlps.2", s);
    q = linear(b, nm, q, w1, N, CKP__ACT_LEAKY, c->mlp_slope, &w2);
    snprintf(nm, sizeof nm, "refine_net.%d.query_block.mlps.4", s);
    q = linear(b, nm, q, w2, N, CKP__ACT_NONE, 0.f, &w1);
    o = new_op(b, CKP__OP_BITUPD);
    if (!o) return g;
    o->in = q;
    o->bitupd = (ckp__bitupd_op){.n = N, .level = (int32_t)c->init_bits + s};
    return g;
}

/* Mask head (seg_block): the 1x1 conv on the last decoder map, reordered into the CHW seg logits.
 */
static void mask_head(builder *b, map dec)
{
    b->group = CKP__G_SEG;
    map seg = conv(b, "seg_block", dec, 1, CKP__ACT_NONE, -1);
    ckp__op *o = new_op(b, CKP__OP_HWC2CHW);
    if (!o) return;
    o->in = seg.id;
    o->out = CKP__B_SEG;
    o->hwc2chw = (ckp__map_op){.c = seg.c, .h = seg.h, .w = seg.w};
}

/* Everything after the backbone, as in the paper's figure: the init head on the stride-32
 * features, then per code stage a decoder stage (twice the grid) and a refinement stage (one
 * more bit per axis), and the mask head on the last decoder map. */
static void heads(builder *b, const map feats[5])
{
    const int32_t S = (int32_t)(b->cfg->code_bits - b->cfg->init_bits);
    graph g = init_head(b, feats[4]);
    map dec = feats[4];
    for (int32_t s = 0; s < S; ++s) {
        dec = decoder_stage(b, s, dec, feats);
        g = refinement_stage(b, s, dec, g);
    }
    mask_head(b, dec);
}

ckp_status ckp__plan_build(ckp_context *ctx, const ckp_weights *w, ckp__plan **out)
{
    *out = NULL;
    ckp_model_config cfg;
    ckp_status st = ckp_weights_config(w, &cfg);
    if (st != CKP_OK) return st;
    ckp__plan *p = (ckp__plan *)ckp__calloc(1, sizeof *p);
    if (!p) return ckp__fail(CKP_E_NOMEM, "plan: out of memory");
    builder b = {ctx, w, &cfg, p, CKP__G_BACKBONE, CKP_OK, -1, -1};
    const int32_t S = (int32_t)cfg.input_size, N = (int32_t)cfg.n_keypoints, G = 1 << cfg.code_bits;
    /* fixed ids: sizes of the outputs (input and knn are bound at run time) */
    const size_t fixed[CKP__B_FIXED] = {(size_t)3 * S * S,
                                        (size_t)N,
                                        (size_t)cfg.code_bits * N,
                                        (size_t)cfg.code_bits * N,
                                        (size_t)2 * G * G,
                                        (size_t)N,
                                        (size_t)N,
                                        (size_t)N,
                                        0};
    for (int i = 0; i < CKP__B_FIXED; ++i)
        new_buf(&b, fixed[i]);
    map x = {-1, S, S, 3};
    ckp__op *o = new_op(&b, CKP__OP_CHW2HWC);
    if (o) {
        o->in = CKP__B_INPUT;
        o->chw2hwc = (ckp__map_op){.c = 3, .h = S, .w = S};
        x.id = o->out = new_buf(&b, (size_t)3 * S * S);
    }
    map feats[5] = {{0}};
    const int *blocks = ckp__resnet_blocks(cfg.backbone);
    if (blocks)
        resnet(&b, blocks, x, feats);
    else
        hrnet_w18(&b, x, feats);
    if (b.st == CKP_OK &&
        (feats[4].h * 32 != S || feats[4].c != (int32_t)ckp__backbone_channels(&cfg, 4)))
        b.st = ckp__fail(CKP_E_INTERNAL, "plan: backbone produced %dx%dx%d", feats[4].h, feats[4].w,
                         feats[4].c);
    if (b.st == CKP_OK) heads(&b, feats);
    /* k-NN tables, one buffer per object */
    if (b.st == CKP_OK) {
        p->n_objects = (int32_t)cfg.n_objects;
        p->knn = (cl_mem *)ckp__calloc(cfg.n_objects, sizeof *p->knn);
        if (!p->knn) b.st = ckp__fail(CKP_E_NOMEM, "plan: out of memory");
        const int32_t ki = ckp_weights_find(w, "keypoints.knn");
        const int32_t *knn = (const int32_t *)ckp_weights_tensor_data(w, ki);
        const size_t per = (size_t)N * cfg.graph_k;
        for (uint32_t i = 0; b.st == CKP_OK && i < cfg.n_objects; ++i)
            p->knn[i] = upload(&b, knn + i * per, per * sizeof(int32_t), "keypoints.knn");
    }
    if (b.st == CKP_OK)
        b.st = ckp__plan_memory(p, ctx->base_align,
                                ctx->max_alloc < SIZE_MAX ? (size_t)ctx->max_alloc : SIZE_MAX);
    if (b.st != CKP_OK) {
        ckp__plan_free(p);
        return b.st;
    }
    *out = p;
    return CKP_OK;
}

void ckp__plan_free(ckp__plan *p)
{
    if (!p) return;
    for (int32_t i = 0; i < p->n_ops; ++i) {
        if (p->ops[i].w) clReleaseMemObject(p->ops[i].w);
        if (p->ops[i].b) clReleaseMemObject(p->ops[i].b);
    }
    if (p->knn)
        for (int32_t i = 0; i < p->n_objects; ++i)
            if (p->knn[i]) clReleaseMemObject(p->knn[i]);
    ckp__free(p->knn);
    ckp__free(p->ops);
    ckp__free(p->buf_bytes);
    ckp__free(p->buf_share);
    ckp__free(p->buf_arena);
    ckp__free(p->buf_offset);
    ckp__free(p->arena_bytes);
    ckp__free(p);
}
