/*
 * estimate.c — image + detection + camera -> pose: crop, resize, normalise, network, decode,
 * RANSAC-EPnP (doc/network.md §4), for one detection or a batch of them (the network run over
 * up to the session's max_batch RoIs at once). Host buffers are allocated per call (a few MB).
 */
#include <math.h>
#include <string.h>

#include "ckp_internal.h"

void ckp_estimate_params_init(ckp_estimate_params *p)
{
    if (!p) return;
    memset(p, 0, sizeof *p);
    p->struct_size = (uint32_t)sizeof *p;
    p->truncate_bbox = 1;
    ckp_decode_params_init(&p->decode);
    p->decode.mask_filter = CKP_MASK_AUTO; /* the self-occlusion policy: see checkerpose.h */
    ckp_ransac_params_init(&p->ransac);
    p->ransac.sampler = CKP_SAMPLER_UNIFORM; /* the official sampler */
}

ckp_status ckp_estimate_params_init_for_model(const ckp_model *m, int32_t obj_index,
                                              ckp_estimate_params *p, uint32_t *set_out)
{
    if (set_out) *set_out = 0;
    ckp_estimate_params_init(p);
    if (!p) return ckp__fail(CKP_E_INVALID_ARG, "ckp_estimate_params_init_for_model: NULL params");
    ckp_object_info o;
    ckp_status st = ckp_model_get_object(m, obj_index, &o);
    if (st != CKP_OK) return st;
    if (o.decode_set & CKP_DECODE_SET_CELL_MODE) p->decode.cell_centre = o.cell_centre;
    if (o.decode_set & CKP_DECODE_SET_MASK_FILTER) p->decode.mask_filter = o.mask_filter;
    if (o.decode_set & CKP_DECODE_SET_RANSAC_PX) p->ransac.reproj_threshold_px = o.ransac_px;
    if (o.decode_set & CKP_DECODE_SET_RANSAC_ITERATIONS)
        p->ransac.max_iterations = o.ransac_iterations;
    if (o.decode_set & CKP_DECODE_SET_RANSAC_CONFIDENCE) p->ransac.confidence = o.ransac_confidence;
    if (set_out) *set_out = o.decode_set;
    return CKP_OK;
}

/* From session.c */
const ckp_model *ckp__session_model(const ckp_session *s);

static void zero_result(ckp_estimate_result *r)
{
    double *uv = r->uv;
    uint8_t *valid = r->valid, *inl = r->inliers;
    int32_t n = r->n_keypoints;
    memset(&r->pnp, 0, sizeof r->pnp);
    memset(&r->crop, 0, sizeof r->crop);
    r->n_valid = 0;
    r->mask_filter = CKP_MASK_NONE;
    if (n > 0) {
        if (uv) memset(uv, 0, sizeof(double) * 2 * (size_t)n);
        if (valid) memset(valid, 0, (size_t)n);
        if (inl) memset(inl, 0, (size_t)n);
        if (r->confidence) memset(r->confidence, 0, sizeof(double) * (size_t)n);
    }
}

/* What every detection of one call shares: the model, its config, the settings. */
typedef struct est_job {
    const ckp_model *m;
    ckp_model_config cfg;
    int32_t N, S, B, G, obj;
    const ckp_estimate_params *p;
    ckp_decode_params dp; /* p->decode with CKP_MASK_AUTO resolved */
} est_job;

/* Host scratch of one batch: input tensors and network outputs of `nb` RoIs, then the 2D/3D
 * points of one RoI at a time. */
typedef struct est_buf {
    unsigned char *blk;
    float *x, *roi_l, *xl, *yl, *seg;
    int32_t *xi, *yi;
    double *uv, *p3, *conf;
    uint8_t *valid, *inl, *roi;
} est_buf;

static ckp_status buf_alloc(const est_job *j, int32_t nb, est_buf *b)
{
    const size_t N = (size_t)j->N, S = (size_t)j->S, B = (size_t)j->B, G = (size_t)j->G;
    const size_t per =
        sizeof(float) * (3 * S * S + N * (1 + 2 * B) + 2 * G * G) + sizeof(int32_t) * 2 * N;
    const size_t bytes = sizeof(double) * 6 * N + per * (size_t)nb + 2 * N + S * S * 3 + 64;
    b->blk = (unsigned char *)ckp__malloc(bytes);
    if (!b->blk) return ckp__fail(CKP_E_NOMEM, "out of memory for the estimate buffers");
    b->uv = (double *)b->blk, b->p3 = b->uv + 2 * N, b->conf = b->p3 + 3 * N;
    b->x = (float *)(b->conf + N);
    b->roi_l = b->x + 3 * S * S * nb, b->xl = b->roi_l + N * nb, b->yl = b->xl + B * N * nb;
    b->seg = b->yl + B * N * nb;
    b->xi = (int32_t *)(b->seg + 2 * G * G * nb), b->yi = b->xi + N * nb;
    b->valid = (uint8_t *)(b->yi + N * nb), b->inl = b->valid + N, b->roi = b->inl + N;
    return CKP_OK;
}

/* The crop of detection `det` into b->x + k*3*S*S (normalised as the model says). */
static ckp_status prepare(const est_job *j, const ckp_image_view *img, const ckp_bbox *det,
                          est_buf *b, int32_t k, ckp_crop *crop)
{
    ckp_bbox box = *det;
    ckp_status st = CKP_OK;
    if (j->p->truncate_bbox && (st = ckp_bbox_truncate(det, &box)) != CKP_OK) return st;
    if ((st = ckp_crop_from_bbox(&box, j->cfg.padding_ratio, img->width, img->height, crop)) !=
        CKP_OK)
        return st;
    st = ckp_crop_resize(img, crop, j->S, b->roi);
    if (st == CKP_OK)
        st = ckp_normalize_roi(b->roi, j->S, img->format, j->cfg.channel_order, j->cfg.mean,
                               j->cfg.std, b->x + (size_t)k * 3 * j->S * j->S);
    return st;
}

/* Decoding and RANSAC-EPnP of RoI k of the batch's outputs into *out (its crop already set). */
static ckp_status finish(const est_job *j, const ckp_camera *cam, est_buf *b, int32_t k,
                         ckp_estimate_result *out)
{
    const size_t N = (size_t)j->N, B = (size_t)j->B, G = (size_t)j->G;
    ckp_net_outputs net = {b->roi_l + k * N,       b->xl + k * B * N, b->yl + k * B * N,
                           b->seg + k * 2 * G * G, b->xi + k * N,     b->yi + k * N};
    const ckp_crop crop = out->crop;
    const double bxywh[4] = {crop.x1, crop.y1, (double)crop.x2 - crop.x1,
                             (double)crop.y2 - crop.y1};
    int32_t n_valid = 0;
    ckp_status st =
        ckp_decode_keypoints(&net, j->N, j->B, bxywh, &j->dp, b->uv, b->valid, &n_valid);
    /* confidences only where they are used: PROSAC's order, or the caller's array */
    const int want_conf = j->p->ransac.sampler == CKP_SAMPLER_PROSAC || out->confidence;
    if (st == CKP_OK && want_conf) st = ckp_keypoint_confidence(&net, j->N, j->B, b->conf);
    if (st == CKP_OK) {
        const float *kp = ckp_model_keypoints_mm(j->m, j->obj);
        for (size_t i = 0; i < 3 * N; ++i)
            b->p3[i] = (double)kp[i];
        out->n_valid = n_valid;
        out->mask_filter = j->dp.mask_filter;
        st = ckp_solve_pnp_ransac_conf(b->p3, b->uv, b->valid, want_conf ? b->conf : NULL, j->N,
                                       cam, &j->p->ransac, &out->pnp, b->inl);
    }
    if (st == CKP_OK) {
        if (out->confidence) memcpy(out->confidence, b->conf, sizeof(double) * N);
        if (out->uv) memcpy(out->uv, b->uv, sizeof(double) * 2 * N);
        if (out->valid) memcpy(out->valid, b->valid, N);
        if (out->inliers) memcpy(out->inliers, b->inl, N);
    } else {
        int32_t keep_valid = out->n_valid, keep_filter = out->mask_filter;
        zero_result(out);
        /* the crop and the decoded points stay informative for diagnostics; never the pose */
        out->crop = crop;
        out->n_valid = keep_valid;
        out->mask_filter = keep_filter;
        if (out->uv && keep_valid) memcpy(out->uv, b->uv, sizeof(double) * 2 * N);
        if (out->valid && keep_valid) memcpy(out->valid, b->valid, N);
        if (out->confidence && keep_valid) memcpy(out->confidence, b->conf, sizeof(double) * N);
    }
    return st;
}

/* Everything the detections share is checked once: the session, params, slot, image, camera. */
static ckp_status job_init(ckp_session *s, const ckp_image_view *img, const ckp_camera *cam,
                           int32_t obj_index, const ckp_estimate_params *p,
                           ckp_estimate_params *defaults, est_job *j)
{
    j->m = ckp__session_model(s);
    ckp_model_get_config(j->m, &j->cfg);
    j->N = (int32_t)j->cfg.n_keypoints, j->S = (int32_t)j->cfg.input_size;
    j->B = (int32_t)j->cfg.code_bits, j->G = 1 << j->B, j->obj = obj_index;
    if (!cam)
        return ckp__fail(CKP_E_INVALID_ARG, "camera intrinsics are required (no default camera)");
    if (!p) { /* the model's recommendations (official defaults where it has none) */
        if (ckp_estimate_params_init_for_model(j->m, obj_index, defaults, NULL) != CKP_OK)
            ckp_estimate_params_init(defaults); /* a bad obj_index fails below */
        p = defaults;
    }
    j->p = p;
    if (p->struct_size != sizeof *p)
        return ckp__fail(CKP_E_INVALID_ARG, "ckp_estimate_params.struct_size is wrong");
    if (obj_index < 0 || (uint32_t)obj_index >= j->cfg.n_objects)
        return ckp__fail(CKP_E_INVALID_ARG, "obj_index %d is not in 0..%u", obj_index,
                         j->cfg.n_objects - 1);
    /* CKP_MASK_AUTO: the visible-mask filter for a severely self-occluded object slot */
    j->dp = p->decode;
    j->dp.mask_filter = ckp_resolve_mask_filter(&j->cfg, obj_index, j->dp.mask_filter);
    ckp_status st = ckp_image_view_validate(img);
    if (st == CKP_OK) st = ckp_camera_validate(cam, img->width, img->height);
    return st;
}

/* The first detection that failed: its index, status and message. */
typedef struct first_fail {
    ckp_status st;
    int32_t k;
    char msg[512];
} first_fail;

static void note_failure(first_fail *f, int32_t k, ckp_status st)
{
    if (st == CKP_OK || (f->st != CKP_OK && f->k < k)) return;
    f->st = st, f->k = k;
    snprintf(f->msg, sizeof f->msg, "%s", ckp_last_error_message());
}

static void set_statuses(ckp_status *status, int32_t n, ckp_status st)
{
    for (int32_t k = 0; status && k < n; ++k)
        status[k] = st;
}

ckp_status ckp_session_estimate_poses(ckp_session *s, const ckp_image_view *img,
                                      const ckp_bbox *dets, int32_t n, const ckp_camera *cam,
                                      int32_t obj_index, const ckp_estimate_params *p,
                                      ckp_estimate_result *out, ckp_status *status)
{
    ckp__clear_error();
    if (!out || n < 1)
        return ckp__fail(CKP_E_INVALID_ARG, "ckp_session_estimate_poses: %s",
                         out ? "no detections" : "NULL results");
    est_job j;
    ckp_estimate_params defaults;
    ckp_status st = CKP_OK;
    if (!s || !img || !dets)
        st = ckp__fail(CKP_E_INVALID_ARG, "ckp_session_estimate_poses: NULL argument");
    else
        st = job_init(s, img, cam, obj_index, p, &defaults, &j);
    for (int32_t k = 0; k < n; ++k) {
        out[k].n_keypoints = s && img && dets ? j.N : 0; /* job_init has run */
        zero_result(&out[k]);
    }
    const int32_t cap = st == CKP_OK && ckp_session_max_batch(s) < n ? ckp_session_max_batch(s) : n;
    est_buf b = {0};
    int32_t *slot = NULL;
    ckp_status *each = NULL;
    if (st == CKP_OK && (st = buf_alloc(&j, cap, &b)) == CKP_OK) {
        slot = (int32_t *)ckp__malloc(sizeof(int32_t) * (size_t)cap);
        each = (ckp_status *)ckp__malloc(sizeof(ckp_status) * (size_t)n);
        if (!slot || !each) st = ckp__fail(CKP_E_NOMEM, "out of memory for the estimate buffers");
    }
    if (st != CKP_OK) { /* shared by every detection */
        ckp__free(slot), ckp__free(each), ckp__free(b.blk);
        set_statuses(status, n, st);
        return st;
    }
    first_fail first = {CKP_OK, -1, ""};
    for (int32_t k0 = 0; k0 < n;) {
        /* the next batch: up to cap detections whose crop is good (the others fail alone) */
        int32_t nb = 0, k = k0;
        for (; k < n && nb < cap; ++k) {
            ckp__clear_error();
            each[k] = prepare(&j, img, &dets[k], &b, nb, &out[k].crop);
            if (each[k] == CKP_OK) {
                slot[nb++] = k;
            } else {
                note_failure(&first, k, each[k]);
                memset(&out[k].crop, 0, sizeof out[k].crop);
            }
        }
        k0 = k;
        if (nb == 0) continue;
        ckp_net_outputs net = {b.roi_l, b.xl, b.yl, b.seg, b.xi, b.yi};
        ckp__clear_error();
        st = ckp_session_run_tensors(s, b.x, nb, obj_index, &net);
        for (int32_t i = 0; i < nb; ++i) {
            const int32_t d = slot[i];
            if (st == CKP_OK) ckp__clear_error();
            each[d] = st == CKP_OK ? finish(&j, cam, &b, i, &out[d]) : st;
            if (st != CKP_OK) zero_result(&out[d]);
            note_failure(&first, d, each[d]);
        }
    }
    for (int32_t k = 0; status && k < n; ++k)
        status[k] = each[k];
    ckp__free(slot), ckp__free(each), ckp__free(b.blk);
    ckp__clear_error();
    if (first.st == CKP_OK) return CKP_OK;
    if (n == 1) return ckp__fail(first.st, "%s", first.msg);
    return ckp__fail(first.st, "detection %d: %s", (int)first.k, first.msg);
}

ckp_status ckp_session_estimate_pose(ckp_session *s, const ckp_image_view *img, const ckp_bbox *det,
                                     const ckp_camera *cam, int32_t obj_index,
                                     const ckp_estimate_params *p, ckp_estimate_result *out)
{
    ckp__clear_error();
    if (!out) return ckp__fail(CKP_E_INVALID_ARG, "ckp_session_estimate_pose: NULL result");
    if (!s || !img || !det) {
        out->n_keypoints = 0;
        zero_result(out);
        return ckp__fail(CKP_E_INVALID_ARG, "ckp_session_estimate_pose: NULL argument");
    }
    return ckp_session_estimate_poses(s, img, det, 1, cam, obj_index, p, out, NULL);
}
