/*
 * minimal.c — the smallest complete use of checkerpose: a PNG, a detection box and the camera
 * intrinsics in, the pose out. Copy it as a starting point.
 *
 *   ckp_minimal M.ckpw image.png x y w h fx fy cx cy
 *
 * Every call returns a status; on failure ckp_last_error_message() says why. With NULL
 * parameters the estimate uses the decoding settings the model file recommends for the object
 * (ckp_estimate_params_init_for_model; the official ones where it has none); pass
 * ckp_estimate_params_init's for the official preset.
 */
#include <stdio.h>
#include <stdlib.h>

#include "checkerpose/checkerpose.h"

static int report(ckp_status st)
{
    fprintf(stderr, "%s: %s\n", ckp_status_name(st), ckp_last_error_message());
    return 1;
}

int main(int argc, char **argv)
{
    if (argc != 11) {
        fprintf(stderr, "usage: %s M.ckpw image.png x y w h fx fy cx cy\n", argv[0]);
        return 2;
    }
    const ckp_bbox det = {atof(argv[3]), atof(argv[4]), atof(argv[5]), atof(argv[6])};
    const ckp_camera cam = {atof(argv[7]), atof(argv[8]), atof(argv[9]), atof(argv[10]), 0.0};

    ckp_context *ctx = NULL;
    ckp_model *model = NULL;
    ckp_session *session = NULL;
    ckp_image img = {0};
    ckp_status st = ckp_context_create(NULL, &ctx);
    if (st == CKP_OK) st = ckp_model_load_file(ctx, argv[1], CKP_LOAD_CHECK_FINITE, &model);
    if (st == CKP_OK) st = ckp_session_create(model, &session);
    if (st == CKP_OK) st = ckp_image_load_png(argv[2], &img);
    if (st == CKP_OK) {
        const ckp_image_view view = {img.data, img.width, img.height, img.stride_bytes, img.format};
        ckp_estimate_result r = {0};
        st = ckp_session_estimate_pose(session, &view, &det, &cam, 0, NULL, &r);
        if (st == CKP_OK) {
            const double *R = r.pnp.pose.R, *t = r.pnp.pose.t;
            printf("R = [%.6f %.6f %.6f; %.6f %.6f %.6f; %.6f %.6f %.6f]\n", R[0], R[1], R[2], R[3],
                   R[4], R[5], R[6], R[7], R[8]);
            printf("t = [%.3f %.3f %.3f] mm, %d of %d keypoints inliers\n", t[0], t[1], t[2],
                   r.pnp.n_inliers, r.n_keypoints);
        }
    }
    const int rc = st == CKP_OK ? 0 : report(st);
    ckp_image_free(&img);
    ckp_session_free(session);
    ckp_model_free(model);
    ckp_context_free(ctx);
    return rc;
}
