/*
 * test_threads.c — sessions are per thread and share one model: two sessions run in two
 * threads at the same time must give bit-identical outputs, equal to a run on one thread; and
 * repeated runs are deterministic. Uses the in-memory hrnet_w18 fixture (N = 16, two objects).
 */
#define _POSIX_C_SOURCE 200809L
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>

#include "ckpw_builder.h"
#include "test_util.h"

typedef struct outputs {
    float roi[16], xl[6 * 16], yl[6 * 16], seg[2 * 64 * 64];
    int32_t xi[16], yi[16];
} outputs;

typedef struct job {
    ckp_session *s;
    const float *x;
    int32_t obj;
    outputs o;
    ckp_status st;
} job;

static ckp_status run(ckp_session *s, const float *x, int32_t obj, outputs *o)
{
    ckp_net_outputs no = {o->roi, o->xl, o->yl, o->seg, o->xi, o->yi};
    return ckp_session_run_tensor(s, x, obj, &no);
}

static void *worker(void *arg)
{
    job *j = (job *)arg;
    for (int r = 0; r < 2 && j->st == CKP_OK; ++r)
        j->st = run(j->s, j->x, j->obj, &j->o);
    return NULL;
}

static void test_two_threads(void **state)
{
    (void)state;
    ckp_model_config cfg;
    ckpw_small_config(&cfg);
    ckpw_file f;
    assert_int_equal(ckpw_build(&cfg, NULL, 0, 4, &f), 0);
    ckp_context *ctx = NULL;
    ckp_model *m = NULL;
    assert_int_equal(ckp_context_create(NULL, &ctx), CKP_OK);
    assert_int_equal(ckp_model_load_memory(ctx, f.buf, f.size, 0, &m), CKP_OK);
    const size_t n_in = 3u * 256 * 256;
    float *x = (float *)malloc(n_in * sizeof(float));
    uint32_t s = 99;
    for (size_t i = 0; i < n_in; ++i) {
        s = s * 1664525u + 1013904223u;
        x[i] = (float)((s >> 9) & 0xffff) / 32768.0f - 1.0f;
    }
    ckp_session *s1 = NULL, *s2 = NULL;
    assert_int_equal(ckp_session_create(m, &s1), CKP_OK);
    assert_int_equal(ckp_session_create(m, &s2), CKP_OK);
    assert_true(ckp_session_device_bytes(s1) > 0);

    outputs *ref = (outputs *)calloc(1, sizeof *ref);
    assert_int_equal(run(s1, x, 1, ref), CKP_OK);
    /* outputs are finite and ids in range */
    for (int i = 0; i < 16; ++i) {
        assert_true(isfinite(ref->roi[i]));
        assert_true(ref->xi[i] >= 0 && ref->xi[i] < 64 && ref->yi[i] >= 0 && ref->yi[i] < 64);
    }
    job *a = (job *)calloc(1, sizeof *a), *b = (job *)calloc(1, sizeof *b);
    a->s = s1, b->s = s2;
    a->x = b->x = x;
    a->obj = b->obj = 1;
    pthread_t ta, tb;
    assert_int_equal(pthread_create(&ta, NULL, worker, a), 0);
    assert_int_equal(pthread_create(&tb, NULL, worker, b), 0);
    pthread_join(ta, NULL);
    pthread_join(tb, NULL);
    assert_int_equal(a->st, CKP_OK);
    assert_int_equal(b->st, CKP_OK);
    assert_memory_equal(&a->o, ref, sizeof *ref);
    assert_memory_equal(&b->o, ref, sizeof *ref);
    /* the other object's graph gives different outputs (the graph is bound per run) */
    outputs *other = (outputs *)calloc(1, sizeof *other);
    assert_int_equal(run(s1, x, 0, other), CKP_OK);
    assert_true(memcmp(other->xl, ref->xl, sizeof ref->xl) != 0);
    /* argument checks */
    expect(run(s1, x, 2, other), CKP_E_INVALID_ARG, "obj_index 2");
    expect(ckp_session_run_tensor(s1, NULL, 0, NULL), CKP_E_INVALID_ARG, NULL);
    ckp_session_free(s1);
    ckp_session_free(s2);
    ckp_session_free(NULL);
    ckp_model_free(m);
    ckp_context_free(ctx);
    ckpw_free(&f);
    free(x), free(ref), free(a), free(b), free(other);
}

int main(void)
{
    const struct CMUnitTest tests[] = {cmocka_unit_test(test_two_threads)};
    return cmocka_run_group_tests_name("threads", tests, NULL, NULL);
}
