/*
 * checkerpose_pose.h — image + detection + camera -> 6-DoF pose (part of checkerpose.h, which
 * includes it last; it can also be included on its own).
 *
 * The whole CheckerPose pipeline of doc/network.md §4: the official square RoI around
 * the detection (ckp_crop_from_bbox), the byte-exact crop + resize (ckp_crop_resize), the
 * model's normalisation (ckp_normalize_roi), the network (ckp_session_run_tensor), decoding
 * (ckp_decode_keypoints) and RANSAC-EPnP (ckp_solve_pnp_ransac) with the model's 3D keypoints.
 * Intrinsics are always explicit: there is no default camera.
 */
#ifndef CHECKERPOSE_POSE_H
#define CHECKERPOSE_POSE_H

#include <stdint.h>

#include "checkerpose/checkerpose.h"          /* ckp_session, ckp_decode_params, ckp_status */
#include "checkerpose/checkerpose_geometry.h" /* ckp_camera, ckp_ransac_params, ckp_pnp_result */
#include "checkerpose/checkerpose_image.h"    /* ckp_image_view, ckp_bbox, ckp_crop */

#ifdef __cplusplus
extern "C" {
#endif

typedef struct ckp_estimate_params {
    uint32_t struct_size;     /* set by ckp_estimate_params_init */
    int32_t truncate_bbox;    /* 1 (default): int()-truncate the detection first, as the official
                                 detection reader does; 0: use it as given */
    ckp_decode_params decode; /* default: official top-left rule, mask_filter CKP_MASK_AUTO (the
                                 visible-mask filter for an object whose stored self-occlusion
                                 r_so(0.4) is >= 0.5, none otherwise; set CKP_MASK_NONE for the
                                 official behaviour on every object) */
    ckp_ransac_params ransac; /* default: 150 iterations, 2 px, confidence 0.99, >= 6 points,
                                 CKP_SAMPLER_UNIFORM (the official solver); with
                                 CKP_SAMPLER_PROSAC the keypoints' confidences order the
                                 samples (ckp_solve_pnp_ransac_conf) */
} ckp_estimate_params;
CKP_API void ckp_estimate_params_init(ckp_estimate_params *p);
/* ckp_estimate_params_init, then the settings object slot `obj_index` of `m` recommends
 * (ckp_object_info.decode_set: cell mode, mask filter, RANSAC threshold, iterations,
 * confidence); a setting the model does not carry (every one, for a v1.0 file) keeps the
 * official default. `*set_out` (nullable) receives decode_set, so that a caller can say where
 * each setting came from. On error (NULL m or p, obj_index out of range: CKP_E_INVALID_ARG) *p
 * holds the official defaults and *set_out is 0. */
CKP_API ckp_status ckp_estimate_params_init_for_model(const ckp_model *m, int32_t obj_index,
                                                      ckp_estimate_params *p, uint32_t *set_out);

/* Result of one estimate. The caller may pass arrays for the per-keypoint outputs (n_keypoints
 * entries each, NULL to skip). */
typedef struct ckp_estimate_result {
    ckp_pnp_result pnp;  /* pose (model -> camera, R row-major, t mm), counts, RMSE */
    ckp_crop crop;       /* the square actually cropped */
    int32_t n_keypoints; /* N of the model */
    int32_t n_valid;     /* keypoints kept by decoding (roi bit, optional mask) */
    int32_t mask_filter; /* the mask filter decoding used (CKP_MASK_AUTO resolved) */
    double *uv;          /* optional [N][2]: decoded 2D keypoints, px */
    uint8_t *valid;      /* optional [N]: kept by decoding */
    uint8_t *inliers;    /* optional [N]: RANSAC inliers */
    double *confidence;  /* optional [N]: ckp_keypoint_confidence of each keypoint */
} ckp_estimate_result;

/* Estimates the pose of object slot `obj_index` in `img` inside the detection `det`, with the
 * settings `p`, or with NULL the ones the model recommends for the slot
 * (ckp_estimate_params_init_for_model: the official defaults for a file that has none, e.g.
 * every v1.0 file); pass ckp_estimate_params_init's for the official preset on any file.
 * On any error the pose and counts are zeroed (never a garbage pose) and the status says why:
 * CKP_E_IMAGE/LIMIT (image view), CKP_E_BBOX (B1–B6), CKP_E_INTRINSICS (K1–K4),
 * CKP_E_INVALID_ARG (NULL camera: K5; bad params; obj_index), CKP_E_PNP_TOO_FEW /
 * CKP_E_PNP_DEGENERATE / CKP_E_PNP_NO_CONSENSUS / CKP_E_NUMERIC from the solver, CKP_E_CL*. */
CKP_API ckp_status ckp_session_estimate_pose(ckp_session *s, const ckp_image_view *img,
                                             const ckp_bbox *det, const ckp_camera *cam,
                                             int32_t obj_index, const ckp_estimate_params *p,
                                             ckp_estimate_result *out);

/* ckp_session_estimate_pose for n >= 1 detections `dets` of object slot `obj_index` in one
 * image, the network run on up to ckp_session_max_batch(s) crops per forward pass
 * (ckp_session_create_batched; a session of max_batch 1 runs them one by one). out[k] (each
 * with its own optional arrays) and status[k] (nullable) are detection k's result and status;
 * each is what ckp_session_estimate_pose would give for that detection alone, bit for bit. A
 * detection that fails (a bad box, no consensus, ...) does not stop the others. Returns CKP_OK
 * when every detection has a pose; else the status of the first that failed, with its message
 * ("detection K: ..." for n > 1). Errors shared by all (NULL arguments, params, obj_index,
 * image, camera) are returned at once and set every status (with a NULL `out` or n < 1 there
 * is none to set: only the return value, CKP_E_INVALID_ARG). */
CKP_API ckp_status ckp_session_estimate_poses(ckp_session *s, const ckp_image_view *img,
                                              const ckp_bbox *dets, int32_t n,
                                              const ckp_camera *cam, int32_t obj_index,
                                              const ckp_estimate_params *p,
                                              ckp_estimate_result *out, ckp_status *status);

#ifdef __cplusplus
}
#endif

#endif /* CHECKERPOSE_POSE_H */
