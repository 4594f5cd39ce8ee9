/*
 * test_status_coverage.c — every public status code of checkerpose.h produced by some test.
 *
 * One small call per ckp_status value that provokes exactly that code through the public API
 * (CKP_E_NOMEM through the library's allocation fault hook, ckp__alloc_fail_after). Codes that
 * cannot be provoked in this process are listed with where they are produced instead:
 *   CKP_E_CL_NO_PLATFORM  `test_context noplatform` (ctest test_context_noplatform: the ICD
 *                         loader sees an empty OCL_ICD_VENDORS directory; it cannot be undone in
 *                         a process that has already loaded a platform).
 *   CKP_E_CL_RESOURCES    test_cl_faults (CL_OUT_OF_RESOURCES / CL_MEM_OBJECT_ALLOCATION_FAILURE
 *                         injected at clCreateBuffer and the enqueue calls): on PoCL every buffer
 *                         the schema allows is far below CL_DEVICE_MAX_MEM_ALLOC_SIZE.
 *   CKP_E_UNSUPPORTED     test_cl_faults unsupported_device: a device answering OpenCL C 1.1 (or
 *                         an unparsable version, or no compiler) through the wrapped
 *                         clGetDeviceInfo; PoCL itself reports OpenCL C 1.2+.
 *   CKP_E_INTERNAL        test_knn_faults: FLANN reporting failure (its C API's NULL / -1 when
 *                         the C++ side throws), wrapped at link time, during ckp_model_create's
 *                         k-NN check. The other returns of it guard invariants that validation
 *                         already established (a tensor missing from weights that passed the
 *                         schema, plan shapes the schema fixed); no input reaches them.
 * A code listed as BY_DESIGN (none now) would be printed as such and not counted.
 * Prints the table and "status codes produced: N / M".
 */
#define _POSIX_C_SOURCE 200809L
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "checkerpose/checkerpose_cl.h"
#include "ckp_kernels_embedded.h"
#include "ckpw_builder.h"
#include "test_util.h"

typedef enum how { HERE, ELSEWHERE, BY_DESIGN } how;

typedef struct row {
    ckp_status code;
    how how;
    const char *where; /* the call (HERE), the test (ELSEWHERE) or the reason (BY_DESIGN) */
    ckp_status got;
} row;

static row rows[] = {
    {CKP_OK, HERE, "ckp_weights_open_memory(valid small model)", 1},
    {CKP_E_INVALID_ARG, HERE, "ckp_weights_open_memory(valid bytes, out = NULL)", 1},
    {CKP_E_NOMEM, HERE,
     "ckp_weights_open_memory with the first allocation failing (ckp__alloc_fail_after = 0)", 1},
    {CKP_E_IO, HERE, "ckp_weights_open_file(a path that does not exist)", 1},
    {CKP_E_FORMAT, HERE, "ckp_weights_open_memory(first 100 bytes of a valid file)", 1},
    {CKP_E_VERSION, HERE, "ckp_weights_open_memory(version_major = 2, header CRC fixed)", 1},
    {CKP_E_LIMIT, HERE, "ckp_solve_pnp_ransac(n = CKP_GEOMETRY_MAX_POINTS + 1)", 1},
    {CKP_E_SCHEMA, HERE, "ckp_weights_open_memory(config arch = 7, CRCs fixed)", 1},
    {CKP_E_CHECKSUM, HERE, "ckp_weights_open_memory(one data byte flipped)", 1},
    {CKP_E_NUMERIC, HERE, "ckp_decode_keypoints(every roi logit NaN)", 1},
    {CKP_E_UNSUPPORTED, ELSEWHERE,
     "test_cl_faults (a device reporting OpenCL C 1.1, or no compiler)", 1},
    {CKP_E_IMAGE, HERE, "ckp_image_load_png_memory(8 bytes that are not a PNG)", 1},
    {CKP_E_BBOX, HERE, "ckp_crop_from_bbox(width 0)", 1},
    {CKP_E_INTRINSICS, HERE, "ckp_camera_validate(fx = 0)", 1},
    {CKP_E_PNP_TOO_FEW, HERE, "ckp_solve_pnp_ransac(3 correspondences)", 1},
    {CKP_E_PNP_DEGENERATE, HERE, "ckp_solve_pnp_ransac(20 identical 3D points)", 1},
    {CKP_E_PNP_NO_CONSENSUS, HERE, "ckp_solve_pnp_ransac(60 unrelated random correspondences)", 1},
    {CKP_E_CL_NO_PLATFORM, ELSEWHERE, "test_context noplatform (ctest test_context_noplatform)", 1},
    {CKP_E_CL_NO_DEVICE, HERE, "ckp_context_create(platform_index = 57)", 1},
    {CKP_E_CL_BUILD, HERE, "ckp_context_create(extra_build_options = \"-cl-no-such-option\")", 1},
    {CKP_E_CL_RESOURCES, ELSEWHERE,
     "test_cl_faults (injected CL_OUT_OF_RESOURCES at clCreateBuffer)", 1},
    {CKP_E_CL, HERE, "ckp_session_create on a program without the kernels (CL_INVALID_KERNEL_NAME)",
     1},
    {CKP_E_INTERNAL, ELSEWHERE, "test_knn_faults (FLANN reporting failure during ckp_model_create)",
     1},
};
#define N_ROWS (sizeof rows / sizeof rows[0])

static row *find(ckp_status c)
{
    for (size_t i = 0; i < N_ROWS; ++i)
        if (rows[i].code == c) return &rows[i];
    fail_msg("status %d has no row", (int)c);
    return NULL;
}

static void produced(ckp_status want, ckp_status got)
{
    row *r = find(want);
    r->got = got;
    if (got != want)
        fail_msg("%s: expected %s, got %s: %s", r->where, ckp_status_name(want),
                 ckp_status_name(got), ckp_last_error_message());
    if (want != CKP_OK && !ckp_last_error_message()[0]) fail_msg("%s: no error message", r->where);
}

static ckp_status open_mem(const ckpw_file *f)
{
    ckp_weights *w = NULL;
    ckp_status st = ckp_weights_open_memory(f->buf, f->size, 0, &w);
    ckp_weights_free(w);
    return st;
}

static void copy_file(const ckpw_file *src, ckpw_file *dst)
{
    *dst = *src;
    dst->buf = (unsigned char *)malloc(src->size);
    assert_non_null(dst->buf);
    memcpy(dst->buf, src->buf, src->size);
}

static void test_weights_codes(ckpw_file *f)
{
    ckp_weights *w = NULL;
    produced(CKP_OK, open_mem(f));
    produced(CKP_E_INVALID_ARG, ckp_weights_open_memory(f->buf, f->size, 0, NULL));
    ckp__alloc_count = 0;
    ckp__alloc_fail_after = 0;
    ckp_status st = ckp_weights_open_memory(f->buf, f->size, 0, &w);
    ckp__alloc_fail_after = -1;
    produced(CKP_E_NOMEM, st);
    produced(CKP_E_IO, ckp_weights_open_file("/nonexistent-dir-ckp/none.ckpw", 0, &w));
    produced(CKP_E_FORMAT, ckp_weights_open_memory(f->buf, 100, 0, &w));

    ckpw_file g;
    copy_file(f, &g);
    put32(g.buf + 12, (get32(g.buf + 12) & 0xffff0000u) | 2u); /* version_major (u16 at 12) = 2 */
    ckpw_fix_header_crc(&g);
    produced(CKP_E_VERSION, open_mem(&g));
    ckpw_free(&g);

    copy_file(f, &g);
    ckp_model_config c;
    ckpw_small_config(&c);
    c.input_size = 64, c.init_bits = 1, c.code_bits = 4;
    c.arch = 7;
    ckpw_write_config(g.buf + g.config_offset, &c);
    ckpw_fix_meta_crc(&g);
    ckpw_fix_header_crc(&g);
    produced(CKP_E_SCHEMA, open_mem(&g));
    ckpw_free(&g);

    copy_file(f, &g);
    g.buf[g.data_offset] ^= 0x40;
    produced(CKP_E_CHECKSUM, open_mem(&g));
    ckpw_free(&g);
    assert_null(w);
}

static const ckp_camera cam = {500, 500, 320, 240, 0};

static void test_geometry_codes(void)
{
    double p3[20 * 3], p2[20 * 2];
    ckp_pnp_result res;
    for (int i = 0; i < 20; ++i) {
        p3[3 * i] = 10.0 * (i % 4), p3[3 * i + 1] = 7.0 * (i % 5), p3[3 * i + 2] = 3.0 * (i % 3);
        p2[2 * i] = 300 + i, p2[2 * i + 1] = 200 + 2 * i;
    }
    produced(CKP_E_LIMIT, ckp_solve_pnp_ransac(p3, p2, NULL, CKP_GEOMETRY_MAX_POINTS + 1, &cam,
                                               NULL, &res, NULL));
    produced(CKP_E_PNP_TOO_FEW, ckp_solve_pnp_ransac(p3, p2, NULL, 3, &cam, NULL, &res, NULL));
    double same[20 * 3];
    for (int i = 0; i < 60; ++i)
        same[i] = 5.0;
    produced(CKP_E_PNP_DEGENERATE,
             ckp_solve_pnp_ransac(same, p2, NULL, 20, &cam, NULL, &res, NULL));
    /* 60 unrelated correspondences (3D in a 100 mm cube 1 m away, 2D uniform in 640x480):
     * no pose explains 6 of them within 2 px. */
    double q3[60 * 3], q2[60 * 2];
    uint32_t r = 12345;
    for (int i = 0; i < 60 * 3; ++i) {
        r = r * 1664525u + 1013904223u;
        q3[i] = (double)(r >> 8) / (double)(1u << 24) * 100.0 + (i % 3 == 2 ? 1000.0 : 0.0);
    }
    for (int i = 0; i < 60 * 2; ++i) {
        r = r * 1664525u + 1013904223u;
        q2[i] = (double)(r >> 8) / (double)(1u << 24) * (i % 2 ? 480.0 : 640.0);
    }
    produced(CKP_E_PNP_NO_CONSENSUS,
             ckp_solve_pnp_ransac(q3, q2, NULL, 60, &cam, NULL, &res, NULL));
    ckp_camera bad = cam;
    bad.fx = 0;
    produced(CKP_E_INTRINSICS, ckp_camera_validate(&bad, 640, 480));

    ckp_bbox box = {10, 10, 0, 20};
    ckp_crop crop;
    produced(CKP_E_BBOX, ckp_crop_from_bbox(&box, 1.5, 640, 480, &crop));
    static const unsigned char not_png[8] = {'n', 'o', 't', ' ', 'a', 'p', 'n', 'g'};
    ckp_image img;
    produced(CKP_E_IMAGE, ckp_image_load_png_memory(not_png, sizeof not_png, &img));

    float roi[4] = {NAN, NAN, NAN, NAN};
    int32_t xi[4] = {0}, yi[4] = {0};
    ckp_net_outputs net = {roi, NULL, NULL, NULL, xi, yi};
    const double b[4] = {0, 0, 64, 64};
    double uv[8];
    uint8_t valid[4];
    int32_t nv;
    produced(CKP_E_NUMERIC, ckp_decode_keypoints(&net, 4, 4, b, NULL, uv, valid, &nv));
}

static void write_text(const char *path, const char *text)
{
    FILE *f = fopen(path, "w");
    assert_non_null(f);
    fputs(text, f);
    fclose(f);
}

static void test_cl_codes(const ckpw_file *f)
{
    ckp_context_params p;
    ckp_context *ctx = NULL;
    ckp_context_params_init(&p);
    p.platform_index = 57;
    produced(CKP_E_CL_NO_DEVICE, ckp_context_create(&p, &ctx));
    ckp_context_params_init(&p);
    p.extra_build_options = "-cl-no-such-option";
    produced(CKP_E_CL_BUILD, ckp_context_create(&p, &ctx));

    /* A kernel directory whose files are all empty: the program builds, holds no kernel, and
     * the session's clCreateKernel fails with CL_INVALID_KERNEL_NAME (doc/bad-inputs.md O7). */
    char dir[200], path[300];
    tmp_template(dir, sizeof dir, "ckp_status_kdir");
    assert_non_null(mkdtemp(dir));
    for (size_t i = 0; i < ckp__kernel_source_count; ++i) {
        snprintf(path, sizeof path, "%s/%s", dir, ckp__kernel_sources[i].name);
        write_text(path, "/* empty */\n");
    }
    ckp_context_params_init(&p);
    p.kernel_dir = dir;
    ckp_status st = ckp_context_create(&p, &ctx);
    for (size_t i = 0; i < ckp__kernel_source_count; ++i) {
        snprintf(path, sizeof path, "%s/%s", dir, ckp__kernel_sources[i].name);
        unlink(path);
    }
    rmdir(dir);
    if (st != CKP_OK)
        fail_msg("context on empty kernels: %s: %s", ckp_status_name(st), ckp_last_error_message());
    ckp_model *m = NULL;
    assert_int_equal(ckp_model_load_memory(ctx, f->buf, f->size, 0, &m), CKP_OK);
    ckp_session *s = NULL;
    st = ckp_session_create(m, &s);
    produced(CKP_E_CL, st);
    if (!strstr(ckp_last_error_message(), "CL_INVALID_KERNEL_NAME"))
        fail_msg("message lacks CL_INVALID_KERNEL_NAME: %s", ckp_last_error_message());
    assert_null(s);
    ckp_model_free(m);
    ckp_context_free(ctx);
}

static void test_status_coverage(void **state)
{
    (void)state;
    ckp_model_config c;
    ckpw_small_config(&c);
    c.input_size = 64, c.init_bits = 1, c.code_bits = 4; /* the smallest input: a small model */
    ckpw_file f;
    assert_int_equal(ckpw_build(&c, NULL, 0, 3, &f), 0);
    test_weights_codes(&f);
    test_geometry_codes();
    test_cl_codes(&f);
    ckpw_free(&f);

    /* The table must list every code of the public enum exactly once (ckp_status_name knows
     * them all: scan the whole range for names that are not "CKP_E_UNKNOWN"). */
    int m = 0, n = 0, here = 0;
    for (int v = -200; v <= 0; ++v) {
        if (strcmp(ckp_status_name((ckp_status)v), "CKP_E_UNKNOWN") == 0) continue;
        find((ckp_status)v);
        ++m;
    }
    assert_int_equal(m, (int)N_ROWS);
    printf("%-24s %-10s %s\n", "status", "produced", "by");
    for (size_t i = 0; i < N_ROWS; ++i) {
        const row *r = &rows[i];
        const char *mark = r->how == HERE        ? (r->got == r->code ? "here" : "NO")
                           : r->how == ELSEWHERE ? "elsewhere"
                                                 : "by design";
        printf("%-24s %-10s %s\n", ckp_status_name(r->code), mark, r->where);
        if (r->how == HERE && r->got == r->code) ++n, ++here;
        if (r->how == ELSEWHERE) ++n;
    }
    printf("not producible by design:");
    size_t k = 0;
    for (size_t i = 0; i < N_ROWS; ++i)
        if (rows[i].how == BY_DESIGN)
            printf("%s %s", k++ ? "," : "", ckp_status_name(rows[i].code));
    printf("%s\n", k ? "" : " none");
    printf("status codes produced: %d / %d (%d in this test, %d by the tests named above; %d not "
           "producible by design)\n",
           n, m, here, n - here, m - n);
    if (n != m) fail_msg("%d public status code(s) not produced by any test", m - n);
}

int main(void)
{
    const struct CMUnitTest tests[] = {cmocka_unit_test(test_status_coverage)};
    return cmocka_run_group_tests_name("status_coverage", tests, NULL, NULL);
}
