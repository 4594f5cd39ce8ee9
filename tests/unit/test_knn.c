/*
 * test_knn.c — the static k-NN graph (lib/knn.c) and its cross-check at model load.
 *
 * ckp__knn_build (FLANN's exact linear index in the default build, brute force with
 * CKP_WITH_FLANN=OFF) must equal, element by element, an independent float64 brute force
 * written here: row i = i itself, then the others by (squared distance, index). Random clouds
 * N = 8, 100, 512 with k = 1, 4, 20; clouds with duplicate points and exact distance ties; the
 * set comparison; argument errors; allocation failures. Then the model-load check on the
 * ckpw_builder fixture: 0 differing rows, and 1 (plus a WARN) after one stored index is changed.
 */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "ckpw_builder.h"
#include "knn.h"
#include "test_util.h"

static uint32_t lcg(uint32_t *s)
{
    *s = *s * 1664525u + 1013904223u;
    return *s >> 8;
}

/* Uniform in [-1, 1] (24 random bits), like normalised keypoints. */
static float urand(uint32_t *s)
{
    return (float)((double)lcg(s) / 8388608.0 - 1.0);
}

/* Independent reference: full sort of (self first, d64, index) by selection. */
static void reference_knn(const float *p, int32_t n, int32_t k, int32_t *out)
{
    double *d = (double *)malloc(sizeof(double) * (size_t)n);
    unsigned char *used = (unsigned char *)malloc((size_t)n);
    assert_non_null(d);
    assert_non_null(used);
    for (int32_t i = 0; i < n; ++i) {
        for (int32_t j = 0; j < n; ++j) {
            double s = 0;
            for (int a = 0; a < 3; ++a) {
                double t = (double)p[3 * i + a] - (double)p[3 * j + a];
                s += t * t;
            }
            d[j] = j == i ? -1.0 : s;
            used[j] = 0;
        }
        for (int32_t t = 0; t < k; ++t) {
            int32_t best = -1;
            for (int32_t j = 0; j < n; ++j)
                if (!used[j] && (best < 0 || d[j] < d[best]))
                    best = j; /* strict: lowest index wins ties */
            used[best] = 1;
            out[(size_t)i * k + t] = best;
        }
    }
    free(d);
    free(used);
}

static void check_cloud(const float *p, int32_t n, int32_t k, const char *what)
{
    int32_t *got = (int32_t *)calloc((size_t)n * k, sizeof(int32_t));
    int32_t *brute = (int32_t *)calloc((size_t)n * k, sizeof(int32_t));
    int32_t *ref = (int32_t *)calloc((size_t)n * k, sizeof(int32_t));
    assert_non_null(got);
    assert_non_null(brute);
    assert_non_null(ref);
    reference_knn(p, n, k, ref);
    if (ckp__knn_build(p, n, k, got) != CKP_OK)
        fail_msg("%s n=%d k=%d: %s", what, n, k, ckp_last_error_message());
    assert_int_equal(ckp__knn_build_brute(p, n, k, brute), CKP_OK);
    for (int32_t i = 0; i < n; ++i) {
        assert_int_equal(got[(size_t)i * k], i); /* self first */
        for (int32_t t = 0; t < k; ++t) {
            int32_t g = got[(size_t)i * k + t], r = ref[(size_t)i * k + t];
            if (g != r || brute[(size_t)i * k + t] != r)
                fail_msg("%s n=%d k=%d row %d slot %d: %s %d, brute %d, reference %d", what, n, k,
                         i, t, ckp__knn_backend(), g, brute[(size_t)i * k + t], r);
        }
    }
    assert_int_equal(ckp__knn_same_sets(got, ref, n, k), 0);
    free(got);
    free(brute);
    free(ref);
}

static void test_random_clouds(void **state)
{
    (void)state;
    const int32_t ns[] = {8, 100, 512}, ks[] = {1, 4, 20};
    uint32_t seed = 12345;
    for (size_t a = 0; a < 3; ++a) {
        float *p = (float *)malloc(sizeof(float) * 3 * (size_t)ns[a]);
        assert_non_null(p);
        for (int rep = 0; rep < 3; ++rep) {
            for (int32_t t = 0; t < 3 * ns[a]; ++t)
                p[t] = urand(&seed);
            for (size_t b = 0; b < 3; ++b) {
                if (ks[b] > ns[a]) {
                    int32_t out[8 * 20];
                    expect(ckp__knn_build(p, ns[a], ks[b], out), CKP_E_INVALID_ARG, "k <= n");
                    continue;
                }
                check_cloud(p, ns[a], ks[b], "random");
            }
        }
        free(p);
    }
    print_message("k-NN backend: %s\n", ckp__knn_backend());
}

/* Duplicates (more copies of a point than k, so the self-first rule matters) and exact ties. */
static void test_duplicates_and_ties(void **state)
{
    (void)state;
    uint32_t seed = 777;
    enum { N = 200 };
    float p[3 * N];
    /* 40 copies of one point, 10 distinct points × 10 copies, 60 random points. */
    for (int i = 0; i < 40; ++i)
        p[3 * i] = 0.25f, p[3 * i + 1] = -0.5f, p[3 * i + 2] = 0.125f;
    for (int i = 40; i < 140; ++i) {
        int g = (i - 40) / 10;
        p[3 * i] = 0.1f * (float)g, p[3 * i + 1] = 0.3f, p[3 * i + 2] = -0.2f;
    }
    for (int i = 140; i < N; ++i)
        for (int a = 0; a < 3; ++a)
            p[3 * i + a] = urand(&seed);
    const int32_t ks[] = {1, 4, 20, 45};
    for (size_t b = 0; b < 4; ++b)
        check_cloud(p, N, ks[b], "duplicates");
    /* An integer lattice 8×8×8 scaled by 1/8: many exactly equal distances. */
    float *g = (float *)malloc(sizeof(float) * 3 * 512);
    assert_non_null(g);
    for (int i = 0; i < 512; ++i) {
        g[3 * i] = (float)(i % 8) / 8.0f;
        g[3 * i + 1] = (float)((i / 8) % 8) / 8.0f;
        g[3 * i + 2] = (float)(i / 64) / 8.0f;
    }
    for (size_t b = 0; b < 3; ++b)
        check_cloud(g, 512, ks[b], "lattice");
    /* All points equal. */
    for (int i = 0; i < 3 * 64; ++i)
        g[i] = 0.5f;
    check_cloud(g, 64, 20, "all equal");
    check_cloud(g, 1, 1, "single point");
    free(g);
}

static void test_same_sets(void **state)
{
    (void)state;
    const int32_t a[] = {0, 1, 2, 1, 0, 3, 2, 3, 0};
    int32_t b[] = {0, 2, 1, 1, 3, 0, 2, 0, 3};
    assert_int_equal(ckp__knn_same_sets(a, b, 3, 3), 0);
    b[2] = 3; /* row 0 now {0, 2, 3} */
    assert_int_equal(ckp__knn_same_sets(a, b, 3, 3), 1);
    b[5] = 1; /* row 1 now {1, 3, 1}: multiset differs */
    assert_int_equal(ckp__knn_same_sets(a, b, 3, 3), 2);
    assert_int_equal(ckp__knn_same_sets(a, a, 0, 3), 0);
    assert_int_equal(ckp__knn_same_sets(NULL, b, 3, 3), -1);
    assert_int_equal(ckp__knn_same_sets(a, b, -1, 3), -1);
}

static void test_bad_args(void **state)
{
    (void)state;
    float p[3 * 4] = {0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1};
    int32_t out[16];
    expect(ckp__knn_build(NULL, 4, 2, out), CKP_E_INVALID_ARG, "NULL");
    expect(ckp__knn_build(p, 4, 2, NULL), CKP_E_INVALID_ARG, "NULL");
    expect(ckp__knn_build(p, 0, 1, out), CKP_E_INVALID_ARG, NULL);
    expect(ckp__knn_build(p, 4, 0, out), CKP_E_INVALID_ARG, NULL);
    expect(ckp__knn_build(p, 4, 5, out), CKP_E_INVALID_ARG, NULL);
    p[7] = NAN;
    expect(ckp__knn_build(p, 4, 2, out), CKP_E_INVALID_ARG, "non-finite");
    expect(ckp__knn_build_brute(p, 4, 2, out), CKP_E_INVALID_ARG, "non-finite");
}

/* Every allocation of ckp__knn_build fails once: NOMEM, then success with the right result. */
static void test_alloc_failures(void **state)
{
    (void)state;
    uint32_t seed = 5;
    float p[3 * 50];
    for (int i = 0; i < 150; ++i)
        p[i] = urand(&seed);
    int32_t got[50 * 4], ref[50 * 4];
    reference_knn(p, 50, 4, ref);
    for (long k = 0;; ++k) {
        ckp__alloc_count = 0;
        ckp__alloc_fail_after = k;
        ckp_status st = ckp__knn_build(p, 50, 4, got);
        ckp__alloc_fail_after = -1;
        if (st == CKP_OK) break;
        expect(st, CKP_E_NOMEM, NULL);
        assert_true(k < 100);
    }
    assert_memory_equal(got, ref, sizeof got);
}

typedef struct warn_capture {
    int n_warn;
    char last[1024];
} warn_capture;

static void capture(void *user, ckp_log_level level, const char *msg)
{
    warn_capture *c = (warn_capture *)user;
    if (level == CKP_LOG_WARN && strstr(msg, "k-NN")) {
        c->n_warn++;
        snprintf(c->last, sizeof c->last, "%s", msg);
    }
}

/* The model-load check on the in-memory fixture (2 objects, N = 16, k = 4). */
static void test_model_load_check(void **state)
{
    (void)state;
    ckp_model_config cfg;
    ckpw_small_config(&cfg);
    ckpw_file f;
    assert_int_equal(ckpw_build(&cfg, NULL, 0, 9, &f), 0);
    warn_capture cap = {0, ""};
    ckp_context_params p;
    ckp_context_params_init(&p);
    p.log_fn = capture;
    p.log_user = &cap;
    p.log_level = CKP_LOG_WARN;
    ckp_context *ctx = NULL;
    ckp_status st = ckp_context_create(&p, &ctx);
    if (st != CKP_OK)
        fail_msg("no OpenCL context: %s: %s", ckp_status_name(st), ckp_last_error_message());
    ckp_model *m = NULL;
    assert_int_equal(ckp_model_load_memory(ctx, f.buf, f.size, CKP_LOAD_CHECK_FINITE, &m), CKP_OK);
    int32_t diff = -7;
    assert_int_equal(ckp_model_knn_check(m, &diff), CKP_OK);
    assert_int_equal(diff, 0);
    assert_int_equal(cap.n_warn, 0);
    expect(ckp_model_knn_check(NULL, &diff), CKP_E_INVALID_ARG, NULL);
    assert_int_equal(diff, -1);
    expect(ckp_model_knn_check(m, NULL), CKP_E_INVALID_ARG, NULL);
    ckp_model_free(m);

    /* Change one stored neighbour of object 1, row 3 to a point outside its set: 1 row differs,
     * a WARN names the object slot, and the model still loads with the stored table. */
    ckp_weights *w = NULL;
    assert_int_equal(ckp_weights_open_memory(f.buf, f.size, 0, &w), CKP_OK);
    int32_t ti = ckp_weights_find(w, "keypoints.knn");
    ckp_tensor_info t;
    assert_int_equal(ckp_weights_tensor(w, ti, &t), CKP_OK);
    ckp_weights_free(w);
    unsigned char *row = f.buf + f.data_offset + t.offset + 4 * (size_t)(1 * 16 + 3) * 4;
    int32_t r[4];
    for (int s = 0; s < 4; ++s)
        r[s] = (int32_t)get32(row + 4 * s);
    int32_t j = 0;
    while (j == r[0] || j == r[1] || j == r[2] || j == r[3])
        ++j;
    put32(row + 12, (uint32_t)j);
    ckpw_fix_tensor_crcs(&f);
    ckpw_fix_meta_crc(&f);
    ckpw_fix_header_crc(&f);
    assert_int_equal(ckp_model_load_memory(ctx, f.buf, f.size, 0, &m), CKP_OK);
    assert_int_equal(ckp_model_knn_check(m, &diff), CKP_OK);
    assert_int_equal(diff, 1);
    assert_int_equal(cap.n_warn, 1);
    assert_non_null(strstr(cap.last, "object slot 1"));
    assert_non_null(strstr(cap.last, "1 of 16 rows"));
    assert_int_equal(ckp_model_knn(m, 1)[3 * 4 + 3], j); /* the stored table is kept */
    ckp_model_free(m);
    ckp_context_free(ctx);
    ckpw_free(&f);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_random_clouds),  cmocka_unit_test(test_duplicates_and_ties),
        cmocka_unit_test(test_same_sets),      cmocka_unit_test(test_bad_args),
        cmocka_unit_test(test_alloc_failures), cmocka_unit_test(test_model_load_check),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
