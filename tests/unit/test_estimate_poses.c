/*
 * test_estimate_poses.c — ckp_session_estimate_poses: N detections of one model in one call, the
 * network run on batches of crops, give for each detection what ckp_session_estimate_pose gives
 * for it alone, bit for bit (pose, counts, crop, keypoints, inliers, confidences); a bad box fails
 * alone; errors shared by all set every status.
 *
 * Data: the shipped demo model and its sample image (examples/data/duck_sample: the GT box, the
 * camera), with the box shifted and scaled into five more detections, and one empty box. Runs on
 * a session of max_batch 4 (two batches: 4 + 2 good crops around the bad one), of max_batch 1 and
 * of max_batch 8 (one batch), with the model's settings and with PROSAC (confidences used).
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "checkerpose/checkerpose.h"

#define ND 7
#define BAD 3 /* the empty box */

static void must(ckp_status st, const char *what)
{
    if (st != CKP_OK) fail_msg("%s: %s: %s", what, ckp_status_name(st), ckp_last_error_message());
}

typedef struct one {
    ckp_estimate_result r;
    double uv[2 * 4096], conf[4096];
    uint8_t valid[4096], inl[4096];
} one;

static void one_init(one *o)
{
    memset(o, 0, sizeof *o);
    o->r.uv = o->uv, o->r.valid = o->valid, o->r.inliers = o->inl, o->r.confidence = o->conf;
}

/* 0 when a and b hold the same bytes (pose, counts, crop, per-keypoint arrays). */
static int same(const one *a, const one *b, int32_t n)
{
    return memcmp(&a->r.pnp, &b->r.pnp, sizeof a->r.pnp) ||
           memcmp(&a->r.crop, &b->r.crop, sizeof a->r.crop) ||
           a->r.n_keypoints != b->r.n_keypoints || a->r.n_valid != b->r.n_valid ||
           a->r.mask_filter != b->r.mask_filter ||
           memcmp(a->uv, b->uv, sizeof(double) * 2 * (size_t)n) ||
           memcmp(a->conf, b->conf, sizeof(double) * (size_t)n) ||
           memcmp(a->valid, b->valid, (size_t)n) || memcmp(a->inl, b->inl, (size_t)n);
}

static one g_ref[ND], g_got[ND];

static void check(ckp_model *m, int32_t max_batch, const ckp_image_view *img, const ckp_bbox *dets,
                  const ckp_camera *cam, const ckp_estimate_params *p, ckp_status *ref_st)
{
    ckp_session *s = NULL;
    must(ckp_session_create_batched(m, max_batch, &s), "ckp_session_create_batched");
    ckp_estimate_result res[ND];
    ckp_status st[ND];
    for (int k = 0; k < ND; ++k) {
        one_init(&g_got[k]);
        res[k] = g_got[k].r;
    }
    const ckp_status all = ckp_session_estimate_poses(s, img, dets, ND, cam, 0, p, res, st);
    assert_int_equal(all, ref_st[BAD]);
    assert_non_null(strstr(ckp_last_error_message(), "detection 3:"));
    int n_pose = 0;
    for (int k = 0; k < ND; ++k) {
        g_got[k].r = res[k];
        assert_int_equal(st[k], ref_st[k]);
        if (same(&g_ref[k], &g_got[k], res[k].n_keypoints))
            fail_msg("max_batch %d: detection %d differs from its single estimate", max_batch, k);
        n_pose += st[k] == CKP_OK;
    }
    printf("max_batch %d: %d of %d detections with a pose, each equal to its single estimate\n",
           max_batch, n_pose, ND);
    ckp_session_free(s);
}

static void test_estimate_poses(void **state)
{
    (void)state;
    ckp_context *ctx = NULL;
    ckp_model *m = NULL;
    ckp_image im;
    must(ckp_context_create(NULL, &ctx), "ckp_context_create");
    must(ckp_model_load_file(ctx, CKP_DEMO_MODEL, 0, &m), "ckp_model_load_file");
    must(ckp_image_load_png(CKP_SAMPLE_PNG, &im), "ckp_image_load_png");
    const ckp_image_view img = {im.data, im.width, im.height, im.stride_bytes, im.format};
    const ckp_camera cam = {572.4114, 573.57043, 325.2611, 242.04899, 0};
    const ckp_bbox dets[ND] = {{293, 131, 66, 83}, {290, 128, 70, 88}, {297, 135, 60, 76},
                               {300, 140, 0, 0},   {288, 125, 78, 95}, {295, 133, 64, 80},
                               {280, 120, 90, 100}};
    ckp_estimate_params prosac;
    must(ckp_estimate_params_init_for_model(m, 0, &prosac, NULL), "params");
    prosac.ransac.sampler = CKP_SAMPLER_PROSAC;
    const ckp_estimate_params *params[2] = {NULL, &prosac};
    for (int pi = 0; pi < 2; ++pi) {
        ckp_session *one_s = NULL;
        must(ckp_session_create(m, &one_s), "ckp_session_create");
        ckp_status ref_st[ND];
        for (int k = 0; k < ND; ++k) {
            one_init(&g_ref[k]);
            ref_st[k] =
                ckp_session_estimate_pose(one_s, &img, &dets[k], &cam, 0, params[pi], &g_ref[k].r);
        }
        ckp_session_free(one_s);
        assert_int_equal(ref_st[BAD], CKP_E_BBOX);
        for (int k = 0; k < ND; ++k)
            if (k != BAD) assert_int_equal(ref_st[k], CKP_OK);
        check(m, 4, &img, dets, &cam, params[pi], ref_st);
        check(m, 1, &img, dets, &cam, params[pi], ref_st);
        check(m, 8, &img, dets, &cam, params[pi], ref_st);
    }

    /* errors shared by every detection */
    ckp_session *s = NULL;
    must(ckp_session_create_batched(m, 2, &s), "ckp_session_create_batched");
    ckp_estimate_result res[ND];
    ckp_status st[ND];
    memset(res, 0, sizeof res);
    assert_int_equal(ckp_session_estimate_poses(s, &img, dets, ND, NULL, 0, NULL, res, st),
                     CKP_E_INVALID_ARG);
    for (int k = 0; k < ND; ++k)
        assert_int_equal(st[k], CKP_E_INVALID_ARG);
    assert_int_equal(ckp_session_estimate_poses(s, &img, dets, ND, &cam, 5, NULL, res, st),
                     CKP_E_INVALID_ARG);
    const ckp_camera bad_cam = {-1, 500, 320, 240, 0};
    assert_int_equal(ckp_session_estimate_poses(s, &img, dets, ND, &bad_cam, 0, NULL, res, NULL),
                     CKP_E_INTRINSICS);
    assert_int_equal(ckp_session_estimate_poses(s, &img, dets, 0, &cam, 0, NULL, res, st),
                     CKP_E_INVALID_ARG);
    assert_int_equal(ckp_session_estimate_poses(s, &img, NULL, 2, &cam, 0, NULL, res, st),
                     CKP_E_INVALID_ARG);
    assert_int_equal(res[0].n_keypoints, 0);
    assert_int_equal(ckp_session_estimate_poses(s, &img, dets, 1, &cam, 0, NULL, NULL, st),
                     CKP_E_INVALID_ARG);
    ckp_session_free(s);
    ckp_image_free(&im);
    ckp_model_free(m);
    ckp_context_free(ctx);
}

int main(void)
{
    const struct CMUnitTest tests[] = {cmocka_unit_test(test_estimate_poses)};
    return cmocka_run_group_tests_name("estimate_poses", tests, NULL, NULL);
}
