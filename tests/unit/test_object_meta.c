/*
 * test_object_meta.c — the v1.1 object slots as a model exposes them: ckp_model_get_object and
 * ckp_estimate_params_init_for_model on in-memory ckpw_builder files (a v1.1 file with full,
 * partial and empty recommendations, and a v1.0 file), against ckp_estimate_params_init.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <string.h>

#include "checkerpose/checkerpose_pose.h"
#include "ckpw_builder.h"
#include "test_util.h"

typedef struct fixture {
    ckp_context *ctx;
    ckp_model *v11, *v10;
    ckpw_file f11, f10;
} fixture;

static fixture g;

/* Slot 0 recommends everything; slot 1 only iterations and mask filter; slot 2 nothing. */
static void objects(ckp_object_info o[3])
{
    memset(o, 0, 3 * sizeof *o);
    ckpw_object_full(&o[0], CKP_MASK_NONE, "duck");
    o[0].n_sym_continuous = 1;
    const float z[6] = {0, 0, 1, 0, 0, 0};
    memcpy(o[0].sym_continuous[0], z, sizeof z);
    o[1].decode_set = CKP_DECODE_SET_RANSAC_ITERATIONS | CKP_DECODE_SET_MASK_FILTER;
    o[1].ransac_iterations = 77;
    o[1].mask_filter = CKP_MASK_FULL;
    strcpy(o[1].name, "can");
}

static void same_params(const ckp_estimate_params *a, const ckp_estimate_params *b)
{
    assert_int_equal(a->struct_size, b->struct_size);
    assert_int_equal(a->truncate_bbox, b->truncate_bbox);
    assert_int_equal(a->decode.cell_centre, b->decode.cell_centre);
    assert_int_equal(a->decode.mask_filter, b->decode.mask_filter);
    assert_int_equal(a->ransac.max_iterations, b->ransac.max_iterations);
    assert_true(a->ransac.reproj_threshold_px == b->ransac.reproj_threshold_px);
    assert_true(a->ransac.confidence == b->ransac.confidence);
}

static void test_full_recommendation(void **state)
{
    (void)state;
    ckp_estimate_params p, off;
    ckp_estimate_params_init(&off);
    uint32_t set = 0;
    assert_int_equal(ckp_estimate_params_init_for_model(g.v11, 0, &p, &set), CKP_OK);
    assert_int_equal(set, CKP_DECODE_SET_ALL);
    assert_int_equal(p.decode.cell_centre, 1);
    assert_int_equal(p.decode.mask_filter, CKP_MASK_NONE);
    assert_int_equal(p.ransac.max_iterations, 1000);
    assert_true(p.ransac.reproj_threshold_px == 5.0);
    assert_true(p.ransac.confidence == 0.995);
    /* everything the slot does not speak about stays as ckp_estimate_params_init has it */
    assert_int_equal(p.truncate_bbox, off.truncate_bbox);
    p.decode.cell_centre = off.decode.cell_centre;
    p.decode.mask_filter = off.decode.mask_filter;
    p.ransac.max_iterations = off.ransac.max_iterations;
    p.ransac.reproj_threshold_px = off.ransac.reproj_threshold_px;
    p.ransac.confidence = off.ransac.confidence;
    assert_memory_equal(&p, &off, sizeof p);
}

static void test_partial_and_empty(void **state)
{
    (void)state;
    ckp_estimate_params p, off;
    ckp_estimate_params_init(&off);
    uint32_t set = 0;
    assert_int_equal(ckp_estimate_params_init_for_model(g.v11, 1, &p, &set), CKP_OK);
    assert_int_equal(set, CKP_DECODE_SET_RANSAC_ITERATIONS | CKP_DECODE_SET_MASK_FILTER);
    assert_int_equal(p.ransac.max_iterations, 77);
    assert_int_equal(p.decode.mask_filter, CKP_MASK_FULL);
    p.ransac.max_iterations = off.ransac.max_iterations;
    p.decode.mask_filter = off.decode.mask_filter;
    same_params(&p, &off);
    set = 99;
    assert_int_equal(ckp_estimate_params_init_for_model(g.v11, 2, &p, &set), CKP_OK);
    assert_int_equal(set, 0);
    same_params(&p, &off);
    /* a v1.0 file: the official defaults for every slot */
    for (int32_t i = 0; i < 3; ++i) {
        set = 99;
        assert_int_equal(ckp_estimate_params_init_for_model(g.v10, i, &p, &set), CKP_OK);
        assert_int_equal(set, 0);
        same_params(&p, &off);
    }
}

static void test_errors(void **state)
{
    (void)state;
    ckp_estimate_params p, off;
    ckp_estimate_params_init(&off);
    uint32_t set = 99;
    p.ransac.max_iterations = -5;
    expect(ckp_estimate_params_init_for_model(g.v11, 3, &p, &set), CKP_E_INVALID_ARG,
           "object slot 3 is not in 0..2");
    assert_int_equal(set, 0);
    same_params(&p, &off); /* the official defaults on error */
    set = 99;
    expect(ckp_estimate_params_init_for_model(g.v11, -1, &p, &set), CKP_E_INVALID_ARG, NULL);
    assert_int_equal(set, 0);
    expect(ckp_estimate_params_init_for_model(NULL, 0, &p, NULL), CKP_E_INVALID_ARG, NULL);
    same_params(&p, &off);
    expect(ckp_estimate_params_init_for_model(g.v11, 0, NULL, &set), CKP_E_INVALID_ARG, "NULL");
    ckp_object_info o;
    expect(ckp_model_get_object(g.v11, 3, &o), CKP_E_INVALID_ARG, "object slot 3");
    expect(ckp_model_get_object(NULL, 0, &o), CKP_E_INVALID_ARG, "NULL");
    expect(ckp_model_get_object(g.v11, 0, NULL), CKP_E_INVALID_ARG, "NULL");
}

static void test_model_objects(void **state)
{
    (void)state;
    ckp_object_info want[3], o;
    objects(want);
    ckp_model_config c;
    assert_int_equal(ckp_model_get_config(g.v11, &c), CKP_OK);
    for (int32_t i = 0; i < 3; ++i) {
        assert_int_equal(ckp_model_get_object(g.v11, i, &o), CKP_OK);
        assert_int_equal(o.obj_id, c.obj_ids[i]);
        assert_true(o.diameter_mm == c.diameter_mm[i]);
        assert_string_equal(o.name, want[i].name);
        assert_int_equal(o.decode_set, want[i].decode_set);
        assert_int_equal(o.n_sym_continuous, want[i].n_sym_continuous);
        assert_memory_equal(o.sym_continuous, want[i].sym_continuous, sizeof o.sym_continuous);
        assert_int_equal(ckp_model_get_object(g.v10, i, &o), CKP_OK);
        assert_string_equal(o.name, "");
        assert_int_equal(o.decode_set + (uint32_t)o.n_sym_continuous, 0);
    }
}

static int setup(void **state)
{
    (void)state;
    ckp_model_config cfg;
    ckpw_small_config(&cfg);
    cfg.n_objects = 3;
    cfg.obj_ids[2] = 9;
    cfg.diameter_mm[2] = 75.f;
    ckp_object_info o[3];
    objects(o);
    if (ckpw_build_v11(&cfg, NULL, 0, 3, o, &g.f11) != 0) return -1;
    if (ckpw_build(&cfg, NULL, 0, 3, &g.f10) != 0) return -1;
    if (ckp_context_create(NULL, &g.ctx) != CKP_OK) {
        fprintf(stderr, "no OpenCL context: %s\n", ckp_last_error_message());
        return -1;
    }
    if (ckp_model_load_memory(g.ctx, g.f11.buf, g.f11.size, 0, &g.v11) != CKP_OK ||
        ckp_model_load_memory(g.ctx, g.f10.buf, g.f10.size, 0, &g.v10) != CKP_OK) {
        fprintf(stderr, "model: %s\n", ckp_last_error_message());
        return -1;
    }
    return 0;
}

static int teardown(void **state)
{
    (void)state;
    ckp_model_free(g.v11);
    ckp_model_free(g.v10);
    ckp_context_free(g.ctx);
    ckpw_free(&g.f11);
    ckpw_free(&g.f10);
    return 0;
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_model_objects),
        cmocka_unit_test(test_full_recommendation),
        cmocka_unit_test(test_partial_and_empty),
        cmocka_unit_test(test_errors),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
