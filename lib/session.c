#define _POSIX_C_SOURCE 200809L
/*
 * session.c — per-thread inference state: a command queue, the session's own kernel objects
 * (clSetKernelArg is the one OpenCL call that is not thread-safe on a shared kernel), and every
 * intermediate buffer of the model's plan, allocated once. A forward pass only enqueues.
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

struct ckp_session {
    const ckp_model *model;
    ckp_context *ctx;
    cl_command_queue q;
    cl_kernel k[CKP__OP_COUNT];
    cl_mem *bufs;
    int32_t n_bufs;
    size_t device_bytes;
    ckp_model_config cfg;
    double group_ms[CKP__G_COUNT];
};

void ckp_session_free(ckp_session *s)
{
    if (!s) return;
    if (s->q) clFinish(s->q);
    if (s->bufs)
        for (int32_t i = 0; i < s->n_bufs; ++i)
            if (s->bufs[i] && i != CKP__B_KNN) clReleaseMemObject(s->bufs[i]);
    for (int i = 0; i < CKP__OP_COUNT; ++i)
        if (s->k[i]) clReleaseKernel(s->k[i]);
    if (s->q) clReleaseCommandQueue(s->q);
    ckp__free(s->bufs);
    ckp__free(s);
}

ckp_status ckp_session_create(ckp_model *m, ckp_session **out)
{
    if (out) *out = NULL;
    ckp__clear_error();
    if (!m || !out) return ckp__fail(CKP_E_INVALID_ARG, "ckp_session_create: NULL argument");
    ckp_session *s = (ckp_session *)ckp__calloc(1, sizeof *s);
    if (!s) return ckp__fail(CKP_E_NOMEM, "out of memory");
    s->model = m;
    s->ctx = ckp__model_context(m);
    ckp_model_get_config(m, &s->cfg);
    const ckp__plan *p = ckp__model_plan(m);
    ckp_status st = CKP_OK;
    cl_int err;
    s->q = clCreateCommandQueue(s->ctx->cl, s->ctx->device,
                                (s->ctx->flags & CKP_CTX_PROFILING) ? CL_QUEUE_PROFILING_ENABLE : 0, &err);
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
        if (!s->bufs) st = ckp__fail(CKP_E_NOMEM, "out of memory");
        else s->n_bufs = p->n_bufs;
    }
    for (int32_t i = 0; st == CKP_OK && i < p->n_bufs; ++i) {
        if (i == CKP__B_KNN || p->buf_bytes[i] == 0) continue;
        if (p->buf_bytes[i] > s->ctx->max_alloc) {
            st = ckp__fail(CKP_E_CL_RESOURCES, "activation buffer %d needs %.1f MiB, device max allocation is %.1f MiB", i,
                           (double)p->buf_bytes[i] / 1048576.0, (double)s->ctx->max_alloc / 1048576.0);
            break;
        }
        s->bufs[i] = clCreateBuffer(s->ctx->cl, CL_MEM_READ_WRITE, p->buf_bytes[i], NULL, &err);
        if (err != CL_SUCCESS) {
            s->bufs[i] = NULL;
            st = ckp__cl_fail(err, "clCreateBuffer");
            ckp__error_prefix("activation buffer %d (%zu bytes)", i, p->buf_bytes[i]);
        } else {
            s->device_bytes += p->buf_bytes[i];
        }
    }
    if (st != CKP_OK) {
        ckp_session_free(s);
        return st;
    }
    *out = s;
    return CKP_OK;
}

size_t ckp_session_device_bytes(const ckp_session *s) { return s ? s->device_bytes : 0; }

static ckp_status enqueue_op(ckp_session *s, const ckp__op *o)
{
    cl_mem *B = s->bufs;
    cl_command_queue q = s->q;
    cl_kernel k = s->k[o->kind];
    const int32_t *d = o->d;
    const ckp__tuning *t = &s->ctx->tuning;
#define M(id) ((id) >= 0 ? B[(id)] : NULL)
    switch (o->kind) {
    case CKP__OP_CONV:
        return ckp__conv_enqueue(t, q, k, &o->conv, M(o->in), o->w, o->b, M(o->res), M(o->out));
    case CKP__OP_CONVT:
        return ckp__convt_enqueue(t, q, k, d[0], d[1], d[2], d[3], M(o->in), o->w, o->b, M(o->out),
                                  (ckp__conv_act)o->act, o->slope);
    case CKP__OP_MAXPOOL:
        return ckp__maxpool3s2_enqueue(t, q, k, d[0], d[1], d[2], M(o->in), M(o->out));
    case CKP__OP_ADDUP:
        return ckp__add_upsample_enqueue(t, q, k, d[0], d[1], d[2], d[3], M(o->in), M(o->in2), M(o->out), d[4]);
    case CKP__OP_BILINEAR:
        return ckp__upsample_bilinear_concat_enqueue(t, q, k, d[0], d[1], d[2], d[3], M(o->in), M(o->in2), M(o->out));
    case CKP__OP_CHW2HWC:
        return ckp__chw_to_hwc_enqueue(t, q, k, d[0], d[1], d[2], M(o->in), M(o->out));
    case CKP__OP_HWC2CHW:
        return ckp__hwc_to_chw_enqueue(t, q, k, d[0], d[1], d[2], M(o->in), M(o->out));
    case CKP__OP_LINEAR:
        return ckp__linear_enqueue(t, q, k, d[0], d[1], d[2], M(o->in), d[3], o->w, o->b, M(o->out), d[2], 0,
                                   (ckp__conv_act)o->act, o->slope);
    case CKP__OP_EDGE:
        return ckp__edgeconv_max_enqueue(t, q, k, d[0], d[1], d[2], M(o->in), M(o->in2), o->b, o->slope, M(o->out),
                                         d[1], 0);
    case CKP__OP_PATCH:
        return ckp__patch_gather_enqueue(t, q, k, d[0], d[1], d[2], M(o->in), B[CKP__B_X_ID], B[CKP__B_Y_ID],
                                         B[CKP__B_ROI], M(o->out), d[3]);
    case CKP__OP_TRANSPOSE:
        return ckp__transpose_enqueue(t, q, k, d[0], d[1], M(o->in), M(o->out));
    case CKP__OP_INITDEC:
        return ckp__init_decode_enqueue(t, q, k, d[0], d[1], M(o->in), B[CKP__B_ROI_LOGITS], B[CKP__B_X_LOGITS],
                                        B[CKP__B_Y_LOGITS], B[CKP__B_X_ID], B[CKP__B_Y_ID], B[CKP__B_ROI]);
    case CKP__OP_BITUPD:
        return ckp__bit_update_enqueue(t, q, k, d[0], d[1], M(o->in), B[CKP__B_X_LOGITS], B[CKP__B_Y_LOGITS],
                                       B[CKP__B_X_ID], B[CKP__B_Y_ID]);
    case CKP__OP_COPYCOLS: {
        const cl_int n = d[0], c = d[1], ldd = d[2], off = d[3];
        const cl_mem dst = M(o->out), src = M(o->in);
        cl_int err = clSetKernelArg(k, 0, sizeof dst, &dst);
        if (err == CL_SUCCESS) err = clSetKernelArg(k, 1, sizeof ldd, &ldd);
        if (err == CL_SUCCESS) err = clSetKernelArg(k, 2, sizeof off, &off);
        if (err == CL_SUCCESS) err = clSetKernelArg(k, 3, sizeof src, &src);
        if (err == CL_SUCCESS) err = clSetKernelArg(k, 4, sizeof c, &c);
        if (err == CL_SUCCESS) err = clSetKernelArg(k, 5, sizeof n, &n);
        if (err == CL_SUCCESS) err = clSetKernelArg(k, 6, sizeof c, &c);
        if (err != CL_SUCCESS) return ckp__cl_fail(err, "clSetKernelArg(ckp_copy_cols)");
        /* CKP_UTIL_VEC columns per work-item; local size t->wg_util along dim 0 (0: NULL) */
        size_t lx = 0;
        if (t->wg_util > 0) {
            ckp_status st = ckp__tuning_local_size(q, k, (size_t)n, t->wg_util, &lx);
            if (st != CKP_OK) return st;
        }
        const size_t g[2] = {lx ? ((size_t)n + lx - 1) / lx * lx : (size_t)n,
                             ((size_t)c + t->util_vec - 1) / t->util_vec};
        const size_t l[2] = {lx, 1};
        err = clEnqueueNDRangeKernel(q, k, 2, NULL, g, lx ? l : NULL, 0, NULL, NULL);
        return err == CL_SUCCESS ? CKP_OK : ckp__cl_fail(err, "clEnqueueNDRangeKernel(ckp_copy_cols)");
    }
    case CKP__OP_WINO_IN:
        return ckp__wino_in_enqueue(q, k, d[0], d[1], d[2], M(o->in), M(o->out));
    case CKP__OP_WINO_OUT:
        return ckp__wino_out_enqueue(q, k, d[0], d[1], d[2], M(o->in), o->b, M(o->res), M(o->out),
                                     (ckp__conv_act)o->act, o->slope);
    default:
        return ckp__fail(CKP_E_INTERNAL, "unknown op kind %d", o->kind);
    }
#undef M
}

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

ckp_status ckp__session_forward(ckp_session *s, const float *chw, int32_t obj_index, ckp_net_outputs *out,
                                int timed);

ckp_status ckp__session_forward(ckp_session *s, const float *chw, int32_t obj_index, ckp_net_outputs *out, int timed)
{
    const ckp__plan *p = ckp__model_plan(s->model);
    const ckp_model_config *c = &s->cfg;
    const size_t S = c->input_size, N = c->n_keypoints, G = (size_t)1 << c->code_bits;
    cl_int err = clEnqueueWriteBuffer(s->q, s->bufs[CKP__B_INPUT], CL_FALSE, 0, 3 * S * S * sizeof(float), chw, 0,
                                      NULL, NULL);
    if (err != CL_SUCCESS) return ckp__cl_fail(err, "clEnqueueWriteBuffer(input)");
    s->bufs[CKP__B_KNN] = p->knn[obj_index];
    for (int g = 0; g < CKP__G_COUNT; ++g) s->group_ms[g] = 0;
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
        ckp_status st = enqueue_op(s, &p->ops[i]);
        if (st != CKP_OK) {
            clFinish(s->q);
            ckp__error_prefix("op %d (%s)", i, ckp__op_kernel_names[p->ops[i].kind]);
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
        if (st == CKP_OK) st = read_out(s, CKP__B_SEG, out->seg_logits, 2 * G * G * sizeof(float));
        if (st == CKP_OK) st = read_out(s, CKP__B_X_ID, out->x_id, N * sizeof(int32_t));
        if (st == CKP_OK) st = read_out(s, CKP__B_Y_ID, out->y_id, N * sizeof(int32_t));
    }
    err = clFinish(s->q);
    if (st == CKP_OK && err != CL_SUCCESS) st = ckp__cl_fail(err, "clFinish");
    return st;
}

ckp_status ckp_session_run_tensor(ckp_session *s, const float *chw, int32_t obj_index, ckp_net_outputs *out)
{
    ckp__clear_error();
    if (!s || !chw || !out) return ckp__fail(CKP_E_INVALID_ARG, "ckp_session_run_tensor: NULL argument");
    if (obj_index < 0 || (uint32_t)obj_index >= s->cfg.n_objects)
        return ckp__fail(CKP_E_INVALID_ARG, "obj_index %d is not in 0..%u (model has %u object(s))", obj_index,
                         s->cfg.n_objects - 1, s->cfg.n_objects);
    return ckp__session_forward(s, chw, obj_index, out, 0);
}

ckp_status ckp_session_profile(ckp_session *s, const float *chw, int32_t obj_index, ckp_profile *out)
{
    ckp__clear_error();
    if (!s || !chw || !out) return ckp__fail(CKP_E_INVALID_ARG, "ckp_session_profile: NULL argument");
    if (obj_index < 0 || (uint32_t)obj_index >= s->cfg.n_objects)
        return ckp__fail(CKP_E_INVALID_ARG, "obj_index %d out of range", obj_index);
    memset(out, 0, sizeof *out);
    double t0 = now_ms();
    ckp_status st = ckp__session_forward(s, chw, obj_index, NULL, 1);
    out->total_ms = now_ms() - t0;
    out->n_groups = CKP__G_COUNT;
    for (int g = 0; g < CKP__G_COUNT; ++g) {
        out->group_ms[g] = s->group_ms[g];
        snprintf(out->group_name[g], sizeof out->group_name[g], "%s", ckp__op_group_names[g]);
    }
    return st;
}

const ckp_model *ckp__session_model(const ckp_session *s);
const ckp_model *ckp__session_model(const ckp_session *s) { return s->model; }
