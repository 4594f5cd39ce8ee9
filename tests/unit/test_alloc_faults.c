/*
 * test_alloc_faults.c — allocation-failure injection along the model, session and estimate
 * paths (doc/bad-inputs.md W21 extended past the loader, and §4).
 *
 * Every host allocation of the library goes through ckp__malloc / ckp__calloc (lib/alloc.c).
 * For each stage below the call is run with allocation k failing (ckp__alloc_fail_after = k)
 * for k = 0, 1, 2, ... until a run completes without reaching allocation k; that last run must
 * give the stage's uninjected result. Every injected run must return CKP_E_NOMEM with a message
 * that says so ("out of memory ..." / "cannot allocate ..."), leave its outputs NULL / zeroed, and
 * leave no library block allocated (ckp__alloc_live back at its value before the call; LSan in the
 * sanitizer build checks the rest, including OpenCL objects). The failing allocation's call site is
 * recorded (ckp__alloc_fail_site), so the test reports how many distinct sites it covered:
 *   F  ckp_weights_open_file with CKP_LOAD_CHECK_FINITE, the small hrnet_w18 model from a
 *      temporary file (the loader half of ckp_model_load_file): the file descriptor must be
 *      closed on every failure too
 *   M  ckp_model_create on those weights, opened once (the model half: host tables, k-NN check,
 *      plan build with every layer packed and uploaded); the full-width hrnet_w18 backbone has
 *      ~400 allocations, and re-validating its 38 MB for each would triple the test's time
 *   R  ckp_model_load_memory, small resnet18 config: the whole load path in one call
 *      (ckp_weights_open_memory + ckp_model_create) and the other backbone's plan
 *   S  ckp_session_create + ckp_session_free on a shared model
 *   W  ckp_workspace_create + ckp_session_create_in_workspace on that model, the workspace
 *      freed first (the session holds it)
 *   E  ckp_session_estimate_pose on a shared session (crop, network, decode, RANSAC-EPnP); a
 *      failed estimate must leave the session usable (the final run reproduces the reference)
 * Prints one line per stage and "alloc fault sites covered: N sites, M injected allocations
 * (K stages), 0 leaks".
 */
#define _POSIX_C_SOURCE 200809L
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <stdio.h>
#include <stdlib.h>
#include <dirent.h>
#include <string.h>
#include <unistd.h>

#include "ckpw_builder.h"
#include "test_timing.h"
#include "test_util.h"

/* ---- shared fixture -------------------------------------------------------------------------- */
enum { IMG_W = 160, IMG_H = 120 };

typedef struct fixture {
    ckp_context *ctx;
    ckpw_file small, resnet;
    char path[256];       /* the small model as a file */
    ckp_weights *weights; /* the small model, opened once */
    ckp_model *model;
    ckp_session *session;
    int32_t n_keypoints;
    uint8_t *pixels;
    ckp_estimate_result ref; /* the uninjected estimate */
    ckp_status ref_st;
} fixture;

static fixture fx;

/* ---- sites ----------------------------------------------------------------------------------- */
#define MAX_SITES 256
static void *all_sites[MAX_SITES];
static int n_all_sites;
static long total_injected;

static int add_site(void **sites, int *n, void *s)
{
    for (int i = 0; i < *n; ++i)
        if (sites[i] == s) return 0;
    if (*n < MAX_SITES) sites[(*n)++] = s;
    return 1;
}

/* One stage: `op` makes the call (and frees what it created); returns its status. */
typedef ckp_status (*stage_fn)(void);

static void run_stage(const char *tag, const char *what, stage_fn op, ckp_status want_final)
{
    void *sites[MAX_SITES];
    int n_sites = 0;
    long injected = 0;
    const double t0 = now_s();
    for (long k = 0;; ++k) {
        const long live0 = ckp__alloc_live;
        ckp__alloc_fail_site = NULL;
        ckp__alloc_count = 0;
        ckp__alloc_fail_after = k;
        const ckp_status st = op();
        ckp__alloc_fail_after = -1;
        const long used = ckp__alloc_count;
        if (ckp__alloc_live != live0)
            fail_msg("%s: allocation %ld failing: %ld library block(s) leaked (%s)", tag, k,
                     ckp__alloc_live - live0, ckp_status_name(st));
        if (used <= k) { /* allocation k was never reached: the complete path */
            if (st != want_final)
                fail_msg("%s: uninjected run gave %s (want %s): %s", tag, ckp_status_name(st),
                         ckp_status_name(want_final), ckp_last_error_message());
            break;
        }
        if (!ckp__alloc_fail_site)
            fail_msg("%s: allocation %ld failed but no site was recorded", tag, k);
        const char *msg = ckp_last_error_message();
        if (st != CKP_E_NOMEM || (!strstr(msg, "memory") && !strstr(msg, "allocate")))
            fail_msg("%s: allocation %ld failing: expected CKP_E_NOMEM ('memory'), got %s: %s", tag,
                     k, ckp_status_name(st), ckp_last_error_message());
        ++injected;
        add_site(sites, &n_sites, ckp__alloc_fail_site);
        add_site(all_sites, &n_all_sites, ckp__alloc_fail_site);
    }
    total_injected += injected;
    printf("stage %s %-48s %4ld allocations failed one at a time, %3d sites, 0 leaks (%.1f s)\n",
           tag, what, injected, n_sites, now_s() - t0);
    if (injected == 0) fail_msg("%s: the path made no allocation", tag);
}

/* ---- the stages ------------------------------------------------------------------------------ */
static ckp_status op_model_create(void)
{
    ckp_model *m = (ckp_model *)(uintptr_t)1;
    ckp_status st = ckp_model_create(fx.ctx, fx.weights, &m);
    if (st != CKP_OK && m) fail_msg("M: model not NULL on %s", ckp_status_name(st));
    ckp_model_free(m);
    return st;
}

static int open_fds(void)
{
    DIR *d = opendir("/proc/self/fd");
    if (!d) return -1;
    int n = 0;
    while (readdir(d))
        ++n;
    closedir(d);
    return n;
}

static ckp_status op_open_file(void)
{
    ckp_weights *w = (ckp_weights *)(uintptr_t)1;
    const int fds = open_fds();
    ckp_status st = ckp_weights_open_file(fx.path, CKP_LOAD_CHECK_FINITE, &w);
    if (st != CKP_OK && w) fail_msg("F: weights not NULL on %s", ckp_status_name(st));
    if (open_fds() != fds)
        fail_msg("F: %d file descriptor(s) left open (%s)", open_fds() - fds, ckp_status_name(st));
    ckp_weights_free(w);
    return st;
}

static ckp_status op_load_resnet(void)
{
    ckp_model *m = (ckp_model *)(uintptr_t)1;
    ckp_status st = ckp_model_load_memory(fx.ctx, fx.resnet.buf, fx.resnet.size, 0, &m);
    if (st != CKP_OK && m) fail_msg("R: model not NULL on %s", ckp_status_name(st));
    ckp_model_free(m);
    return st;
}

static ckp_status op_session(void)
{
    ckp_session *s = (ckp_session *)(uintptr_t)1;
    ckp_status st = ckp_session_create(fx.model, &s);
    if (st != CKP_OK && s) fail_msg("S: session not NULL on %s", ckp_status_name(st));
    ckp_session_free(s);
    return st;
}

static ckp_status op_workspace(void)
{
    ckp_workspace *ws = (ckp_workspace *)(uintptr_t)1;
    ckp_session *s = NULL;
    ckp_model *models[1] = {fx.model};
    ckp_status st = ckp_workspace_create(fx.ctx, models, 1, &ws);
    if (st != CKP_OK && ws) fail_msg("W: workspace not NULL on %s", ckp_status_name(st));
    if (st == CKP_OK) {
        s = (ckp_session *)(uintptr_t)1;
        st = ckp_session_create_in_workspace(fx.model, ws, &s);
        if (st != CKP_OK && s) fail_msg("W: session not NULL on %s", ckp_status_name(st));
    }
    ckp_workspace_free(ws); /* before the session: the session keeps it alive */
    ckp_session_free(s);
    return st;
}

typedef struct estimate_out {
    ckp_estimate_result r;
    double uv[2 * 64], conf[64];
    uint8_t valid[64], inliers[64];
} estimate_out;

static ckp_status estimate(estimate_out *o)
{
    const ckp_image_view img = {fx.pixels, IMG_W, IMG_H, 3 * IMG_W, CKP_PIXEL_RGB8};
    const ckp_bbox box = {40, 30, 64, 56};
    const ckp_camera cam = {500, 500, IMG_W / 2.0, IMG_H / 2.0, 0};
    memset(o, 0x5a, sizeof *o);
    o->r.uv = o->uv, o->r.valid = o->valid, o->r.inliers = o->inliers, o->r.confidence = o->conf;
    return ckp_session_estimate_pose(fx.session, &img, &box, &cam, 0, NULL, &o->r);
}

static ckp_status op_estimate(void)
{
    estimate_out o;
    const ckp_status st = estimate(&o);
    if (st == CKP_E_NOMEM) {
        static const ckp_pnp_result zero;
        if (memcmp(&o.r.pnp, &zero, sizeof zero) != 0)
            fail_msg("E: pose not zeroed after CKP_E_NOMEM");
        if (o.r.n_keypoints != fx.n_keypoints) fail_msg("E: n_keypoints %d", (int)o.r.n_keypoints);
        for (int32_t i = 0; i < fx.n_keypoints; ++i)
            if (o.inliers[i]) fail_msg("E: inlier flag %d set after CKP_E_NOMEM", (int)i);
    } else if (st == fx.ref_st && memcmp(&o.r.pnp, &fx.ref.pnp, sizeof o.r.pnp) != 0) {
        fail_msg("E: the uninjected estimate differs from the reference");
    }
    return st;
}

/* ---- the test -------------------------------------------------------------------------------- */
static void test_alloc_faults(void **state)
{
    (void)state;
    ckp_model_config c;
    ckpw_small_config(&c);
    c.input_size = 64, c.init_bits = 1, c.code_bits = 4; /* the smallest input: a small model */
    assert_int_equal(ckpw_build(&c, NULL, 0, 3, &fx.small), 0);
    fx.n_keypoints = (int32_t)c.n_keypoints;
    assert_true(fx.n_keypoints <= 64);
    ckpw_resnet18_small_config(&c);
    assert_int_equal(ckpw_build(&c, NULL, 0, 5, &fx.resnet), 0);

    tmp_template(fx.path, sizeof fx.path, "ckp_alloc_faults");
    int fd = mkstemp(fx.path);
    assert_true(fd >= 0);
    assert_true(write(fd, fx.small.buf, fx.small.size) == (ssize_t)fx.small.size);
    close(fd);

    fx.pixels = (uint8_t *)malloc(3 * IMG_W * IMG_H);
    assert_non_null(fx.pixels);
    uint32_t r = 99;
    for (int i = 0; i < 3 * IMG_W * IMG_H; ++i) {
        r = r * 1664525u + 1013904223u;
        fx.pixels[i] = (uint8_t)(r >> 24);
    }

    ckp_status st = ckp_context_create(NULL, &fx.ctx);
    if (st != CKP_OK)
        fail_msg("no OpenCL context: %s: %s", ckp_status_name(st), ckp_last_error_message());
    const long live_start = ckp__alloc_live;

    run_stage("F", "ckp_weights_open_file (CKP_LOAD_CHECK_FINITE)", op_open_file, CKP_OK);
    assert_int_equal(ckp_weights_open_memory(fx.small.buf, fx.small.size, 0, &fx.weights), CKP_OK);
    run_stage("M", "ckp_model_create (small hrnet_w18: k-NN, plan)", op_model_create, CKP_OK);
    run_stage("R", "ckp_model_load_memory (small resnet18)", op_load_resnet, CKP_OK);

    assert_int_equal(ckp_model_create(fx.ctx, fx.weights, &fx.model), CKP_OK);
    ckp_weights_free(fx.weights);
    run_stage("S", "ckp_session_create", op_session, CKP_OK);
    run_stage("W", "ckp_workspace_create + ckp_session_create_in_workspace", op_workspace, CKP_OK);

    assert_int_equal(ckp_session_create(fx.model, &fx.session), CKP_OK);
    estimate_out ref;
    fx.ref_st = estimate(&ref);
    fx.ref = ref.r;
    ckp__alloc_count = 0;
    (void)estimate(&ref);
    const long est_allocs = ckp__alloc_count;
    printf("estimate reference: %s (%d of %d keypoints decoded, %ld allocations)\n",
           ckp_status_name(fx.ref_st), (int)ref.r.n_valid, (int)fx.n_keypoints, est_allocs);
    /* random weights: any solver outcome is fine, but the path must reach the solver */
    if (fx.ref_st != CKP_OK && fx.ref_st != CKP_E_PNP_NO_CONSENSUS &&
        fx.ref_st != CKP_E_PNP_DEGENERATE && fx.ref_st != CKP_E_PNP_TOO_FEW)
        fail_msg("reference estimate: %s: %s", ckp_status_name(fx.ref_st),
                 ckp_last_error_message());
    run_stage("E", "ckp_session_estimate_pose", op_estimate, fx.ref_st);

    ckp_session_free(fx.session);
    ckp_model_free(fx.model);
    if (ckp__alloc_live != live_start)
        fail_msg("%ld library block(s) still allocated", ckp__alloc_live - live_start);
    ckp_context_free(fx.ctx);
    printf("alloc fault sites covered: %d sites, %ld injected allocations (6 stages), 0 leaks\n",
           n_all_sites, total_injected);

    unlink(fx.path);
    free(fx.pixels);
    ckpw_free(&fx.small);
    ckpw_free(&fx.resnet);
}

int main(void)
{
    const struct CMUnitTest tests[] = {cmocka_unit_test(test_alloc_faults)};
    return cmocka_run_group_tests_name("alloc_faults", tests, NULL, NULL);
}
