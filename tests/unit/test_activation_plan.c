/*
 * test_activation_plan.c — the activation memory planner (lib/planner.c) never changes results:
 * a session in the planned arena and one with a buffer of its own per intermediate buffer
 * (CKP_CTX_NO_ACTIVATION_PLAN) give bit-identical outputs (every logit and id) on the same input.
 *
 * Models (ckpw_builder, random weights): the hrnet_w18 small fixture at 64x64 (two objects: both
 * k-NN tables run), the resnet18 small configuration, and the official hrnet_w18 and resnet34
 * configurations (256x256, 512 keypoints), and the shipped demo model (examples/models, trained
 * weights). Each planned session runs twice on different inputs
 * and then on the first again, so a value left over from an earlier pass in shared memory would
 * show. The planned model is then re-planned with small arenas (a cap of a third of the plan,
 * and one below its largest buffer, which then gets an arena of its own) and must still match.
 * Also checked: ckp_session_device_bytes equals the planned bytes (and, without the planner, the
 * plan's unplanned total), and lower bound <= planned <= unplanned. Prints, per model, the
 * unplanned, planned and lower-bound MiB.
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
#include "network.h"
#include "test_util.h"

const ckp__plan *ckp__model_plan(const ckp_model *m);

static void run(ckp_session *s, const float *x, int32_t obj, net_outs *o)
{
    ckp_net_outputs no = net_outs_view(o);
    ckp_status st = ckp_session_run_tensor(s, x, obj, &no);
    if (st != CKP_OK) fail_msg("run: %s: %s", ckp_status_name(st), ckp_last_error_message());
}

static void must(ckp_status st, const char *what)
{
    if (st != CKP_OK) fail_msg("%s: %s: %s", what, ckp_status_name(st), ckp_last_error_message());
}

typedef struct model {
    ckp_context *ctx;
    ckp_model *m;
} model;

static void model_open(model *md, const ckpw_file *f, uint32_t flags)
{
    ckp_context_params p;
    ckp_context_params_init(&p);
    p.flags = flags;
    must(ckp_context_create(&p, &md->ctx), "ckp_context_create");
    must(ckp_model_load_memory(md->ctx, f->buf, f->size, 0, &md->m), "ckp_model_load_memory");
}

static void model_close(model *md)
{
    ckp_model_free(md->m);
    ckp_context_free(md->ctx);
}

/* Re-plans the model's activation memory with arenas of at most `cap` bytes (the test owns the
 * model; sessions created afterwards use the new plan). */
static void replan(model *md, size_t cap)
{
    ckp__plan *p = (ckp__plan *)ckp__model_plan(md->m);
    ckp__free(p->buf_arena), ckp__free(p->buf_offset), ckp__free(p->arena_bytes);
    p->buf_arena = NULL, p->buf_offset = NULL, p->arena_bytes = NULL;
    must(ckp__plan_memory(p, md->ctx->base_align, cap), "ckp__plan_memory");
}

/* ref[k] (without the planner) against a planned session of md on inputs x[k] (objects obj[k]). */
static void check_planned(const char *label, model *md, float *const x[3], const int32_t obj[3],
                          net_outs ref[3], net_outs *got)
{
    const ckp__plan *p = ckp__model_plan(md->m);
    ckp_session *s = NULL;
    must(ckp_session_create(md->m, &s), "ckp_session_create (planned)");
    assert_int_equal(ckp_session_device_bytes(s), p->planned_bytes);
    for (int k = 0; k < 3; ++k) {
        run(s, x[k], obj[k], got);
        const char *what = net_outs_diff(&ref[k], got);
        if (what)
            fail_msg("%s (%d arena(s)), pass %d: %s differs from the unplanned session", label,
                     p->n_arenas, k, what);
    }
    ckp_session_free(s);
}

/* The check on the weight file f (buf, size) of configuration cfg. */
static void check_file(const char *label, const ckp_model_config *cfg, const ckpw_file *fp)
{
    const ckpw_file f = *fp;
    const size_t nin = 3u * (size_t)cfg->input_size * (size_t)cfg->input_size;
    float *x[3];
    uint32_t r = 7;
    for (int k = 0; k < 2; ++k) {
        x[k] = malloc(nin * sizeof(float));
        assert_non_null(x[k]);
        net_random_input(x[k], nin, &r);
    }
    x[2] = x[0];
    const int32_t last = (int32_t)cfg->n_objects - 1, obj[3] = {0, last, 0};
    net_outs ref[3], got;
    for (int k = 0; k < 3; ++k)
        assert_int_equal(net_outs_alloc(&ref[k], cfg), 0);
    assert_int_equal(net_outs_alloc(&got, cfg), 0);

    model md;
    model_open(&md, &f, CKP_CTX_NO_ACTIVATION_PLAN);
    const ckp__plan *p = ckp__model_plan(md.m);
    ckp_session *s = NULL;
    must(ckp_session_create(md.m, &s), "ckp_session_create (unplanned)");
    assert_int_equal(ckp_session_device_bytes(s), p->unplanned_bytes);
    for (int k = 0; k < 3; ++k)
        run(s, x[k], obj[k], &ref[k]);
    ckp_session_free(s);
    model_close(&md);

    model_open(&md, &f, 0);
    p = ckp__model_plan(md.m);
    size_t planned = 0, lower = 0;
    must(ckp_model_activation_bytes(md.m, &planned, &lower), "ckp_model_activation_bytes");
    assert_int_equal(planned, p->planned_bytes);
    assert_int_equal(lower, p->lower_bound_bytes);
    assert_true(lower <= planned && planned <= p->unplanned_bytes);
    printf("%-14s activations: unplanned %7.2f MiB, planned %7.2f MiB (%d arena(s)), lower "
           "bound %7.2f MiB (x%.3f), %d buffers, %d ops\n",
           label, (double)p->unplanned_bytes / 1048576.0, (double)planned / 1048576.0, p->n_arenas,
           (double)lower / 1048576.0, (double)planned / (double)lower, p->n_bufs, p->n_ops);
    check_planned(label, &md, x, obj, ref, &got);

    size_t largest = 0;
    for (int32_t i = 0; i < p->n_bufs; ++i)
        if (p->buf_arena[i] >= 0 && p->buf_bytes[i] > largest) largest = p->buf_bytes[i];
    replan(&md, planned / 3);
    assert_true(p->n_arenas >= 3);
    check_planned(label, &md, x, obj, ref, &got);
    replan(&md, largest - 1);
    assert_true(p->n_arenas >= 2);
    check_planned(label, &md, x, obj, ref, &got);
    model_close(&md);

    for (int k = 0; k < 3; ++k)
        net_outs_free(&ref[k]);
    net_outs_free(&got);
    free(x[0]), free(x[1]);
}

static void check_model(const char *label, const ckp_model_config *cfg)
{
    ckpw_file f;
    assert_int_equal(ckpw_build(cfg, NULL, 0, 11, &f), 0);
    check_file(label, cfg, &f);
    ckpw_free(&f);
}

static void test_hrnet_small(void **state)
{
    (void)state;
    ckp_model_config cfg;
    ckpw_small64_config(&cfg);
    check_model("hrnet_w18 64", &cfg);
}

static void test_resnet18_small(void **state)
{
    (void)state;
    ckp_model_config cfg;
    ckpw_resnet18_small_config(&cfg);
    check_model("resnet18 128", &cfg);
}

static void test_hrnet_official(void **state)
{
    (void)state;
    ckp_model_config cfg;
    ckpw_official_config(&cfg, CKP_BACKBONE_HRNET_W18);
    check_model("hrnet_w18", &cfg);
}

static void test_resnet34_official(void **state)
{
    (void)state;
    ckp_model_config cfg;
    ckpw_official_config(&cfg, CKP_BACKBONE_RESNET34);
    check_model("resnet34", &cfg);
}

/* The shipped demo model (examples/models, trained weights). */
static void test_demo_model(void **state)
{
    (void)state;
    ckpw_file f;
    ckp_model_config cfg;
    must(ckpw_read(CKP_DEMO_MODEL, &f, &cfg), CKP_DEMO_MODEL);
    check_file("demo model", &cfg, &f);
    ckp__free(f.buf);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_hrnet_small), cmocka_unit_test(test_resnet18_small),
        cmocka_unit_test(test_demo_model), cmocka_unit_test(test_hrnet_official),
        cmocka_unit_test(test_resnet34_official)};
    return cmocka_run_group_tests_name("activation_plan", tests, NULL, NULL);
}
