/*
 * model.c — a validated weight file uploaded to the device.
 *
 * Every tensor becomes one read-only device buffer (sizes checked against the device's
 * CL_DEVICE_MAX_MEM_ALLOC_SIZE before any call). The host keeps the config, the keypoints and
 * the k-NN graph, which the host-side stages (decoding, PnP) need.
 */
#include <stdio.h>
#include <string.h>

#include "ckp_cl.h"
#include "knn.h"
#include "network.h"

struct ckp_model {
    ckp_context *ctx;
    ckp_model_config cfg;
    ckp_object_info *objects; /* n_objects slots */
    ckp__plan *plan;
    float *keypoints_mm;        /* n_objects × N × 3 */
    int32_t *knn;               /* n_objects × N × k */
    int32_t knn_rows_differing; /* rows whose recomputed k-NN set differs from the stored one */
};

void ckp_model_free(ckp_model *m)
{
    if (!m) return;
    ckp__plan_free(m->plan);
    ckp__free(m->objects);
    ckp__free(m->keypoints_mm);
    ckp__free(m->knn);
    ckp__free(m);
}

static ckp_status copy_host_tensor(const ckp_weights *w, const char *name, void **dst)
{
    int32_t i = ckp_weights_find(w, name);
    ckp_tensor_info t;
    ckp_status st = ckp_weights_tensor(w, i, &t);
    if (st != CKP_OK) return ckp__fail(CKP_E_INTERNAL, "validated weights lack '%s'", name);
    *dst = ckp__malloc((size_t)t.nbytes);
    if (!*dst) return ckp__fail(CKP_E_NOMEM, "out of memory for '%s'", name);
    memcpy(*dst, ckp_weights_tensor_data(w, i), (size_t)t.nbytes);
    return CKP_OK;
}

/* Recomputes each object's static k-NN graph from `keypoints.normalized` (lib/knn.c: FLANN or
 * brute force, exact) and compares its per-row neighbour sets with the stored `keypoints.knn`.
 * A difference is logged (WARN) and counted; the stored table is kept either way, because it
 * reproduces torch.topk's tie order and EdgeConv's max only depends on the set. */
static ckp_status check_knn(ckp_context *ctx, const ckp_weights *w, ckp_model *m)
{
    const int32_t n = (int32_t)m->cfg.n_keypoints, k = (int32_t)m->cfg.graph_k;
    int32_t ti = ckp_weights_find(w, "keypoints.normalized");
    ckp_tensor_info t;
    if (ckp_weights_tensor(w, ti, &t) != CKP_OK ||
        t.nbytes != (uint64_t)m->cfg.n_objects * (uint64_t)n * 3u * sizeof(float))
        return ckp__fail(CKP_E_INTERNAL, "validated weights lack 'keypoints.normalized'");
    float *pts = (float *)ckp__malloc((size_t)n * 3 * sizeof(float));
    int32_t *graph = (int32_t *)ckp__malloc((size_t)n * (size_t)k * sizeof(int32_t));
    ckp_status st =
        pts && graph ? CKP_OK : ckp__fail(CKP_E_NOMEM, "out of memory for the k-NN check");
    const unsigned char *src = (const unsigned char *)ckp_weights_tensor_data(w, ti);
    m->knn_rows_differing = 0;
    for (uint32_t o = 0; st == CKP_OK && o < m->cfg.n_objects; ++o) {
        memcpy(pts, src + (size_t)o * (size_t)n * 3 * sizeof(float), (size_t)n * 3 * sizeof(float));
        st = ckp__knn_build(pts, n, k, graph);
        if (st != CKP_OK) {
            ckp__error_prefix("k-NN graph of object slot %u", o);
            break;
        }
        int d = ckp__knn_same_sets(graph, m->knn + (size_t)o * (size_t)n * (size_t)k, n, k);
        if (d < 0) {
            st = ckp__fail(CKP_E_INTERNAL, "k-NN comparison failed");
            break;
        }
        if (d > 0)
            ckp__log(ctx, CKP_LOG_WARN,
                     "model: object slot %u (obj_id %d): the %s k-NN graph differs from the stored "
                     "keypoints.knn in %d of %d rows; keeping the stored table",
                     o, o < CKP_MAX_OBJECTS ? m->cfg.obj_ids[o] : 0, ckp__knn_backend(), d, n);
        m->knn_rows_differing += d;
    }
    ckp__free(pts);
    ckp__free(graph);
    return st;
}

ckp_status ckp_model_create(ckp_context *ctx, const ckp_weights *w, ckp_model **out)
{
    if (out) *out = NULL;
    ckp__clear_error();
    if (!ctx || !w || !out) return ckp__fail(CKP_E_INVALID_ARG, "ckp_model_create: NULL argument");
    ckp_model *m = (ckp_model *)ckp__calloc(1, sizeof *m);
    if (!m) return ckp__fail(CKP_E_NOMEM, "out of memory");
    ckp_status st = ckp_weights_config(w, &m->cfg);
    m->ctx = ctx;
    if (st == CKP_OK) {
        m->objects = (ckp_object_info *)ckp__calloc(m->cfg.n_objects, sizeof *m->objects);
        if (!m->objects) st = ckp__fail(CKP_E_NOMEM, "out of memory for the object slots");
    }
    for (uint32_t i = 0; st == CKP_OK && i < m->cfg.n_objects; ++i)
        st = ckp_weights_object(w, (int32_t)i, &m->objects[i]);
    if (st == CKP_OK) st = copy_host_tensor(w, "keypoints.mm", (void **)&m->keypoints_mm);
    if (st == CKP_OK) st = copy_host_tensor(w, "keypoints.knn", (void **)&m->knn);
    if (st == CKP_OK) st = check_knn(ctx, w, m);
    if (st == CKP_OK) st = ckp__plan_build(ctx, w, &m->plan);
    if (st != CKP_OK) {
        ckp_model_free(m);
        return st;
    }
    ckp__log(ctx, CKP_LOG_INFO, "model: %s, %d ops, %.1f MiB of packed weights on the device",
             ckp_backbone_name(m->cfg.backbone), m->plan->n_ops,
             (double)m->plan->weight_bytes / 1048576.0);
    *out = m;
    return CKP_OK;
}

ckp_status ckp_model_load_file(ckp_context *ctx, const char *path, uint32_t flags, ckp_model **out)
{
    if (out) *out = NULL;
    if (!ctx || !out) return ckp__fail(CKP_E_INVALID_ARG, "ckp_model_load_file: NULL argument");
    ckp_weights *w = NULL;
    ckp_status st = ckp_weights_open_file(path, flags, &w);
    if (st == CKP_OK) st = ckp__weights_set_releasable(w); /* ours alone: the plan frees each */
    if (st == CKP_OK) st = ckp_model_create(ctx, w, out);  /* tensor once it is uploaded */
    ckp_weights_free(w);
    return st;
}

ckp_status ckp_model_load_memory(ckp_context *ctx, const void *data, size_t size, uint32_t flags,
                                 ckp_model **out)
{
    if (out) *out = NULL;
    if (!ctx || !out) return ckp__fail(CKP_E_INVALID_ARG, "ckp_model_load_memory: NULL argument");
    ckp_weights *w = NULL;
    ckp_status st = ckp_weights_open_memory(data, size, flags, &w);
    if (st == CKP_OK) st = ckp__weights_set_releasable(w);
    if (st == CKP_OK) st = ckp_model_create(ctx, w, out);
    ckp_weights_free(w);
    return st;
}

ckp_status ckp_model_get_config(const ckp_model *m, ckp_model_config *out)
{
    if (!m || !out) return ckp__fail(CKP_E_INVALID_ARG, "ckp_model_get_config: NULL argument");
    *out = m->cfg;
    return CKP_OK;
}

ckp_status ckp_model_get_object(const ckp_model *m, int32_t obj_index, ckp_object_info *out)
{
    return ckp__object_slot(m ? m->objects : NULL, m ? m->cfg.n_objects : 0, obj_index, out,
                            "ckp_model_get_object");
}

size_t ckp_model_device_bytes(const ckp_model *m)
{
    return m ? m->plan->weight_bytes : 0;
}

ckp_status ckp_model_activation_bytes(const ckp_model *m, size_t *planned, size_t *lower_bound)
{
    if (!m) return ckp__fail(CKP_E_INVALID_ARG, "ckp_model_activation_bytes: NULL model");
    if (planned) *planned = m->plan->planned_bytes;
    if (lower_bound) *lower_bound = m->plan->lower_bound_bytes;
    return CKP_OK;
}

const ckp__plan *ckp__model_plan(const ckp_model *m);
const ckp__plan *ckp__model_plan(const ckp_model *m)
{
    return m->plan;
}
ckp_context *ckp__model_context(const ckp_model *m);
ckp_context *ckp__model_context(const ckp_model *m)
{
    return m->ctx;
}

const float *ckp_model_keypoints_mm(const ckp_model *m, int32_t obj_index)
{
    if (!m || obj_index < 0 || (uint32_t)obj_index >= m->cfg.n_objects) return NULL;
    return m->keypoints_mm + (size_t)obj_index * m->cfg.n_keypoints * 3;
}

const int32_t *ckp_model_knn(const ckp_model *m, int32_t obj_index)
{
    if (!m || obj_index < 0 || (uint32_t)obj_index >= m->cfg.n_objects) return NULL;
    return m->knn + (size_t)obj_index * m->cfg.n_keypoints * m->cfg.graph_k;
}

ckp_status ckp_model_knn_check(const ckp_model *m, int32_t *n_rows_differing)
{
    if (n_rows_differing) *n_rows_differing = -1;
    if (!m || !n_rows_differing)
        return ckp__fail(CKP_E_INVALID_ARG, "ckp_model_knn_check: NULL argument");
    *n_rows_differing = m->knn_rows_differing;
    return CKP_OK;
}
