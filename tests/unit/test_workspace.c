/*
 * test_workspace.c — sessions of several models in one ckp_workspace (shared activation arenas).
 *
 * Three models in one context: the hrnet_w18 small fixture at 64x64 (two objects), the resnet18
 * small configuration (random weights, ckpw_builder) and the shipped demo model. Each first runs
 * in a session of its own (the reference). Then one workspace is made for all three, a session
 * of each is created in it, and the three run interleaved, on two inputs each, so that every
 * pass starts from memory another model has just written. Every output (logits and ids) must
 * equal the reference byte for byte. Also checked:
 *   - the workspace's bytes are the sum over arenas of the largest arena of any of the models:
 *     at most the sum of the three planned sizes, at least the largest;
 *   - a session in a workspace reports 0 device bytes of its own;
 *   - the workspace may be freed before its sessions, which keep running;
 *   - a model whose plan does not fit (a workspace made for the smallest model only), a model
 *     of another context, a context without the planner, and NULL / count errors are refused
 *     with CKP_E_INVALID_ARG and a message.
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

const ckp__plan *ckp__model_plan(const ckp_model *m); /* model.c */

enum { N_MODELS = 3, PASSES = 2 };

static void must(ckp_status st, const char *what)
{
    if (st != CKP_OK) fail_msg("%s: %s: %s", what, ckp_status_name(st), ckp_last_error_message());
}

typedef struct fixture {
    ckp_context *ctx;
    ckpw_file file[N_MODELS];
    ckp_model *m[N_MODELS];
    ckp_model_config cfg[N_MODELS];
    float *x[N_MODELS][PASSES];
    net_outs ref[N_MODELS][PASSES], got;
} fixture;

static fixture fx;

static void run(ckp_session *s, int j, int k, net_outs *o)
{
    ckp_net_outputs no = net_outs_view(o);
    const int32_t obj = k % (int32_t)fx.cfg[j].n_objects;
    must(ckp_session_run_tensor(s, fx.x[j][k], obj, &no), "ckp_session_run_tensor");
}

static int setup(void **state)
{
    (void)state;
    ckp_model_config c;
    ckpw_small64_config(&c);
    assert_int_equal(ckpw_build(&c, NULL, 0, 11, &fx.file[0]), 0);
    ckpw_resnet18_small_config(&c);
    assert_int_equal(ckpw_build(&c, NULL, 0, 12, &fx.file[1]), 0);
    must(ckp__read_input(CKP_DEMO_MODEL, UINT64_MAX, "demo model", &fx.file[2].buf,
                         &fx.file[2].size),
         CKP_DEMO_MODEL);
    must(ckp_context_create(NULL, &fx.ctx), "ckp_context_create");
    uint32_t r = 5;
    for (int j = 0; j < N_MODELS; ++j) {
        must(ckp_model_load_memory(fx.ctx, fx.file[j].buf, fx.file[j].size, 0, &fx.m[j]),
             "ckp_model_load_memory");
        must(ckp_model_get_config(fx.m[j], &fx.cfg[j]), "ckp_model_get_config");
        const size_t nin = 3u * fx.cfg[j].input_size * fx.cfg[j].input_size;
        ckp_session *s = NULL;
        must(ckp_session_create(fx.m[j], &s), "ckp_session_create");
        for (int k = 0; k < PASSES; ++k) {
            fx.x[j][k] = (float *)malloc(nin * sizeof(float));
            assert_non_null(fx.x[j][k]);
            net_random_input(fx.x[j][k], nin, &r);
            assert_int_equal(net_outs_alloc(&fx.ref[j][k], &fx.cfg[j]), 0);
            run(s, j, k, &fx.ref[j][k]);
        }
        ckp_session_free(s);
    }
    return 0;
}

static int teardown(void **state)
{
    (void)state;
    for (int j = 0; j < N_MODELS; ++j) {
        for (int k = 0; k < PASSES; ++k) {
            free(fx.x[j][k]);
            net_outs_free(&fx.ref[j][k]);
        }
        ckp_model_free(fx.m[j]);
    }
    ckp_context_free(fx.ctx);
    ckpw_free(&fx.file[0]), ckpw_free(&fx.file[1]);
    ckp__free(fx.file[2].buf);
    return 0;
}

static void test_shared_runs_match(void **state)
{
    (void)state;
    ckp_workspace *ws = NULL;
    must(ckp_workspace_create(fx.ctx, fx.m, N_MODELS, &ws), "ckp_workspace_create");
    size_t sum = 0, largest = 0;
    for (int j = 0; j < N_MODELS; ++j) {
        size_t planned = 0;
        must(ckp_model_activation_bytes(fx.m[j], &planned, NULL), "ckp_model_activation_bytes");
        sum += planned;
        largest = planned > largest ? planned : largest;
    }
    size_t want = 0; /* per arena index, the largest arena of any model */
    for (int32_t a = 0;; ++a) {
        size_t most = 0;
        int any = 0;
        for (int j = 0; j < N_MODELS; ++j) {
            const ckp__plan *p = ckp__model_plan(fx.m[j]);
            if (a < p->n_arenas)
                any = 1, most = p->arena_bytes[a] > most ? p->arena_bytes[a] : most;
        }
        if (!any) break;
        want += most;
    }
    const size_t have = ckp_workspace_device_bytes(ws);
    assert_int_equal(have, want);
    assert_true(have >= largest && have <= sum);
    printf("workspace for %d models: %.2f MiB (separate sessions: %.2f MiB)\n", N_MODELS,
           (double)have / 1048576.0, (double)sum / 1048576.0);

    ckp_session *s[N_MODELS];
    for (int j = 0; j < N_MODELS; ++j) {
        must(ckp_session_create_in_workspace(fx.m[j], ws, &s[j]), "create_in_workspace");
        assert_int_equal(ckp_session_device_bytes(s[j]), 0);
    }
    ckp_workspace_free(ws); /* the sessions keep it */
    assert_int_equal(net_outs_alloc(&fx.got, &fx.cfg[0]), 0);
    for (int k = 0; k < PASSES; ++k)
        for (int j = 0; j < N_MODELS; ++j) {
            net_outs_free(&fx.got);
            assert_int_equal(net_outs_alloc(&fx.got, &fx.cfg[j]), 0);
            run(s[j], j, k, &fx.got);
            const char *what = net_outs_diff(&fx.ref[j][k], &fx.got);
            if (what)
                fail_msg("model %d, pass %d in the workspace: %s differs from its own session", j,
                         k, what);
        }
    net_outs_free(&fx.got);
    for (int j = 0; j < N_MODELS; ++j)
        ckp_session_free(s[j]);
}

static void expect_invalid(ckp_status st, const char *needle)
{
    assert_int_equal(st, CKP_E_INVALID_ARG);
    if (!strstr(ckp_last_error_message(), needle))
        fail_msg("message '%s' lacks '%s'", ckp_last_error_message(), needle);
}

static void test_refusals(void **state)
{
    (void)state;
    /* the smallest plan: its workspace is too small for at least one of the others */
    int small = 0;
    for (int j = 1; j < N_MODELS; ++j)
        if (ckp__model_plan(fx.m[j])->planned_bytes < ckp__model_plan(fx.m[small])->planned_bytes)
            small = j;
    ckp_workspace *ws = NULL;
    must(ckp_workspace_create(fx.ctx, &fx.m[small], 1, &ws), "ckp_workspace_create");
    int refused = 0;
    for (int j = 0; j < N_MODELS; ++j) {
        ckp_session *s = (ckp_session *)(uintptr_t)1;
        const ckp_status st = ckp_session_create_in_workspace(fx.m[j], ws, &s);
        if (st == CKP_OK) {
            ckp_session_free(s);
            continue;
        }
        assert_null(s);
        expect_invalid(st, "does not fit the workspace");
        ++refused;
    }
    assert_true(refused >= 1);

    ckp_context *other = NULL;
    ckp_model *om = NULL;
    must(ckp_context_create(NULL, &other), "ckp_context_create");
    must(ckp_model_load_memory(other, fx.file[0].buf, fx.file[0].size, 0, &om), "load");
    ckp_session *s = NULL;
    expect_invalid(ckp_session_create_in_workspace(om, ws, &s), "different contexts");
    ckp_workspace *w2 = (ckp_workspace *)(uintptr_t)1;
    ckp_model *mixed[2] = {fx.m[0], om};
    expect_invalid(ckp_workspace_create(fx.ctx, mixed, 2, &w2), "another context");
    assert_null(w2);
    expect_invalid(ckp_workspace_create(fx.ctx, mixed, 0, &w2), "0 models");
    expect_invalid(ckp_workspace_create(NULL, mixed, 1, &w2), "NULL");
    expect_invalid(ckp_session_create_in_workspace(fx.m[0], NULL, &s), "NULL");
    ckp_model_free(om);
    ckp_context_free(other);

    ckp_context_params cp;
    ckp_context_params_init(&cp);
    cp.flags = CKP_CTX_NO_ACTIVATION_PLAN;
    must(ckp_context_create(&cp, &other), "ckp_context_create (no plan)");
    must(ckp_model_load_memory(other, fx.file[0].buf, fx.file[0].size, 0, &om), "load");
    expect_invalid(ckp_workspace_create(other, &om, 1, &w2), "CKP_CTX_NO_ACTIVATION_PLAN");
    ckp_model_free(om);
    ckp_context_free(other);
    ckp_workspace_free(ws);
    ckp_workspace_free(NULL);
}

int main(void)
{
    const struct CMUnitTest tests[] = {cmocka_unit_test(test_shared_runs_match),
                                       cmocka_unit_test(test_refusals)};
    return cmocka_run_group_tests_name("workspace", tests, setup, teardown);
}
