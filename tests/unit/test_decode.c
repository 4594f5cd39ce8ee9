/*
 * test_decode.c — keypoint confidence and sub-cell decoding (lib/decode.c), against formulas
 * written out here independently of the library:
 *   - ckp_keypoint_confidence: the product over the 2·B bits of 1 / (1 + e^-|l|), computed
 *     directly in long double (relative error ≤ 1e-12); 0 for a NaN logit; no underflow to 0
 *     for 24 unsure bits; errors leave the output zeroed;
 *   - CKP_CELL_SUBCELL: the id with every bit replaced by sigmoid(logit), + 1/2, clamped to the
 *     decoded cell (absolute error ≤ 1e-4 px, the float32 rounding the decoder applies); sure
 *     bits give the cell centre exactly as CKP_CELL_CENTRE does; an unsure last bit moves the
 *     point towards the neighbouring cell by the probability it belongs there;
 *   - the official corner and centre rules are unchanged, bad cell modes and sub-cell decoding
 *     without logits are refused.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <string.h>

#include "checkerpose/checkerpose.h"

enum { N = 7, B = 6, G = 64 };

static const double k_box[4] = {100.0, 50.0, 128.0, 96.0};

typedef struct fixture {
    float roi[N], xl[B * N], yl[B * N];
    int32_t xi[N], yi[N];
    ckp_net_outputs net;
} fixture;

/* Logits consistent with the ids: sign from the bit, magnitude from `mag` (per bit, per point). */
static void make(fixture *f, const int32_t xi[N], const int32_t yi[N], float (*mag)(int, int))
{
    for (int i = 0; i < N; ++i) {
        f->roi[i] = 2.0f;
        f->xi[i] = xi[i], f->yi[i] = yi[i];
        for (int l = 0; l < B; ++l) {
            const int bx = (xi[i] >> (B - 1 - l)) & 1, by = (yi[i] >> (B - 1 - l)) & 1;
            f->xl[l * N + i] = (bx ? 1.0f : -1.0f) * mag(l, i);
            f->yl[l * N + i] = (by ? 1.0f : -1.0f) * mag(l, 6 - i);
        }
    }
    f->net = (ckp_net_outputs){f->roi, f->xl, f->yl, NULL, f->xi, f->yi};
}

static float mag_varied(int l, int i)
{
    return 0.05f + 0.7f * (float)((l * 3 + i * 5) % 11); /* 0.05 .. 7.05 */
}

static float mag_sure(int l, int i)
{
    (void)l, (void)i;
    return 40.0f; /* sigmoid(-40) ~ 4e-18: every bit certain */
}

static const int32_t k_xi[N] = {0, 63, 17, 32, 31, 5, 40}, k_yi[N] = {63, 0, 9, 33, 30, 58, 12};

static long double sig(long double a)
{
    return 1.0L / (1.0L + expl(-a));
}

static void test_confidence_formula(void **state)
{
    (void)state;
    fixture f;
    make(&f, k_xi, k_yi, mag_varied);
    double conf[N];
    assert_int_equal(ckp_keypoint_confidence(&f.net, N, B, conf), CKP_OK);
    for (int i = 0; i < N; ++i) {
        long double want = 1.0L;
        for (int l = 0; l < B; ++l)
            want *=
                sig(fabsl((long double)f.xl[l * N + i])) * sig(fabsl((long double)f.yl[l * N + i]));
        const double rel = fabs(conf[i] - (double)want) / (double)want;
        if (!(rel <= 1e-12))
            fail_msg("keypoint %d: %.17g vs %.17Lg (rel %.3g)", i, conf[i], want, rel);
        assert_true(conf[i] > 0.0 && conf[i] <= 1.0);
    }
    /* the confidence does not depend on which way the bits point */
    for (int k = 0; k < B * N; ++k)
        f.xl[k] = -f.xl[k];
    double flipped[N];
    assert_int_equal(ckp_keypoint_confidence(&f.net, N, B, flipped), CKP_OK);
    assert_memory_equal(conf, flipped, sizeof conf);
    /* 2·12 bits at logit 0 each: 2^-24, not 0; sure bits: 1 */
    enum { B12 = 12 };
    float zl[B12], ol[B12];
    int32_t id = 0;
    float r = 1.0f;
    for (int l = 0; l < B12; ++l)
        zl[l] = 0.0f, ol[l] = 60.0f;
    ckp_net_outputs z = {&r, zl, zl, NULL, &id, &id}, o = {&r, ol, ol, NULL, &id, &id};
    double c = -1;
    assert_int_equal(ckp_keypoint_confidence(&z, 1, B12, &c), CKP_OK);
    assert_true(fabs(c - ldexp(1.0, -24)) <= 1e-12 * ldexp(1.0, -24));
    assert_int_equal(ckp_keypoint_confidence(&o, 1, B12, &c), CKP_OK);
    assert_true(c == 1.0);
}

static void test_confidence_nan_and_errors(void **state)
{
    (void)state;
    fixture f;
    make(&f, k_xi, k_yi, mag_varied);
    f.yl[3 * N + 2] = NAN;
    double conf[N];
    assert_int_equal(ckp_keypoint_confidence(&f.net, N, B, conf), CKP_OK);
    assert_true(conf[2] == 0.0);
    assert_true(conf[1] > 0.0 && conf[3] > 0.0);
    memset(conf, 0x5a, sizeof conf);
    assert_int_equal(ckp_keypoint_confidence(&f.net, N, 13, conf), CKP_E_INVALID_ARG);
    for (int i = 0; i < N; ++i)
        assert_true(conf[i] == 0.0);
    assert_int_equal(ckp_keypoint_confidence(&f.net, 0, B, conf), CKP_E_INVALID_ARG);
    assert_int_equal(ckp_keypoint_confidence(NULL, N, B, conf), CKP_E_INVALID_ARG);
    f.net.x_logits = NULL;
    assert_int_equal(ckp_keypoint_confidence(&f.net, N, B, conf), CKP_E_INVALID_ARG);
    assert_non_null(strstr(ckp_last_error_message(), "NULL"));
}

static ckp_status decode(const fixture *f, int32_t cell, double uv[2 * N])
{
    ckp_decode_params p;
    ckp_decode_params_init(&p);
    p.cell_centre = cell;
    uint8_t valid[N];
    int32_t nv = -1;
    const ckp_status st = ckp_decode_keypoints(&f->net, N, B, k_box, &p, uv, valid, &nv);
    if (st == CKP_OK) assert_int_equal(nv, N);
    return st;
}

/* The sub-cell position in cells along one axis: the formula of checkerpose.h, written out. */
static double want_subcell(const float *logits, int i, int32_t id)
{
    double s = 0.0;
    for (int j = 0; j < B; ++j) {
        const int w = 1 << (B - 1 - j), bit = (id >> (B - 1 - j)) & 1;
        s += ((double)sig((long double)logits[j * N + i]) - bit) * w;
    }
    s = s < -0.5 ? -0.5 : s > 0.5 ? 0.5 : s;
    return id + 0.5 + s;
}

static void test_subcell_formula(void **state)
{
    (void)state;
    fixture f;
    make(&f, k_xi, k_yi, mag_varied);
    double uv[2 * N];
    assert_int_equal(decode(&f, CKP_CELL_SUBCELL, uv), CKP_OK);
    const double cw = k_box[2] / G, ch = k_box[3] / G;
    int moved = 0;
    for (int i = 0; i < N; ++i) {
        const double wu = k_box[0] + want_subcell(f.xl, i, f.xi[i]) * cw;
        const double wv = k_box[1] + want_subcell(f.yl, i, f.yi[i]) * ch;
        if (fabs(uv[2 * i] - wu) > 1e-4 || fabs(uv[2 * i + 1] - wv) > 1e-4)
            fail_msg("keypoint %d: (%.6f, %.6f) vs (%.6f, %.6f)", i, uv[2 * i], uv[2 * i + 1], wu,
                     wv);
        /* inside the decoded cell, edges included */
        assert_true(uv[2 * i] >= k_box[0] + f.xi[i] * cw - 1e-4);
        assert_true(uv[2 * i] <= k_box[0] + (f.xi[i] + 1) * cw + 1e-4);
        assert_true(uv[2 * i + 1] >= k_box[1] + f.yi[i] * ch - 1e-4);
        assert_true(uv[2 * i + 1] <= k_box[1] + (f.yi[i] + 1) * ch + 1e-4);
        moved += fabs(uv[2 * i] - (k_box[0] + (f.xi[i] + 0.5) * cw)) > 0.05 * cw;
    }
    assert_true(moved >= 3); /* the fixture's unsure bits do move points off the centre */
}

static void test_subcell_sure_and_last_bit(void **state)
{
    (void)state;
    fixture f;
    make(&f, k_xi, k_yi, mag_sure);
    double sub[2 * N], centre[2 * N], corner[2 * N];
    assert_int_equal(decode(&f, CKP_CELL_SUBCELL, sub), CKP_OK);
    assert_int_equal(decode(&f, CKP_CELL_CENTRE, centre), CKP_OK);
    assert_int_equal(decode(&f, CKP_CELL_CORNER, corner), CKP_OK);
    assert_memory_equal(sub, centre, sizeof sub); /* sure bits: the centre, to the bit */
    const double cw = k_box[2] / G;
    for (int i = 0; i < N; ++i) { /* the official rules as before */
        assert_true(corner[2 * i] == (double)(float)(k_box[0] + f.xi[i] * cw));
        assert_true(centre[2 * i] == (double)(float)(k_box[0] + (f.xi[i] + 0.5) * cw));
    }
    /* keypoint 2 (x_id 17, last bit 1): its last bit 1 with probability 0.75 puts it a quarter
     * cell before the centre, towards cell 16 */
    f.xl[(B - 1) * N + 2] = (float)log(3.0);
    assert_int_equal(decode(&f, CKP_CELL_SUBCELL, sub), CKP_OK);
    assert_true(fabs(sub[4] - (k_box[0] + (17 + 0.25) * cw)) <= 1e-4);
    /* keypoint 3 (x_id 32, last bit 0) unsure of bit 4 (weight 2): clamped to the cell edge */
    f.xl[(B - 2) * N + 3] = -0.1f;
    assert_int_equal(decode(&f, CKP_CELL_SUBCELL, sub), CKP_OK);
    assert_true(fabs(sub[6] - (k_box[0] + 33 * cw)) <= 1e-4);
}

static void test_cell_mode_errors(void **state)
{
    (void)state;
    fixture f;
    make(&f, k_xi, k_yi, mag_varied);
    double uv[2 * N];
    assert_int_equal(decode(&f, 3, uv), CKP_E_INVALID_ARG);
    assert_non_null(strstr(ckp_last_error_message(), "CKP_CELL_"));
    assert_int_equal(decode(&f, -1, uv), CKP_E_INVALID_ARG);
    f.net.y_logits = NULL;
    assert_int_equal(decode(&f, CKP_CELL_SUBCELL, uv), CKP_E_INVALID_ARG);
    assert_non_null(strstr(ckp_last_error_message(), "sub-cell"));
    assert_int_equal(decode(&f, CKP_CELL_CENTRE, uv), CKP_OK); /* the others need no logits */
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_confidence_formula), cmocka_unit_test(test_confidence_nan_and_errors),
        cmocka_unit_test(test_subcell_formula), cmocka_unit_test(test_subcell_sure_and_last_bit),
        cmocka_unit_test(test_cell_mode_errors)};
    return cmocka_run_group_tests_name("decode", tests, NULL, NULL);
}
