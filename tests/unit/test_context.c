/*
 * test_context.c — OpenCL context and model upload on the real platform (PoCL in CI), a forward
 * pass of the small resnet18 config, the default mask policy (CKP_MASK_AUTO from the stored
 * self-occlusion) through ckp_session_estimate_pose, and the OpenCL failure cases O1–O3, O10 of
 * doc/bad-inputs.md. A missing platform is a failure here, not a skip: these tests exist to run the
 * kernels.
 *
 * Usage: test_context            the main suite
 *        test_context noplatform run with OCL_ICD_VENDORS pointing at an empty directory (O1)
 */
#define _GNU_SOURCE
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
#include "ckp_cl.h"
#include "ckpw_builder.h"
#include "ckp_kernels_embedded.h"
#include "test_util.h"
#include "tuning.h"

typedef struct log_capture {
    int n_error;
    char last[4096];
} log_capture;

static void capture(void *user, ckp_log_level level, const char *msg)
{
    log_capture *c = (log_capture *)user;
    if (level == CKP_LOG_ERROR) c->n_error++;
    snprintf(c->last, sizeof c->last, "%s", msg);
}

static void test_default_context(void **state)
{
    (void)state;
    ckp_context *ctx = NULL;
    ckp_status st = ckp_context_create(NULL, &ctx);
    if (st != CKP_OK)
        fail_msg("no OpenCL context: %s: %s", ckp_status_name(st), ckp_last_error_message());
    char name[256];
    assert_int_equal(ckp_context_device_name(ctx, name, sizeof name), CKP_OK);
    assert_true(strlen(name) > 3);
    /* the tuning row is the table's row for the device class and vector width: on a CPU,
     * "cpu" for 16 float lanes and "cpu-narrow" below */
    const char *row = ckp_context_tuning_row(ctx);
    assert_string_equal(row,
                        ckp__tuning_for_device(ctx->device_type, ctx->native_float_width)->profile);
    if (ctx->device_type & CL_DEVICE_TYPE_CPU)
        assert_string_equal(row, ctx->native_float_width >= 16 ? "cpu" : "cpu-narrow");
    assert_string_equal(ckp_context_tuning_row(NULL), "");
    ckp_context_free(ctx);
}

static void test_params_validation(void **state)
{
    (void)state;
    ckp_context_params p;
    ckp_context *ctx = NULL;
    ckp_context_params_init(&p);
    p.struct_size = 4;
    expect(ckp_context_create(&p, &ctx), CKP_E_INVALID_ARG, "struct_size");
    ckp_context_params_init(&p);
    p.device_types = 0;
    expect(ckp_context_create(&p, &ctx), CKP_E_INVALID_ARG, "device_types");
    ckp_context_params_init(&p);
    p.flags = 0x100;
    expect(ckp_context_create(&p, &ctx), CKP_E_INVALID_ARG, "flags");
    ckp_context_params_init(&p);
    p.platform_index = -2;
    expect(ckp_context_create(&p, &ctx), CKP_E_INVALID_ARG, NULL);
    expect(ckp_context_create(NULL, NULL), CKP_E_INVALID_ARG, NULL);
    assert_null(ctx);
}

/* O2: a device kind or index that does not exist; the message lists the platforms seen. */
static void test_no_device(void **state)
{
    (void)state;
    ckp_context_params p;
    ckp_context *ctx = NULL;
    ckp_context_params_init(&p);
    p.platform_index = 57;
    expect(ckp_context_create(&p, &ctx), CKP_E_CL_NO_DEVICE, "platforms: [0]");
    ckp_context_params_init(&p);
    p.device_index = 99;
    expect(ckp_context_create(&p, &ctx), CKP_E_CL_NO_DEVICE, "platforms:");
    /* PoCL exposes only a CPU device: asking for a GPU only must fail cleanly (on a machine
     * with a GPU this succeeds, which is also correct). */
    ckp_context_params_init(&p);
    p.device_types = CKP_DEVICE_GPU;
    ckp_status st = ckp_context_create(&p, &ctx);
    if (st == CKP_OK)
        ckp_context_free(ctx);
    else
        expect(st, CKP_E_CL_NO_DEVICE, "platforms:");
    assert_int_equal(ckp_last_cl_error(), st == CKP_OK ? 0 : -1);
}

/* O3: a kernel with a compile error, through the run-time kernel directory. */
static void write_text(const char *path, const char *text)
{
    FILE *f = fopen(path, "w");
    assert_non_null(f);
    fputs(text, f);
    fclose(f);
}

static void test_build_failure(void **state)
{
    (void)state;
    char dir[200];
    tmp_template(dir, sizeof dir, "ckp_kdir");
    assert_non_null(mkdtemp(dir));
    /* Every file of the program, empty, except util.cl which gets a compile error. */
    char a[300], b[300];
    for (size_t i = 0; i < ckp__kernel_source_count; ++i) {
        snprintf(a, sizeof a, "%s/%s", dir, ckp__kernel_sources[i].name);
        write_text(a, "/* empty */\n");
    }
    snprintf(b, sizeof b, "%s/util.cl", dir);
    write_text(b, "__kernel void ckp_broken(__global float *x) { x[0] = undeclared_thing; }\n");
    log_capture cap = {0};
    ckp_context_params p;
    ckp_context_params_init(&p);
    p.kernel_dir = dir;
    p.log_fn = capture;
    p.log_user = &cap;
    ckp_context *ctx = NULL;
    expect(ckp_context_create(&p, &ctx), CKP_E_CL_BUILD, "CL_BUILD_PROGRAM_FAILURE");
    assert_null(ctx);
    assert_non_null(strstr(ckp_last_build_log(), "undeclared_thing"));
    assert_int_equal(cap.n_error, 1);
    assert_non_null(strstr(cap.last, "undeclared_thing"));
    assert_int_equal(ckp_last_cl_error(), -11);
    /* A working kernel directory (the repo's own kernels) builds. */
    ckp_context_params_init(&p);
    p.kernel_dir = CKP_KERNEL_SOURCE_DIR;
    assert_int_equal(ckp_context_create(&p, &ctx), CKP_OK);
    ckp_context_free(ctx);
    /* A missing file in the directory is an I/O error naming it. */
    unlink(b);
    ckp_context_params_init(&p);
    p.kernel_dir = dir;
    expect(ckp_context_create(&p, &ctx), CKP_E_IO, "util.cl");
    for (size_t i = 0; i < ckp__kernel_source_count; ++i) {
        snprintf(a, sizeof a, "%s/%s", dir, ckp__kernel_sources[i].name);
        unlink(a);
    }
    rmdir(dir);
    /* Extra build options reach the compiler: an invalid one fails the build. */
    ckp_context_params_init(&p);
    p.extra_build_options = "-DCKP_UTIL_VEC=nonsense_token";
    expect(ckp_context_create(&p, &ctx), CKP_E_CL_BUILD, NULL);
}

/* Upload a model, check its device memory, keypoints and graph; then the interop path. */
static void test_model_upload(void **state)
{
    (void)state;
    ckp_model_config cfg;
    ckpw_small_config(&cfg);
    ckpw_file f;
    assert_int_equal(ckpw_build(&cfg, NULL, 0, 9, &f), 0);
    ckp_context *ctx = NULL;
    assert_int_equal(ckp_context_create(NULL, &ctx), CKP_OK);
    ckp_model *m = NULL;
    assert_int_equal(ckp_model_load_memory(ctx, f.buf, f.size, CKP_LOAD_CHECK_FINITE, &m), CKP_OK);
    ckp_model_config got;
    assert_int_equal(ckp_model_get_config(m, &got), CKP_OK);
    assert_int_equal(got.n_keypoints, 16);
    size_t bytes = ckp_model_device_bytes(m);
    assert_true(bytes > 40u * 1024 * 1024); /* packed weights (channel blocks padded) */
    const float *kp = ckp_model_keypoints_mm(m, 1);
    assert_non_null(kp);
    assert_null(ckp_model_keypoints_mm(m, 2));
    const int32_t *knn = ckp_model_knn(m, 0);
    assert_non_null(knn);
    for (int i = 0; i < 16; ++i)
        assert_int_equal(knn[i * 4], i); /* nearest is self */
    ckp_model_free(m);
    /* A bad file fails with the reader's status and leaves *out NULL. */
    m = (ckp_model *)0x1;
    expect(ckp_model_load_memory(ctx, f.buf, 100, 0, &m), CKP_E_FORMAT, NULL);
    assert_null(m);
    ckp_context_free(ctx);

    /* Interop: the caller's context. */
    cl_platform_id plat;
    cl_device_id dev;
    assert_int_equal(clGetPlatformIDs(1, &plat, NULL), CL_SUCCESS);
    assert_int_equal(clGetDeviceIDs(plat, CL_DEVICE_TYPE_ALL, 1, &dev, NULL), CL_SUCCESS);
    cl_int err;
    cl_context cl = clCreateContext(NULL, 1, &dev, NULL, NULL, &err);
    assert_int_equal(err, CL_SUCCESS);
    assert_int_equal(ckp_context_create_from_cl(NULL, cl, dev, &ctx), CKP_OK);
    assert_int_equal(ckp_model_load_memory(ctx, f.buf, f.size, 0, &m), CKP_OK);
    ckp_model_free(m);
    ckp_context_free(ctx);
    clReleaseContext(cl); /* the caller's reference is still valid after ckp_context_free */
    expect(ckp_context_create_from_cl(NULL, NULL, dev, &ctx), CKP_E_INVALID_ARG, NULL);
    ckpw_free(&f);
}

/* The small resnet18 config (backbone_width 32, input 128, code_bits 5) builds a plan and runs:
 * every output finite, ids in [0, 2^code_bits), outputs sized from the config; repeatable. */
static void test_resnet18_small_forward(void **state)
{
    (void)state;
    ckp_model_config cfg;
    ckpw_resnet18_small_config(&cfg);
    ckpw_file f;
    assert_int_equal(ckpw_build(&cfg, NULL, 0, 5, &f), 0);
    ckp_context *ctx = NULL;
    ckp_model *m = NULL;
    ckp_session *s = NULL;
    assert_int_equal(ckp_context_create(NULL, &ctx), CKP_OK);
    assert_int_equal(ckp_model_load_memory(ctx, f.buf, f.size, CKP_LOAD_CHECK_FINITE, &m), CKP_OK);
    assert_int_equal(ckp_session_create(m, &s), CKP_OK);
    enum { S = 128, N = 64, B = 5, G = 1 << B };
    float *x = (float *)malloc(sizeof(float) * 3 * S * S);
    float *o1 = (float *)malloc(sizeof(float) * (N * (1 + 2 * B) + 2 * G * G) * 2);
    int32_t ids[2][2][N];
    assert_true(x && o1);
    uint32_t r = 7;
    for (int i = 0; i < 3 * S * S; ++i) {
        r = r * 1664525u + 1013904223u;
        x[i] = (float)((r >> 9) & 0xffff) / 32768.0f - 1.0f;
    }
    const size_t per = (size_t)N * (1 + 2 * B) + 2 * G * G;
    for (int run = 0; run < 2; ++run) {
        float *o = o1 + run * per;
        ckp_net_outputs no = {o, o + N, o + N + B * N, o + N + 2 * B * N, ids[run][0], ids[run][1]};
        ckp_status st = ckp_session_run_tensor(s, x, 0, &no);
        if (st != CKP_OK) fail_msg("run: %s: %s", ckp_status_name(st), ckp_last_error_message());
    }
    for (size_t i = 0; i < per; ++i)
        if (!isfinite(o1[i])) fail_msg("output %zu is not finite", i);
    for (int i = 0; i < N; ++i)
        for (int a = 0; a < 2; ++a)
            assert_true(ids[0][a][i] >= 0 && ids[0][a][i] < G);
    assert_memory_equal(o1, o1 + per, per * sizeof(float)); /* deterministic */
    assert_memory_equal(ids[0], ids[1], sizeof ids[0]);
    free(x);
    free(o1);
    ckp_session_free(s);
    ckp_model_free(m);
    ckp_context_free(ctx);
    ckpw_free(&f);
}

/* The default mask policy CKP_MASK_AUTO through ckp_session_estimate_pose: object slot 0 stores
 * r_so(0.4) = 0.6 (severe: decoded with the visible mask), slot 1 stores 0.3 (no filter); an
 * explicit mask_filter overrides the policy. */
typedef struct policy_run {
    ckp_status st;
    int32_t n_valid, mask_filter;
    uint8_t valid[64];
} policy_run;

static policy_run estimate_with(ckp_session *s, int32_t obj, int32_t mask_filter, int use_defaults)
{
    enum { W = 200, H = 160 };
    static uint8_t px[W * H * 3];
    for (int i = 0; i < W * H * 3; ++i)
        px[i] = (uint8_t)((i * 37 + (i / (3 * W)) * 11) & 0xff);
    const ckp_image_view img = {px, W, H, 3 * W, CKP_PIXEL_RGB8};
    const ckp_bbox box = {40, 30, 64, 56};
    const ckp_camera cam = {500, 500, W / 2.0, H / 2.0, 0};
    ckp_estimate_params p;
    ckp_estimate_params_init(&p);
    if (!use_defaults) p.decode.mask_filter = mask_filter;
    policy_run r;
    memset(&r, 0, sizeof r);
    ckp_estimate_result res;
    memset(&res, 0, sizeof res);
    res.valid = r.valid;
    r.st = ckp_session_estimate_pose(s, &img, &box, &cam, obj, use_defaults ? NULL : &p, &res);
    if (r.st != CKP_OK && r.st != CKP_E_PNP_TOO_FEW && r.st != CKP_E_PNP_DEGENERATE &&
        r.st != CKP_E_PNP_NO_CONSENSUS)
        fail_msg("estimate: %s: %s", ckp_status_name(r.st), ckp_last_error_message());
    r.n_valid = res.n_valid;
    r.mask_filter = res.mask_filter;
    assert_int_equal(res.n_keypoints, 64);
    return r;
}

static void test_estimate_mask_policy(void **state)
{
    (void)state;
    ckp_model_config cfg;
    ckpw_resnet18_small_config(&cfg);
    cfg.n_objects = 2;
    cfg.obj_ids[1] = 2;
    cfg.diameter_mm[1] = 80.f;
    const float severe[3] = {0.3f, 0.45f, 0.6f}, mild[3] = {0.1f, 0.2f, 0.3f};
    memcpy(cfg.self_occlusion[0], severe, sizeof severe);
    memcpy(cfg.self_occlusion[1], mild, sizeof mild);
    ckpw_file f;
    assert_int_equal(ckpw_build(&cfg, NULL, 0, 5, &f), 0);
    ckp_context *ctx = NULL;
    ckp_model *m = NULL;
    ckp_session *s = NULL;
    assert_int_equal(ckp_context_create(NULL, &ctx), CKP_OK);
    assert_int_equal(ckp_model_load_memory(ctx, f.buf, f.size, 0, &m), CKP_OK);
    assert_int_equal(ckp_session_create(m, &s), CKP_OK);
    ckp_model_config got;
    assert_int_equal(ckp_model_get_config(m, &got), CKP_OK);
    assert_true(got.self_occlusion[0][2] == 0.6f && got.self_occlusion[1][2] == 0.3f);
    ckp_estimate_params p;
    ckp_estimate_params_init(&p);
    assert_int_equal(p.decode.mask_filter, CKP_MASK_AUTO);

    /* slot 0, severe: AUTO (the default, also with NULL params) = the visible-mask filter */
    const policy_run a0 = estimate_with(s, 0, CKP_MASK_AUTO, 0), d0 = estimate_with(s, 0, 0, 1);
    const policy_run v0 = estimate_with(s, 0, CKP_MASK_VISIBLE, 0),
                     n0 = estimate_with(s, 0, CKP_MASK_NONE, 0);
    assert_int_equal(a0.mask_filter, CKP_MASK_VISIBLE);
    assert_int_equal(d0.mask_filter, CKP_MASK_VISIBLE);
    assert_int_equal(v0.mask_filter, CKP_MASK_VISIBLE);
    assert_int_equal(n0.mask_filter, CKP_MASK_NONE);
    assert_int_equal(a0.n_valid, v0.n_valid);
    assert_memory_equal(a0.valid, v0.valid, 64);
    assert_memory_equal(d0.valid, v0.valid, 64);
    /* the filter matters for this input: explicit NONE keeps more points, a superset */
    assert_true(n0.n_valid > v0.n_valid);
    for (int i = 0; i < 64; ++i)
        assert_true(n0.valid[i] >= v0.valid[i]);

    /* slot 1, not severe: AUTO = no filter; VISIBLE on request */
    const policy_run a1 = estimate_with(s, 1, CKP_MASK_AUTO, 0),
                     n1 = estimate_with(s, 1, CKP_MASK_NONE, 0);
    const policy_run v1 = estimate_with(s, 1, CKP_MASK_VISIBLE, 0);
    assert_int_equal(a1.mask_filter, CKP_MASK_NONE);
    assert_int_equal(a1.n_valid, n1.n_valid);
    assert_memory_equal(a1.valid, n1.valid, 64);
    assert_int_equal(v1.mask_filter, CKP_MASK_VISIBLE);
    assert_true(v1.n_valid <= n1.n_valid);

    /* The same weights in a v1.1 file whose slot 0 recommends no mask filter: NULL params now
     * follow the model (= explicit NONE), explicit params still win, slot 1 (nothing
     * recommended) keeps the official AUTO. */
    ckp_object_info objs[2];
    memset(objs, 0, sizeof objs);
    objs[0].decode_set = CKP_DECODE_SET_MASK_FILTER;
    objs[0].mask_filter = CKP_MASK_NONE;
    ckpw_file f11;
    assert_int_equal(ckpw_build_v11(&cfg, NULL, 0, 5, objs, &f11), 0);
    ckp_session_free(s);
    ckp_model_free(m);
    assert_int_equal(ckp_model_load_memory(ctx, f11.buf, f11.size, 0, &m), CKP_OK);
    assert_int_equal(ckp_session_create(m, &s), CKP_OK);
    const policy_run m0 = estimate_with(s, 0, 0, 1), e0 = estimate_with(s, 0, CKP_MASK_VISIBLE, 0);
    assert_int_equal(m0.mask_filter, CKP_MASK_NONE);
    assert_int_equal(m0.n_valid, n0.n_valid);
    assert_memory_equal(m0.valid, n0.valid, 64);
    assert_int_equal(e0.mask_filter, CKP_MASK_VISIBLE);
    assert_memory_equal(e0.valid, v0.valid, 64);
    const policy_run m1 = estimate_with(s, 1, 0, 1);
    assert_int_equal(m1.mask_filter, CKP_MASK_NONE); /* AUTO on a mild slot */
    assert_memory_equal(m1.valid, a1.valid, 64);
    ckpw_free(&f11);

    ckp_session_free(s);
    ckp_model_free(m);
    ckp_context_free(ctx);
    ckpw_free(&f);
}

/* O10: create/destroy repeatedly (LSan in the sanitizer build checks for leaks). */
static void test_repeat(void **state)
{
    (void)state;
    for (int i = 0; i < 20; ++i) {
        ckp_context *ctx = NULL;
        assert_int_equal(ckp_context_create(NULL, &ctx), CKP_OK);
        ckp_context_free(ctx);
    }
}

/* Every allocation of context creation fails once: NOMEM (or the mapped OpenCL status) and no leak.
 */
static void test_alloc_failures(void **state)
{
    (void)state;
    for (long k = 0;; ++k) {
        ckp__alloc_count = 0;
        ckp__alloc_fail_after = k;
        ckp_context *ctx = NULL;
        ckp_status st = ckp_context_create(NULL, &ctx);
        ckp__alloc_fail_after = -1;
        if (st == CKP_OK) {
            ckp_context_free(ctx);
            break;
        }
        expect(st, CKP_E_NOMEM, NULL);
        assert_null(ctx);
    }
}

static void test_status_strings(void **state)
{
    (void)state;
    assert_string_equal(ckp_status_name(CKP_E_SCHEMA), "CKP_E_SCHEMA");
    assert_string_equal(ckp_status_name((ckp_status)-12345), "CKP_E_UNKNOWN");
    assert_true(strlen(ckp_status_string(CKP_E_CL_BUILD)) > 5);
    assert_int_equal(ckp_version_number(), CKP_VERSION_NUMBER);
    assert_string_equal(ckp_version_string(), CKP_VERSION_STRING);
}

static int run_noplatform(void)
{
    ckp_context *ctx = NULL;
    ckp_status st = ckp_context_create(NULL, &ctx);
    if (st != CKP_E_CL_NO_PLATFORM || ctx ||
        !strstr(ckp_last_error_message(), "no OpenCL platform")) {
        fprintf(stderr, "expected CKP_E_CL_NO_PLATFORM, got %s: %s\n", ckp_status_name(st),
                ckp_last_error_message());
        return 1;
    }
    printf("1 passed, 0 failed\n");
    return 0;
}

int main(int argc, char **argv)
{
    if (argc > 1 && strcmp(argv[1], "noplatform") == 0) return run_noplatform();
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_status_strings),
        cmocka_unit_test(test_default_context),
        cmocka_unit_test(test_params_validation),
        cmocka_unit_test(test_no_device),
        cmocka_unit_test(test_build_failure),
        cmocka_unit_test(test_model_upload),
        cmocka_unit_test(test_repeat),
        cmocka_unit_test(test_alloc_failures),
        cmocka_unit_test(test_resnet18_small_forward),
        cmocka_unit_test(test_estimate_mask_policy),
    };
    return cmocka_run_group_tests_name("context", tests, NULL, NULL);
}
