/*
 * test_knn_faults.c — FLANN reporting failure inside ckp__knn_build (lib/knn.c) and so inside
 * ckp_model_create's k-NN cross-check: CKP_E_INTERNAL, a message naming the FLANN call, no
 * handle, nothing leaked.
 *
 * FLANN's C API answers NULL (flann_build_index_float) or -1
 * (flann_find_nearest_neighbors_index_float) when the C++ side throws a runtime error. No input
 * the library accepts makes exact linear search fail, so the executable is linked with
 * -Wl,--wrap for both functions (the test links the static library): when armed, the wrapper
 * fails the N-th call instead of calling FLANN. Cases: the index build failing; the batch
 * query failing; a per-row re-query failing (the path taken when a row's candidate list cannot
 * prove its k nearest, forced here with duplicate points); each at ckp__knn_build and
 * along ckp_model_create (status, message, *out NULL, ckp__alloc_live back to its baseline).
 * Only built with CKP_WITH_FLANN (the brute-force build has no FLANN call).
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <flann/flann.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "ckp_internal.h"
#include "ckpw_builder.h"
#include "knn.h"
#include "test_util.h"

/* ---- the wrapped FLANN calls ----------------------------------------------------------------- */
enum { W_BUILD, W_FIND, W_COUNT };
static long wcalls[W_COUNT];
static int arm_f = -1;
static long arm_idx = -1;

flann_index_t __real_flann_build_index_float(float *d, int rows, int cols, float *speedup,
                                             struct FLANNParameters *p);
flann_index_t __wrap_flann_build_index_float(float *d, int rows, int cols, float *speedup,
                                             struct FLANNParameters *p);
flann_index_t __wrap_flann_build_index_float(float *d, int rows, int cols, float *speedup,
                                             struct FLANNParameters *p)
{
    const long c = wcalls[W_BUILD]++;
    if (arm_f == W_BUILD && c == arm_idx) return NULL;
    return __real_flann_build_index_float(d, rows, cols, speedup, p);
}

int __real_flann_find_nearest_neighbors_index_float(flann_index_t i, float *q, int n, int *idx,
                                                    float *dst, int k, struct FLANNParameters *p);
int __wrap_flann_find_nearest_neighbors_index_float(flann_index_t i, float *q, int n, int *idx,
                                                    float *dst, int k, struct FLANNParameters *p);
int __wrap_flann_find_nearest_neighbors_index_float(flann_index_t i, float *q, int n, int *idx,
                                                    float *dst, int k, struct FLANNParameters *p)
{
    const long c = wcalls[W_FIND]++;
    if (arm_f == W_FIND && c == arm_idx) return -1;
    return __real_flann_find_nearest_neighbors_index_float(i, q, n, idx, dst, k, p);
}

static void arm(int f, long idx)
{
    memset(wcalls, 0, sizeof wcalls);
    arm_f = f, arm_idx = idx;
}

static const char *const wname[W_COUNT] = {"flann_build_index_float",
                                           "flann_find_nearest_neighbors_index_float"};

/* 40 copies of one point, then 24 distinct ones: a duplicate's k + 8 candidates all lie at
 * distance 0, which cannot prove its k nearest, so the per-row re-query runs. */
static void cloud(float *p)
{
    for (int i = 0; i < 64; ++i) {
        const int j = i < 40 ? 0 : i - 39;
        p[3 * i] = (float)(j % 5), p[3 * i + 1] = (float)(j / 5 % 5),
              p[3 * i + 2] = 0.25f * (float)j;
    }
}

static void test_knn_build(void **state)
{
    (void)state;
    float p[3 * 64];
    cloud(p);
    int32_t ref[64 * 12], got[64 * 12];
    arm(-1, -1);
    assert_int_equal(ckp__knn_build(p, 64, 12, ref), CKP_OK);
    const long n_find = wcalls[W_FIND];
    if (n_find < 2)
        fail_msg("the duplicates did not force a per-row re-query (%ld find calls)", n_find);
    printf("uninjected: %ld build, %ld find calls\n", wcalls[W_BUILD], n_find);
    long cases = 0;
    for (int f = 0; f < W_COUNT; ++f) {
        const long n = f == W_BUILD ? 1 : n_find;
        for (long i = 0; i < n; ++i) {
            const long live0 = ckp__alloc_live;
            arm(f, i);
            expect(ckp__knn_build(p, 64, 12, got), CKP_E_INTERNAL, wname[f]);
            arm(-1, -1);
            if (ckp__alloc_live != live0)
                fail_msg("%s call %ld failing: %ld blocks leaked", wname[f], i,
                         ckp__alloc_live - live0);
            ++cases;
        }
    }
    assert_int_equal(ckp__knn_build(p, 64, 12, got), CKP_OK);
    assert_memory_equal(got, ref, sizeof got);
    printf("ckp__knn_build: %ld injected FLANN failures -> CKP_E_INTERNAL, 0 leaks\n", cases);
}

static void test_model_create(void **state)
{
    (void)state;
    ckp_model_config cfg;
    ckpw_small_config(&cfg);
    ckpw_file f;
    assert_int_equal(ckpw_build(&cfg, NULL, 0, 9, &f), 0);
    ckp_weights *w = NULL;
    assert_int_equal(ckp_weights_open_memory(f.buf, f.size, 0, &w), CKP_OK);
    ckp_context *ctx = NULL;
    ckp_status st = ckp_context_create(NULL, &ctx);
    if (st != CKP_OK)
        fail_msg("no OpenCL context: %s: %s", ckp_status_name(st), ckp_last_error_message());
    ckp_model *m = NULL;
    arm(-1, -1);
    assert_int_equal(ckp_model_create(ctx, w, &m), CKP_OK);
    ckp_model_free(m);
    const long n_build = wcalls[W_BUILD], n_find = wcalls[W_FIND];
    assert_true(n_build >= 1 && n_find >= 1);
    long cases = 0;
    for (int fn = 0; fn < W_COUNT; ++fn) {
        const long n = fn == W_BUILD ? n_build : n_find;
        for (long i = 0; i < n; ++i) {
            const long live0 = ckp__alloc_live;
            m = (ckp_model *)&cfg; /* must be overwritten with NULL */
            arm(fn, i);
            st = ckp_model_create(ctx, w, &m);
            arm(-1, -1);
            expect(st, CKP_E_INTERNAL, wname[fn]);
            expect(st, CKP_E_INTERNAL, "k-NN graph of object slot");
            assert_null(m);
            if (ckp__alloc_live != live0)
                fail_msg("model create, %s call %ld failing: %ld blocks leaked", wname[fn], i,
                         ckp__alloc_live - live0);
            ++cases;
        }
    }
    printf("ckp_model_create: %ld injected FLANN failures -> CKP_E_INTERNAL (%s)\n", cases,
           ckp_last_error_message());
    assert_int_equal(ckp_model_create(ctx, w, &m), CKP_OK); /* the context is still usable */
    ckp_model_free(m);
    ckp_context_free(ctx);
    ckp_weights_free(w);
    ckpw_free(&f);
}

int main(void)
{
    const struct CMUnitTest tests[] = {cmocka_unit_test(test_knn_build),
                                       cmocka_unit_test(test_model_create)};
    return cmocka_run_group_tests_name("knn_faults", tests, NULL, NULL);
}
