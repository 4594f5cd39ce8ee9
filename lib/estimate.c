/*
 * estimate.c — image + detection + camera -> pose: crop, resize, normalise, network, decode,
 * RANSAC-EPnP (doc/network.md §4). Host buffers are allocated per call (a few MB).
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

ckp_status ckp_session_estimate_pose(ckp_session *s, const ckp_image_view *img, const ckp_bbox *det,
                                     const ckp_camera *cam, int32_t obj_index,
                                     const ckp_estimate_params *p, ckp_estimate_result *out)
{
    ckp_estimate_params defaults;
    ckp__clear_error();
    if (!out) return ckp__fail(CKP_E_INVALID_ARG, "ckp_session_estimate_pose: NULL result");
    out->n_keypoints = 0;
    if (!s || !img || !det) {
        zero_result(out);
        return ckp__fail(CKP_E_INVALID_ARG, "ckp_session_estimate_pose: NULL argument");
    }
    const ckp_model *m = ckp__session_model(s);
    ckp_model_config cfg;
    ckp_model_get_config(m, &cfg);
    const int32_t N = (int32_t)cfg.n_keypoints, S = (int32_t)cfg.input_size,
                  B = (int32_t)cfg.code_bits;
    const int32_t G = 1 << B;
    out->n_keypoints = N;
    zero_result(out);
    if (!cam)
        return ckp__fail(CKP_E_INVALID_ARG, "camera intrinsics are required (no default camera)");
    if (!p) { /* the model's recommendations (official defaults where it has none) */
        if (ckp_estimate_params_init_for_model(m, obj_index, &defaults, NULL) != CKP_OK)
            ckp_estimate_params_init(&defaults); /* a bad obj_index fails below */
        p = &defaults;
    }
    if (p->struct_size != sizeof *p)
        return ckp__fail(CKP_E_INVALID_ARG, "ckp_estimate_params.struct_size is wrong");
    if (obj_index < 0 || (uint32_t)obj_index >= cfg.n_objects)
        return ckp__fail(CKP_E_INVALID_ARG, "obj_index %d is not in 0..%u", obj_index,
                         cfg.n_objects - 1);
    ckp_status st = ckp_image_view_validate(img);
    if (st != CKP_OK) return st;
    st = ckp_camera_validate(cam, img->width, img->height);
    if (st != CKP_OK) return st;
    ckp_bbox box = *det;
    if (p->truncate_bbox && (st = ckp_bbox_truncate(det, &box)) != CKP_OK) return st;
    ckp_crop crop;
    if ((st = ckp_crop_from_bbox(&box, cfg.padding_ratio, img->width, img->height, &crop)) !=
        CKP_OK)
        return st;

    /* one host block: roi bytes, input tensor, outputs, 2D/3D points */
    const size_t n_roi = (size_t)S * S * 3, n_in = (size_t)3 * S * S;
    const size_t bytes =
        n_roi + sizeof(float) * (n_in + (size_t)N * (1 + 2 * B) + (size_t)2 * G * G) +
        sizeof(int32_t) * 2 * (size_t)N + sizeof(double) * 6 * (size_t)N + 2 * (size_t)N + 64;
    unsigned char *blk = (unsigned char *)ckp__malloc(bytes);
    if (!blk) return ckp__fail(CKP_E_NOMEM, "out of memory for the estimate buffers");
    double *uv = (double *)blk, *p3 = uv + 2 * (size_t)N, *conf = p3 + 3 * (size_t)N;
    float *x = (float *)(conf + (size_t)N);
    float *roi_l = x + n_in, *xl = roi_l + N, *yl = xl + (size_t)B * N, *seg = yl + (size_t)B * N;
    int32_t *xi = (int32_t *)(seg + (size_t)2 * G * G), *yi = xi + N;
    uint8_t *valid = (uint8_t *)(yi + N), *inl = valid + N, *roi = inl + N;

    st = ckp_crop_resize(img, &crop, S, roi);
    if (st == CKP_OK)
        st = ckp_normalize_roi(roi, S, img->format, cfg.channel_order, cfg.mean, cfg.std, x);
    ckp_net_outputs net = {roi_l, xl, yl, seg, xi, yi};
    if (st == CKP_OK) st = ckp_session_run_tensor(s, x, obj_index, &net);
    const double bxywh[4] = {crop.x1, crop.y1, (double)crop.x2 - crop.x1,
                             (double)crop.y2 - crop.y1};
    int32_t n_valid = 0;
    /* CKP_MASK_AUTO: the visible-mask filter for a severely self-occluded object slot */
    ckp_decode_params dp = p->decode;
    dp.mask_filter = ckp_resolve_mask_filter(&cfg, obj_index, dp.mask_filter);
    if (st == CKP_OK) st = ckp_decode_keypoints(&net, N, B, bxywh, &dp, uv, valid, &n_valid);
    /* confidences only where they are used: PROSAC's order, or the caller's array */
    const int want_conf = p->ransac.sampler == CKP_SAMPLER_PROSAC || out->confidence;
    if (st == CKP_OK && want_conf) st = ckp_keypoint_confidence(&net, N, B, conf);
    if (st == CKP_OK) {
        const float *kp = ckp_model_keypoints_mm(m, obj_index);
        for (size_t i = 0; i < 3 * (size_t)N; ++i)
            p3[i] = (double)kp[i];
        out->crop = crop;
        out->n_valid = n_valid;
        out->mask_filter = dp.mask_filter;
        st = ckp_solve_pnp_ransac_conf(p3, uv, valid, want_conf ? conf : NULL, N, cam, &p->ransac,
                                       &out->pnp, inl);
    }
    if (st == CKP_OK) {
        if (out->confidence) memcpy(out->confidence, conf, sizeof(double) * (size_t)N);
        if (out->uv) memcpy(out->uv, uv, sizeof(double) * 2 * (size_t)N);
        if (out->valid) memcpy(out->valid, valid, (size_t)N);
        if (out->inliers) memcpy(out->inliers, inl, (size_t)N);
    } else {
        ckp_crop keep = out->crop;
        int32_t keep_valid = out->n_valid, keep_filter = out->mask_filter;
        zero_result(out);
        /* the crop and the decoded points stay informative for diagnostics; never the pose */
        out->crop = keep;
        out->n_valid = keep_valid;
        out->mask_filter = keep_filter;
        if (out->uv && keep_valid) memcpy(out->uv, uv, sizeof(double) * 2 * (size_t)N);
        if (out->valid && keep_valid) memcpy(out->valid, valid, (size_t)N);
        if (out->confidence && keep_valid)
            memcpy(out->confidence, conf, sizeof(double) * (size_t)N);
    }
    ckp__free(blk);
    return st;
}
