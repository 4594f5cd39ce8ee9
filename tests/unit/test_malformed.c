/*
 * test_malformed.c — every malformed weight file and PNG of malformed_gen through the loaders
 * from memory: the expected status for each (FORMAT.md §8 order), outputs NULL / zeroed on
 * error, an error message, no crash; leaks are caught by the ASan pass of .ci/test. Prints
 *   malformed weight files: N, expected codes: N (100%)
 *   malformed PNG files: N, expected codes: N (100%)
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "ckp_internal.h"
#include "malformed_gen.h"

typedef struct tally {
    long total, malformed, malformed_ok, ok_cases, mismatches;
    long slot_malformed, slot_ok; /* v1.1 object-slot cases (names "v1.1 ...", W23–W27) */
} tally;

static void report(tally *t, const mf_case *c, ckp_status got)
{
    t->total++;
    int good = got == c->expect;
    if (c->expect != CKP_OK) {
        t->malformed++;
        t->malformed_ok += good;
        if (!strncmp(c->name, "v1.1 ", 5)) t->slot_malformed++, t->slot_ok += good;
    } else {
        t->ok_cases += good;
    }
    if (!good) {
        t->mismatches++;
        if (t->mismatches <= 40)
            fprintf(stderr, "MISMATCH %s: expected %s, got %s: %s\n", c->name,
                    ckp_status_name(c->expect), ckp_status_name(got), ckp_last_error_message());
    }
    if (got != CKP_OK && !ckp_last_error_message()[0]) {
        t->mismatches++;
        fprintf(stderr, "NO MESSAGE %s (%s)\n", c->name, ckp_status_name(got));
    }
}

static const void *maybe_copy(const mf_case *c, void **owned)
{
    *owned = NULL;
    if (!c->copy) return c->data;
    *owned = malloc(c->size ? c->size : 1);
    if (c->size) memcpy(*owned, c->data, c->size);
    return *owned;
}

static void inject(long k)
{
    ckp__alloc_count = 0;
    ckp__alloc_fail_after = k;
}

static void weights_sink(void *ctx, mf_case *c)
{
    void *owned;
    const void *d = maybe_copy(c, &owned);
    ckp_weights *w = (ckp_weights *)(uintptr_t)1;
    if (c->fail_alloc >= 0) inject(c->fail_alloc);
    ckp_status st = ckp_weights_open_memory(d, c->size, c->flags, &w);
    inject(-1);
    if (c->fail_alloc >= 0 && st == CKP_OK) {
        c->past_last = 1; /* every allocation index has been failed once: the W21 sweep ends */
        c->expect = CKP_OK;
    }
    if (st == CKP_OK) {
        if (!w) fprintf(stderr, "%s: OK but NULL handle\n", c->name), st = CKP_E_INTERNAL;
        ckp_weights_free(w);
    } else if (w != NULL) {
        fprintf(stderr, "%s: handle not NULL on error\n", c->name);
        st = CKP_E_INTERNAL;
    }
    report((tally *)ctx, c, st);
    free(owned);
}

static void png_sink(void *ctx, mf_case *c)
{
    void *owned;
    const void *d = maybe_copy(c, &owned);
    ckp_image img;
    memset(&img, 0x5A, sizeof img);
    if (c->fail_alloc >= 0) inject(c->fail_alloc);
    ckp_status st = ckp_image_load_png_memory(d, c->size, &img);
    inject(-1);
    if (st == CKP_OK) {
        if (!img.data || img.format != CKP_PIXEL_RGB8 || img.width != 13 || img.height != 7 ||
            img.stride_bytes != 39)
            fprintf(stderr, "%s: OK with a bad image\n", c->name), st = CKP_E_INTERNAL;
        ckp_image_free(&img);
    } else {
        static const ckp_image z;
        if (memcmp(&img, &z, sizeof z) != 0)
            fprintf(stderr, "%s: output not zeroed\n", c->name), st = CKP_E_INTERNAL;
    }
    report((tally *)ctx, c, st);
    free(owned);
}

/* Runs one generator through its sink, prints the tally line report_hardening.sh reads, and
 * requires at least `min_malformed` malformed cases (`min_slot` of them on v1.1 object slots),
 * every one with its expected code. */
static void run_cases(long (*gen)(mf_sink, void *), mf_sink sink, const char *what,
                      const char *valid_what, long min_malformed, long min_slot)
{
    tally t = {0};
    long n = gen(sink, &t);
    assert_true(n > 0);
    printf("malformed %s: %ld, expected codes: %ld (%.0f%%)  [+%ld %s]\n", what, t.malformed,
           t.malformed_ok, t.malformed ? 100.0 * (double)t.malformed_ok / (double)t.malformed : 0.0,
           t.ok_cases, valid_what);
    if (t.slot_malformed)
        printf("malformed %s, v1.1 object slots (W23-W27): %ld, expected codes: %ld\n", what,
               t.slot_malformed, t.slot_ok);
    assert_true(t.malformed >= min_malformed);
    assert_true(t.slot_malformed >= min_slot);
    assert_int_equal(t.mismatches, 0);
}

static void test_malformed_weights(void **state)
{
    (void)state;
    run_cases(mf_weights_cases, weights_sink, "weight files", "valid variants", 1000, 500);
}

static void test_malformed_png(void **state)
{
    (void)state;
    run_cases(mf_png_cases, png_sink, "PNG files", "valid images", 150, 0);
}

/* W22: API misuse. */
static void test_api_misuse(void **state)
{
    (void)state;
    ckp_weights *w = (ckp_weights *)(uintptr_t)1;
    assert_int_equal(ckp_weights_open_memory("x", 1, 0, NULL), CKP_E_INVALID_ARG);
    assert_int_equal(ckp_weights_open_memory(NULL, 10, 0, &w), CKP_E_INVALID_ARG);
    assert_null(w);
    w = (ckp_weights *)(uintptr_t)1;
    assert_int_equal(ckp_weights_open_memory("xxxxxxxxxx", 10, 0x80, &w), CKP_E_INVALID_ARG);
    assert_null(w);
    assert_int_equal(ckp_weights_open_memory(NULL, 0, 0, &w), CKP_E_FORMAT);
    ckp_weights_free(NULL);
    ckp_image img;
    assert_int_equal(ckp_image_load_png_memory(NULL, 5, &img), CKP_E_INVALID_ARG);
    assert_int_equal(ckp_image_load_png_memory("x", 1, NULL), CKP_E_INVALID_ARG);
    ckp_image_free(NULL);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_api_misuse),
        cmocka_unit_test(test_malformed_png),
        cmocka_unit_test(test_malformed_weights),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
