/*
 * test_tuning_rows.c — tuning never changes results (lib/tuning.h): the same network pass under
 * every row of the tuning table and a few odd ones must give bit-identical outputs.
 *
 * Two in-memory models (ckpw_builder: the hrnet_w18 small fixture at 64x64 and the resnet18
 * small configuration at 128x128, random weights) run one ckp_session_run_tensor per row: the
 * device's own row (no options), then the "cpu", "cpu-narrow" and "gpu" rows of lib/tuning.c
 * forced through extra_build_options, then odd tiles (3 / 5 px, 48-wide blocks, odd vector
 * widths and local sizes). A row changes which work-item computes an output and the packed
 * weight layout, never the order of an output's terms, so every output (logits and ids) must
 * equal the first row's byte for byte. Each context's tuning profile and values are printed.
 *
 * CKP_TUNING_ROWS (a comma list of row indices into k_rows, 0 first) runs a subset: the run under
 * qemu (tests/cross) takes the device's row (on arm64 the 4-lane "cpu-narrow"), "cpu" and "gpu",
 * as every row costs a full kernel build, about 8x slower under emulation.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "ckp_cl.h"
#include "ckpw_builder.h"
#include "net_outs.h"
#include "test_util.h"

static const char *const k_rows[] = {
    NULL, /* the device's row */
    "-DCKP_CONV_PX=8 -DCKP_CONV_CO=32 -DCKP_CONVT_PX=8 -DCKP_CONVT_CO=16 -DCKP_MAPS_PX=4 "
    "-DCKP_LIN_PT=8 "
    "-DCKP_LIN_CO=32 -DCKP_EC_CH=32 -DCKP_UTIL_VEC=16",                               /* cpu */
    "-DCKP_CONV_PX=4 -DCKP_CONV_CO=16 -DCKP_LIN_PT=4 -DCKP_LIN_CO=16 -DCKP_EC_CH=16", /* cpu-narrow
                                                                                       */
    "-DCKP_CONV_PX=2 -DCKP_CONV_CO=32 -DCKP_CONVT_PX=2 -DCKP_MAPS_PX=1 -DCKP_LIN_PT=2 "
    "-DCKP_LIN_CO=32 -DCKP_EC_CH=16 "
    "-DCKP_UTIL_VEC=1 "
    "-DCKP_WG_TILE=64 -DCKP_WG_MAP=64 -DCKP_WG_GATHER=64 -DCKP_WG_POINT=64 -DCKP_WG_UTIL=64", /* gpu
                                                                                               */
    "-DCKP_CONV_PX=3 -DCKP_CONV_CO=48 -DCKP_CONVT_PX=5 -DCKP_CONVT_CO=32 -DCKP_MAPS_PX=3 "
    "-DCKP_LIN_PT=5 "
    "-DCKP_LIN_CO=48 -DCKP_EC_CH=48 -DCKP_UTIL_VEC=5 -DCKP_WG_TILE=3 -DCKP_WG_MAP=5", /* odd */
    "-DCKP_CONV_PX=1 -DCKP_CONV_CO=64 -DCKP_LIN_PT=1 -DCKP_LIN_CO=64 -DCKP_EC_CH=64 "
    "-DCKP_WG_TILE=1", /* one */
};
#define N_ROWS (sizeof k_rows / sizeof k_rows[0])

/* Row 0 (the reference) always runs; CKP_TUNING_ROWS unset: every row. */
static int row_selected(size_t i)
{
    const char *env = getenv("CKP_TUNING_ROWS");
    if (!env || !*env || i == 0) return 1;
    for (const char *p = env; *p;) {
        char *end;
        unsigned long v = strtoul(p, &end, 10);
        if (end == p) fail_msg("CKP_TUNING_ROWS '%s': not a comma list of row numbers", env);
        if (v >= N_ROWS) fail_msg("CKP_TUNING_ROWS '%s': row %lu of 0..%zu", env, v, N_ROWS - 1);
        if (v == i) return 1;
        p = *end == ',' ? end + 1 : end;
        if (*end && *end != ',') fail_msg("CKP_TUNING_ROWS '%s': not a comma list", env);
    }
    return 0;
}

static void run_rows(const char *label, const ckp_model_config *cfg)
{
    ckpw_file f;
    assert_int_equal(ckpw_build(cfg, NULL, 0, 11, &f), 0);
    const size_t nin = 3u * (size_t)cfg->input_size * (size_t)cfg->input_size;
    float *x = malloc(nin * sizeof(float));
    assert_non_null(x);
    uint32_t r = 7;
    net_random_input(x, nin, &r);
    net_outs ref, got;
    assert_int_equal(net_outs_alloc(&ref, cfg), 0);
    assert_int_equal(net_outs_alloc(&got, cfg), 0);
    for (size_t i = 0; i < N_ROWS; ++i) {
        if (!row_selected(i)) continue;
        ckp_context_params p;
        ckp_context_params_init(&p);
        p.extra_build_options = k_rows[i];
        ckp_context *ctx = NULL;
        ckp_model *m = NULL;
        ckp_session *s = NULL;
        ckp_status st = ckp_context_create(&p, &ctx);
        if (st == CKP_OK) st = ckp_model_load_memory(ctx, f.buf, f.size, 0, &m);
        if (st == CKP_OK) st = ckp_session_create(m, &s);
        ckp_net_outputs no = net_outs_view(i ? &got : &ref);
        if (st == CKP_OK) st = ckp_session_run_tensor(s, x, 0, &no);
        if (st != CKP_OK)
            fail_msg("%s, row %zu (%s): %s: %s", label, i, k_rows[i] ? k_rows[i] : "device",
                     ckp_status_name(st), ckp_last_error_message());
        const ckp__tuning *t = &ctx->tuning;
        printf("%-14s row %zu %-11s conv %dx%d convt %dx%d lin %dx%d ec %d maps %d util %d wg "
               "%d/%d/%d/%d/%d\n",
               label, i, t->profile, t->conv_px, t->conv_co, t->convt_px, t->convt_co, t->lin_pt,
               t->lin_co, t->ec_ch, t->maps_px, t->util_vec, t->wg_tile, t->wg_map, t->wg_gather,
               t->wg_point, t->wg_util);
        if (i) {
            const char *what = net_outs_diff(&got, &ref);
            if (what)
                fail_msg("%s: row %zu (%s): %s differs from the device row", label, i, k_rows[i],
                         what);
        }
        ckp_session_free(s);
        ckp_model_free(m);
        ckp_context_free(ctx);
    }
    net_outs_free(&ref);
    net_outs_free(&got);
    free(x);
    ckpw_free(&f);
}

static void test_hrnet_small(void **state)
{
    (void)state;
    ckp_model_config cfg;
    ckpw_small64_config(&cfg);
    run_rows("hrnet_w18 64", &cfg);
}

static void test_resnet18_small(void **state)
{
    (void)state;
    ckp_model_config cfg;
    ckpw_resnet18_small_config(&cfg);
    run_rows("resnet18 128", &cfg);
}

int main(void)
{
    const struct CMUnitTest tests[] = {cmocka_unit_test(test_hrnet_small),
                                       cmocka_unit_test(test_resnet18_small)};
    return cmocka_run_group_tests_name("tuning_rows", tests, NULL, NULL);
}
