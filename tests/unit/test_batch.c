/*
 * test_batch.c — a batched forward pass (ckp_session_create_batched, ckp_session_run_tensors)
 * gives, RoI for RoI, the bytes that single-RoI passes give: every logit, id and mask value.
 *
 * Models (ckpw_builder, random weights): the hrnet_w18 small fixture at 64x64 (two objects), the
 * resnet18 small configuration, the shipped demo model (trained weights), and the official
 * hrnet_w18 configuration (256x256, 512 keypoints: Winograd layers, run in bands) and resnet34.
 * A session of max_batch 5 runs batches of 3, 5 and 1 (a smaller batch after a larger one, so a
 * value left from the earlier pass would show) of distinct inputs, on the first and the last
 * object slot; the hrnet_w18 small fixture also without the activation planner and with
 * -DCKP_WINO=0. Also checked: the activation bytes of a batched session are max_batch times a
 * single session's, and the argument errors.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "ckpw_builder.h"
#include "net_outs.h"
#include "test_util.h"

#define MAXB 5

static void must(ckp_status st, const char *what)
{
    if (st != CKP_OK) fail_msg("%s: %s: %s", what, ckp_status_name(st), ckp_last_error_message());
}

/* Outputs of n RoIs, each array [n][...] as ckp_session_run_tensors writes them. */
typedef struct batch_outs {
    net_outs one; /* sizes of one RoI (its arrays unused) */
    float *roi, *xl, *yl, *seg;
    int32_t *xi, *yi;
} batch_outs;

static void batch_alloc(batch_outs *b, const ckp_model_config *c, size_t n)
{
    assert_int_equal(net_outs_alloc(&b->one, c), 0);
    const size_t k = b->one.n, bits = b->one.nb, g = b->one.ng;
    b->roi = calloc(n * k, sizeof(float)), b->xl = calloc(n * k * bits, sizeof(float));
    b->yl = calloc(n * k * bits, sizeof(float)), b->seg = calloc(n * g, sizeof(float));
    b->xi = calloc(n * k, sizeof(int32_t)), b->yi = calloc(n * k, sizeof(int32_t));
    assert_true(b->roi && b->xl && b->yl && b->seg && b->xi && b->yi);
}

static void batch_free(batch_outs *b)
{
    free(b->roi), free(b->xl), free(b->yl), free(b->seg), free(b->xi), free(b->yi);
    net_outs_free(&b->one);
}

/* The name of the first output of RoI j of the batch that differs from `ref`, NULL if none. */
static const char *batch_diff(const batch_outs *b, size_t j, const net_outs *ref)
{
    const size_t k = ref->n, bits = ref->nb, g = ref->ng;
    if (memcmp(b->roi + j * k, ref->roi, k * sizeof(float))) return "roi logits";
    if (memcmp(b->xl + j * k * bits, ref->xl, k * bits * sizeof(float))) return "x logits";
    if (memcmp(b->yl + j * k * bits, ref->yl, k * bits * sizeof(float))) return "y logits";
    if (memcmp(b->seg + j * g, ref->seg, g * sizeof(float))) return "seg logits";
    if (memcmp(b->xi + j * k, ref->xi, k * sizeof(int32_t))) return "x ids";
    if (memcmp(b->yi + j * k, ref->yi, k * sizeof(int32_t))) return "y ids";
    return NULL;
}

static void check_file(const char *label, const ckp_model_config *cfg, const ckpw_file *f,
                       uint32_t flags, const char *options)
{
    const size_t nin = 3u * (size_t)cfg->input_size * (size_t)cfg->input_size;
    float *x = malloc(MAXB * nin * sizeof(float));
    assert_non_null(x);
    uint32_t r = 23;
    net_random_input(x, MAXB * nin, &r);

    ckp_context *ctx = NULL;
    ckp_model *m = NULL;
    must(ckpw_open_model(f, flags, options, &ctx, &m), "ckpw_open_model");
    ckp_session *one = NULL, *bat = NULL;
    must(ckp_session_create(m, &one), "ckp_session_create");
    must(ckp_session_create_batched(m, MAXB, &bat), "ckp_session_create_batched");
    assert_int_equal(ckp_session_max_batch(one), 1);
    assert_int_equal(ckp_session_max_batch(bat), MAXB);
    assert_int_equal(ckp_session_device_bytes(bat), MAXB * ckp_session_device_bytes(one));

    const int32_t objs[2] = {0, (int32_t)cfg->n_objects - 1};
    net_outs ref[MAXB];
    batch_outs got;
    for (int j = 0; j < MAXB; ++j)
        assert_int_equal(net_outs_alloc(&ref[j], cfg), 0);
    batch_alloc(&got, cfg, MAXB);
    for (int oi = 0; oi < (objs[1] != objs[0] ? 2 : 1); ++oi) {
        for (int j = 0; j < MAXB; ++j) {
            ckp_net_outputs v = net_outs_view(&ref[j]);
            must(ckp_session_run_tensor(one, x + j * nin, objs[oi], &v), "single-RoI pass");
        }
        static const int32_t sizes[] = {3, MAXB, 1};
        for (size_t t = 0; t < sizeof sizes / sizeof sizes[0]; ++t) {
            const int32_t n = sizes[t], first = MAXB - n; /* the last n inputs */
            ckp_net_outputs v = {got.roi, got.xl, got.yl, got.seg, got.xi, got.yi};
            must(ckp_session_run_tensors(bat, x + (size_t)first * nin, n, objs[oi], &v),
                 "batched pass");
            for (int32_t j = 0; j < n; ++j) {
                const char *what = batch_diff(&got, (size_t)j, &ref[first + j]);
                if (what)
                    fail_msg("%s, object slot %d, batch of %d: RoI %d's %s differ from its "
                             "single-RoI pass",
                             label, objs[oi], n, j, what);
            }
        }
    }
    printf("%-22s batches of 3, %d, 1 equal single passes (activations %.1f MiB at max_batch "
           "%d)\n",
           label, MAXB, (double)ckp_session_device_bytes(bat) / 1048576.0, MAXB);

    /* argument errors */
    ckp_net_outputs v = {got.roi, got.xl, got.yl, got.seg, got.xi, got.yi};
    assert_int_equal(ckp_session_run_tensors(bat, x, 0, 0, &v), CKP_E_INVALID_ARG);
    assert_int_equal(ckp_session_run_tensors(bat, x, MAXB + 1, 0, &v), CKP_E_INVALID_ARG);
    assert_non_null(strstr(ckp_last_error_message(), "max_batch"));
    assert_int_equal(ckp_session_run_tensors(one, x, 2, 0, &v), CKP_E_INVALID_ARG);
    assert_int_equal(ckp_session_run_tensors(bat, x, 2, (int32_t)cfg->n_objects, &v),
                     CKP_E_INVALID_ARG);
    assert_int_equal(ckp_session_run_tensors(bat, NULL, 2, 0, &v), CKP_E_INVALID_ARG);
    ckp_session *none = (ckp_session *)1;
    assert_int_equal(ckp_session_create_batched(m, 0, &none), CKP_E_INVALID_ARG);
    assert_null(none);
    assert_int_equal(ckp_session_create_batched(m, CKP_MAX_BATCH + 1, &none), CKP_E_INVALID_ARG);
    assert_int_equal(ckp_session_create_batched(NULL, 2, &none), CKP_E_INVALID_ARG);
    assert_int_equal(ckp_session_max_batch(NULL), 0);

    for (int j = 0; j < MAXB; ++j)
        net_outs_free(&ref[j]);
    batch_free(&got);
    ckp_session_free(bat);
    ckp_session_free(one);
    ckp_model_free(m);
    ckp_context_free(ctx);
    free(x);
}

static void check_model(const char *label, const ckp_model_config *cfg, uint32_t flags,
                        const char *options)
{
    ckpw_file f;
    assert_int_equal(ckpw_build(cfg, NULL, 0, 11, &f), 0);
    check_file(label, cfg, &f, flags, options);
    ckpw_free(&f);
}

static void test_hrnet_small(void **state)
{
    (void)state;
    ckp_model_config cfg;
    ckpw_small64_config(&cfg);
    check_model("hrnet_w18 64", &cfg, 0, NULL);
    check_model("hrnet_w18 64 unplanned", &cfg, CKP_CTX_NO_ACTIVATION_PLAN, NULL);
    check_model("hrnet_w18 64 direct", &cfg, 0, "-DCKP_WINO=0");
}

static void test_resnet18_small(void **state)
{
    (void)state;
    ckp_model_config cfg;
    ckpw_resnet18_small_config(&cfg);
    check_model("resnet18 128", &cfg, 0, NULL);
}

static void test_demo_model(void **state)
{
    (void)state;
    ckpw_file f;
    ckp_model_config cfg;
    must(ckpw_read(CKP_DEMO_MODEL, &f, &cfg), CKP_DEMO_MODEL);
    check_file("demo model", &cfg, &f, 0, NULL);
    ckp__free(f.buf);
}

static void test_official(void **state)
{
    (void)state;
    ckp_model_config cfg;
    ckpw_official_config(&cfg, CKP_BACKBONE_HRNET_W18);
    check_model("hrnet_w18", &cfg, 0, NULL);
    ckpw_official_config(&cfg, CKP_BACKBONE_RESNET34);
    check_model("resnet34", &cfg, 0, NULL);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_hrnet_small), cmocka_unit_test(test_resnet18_small),
        cmocka_unit_test(test_demo_model), cmocka_unit_test(test_official)};
    return cmocka_run_group_tests_name("batch", tests, NULL, NULL);
}
