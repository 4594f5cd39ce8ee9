#define _POSIX_C_SOURCE 200809L
/*
 * session.c — per-thread inference state: a command queue, the session's own kernel objects
 * (clSetKernelArg is the one OpenCL call that is not thread-safe on a shared kernel), and every
 * intermediate buffer of the model's plan, allocated once (sub-buffers of the planned arenas,
 * alloc_planned). A forward pass only enqueues: one
 * enqueue function per op kind passes the op's named parameters (network.h) to its kernel's host
 * side.
 */
#include <stdio.h>
#include <string.h>
#include <time.h>

#include "graph_ops.h"
#include "map_ops.h"
#include "network.h"

/* From model.c */
const ckp__plan *ckp__model_plan(const ckp_model *m);
ckp_context *ckp__model_context(const ckp_model *m);

struct ckp_workspace {
    ckp_context *ctx;
    cl_mem *arenas;
    size_t *arena_bytes;
    int32_t n_arenas;
    int32_t refs; /* the caller's reference, then one per session in it */
    size_t device_bytes;
};

struct ckp_session {
    const ckp_model *model;
    ckp_context *ctx;
    cl_command_queue q;
    cl_kernel k[CKP__OP_COUNT];
    cl_mem *bufs;      /* per buffer id of the plan */
    cl_mem *arenas;    /* the planned arenas (NULL without the planner): its own, or ws->arenas */
    ckp_workspace *ws; /* NULL: the arenas are the session's own */
    int32_t n_bufs, n_arenas;
    int32_t max_batch; /* RoIs per forward pass the buffers hold: each is max_batch plan-sized */
    int32_t nb;        /* the RoIs of the pass being enqueued (1..max_batch) */
    size_t device_bytes;
    ckp_model_config cfg;
    double group_ms[CKP__G_COUNT];
};

/* Whether s->bufs[i] is a handle of the session's own: every buffer but the k-NN table (the
 * model's) and, without the planner, the views of a shared storage id (network.c scratch_buf). */
static int owns_buf(const ckp_session *s, const ckp__plan *p, int32_t i)
{
    return s->bufs[i] && i != CKP__B_KNN && (s->arenas || p->buf_share[i] == i);
}

void ckp_session_free(ckp_session *s)
{
    if (!s) return;
    if (s->q) clFinish(s->q);
    const ckp__plan *p = ckp__model_plan(s->model);
    if (s->bufs)
        for (int32_t i = 0; i < s->n_bufs; ++i)
            if (owns_buf(s, p, i)) clReleaseMemObject(s->bufs[i]);
    if (s->arenas && !s->ws) {
        for (int32_t a = 0; a < s->n_arenas; ++a)
            if (s->arenas[a]) clReleaseMemObject(s->arenas[a]);
        ckp__free(s->arenas);
    }
    for (int i = 0; i < CKP__OP_COUNT; ++i)
        if (s->k[i]) clReleaseKernel(s->k[i]);
    if (s->q) clReleaseCommandQueue(s->q);
    ckp__free(s->bufs);
    ckp_workspace_free(s->ws); /* the session's reference */
    ckp__free(s);
}

/* A device buffer of `bytes` in ctx, added to *total; the message names it "WHAT I". */
static ckp_status new_buffer(ckp_context *ctx, size_t bytes, cl_mem *out, size_t *total,
                             const char *what, int32_t i)
{
    cl_int err;
    *out = clCreateBuffer(ctx->cl, CL_MEM_READ_WRITE, bytes, NULL, &err);
    if (err == CL_SUCCESS) {
        *total += bytes;
        return CKP_OK;
    }
    *out = NULL;
    ckp_status st = ckp__cl_fail(err, "clCreateBuffer");
    ckp__error_prefix("%s %d (%zu bytes)", what, i, bytes);
    return st;
}

/* The planned layout (planner.c): one device buffer per arena and every intermediate buffer a
 * sub-buffer of its arena at its planned offset. Sub-buffers rather than an offset passed to
 * each kernel: the kernels and their host sides stay as they are (a cl_mem per buffer, no offset
 * argument to add to every kernel and launch), a sub-buffer is core OpenCL since 1.1 (the library
 * needs 1.2), and the offsets satisfy its one requirement, an origin aligned to
 * CL_DEVICE_MEM_BASE_ADDR_ALIGN (planner.c aligns to it). OpenCL leaves undefined only the
 * concurrent use of overlapping sub-buffers (a write through one while another is read or
 * written); a session's queue is in order, so its commands never run concurrently, and two
 * buffers live at the same op, in particular any two one kernel takes, never overlap (planner.c
 * checks it). */
static ckp_status alloc_planned(ckp_session *s, const ckp__plan *p)
{
    ckp_status st = CKP_OK;
    if (s->ws) { /* the workspace's arenas (ckp_session_create_in_workspace checked the fit) */
        s->arenas = s->ws->arenas;
        s->n_arenas = s->ws->n_arenas;
    } else {
        s->arenas = (cl_mem *)ckp__calloc((size_t)p->n_arenas + 1, sizeof *s->arenas);
        if (!s->arenas) return ckp__fail(CKP_E_NOMEM, "out of memory");
        s->n_arenas = p->n_arenas;
        for (int32_t a = 0; st == CKP_OK && a < p->n_arenas; ++a)
            st = new_buffer(s->ctx, p->arena_bytes[a] * (size_t)s->max_batch, &s->arenas[a],
                            &s->device_bytes, "activation arena", a);
    }
    /* a batch of B: every size and offset times B (still multiples of the base alignment), so
     * that each buffer holds B single-RoI buffers one after another and the plan's overlaps stay
     * as they were */
    const size_t B = (size_t)s->max_batch;
    for (int32_t i = 0; st == CKP_OK && i < p->n_bufs; ++i) {
        if (p->buf_arena[i] < 0) continue;
        const cl_buffer_region r = {p->buf_offset[i] * B, p->buf_bytes[i] * B};
        cl_int err;
        s->bufs[i] = clCreateSubBuffer(s->arenas[p->buf_arena[i]], CL_MEM_READ_WRITE,
                                       CL_BUFFER_CREATE_TYPE_REGION, &r, &err);
        if (err != CL_SUCCESS) {
            s->bufs[i] = NULL;
            st = ckp__cl_fail(err, "clCreateSubBuffer");
            ckp__error_prefix("activation buffer %d (%zu bytes at %zu in arena %d)", i, r.size,
                              r.origin, p->buf_arena[i]);
        }
    }
    return st;
}

/* Without the planner (CKP_CTX_NO_ACTIVATION_PLAN): a device buffer per storage id. */
static ckp_status alloc_unplanned(ckp_session *s, const ckp__plan *p)
{
    ckp_status st = CKP_OK;
    for (int32_t i = 0; st == CKP_OK && i < p->n_bufs; ++i)
        if (i != CKP__B_KNN && p->buf_bytes[i] != 0 && p->buf_share[i] == i)
            st = new_buffer(s->ctx, p->buf_bytes[i] * (size_t)s->max_batch, &s->bufs[i],
                            &s->device_bytes, "activation buffer", i);
    for (int32_t i = 0; st == CKP_OK && i < p->n_bufs; ++i)
        if (p->buf_share[i] != i) s->bufs[i] = s->bufs[p->buf_share[i]];
    return st;
}

static ckp_status session_create(ckp_model *m, ckp_workspace *ws, int32_t max_batch,
                                 ckp_session **out)
{
    ckp_session *s = (ckp_session *)ckp__calloc(1, sizeof *s);
    if (!s) return ckp__fail(CKP_E_NOMEM, "out of memory");
    s->model = m;
    s->max_batch = max_batch;
    s->nb = 1;
    s->ctx = ckp__model_context(m);
    if (ws) {
        s->ws = ws;
        ++ws->refs;
    }
    ckp_model_get_config(m, &s->cfg);
    const ckp__plan *p = ckp__model_plan(m);
    ckp_status st = CKP_OK;
    cl_int err;
    s->q = clCreateCommandQueue(s->ctx->cl, s->ctx->device,
                                (s->ctx->flags & CKP_CTX_PROFILING) ? CL_QUEUE_PROFILING_ENABLE : 0,
                                &err);
    if (err != CL_SUCCESS) {
        s->q = NULL;
        st = ckp__cl_fail(err, "clCreateCommandQueue");
    }
    for (int i = 0; st == CKP_OK && i < CKP__OP_COUNT; ++i) {
        s->k[i] = clCreateKernel(s->ctx->program, ckp__op_kernel_names[i], &err);
        if (err != CL_SUCCESS) {
            s->k[i] = NULL;
            st = ckp__cl_fail(err, "clCreateKernel");
            ckp__error_prefix("kernel '%s'", ckp__op_kernel_names[i]);
        }
    }
    if (st == CKP_OK) {
        s->bufs = (cl_mem *)ckp__calloc((size_t)p->n_bufs, sizeof *s->bufs);
        if (!s->bufs)
            st = ckp__fail(CKP_E_NOMEM, "out of memory");
        else
            s->n_bufs = p->n_bufs;
    }
    for (int32_t i = 0; st == CKP_OK && i < p->n_bufs; ++i)
        if (p->buf_bytes[i] * (size_t)max_batch > s->ctx->max_alloc)
            st = ckp__fail(CKP_E_CL_RESOURCES,
                           "activation buffer %d needs %.1f MiB, device max allocation is %.1f MiB",
                           i, (double)p->buf_bytes[i] * max_batch / 1048576.0,
                           (double)s->ctx->max_alloc / 1048576.0);
    if (st == CKP_OK)
        st = (s->ctx->flags & CKP_CTX_NO_ACTIVATION_PLAN) ? alloc_unplanned(s, p)
                                                          : alloc_planned(s, p);
    if (st != CKP_OK) {
        ckp_session_free(s);
        return st;
    }
    *out = s;
    return CKP_OK;
}

ckp_status ckp_session_create(ckp_model *m, ckp_session **out)
{
    if (out) *out = NULL;
    ckp__clear_error();
    if (!m || !out) return ckp__fail(CKP_E_INVALID_ARG, "ckp_session_create: NULL argument");
    return session_create(m, NULL, 1, out);
}

ckp_status ckp_session_create_batched(ckp_model *m, int32_t max_batch, ckp_session **out)
{
    if (out) *out = NULL;
    ckp__clear_error();
    if (!m || !out)
        return ckp__fail(CKP_E_INVALID_ARG, "ckp_session_create_batched: NULL argument");
    if (max_batch < 1 || max_batch > CKP_MAX_BATCH)
        return ckp__fail(CKP_E_INVALID_ARG, "ckp_session_create_batched: max_batch %d (1..%d)",
                         (int)max_batch, CKP_MAX_BATCH);
    return session_create(m, NULL, max_batch, out);
}

int32_t ckp_session_max_batch(const ckp_session *s)
{
    return s ? s->max_batch : 0;
}

size_t ckp_session_device_bytes(const ckp_session *s)
{
    return s ? s->device_bytes : 0;
}

/* ---- workspaces: arenas shared by sessions of several models ------------------------------- */

void ckp_workspace_free(ckp_workspace *ws)
{
    if (!ws || --ws->refs > 0) return;
    for (int32_t a = 0; ws->arenas && a < ws->n_arenas; ++a)
        if (ws->arenas[a]) clReleaseMemObject(ws->arenas[a]);
    ckp__free(ws->arenas);
    ckp__free(ws->arena_bytes);
    ckp__free(ws);
}

size_t ckp_workspace_device_bytes(const ckp_workspace *ws)
{
    return ws ? ws->device_bytes : 0;
}

ckp_status ckp_workspace_create(ckp_context *ctx, ckp_model *const *models, int32_t n_models,
                                ckp_workspace **out)
{
    if (out) *out = NULL;
    ckp__clear_error();
    if (!ctx || !models || !out)
        return ckp__fail(CKP_E_INVALID_ARG, "ckp_workspace_create: NULL argument");
    if (n_models < 1 || n_models > 1024)
        return ckp__fail(CKP_E_INVALID_ARG, "ckp_workspace_create: %d models (1..1024)",
                         (int)n_models);
    if (ctx->flags & CKP_CTX_NO_ACTIVATION_PLAN)
        return ckp__fail(CKP_E_INVALID_ARG, "a workspace needs the activation planner (the "
                                            "context has CKP_CTX_NO_ACTIVATION_PLAN)");
    int32_t n_arenas = 0;
    for (int32_t j = 0; j < n_models; ++j) {
        if (!models[j])
            return ckp__fail(CKP_E_INVALID_ARG, "ckp_workspace_create: models[%d] is NULL", (int)j);
        if (ckp__model_context(models[j]) != ctx)
            return ckp__fail(CKP_E_INVALID_ARG, "models[%d] belongs to another context", (int)j);
        const ckp__plan *p = ckp__model_plan(models[j]);
        if (p->n_arenas > n_arenas) n_arenas = p->n_arenas;
    }
    ckp_workspace *ws = (ckp_workspace *)ckp__calloc(1, sizeof *ws);
    if (!ws) return ckp__fail(CKP_E_NOMEM, "out of memory");
    ws->ctx = ctx;
    ws->refs = 1;
    ws->arenas = (cl_mem *)ckp__calloc((size_t)n_arenas + 1, sizeof *ws->arenas);
    ws->arena_bytes = (size_t *)ckp__calloc((size_t)n_arenas + 1, sizeof *ws->arena_bytes);
    if (!ws->arenas || !ws->arena_bytes) {
        ckp_workspace_free(ws);
        return ckp__fail(CKP_E_NOMEM, "out of memory");
    }
    ws->n_arenas = n_arenas;
    for (int32_t j = 0; j < n_models; ++j) { /* arena a: the largest arena a of any model */
        const ckp__plan *p = ckp__model_plan(models[j]);
        for (int32_t a = 0; a < p->n_arenas; ++a)
            if (p->arena_bytes[a] > ws->arena_bytes[a]) ws->arena_bytes[a] = p->arena_bytes[a];
    }
    ckp_status st = CKP_OK;
    for (int32_t a = 0; st == CKP_OK && a < n_arenas; ++a)
        st = new_buffer(ctx, ws->arena_bytes[a], &ws->arenas[a], &ws->device_bytes,
                        "workspace arena", a);
    if (st != CKP_OK) {
        ckp_workspace_free(ws);
        return st;
    }
    *out = ws;
    return CKP_OK;
}

ckp_status ckp_session_create_in_workspace(ckp_model *m, ckp_workspace *ws, ckp_session **out)
{
    if (out) *out = NULL;
    ckp__clear_error();
    if (!m || !ws || !out)
        return ckp__fail(CKP_E_INVALID_ARG, "ckp_session_create_in_workspace: NULL argument");
    if (ckp__model_context(m) != ws->ctx)
        return ckp__fail(CKP_E_INVALID_ARG, "the model and the workspace have different contexts");
    const ckp__plan *p = ckp__model_plan(m);
    for (int32_t a = 0; a < p->n_arenas; ++a)
        if (a >= ws->n_arenas || p->arena_bytes[a] > ws->arena_bytes[a])
            return ckp__fail(CKP_E_INVALID_ARG,
                             "the model's activation arena %d (%zu bytes) does not fit the "
                             "workspace (%zu bytes there): list the model at "
                             "ckp_workspace_create",
                             (int)a, p->arena_bytes[a], a < ws->n_arenas ? ws->arena_bytes[a] : 0);
    return session_create(m, ws, 1, out);
}

/* ---- one enqueue function per op kind (network.h), over the session's buffers ---------------- */
static cl_mem buf(const ckp_session *s, int32_t id)
{
    return id >= 0 ? s->bufs[id] : NULL;
}

static ckp_status enqueue_conv(const ckp_session *s, cl_kernel k, const ckp__op *o)
{
    ckp__conv_desc d = o->conv;
    int32_t nb = s->nb;
    if (d.w_row_stride != 0) { /* a Winograd product: one 1x1 pass over the nb RoIs' tiles */
        d.w *= nb, d.ow *= nb;
        nb = 1;
    }
    return ckp__conv_enqueue(&s->ctx->tuning, s->q, k, &d, buf(s, o->in), o->w, o->b,
                             buf(s, o->res), buf(s, o->out), nb);
}

static ckp_status enqueue_convt(const ckp_session *s, cl_kernel k, const ckp__op *o)
{
    const ckp__convt_op *p = &o->convt;
    return ckp__convt_enqueue(&s->ctx->tuning, s->q, k, p->h, p->w, p->ci, p->co, buf(s, o->in),
                              o->w, o->b, buf(s, o->out), p->act, p->slope, s->nb);
}

static ckp_status enqueue_maxpool(const ckp_session *s, cl_kernel k, const ckp__op *o)
{
    const ckp__map_op *p = &o->maxpool;
    return ckp__maxpool3s2_enqueue(&s->ctx->tuning, s->q, k, p->h, p->w, p->c, buf(s, o->in),
                                   buf(s, o->out), s->nb);
}

static ckp_status enqueue_addup(const ckp_session *s, cl_kernel k, const ckp__op *o)
{
    const ckp__addup_op *p = &o->addup;
    return ckp__add_upsample_enqueue(&s->ctx->tuning, s->q, k, p->h, p->w, p->c, p->shift,
                                     buf(s, o->in), buf(s, o->in2), buf(s, o->out), p->relu, s->nb);
}

static ckp_status enqueue_bilinear(const ckp_session *s, cl_kernel k, const ckp__op *o)
{
    const ckp__bilinear_op *p = &o->bilinear;
    return ckp__upsample_bilinear_concat_enqueue(&s->ctx->tuning, s->q, k, p->h, p->w, p->ca, p->cb,
                                                 buf(s, o->in), buf(s, o->in2), buf(s, o->out),
                                                 s->nb);
}

static ckp_status enqueue_chw2hwc(const ckp_session *s, cl_kernel k, const ckp__op *o)
{
    const ckp__map_op *p = &o->chw2hwc;
    return ckp__chw_to_hwc_enqueue(&s->ctx->tuning, s->q, k, p->c, p->h, p->w, buf(s, o->in),
                                   buf(s, o->out), s->nb);
}

static ckp_status enqueue_hwc2chw(const ckp_session *s, cl_kernel k, const ckp__op *o)
{
    const ckp__map_op *p = &o->hwc2chw;
    return ckp__hwc_to_chw_enqueue(&s->ctx->tuning, s->q, k, p->c, p->h, p->w, buf(s, o->in),
                                   buf(s, o->out), s->nb);
}

static ckp_status enqueue_linear(const ckp_session *s, cl_kernel k, const ckp__op *o)
{
    const ckp__linear_op *p = &o->linear;
    /* the batch's rows are one matrix: nb * n rows of stride ldx */
    return ckp__linear_enqueue(&s->ctx->tuning, s->q, k, p->n * s->nb, p->ci, p->co, buf(s, o->in),
                               p->ldx, o->w, o->b, buf(s, o->out), p->co, 0, p->act, p->slope);
}

static ckp_status enqueue_edgeconv(const ckp_session *s, cl_kernel k, const ckp__op *o)
{
    const ckp__edgeconv_op *p = &o->edgeconv;
    return ckp__edgeconv_max_enqueue(&s->ctx->tuning, s->q, k, p->n, p->c, p->k, buf(s, o->in),
                                     buf(s, o->in2), o->b, p->slope, buf(s, o->out), p->c, 0,
                                     s->nb);
}

static ckp_status enqueue_patch(const ckp_session *s, cl_kernel k, const ckp__op *o)
{
    const ckp__patch_op *p = &o->patch;
    cl_mem const *B = s->bufs;
    return ckp__patch_gather_enqueue(&s->ctx->tuning, s->q, k, p->n, p->grid, p->p, buf(s, o->in),
                                     B[CKP__B_X_ID], B[CKP__B_Y_ID], B[CKP__B_ROI], buf(s, o->out),
                                     p->ldo, s->nb);
}

static ckp_status enqueue_transpose(const ckp_session *s, cl_kernel k, const ckp__op *o)
{
    const ckp__transpose_op *p = &o->transpose;
    return ckp__transpose_enqueue(&s->ctx->tuning, s->q, k, p->rows, p->cols, buf(s, o->in),
                                  buf(s, o->out), s->nb);
}

static ckp_status enqueue_initdec(const ckp_session *s, cl_kernel k, const ckp__op *o)
{
    const ckp__initdec_op *p = &o->initdec;
    cl_mem const *B = s->bufs;
    return ckp__init_decode_enqueue(&s->ctx->tuning, s->q, k, p->n, p->bits,
                                    (int32_t)s->cfg.code_bits, buf(s, o->in), B[CKP__B_ROI_LOGITS],
                                    B[CKP__B_X_LOGITS], B[CKP__B_Y_LOGITS], B[CKP__B_X_ID],
                                    B[CKP__B_Y_ID], B[CKP__B_ROI], s->nb);
}

static ckp_status enqueue_bitupd(const ckp_session *s, cl_kernel k, const ckp__op *o)
{
    const ckp__bitupd_op *p = &o->bitupd;
    cl_mem const *B = s->bufs;
    return ckp__bit_update_enqueue(&s->ctx->tuning, s->q, k, p->n, p->level,
                                   (int32_t)s->cfg.code_bits, buf(s, o->in), B[CKP__B_X_LOGITS],
                                   B[CKP__B_Y_LOGITS], B[CKP__B_X_ID], B[CKP__B_Y_ID], s->nb);
}

/* ckp_copy_cols (kernels/util.cl): CKP_UTIL_VEC columns per work-item, local size t->wg_util
 * along dim 0 (0: the runtime's choice). */
static ckp_status enqueue_copycols(const ckp_session *s, cl_kernel k, const ckp__op *o)
{
    const ckp__copycols_op *p = &o->copycols;
    const ckp__tuning *t = &s->ctx->tuning;
    const cl_mem dst = buf(s, o->out), src = buf(s, o->in);
    const cl_int rows = p->n * s->nb; /* the batch's rows are one matrix */
    const ckp__karg args[] = {CKP__KARG(dst),  CKP__KARG(p->ldd), CKP__KARG(p->off), CKP__KARG(src),
                              CKP__KARG(p->c), CKP__KARG(rows),   CKP__KARG(p->c)};
    const size_t items[2] = {(size_t)rows, ((size_t)p->c + t->util_vec - 1) / t->util_vec};
    return ckp__launch(s->q, k, "ckp_copy_cols", args, CKP__COUNT(args), 2, items, t->wg_util);
}

static ckp_status enqueue_wino_in(const ckp_session *s, cl_kernel k, const ckp__op *o)
{
    const ckp__wino_in_op *p = &o->wino_in;
    return ckp__wino_in_enqueue(s->q, k, p->h, p->w, p->c, p->ty0, p->rows, buf(s, o->in),
                                buf(s, o->out), s->nb);
}

static ckp_status enqueue_wino_out(const ckp_session *s, cl_kernel k, const ckp__op *o)
{
    const ckp__wino_out_op *p = &o->wino_out;
    return ckp__wino_out_enqueue(s->q, k, p->oh, p->ow, p->co, p->ty0, p->rows, buf(s, o->in), o->b,
                                 buf(s, o->res), buf(s, o->out), p->act, p->slope, s->nb);
}

/* The dispatch, from the op table (network.h). */
typedef ckp_status enqueue_fn(const ckp_session *s, cl_kernel k, const ckp__op *o);
#define CKP__OP_ENQUEUE(KIND, member, params, kernel) enqueue_##member,
static enqueue_fn *const k_enqueue[CKP__OP_COUNT] = {CKP__OP_KINDS(CKP__OP_ENQUEUE)};
#undef CKP__OP_ENQUEUE

static double now_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e3 + (double)ts.tv_nsec * 1e-6;
}

static ckp_status read_out(ckp_session *s, int id, void *dst, size_t bytes)
{
    if (!dst) return CKP_OK;
    cl_int err = clEnqueueReadBuffer(s->q, s->bufs[id], CL_TRUE, 0, bytes, dst, 0, NULL, NULL);
    return err == CL_SUCCESS ? CKP_OK : ckp__cl_fail(err, "clEnqueueReadBuffer");
}

/* One forward pass of nb (1..max_batch) RoIs: chw [nb][3][S][S] in, every output [nb][...]. */
static ckp_status forward(ckp_session *s, const float *chw, int32_t nb, int32_t obj_index,
                          ckp_net_outputs *out, int timed)
{
    const ckp__plan *p = ckp__model_plan(s->model);
    const ckp_model_config *c = &s->cfg;
    const size_t S = c->input_size, G = (size_t)1 << c->code_bits;
    const size_t N = (size_t)c->n_keypoints * nb; /* keypoints of the batch */
    s->nb = nb;
    cl_int err = clEnqueueWriteBuffer(s->q, s->bufs[CKP__B_INPUT], CL_FALSE, 0,
                                      3 * S * S * nb * sizeof(float), chw, 0, NULL, NULL);
    if (err != CL_SUCCESS) return ckp__cl_fail(err, "clEnqueueWriteBuffer(input)");
    s->bufs[CKP__B_KNN] = p->knn[obj_index];
    for (int g = 0; g < CKP__G_COUNT; ++g)
        s->group_ms[g] = 0;
    double t0 = timed ? now_ms() : 0;
    int cur_group = p->n_ops ? p->ops[0].group : 0;
    for (int32_t i = 0; i < p->n_ops; ++i) {
        if (timed && p->ops[i].group != cur_group) {
            clFinish(s->q);
            double t1 = now_ms();
            s->group_ms[cur_group] += t1 - t0;
            t0 = t1;
            cur_group = p->ops[i].group;
        }
        const ckp__op *o = &p->ops[i];
        ckp_status st = k_enqueue[o->kind](s, s->k[o->kind], o);
        if (st != CKP_OK) {
            clFinish(s->q);
            ckp__error_prefix("op %d (%s)", i, ckp__op_kernel_names[o->kind]);
            return st;
        }
    }
    if (timed) {
        clFinish(s->q);
        s->group_ms[cur_group] += now_ms() - t0;
    }
    ckp_status st = CKP_OK;
    if (out) {
        const size_t cb = c->code_bits;
        if (st == CKP_OK) st = read_out(s, CKP__B_ROI_LOGITS, out->roi_logits, N * sizeof(float));
        if (st == CKP_OK) st = read_out(s, CKP__B_X_LOGITS, out->x_logits, cb * N * sizeof(float));
        if (st == CKP_OK) st = read_out(s, CKP__B_Y_LOGITS, out->y_logits, cb * N * sizeof(float));
        if (st == CKP_OK)
            st = read_out(s, CKP__B_SEG, out->seg_logits, 2 * G * G * nb * sizeof(float));
        if (st == CKP_OK) st = read_out(s, CKP__B_X_ID, out->x_id, N * sizeof(int32_t));
        if (st == CKP_OK) st = read_out(s, CKP__B_Y_ID, out->y_id, N * sizeof(int32_t));
    }
    err = clFinish(s->q);
    if (st == CKP_OK && err != CL_SUCCESS) st = ckp__cl_fail(err, "clFinish");
    return st;
}

ckp_status ckp_session_run_tensors(ckp_session *s, const float *chw, int32_t n, int32_t obj_index,
                                   ckp_net_outputs *out)
{
    ckp__clear_error();
    if (!s || !chw || !out)
        return ckp__fail(CKP_E_INVALID_ARG, "ckp_session_run_tensors: NULL argument");
    if (n < 1 || n > s->max_batch)
        return ckp__fail(CKP_E_INVALID_ARG, "%d RoIs for a session of max_batch %d", (int)n,
                         (int)s->max_batch);
    if (obj_index < 0 || (uint32_t)obj_index >= s->cfg.n_objects)
        return ckp__fail(CKP_E_INVALID_ARG, "obj_index %d is not in 0..%u (model has %u object(s))",
                         obj_index, s->cfg.n_objects - 1, s->cfg.n_objects);
    return forward(s, chw, n, obj_index, out, 0);
}

ckp_status ckp_session_run_tensor(ckp_session *s, const float *chw, int32_t obj_index,
                                  ckp_net_outputs *out)
{
    ckp__clear_error();
    if (!s || !chw || !out)
        return ckp__fail(CKP_E_INVALID_ARG, "ckp_session_run_tensor: NULL argument");
    return ckp_session_run_tensors(s, chw, 1, obj_index, out);
}

ckp_status ckp_session_warmup(ckp_session *s)
{
    ckp__clear_error();
    if (!s) return ckp__fail(CKP_E_INVALID_ARG, "ckp_session_warmup: NULL session");
    const size_t S = s->cfg.input_size;
    float *x = (float *)ckp__calloc(3 * S * S, sizeof *x);
    if (!x) return ckp__fail(CKP_E_NOMEM, "ckp_session_warmup: out of memory");
    ckp_net_outputs none = {0};
    ckp_status st = forward(s, x, 1, 0, &none, 0);
    ckp__free(x);
    if (st == CKP_OK) ckp__program_cache_store(s->ctx);
    return st;
}

ckp_status ckp_session_profile(ckp_session *s, const float *chw, int32_t obj_index,
                               ckp_profile *out)
{
    ckp__clear_error();
    if (!s || !chw || !out)
        return ckp__fail(CKP_E_INVALID_ARG, "ckp_session_profile: NULL argument");
    if (obj_index < 0 || (uint32_t)obj_index >= s->cfg.n_objects)
        return ckp__fail(CKP_E_INVALID_ARG, "obj_index %d out of range", obj_index);
    memset(out, 0, sizeof *out);
    double t0 = now_ms();
    ckp_status st = forward(s, chw, 1, obj_index, NULL, 1);
    out->total_ms = now_ms() - t0;
    out->n_groups = CKP__G_COUNT;
    for (int g = 0; g < CKP__G_COUNT; ++g) {
        out->group_ms[g] = s->group_ms[g];
        snprintf(out->group_name[g], sizeof out->group_name[g], "%s", ckp__op_group_names[g]);
    }
    return st;
}

const ckp_model *ckp__session_model(const ckp_session *s);
const ckp_model *ckp__session_model(const ckp_session *s)
{
    return s->model;
}
