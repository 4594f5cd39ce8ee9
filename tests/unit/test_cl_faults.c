/*
 * test_cl_faults.c — fault injection at every OpenCL call site of the library (doc/bad-inputs.md
 * O5 and §4).
 *
 * The executable is linked with -Wl,--wrap=clX for every cl* function that lib/ calls (the
 * test links the static library, so the library's references resolve to the __wrap_clX
 * below). Each wrapper counts its calls, records the call site (its return address) and, when
 * armed, fails exactly one call (the N-th of one function) with an OpenCL error instead of
 * calling __real_clX; object-creating calls set *errcode_ret and return NULL. Every successful
 * create/retain/release of a cl_mem / cl_kernel / cl_program / cl_command_queue / cl_context
 * is counted, so an error path that forgets a release shows up as an imbalance.
 *
 * Six stages, each run once without injection (to count the calls and learn the sites), then
 * once per selected (function, call index) with that call failing:
 *   C  ckp_context_create + ckp_context_free
 *   I  ckp_context_create_from_cl (the caller's cl_context) + ckp_context_free
 *   M  ckp_model_create from the in-memory ckpw_builder small model (opened once) +
 *      ckp_model_free, on a shared context
 *   S  ckp_session_create + ckp_session_free on a shared model
 *   W  ckp_workspace_create + ckp_session_create_in_workspace on that model, then both freed
 *   R  one ckp_session_run_tensor (on a shared context, model and session; a failed pass must
 *      leave the session usable: the last uninjected pass must reproduce the reference)
 * Selection: every call index below 50, then every 37th, the last one, and the first call of
 * every distinct call site not yet covered ("test_cl_faults full": every index).
 *
 * Each injection must give the mapped status (ckp__cl_fail: CL_OUT_OF_HOST_MEMORY ->
 * CKP_E_NOMEM; CL_OUT_OF_RESOURCES / CL_MEM_OBJECT_ALLOCATION_FAILURE -> CKP_E_CL_RESOURCES;
 * others -> CKP_E_CL; clBuildProgram -> CKP_E_CL_BUILD), with ckp_last_cl_error() equal to the
 * injected code and a message naming its symbolic name; and the object counts must return to
 * the stage's baseline after the handles are freed.
 *
 * Call sites where a failure is tolerated by design (the status stays CKP_OK):
 *   - clGetPlatformInfo(CL_PLATFORM_NAME) (platform list in messages; context.c query_device):
 *     the name is informational ("?" / "").
 *   - clGetDeviceIDs(..., devices = NULL, &n) in context.c platform_list: the device count of
 *     the "platforms seen" message.
 *   - clGetDeviceInfo(CL_DEVICE_NAME): informational.
 *   - clGetProgramBuildInfo (both calls): the build log is then empty.
 *   - clFinish in ckp_session_free: the release proceeds regardless.
 * Release calls are counted, never failed (a failed release cannot be handled by a caller).
 *
 * Extra cases: clGetPlatformIDs failing with -1001 -> CKP_E_CL_NO_PLATFORM; every
 * clGetDeviceIDs failing with CL_DEVICE_NOT_FOUND -> CKP_E_CL_NO_DEVICE.
 *
 * test_unsupported_device: the device answers clGetDeviceInfo as an OpenCL C 1.1 device, as a
 * device with an unparsable version string, and as one without a compiler. Automatic choice,
 * a choice by index and ckp_context_create_from_cl must each give CKP_E_UNSUPPORTED with a
 * message naming the device and what it lacks, a NULL handle and no OpenCL object left live;
 * OpenCL C 1.2 and 3.0 answers are accepted.
 */
#define _POSIX_C_SOURCE 200809L
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "checkerpose/checkerpose_cl.h"
#include "ckp_cl.h"
#include "ckpw_builder.h"
#include "test_timing.h"
#include "test_util.h"

/* ---- the wrapped functions ------------------------------------------------------------------- */
enum {
    F_clGetPlatformIDs,
    F_clGetPlatformInfo,
    F_clGetDeviceIDs,
    F_clGetDeviceInfo,
    F_clCreateContext,
    F_clRetainContext,
    F_clCreateProgramWithSource,
    F_clBuildProgram,
    F_clGetProgramBuildInfo,
    F_clCreateCommandQueue,
    F_clCreateKernel,
    F_clCreateBuffer,
    F_clCreateSubBuffer,
    F_clSetKernelArg,
    F_clGetCommandQueueInfo,
    F_clGetKernelWorkGroupInfo,
    F_clEnqueueNDRangeKernel,
    F_clEnqueueWriteBuffer,
    F_clEnqueueReadBuffer,
    F_clFinish,
    F_INJECTABLE, /* the release functions below are counted, never failed */
    F_clReleaseMemObject = F_INJECTABLE,
    F_clReleaseKernel,
    F_clReleaseProgram,
    F_clReleaseCommandQueue,
    F_clReleaseContext,
    F_COUNT
};
static const char *const fname[F_COUNT] = {"clGetPlatformIDs",
                                           "clGetPlatformInfo",
                                           "clGetDeviceIDs",
                                           "clGetDeviceInfo",
                                           "clCreateContext",
                                           "clRetainContext",
                                           "clCreateProgramWithSource",
                                           "clBuildProgram",
                                           "clGetProgramBuildInfo",
                                           "clCreateCommandQueue",
                                           "clCreateKernel",
                                           "clCreateBuffer",
                                           "clCreateSubBuffer",
                                           "clSetKernelArg",
                                           "clGetCommandQueueInfo",
                                           "clGetKernelWorkGroupInfo",
                                           "clEnqueueNDRangeKernel",
                                           "clEnqueueWriteBuffer",
                                           "clEnqueueReadBuffer",
                                           "clFinish",
                                           "clReleaseMemObject",
                                           "clReleaseKernel",
                                           "clReleaseProgram",
                                           "clReleaseCommandQueue",
                                           "clReleaseContext"};

enum { K_MEM, K_KERNEL, K_PROGRAM, K_QUEUE, K_CONTEXT, K_COUNT };
static const char *const kname[K_COUNT] = {"cl_mem", "cl_kernel", "cl_program", "cl_command_queue",
                                           "cl_context"};
static long live[K_COUNT];

/* ---- call log, sites, injection state -------------------------------------------------------- */
#define MAX_SITES 512
typedef struct site {
    int f;
    void *ra;
    int tolerated;
    int covered;
    int success_path; /* seen in an uninjected (counting) pass */
} site;
static site sites[MAX_SITES];
static int n_sites;

typedef struct call_log {
    int *site_of; /* call index -> site id */
    long n, cap;
} call_log;

static long calls[F_COUNT];
static call_log *recording; /* non-NULL during a counting pass: one log per function */
static int in_free_phase;   /* set while the test frees handles (clFinish there is tolerated) */
static int inj_f = -1;
static long inj_idx = -1;
static int inj_sticky; /* fail every call >= inj_idx, not only that one */
static cl_int inj_code;
static long inj_hits;
static int hit_tolerated, hit_site;

static int site_id(int f, void *ra, int tolerated)
{
    for (int i = 0; i < n_sites; ++i)
        if (sites[i].f == f && sites[i].ra == ra && sites[i].tolerated == tolerated) return i;
    if (n_sites == MAX_SITES) return -1;
    sites[n_sites] = (site){f, ra, tolerated, 0, 0};
    return n_sites++;
}

/* Counts a call; returns 1 (and the error code) when this call is to fail. */
static int hit(int f, void *ra, int tolerated, cl_int *code)
{
    const long idx = calls[f]++;
    int sid = site_id(f, ra, tolerated);
    if (recording && sid >= 0) {
        call_log *l = &recording[f];
        if (l->n == l->cap) {
            l->cap = l->cap ? l->cap * 2 : 64;
            l->site_of = (int *)realloc(l->site_of, (size_t)l->cap * sizeof *l->site_of);
            if (!l->site_of) abort();
        }
        l->site_of[l->n++] = sid;
        sites[sid].success_path = 1;
    }
    if (f == inj_f && (idx == inj_idx || (inj_sticky && idx >= inj_idx))) {
        if (inj_hits++ == 0) hit_tolerated = tolerated, hit_site = sid;
        *code = inj_code;
        return 1;
    }
    return 0;
}

#define RA __builtin_return_address(0)

/* cl_int-returning calls; `tol` is the "failure tolerated by design" predicate on the arguments. */
#define WRAP_INT(name, params, args, tol)                                                          \
    cl_int __real_##name params;                                                                   \
    cl_int __wrap_##name params;                                                                   \
    cl_int __wrap_##name params                                                                    \
    {                                                                                              \
        cl_int inj_e_;                                                                             \
        if (hit(F_##name, RA, (tol), &inj_e_)) return inj_e_;                                      \
        return __real_##name args;                                                                 \
    }

/* Object-creating calls: errcode_ret convention, and the live count of kind `k`. */
#define WRAP_OBJ(type, name, params, args, errp, k)                                                \
    type __real_##name params;                                                                     \
    type __wrap_##name params;                                                                     \
    type __wrap_##name params                                                                      \
    {                                                                                              \
        cl_int inj_e_;                                                                             \
        if (hit(F_##name, RA, 0, &inj_e_)) {                                                       \
            if (errp) *(errp) = inj_e_;                                                            \
            return NULL;                                                                           \
        }                                                                                          \
        type r = __real_##name args;                                                               \
        if (r) live[k]++;                                                                          \
        return r;                                                                                  \
    }

#define WRAP_REL(type, name, k)                                                                    \
    cl_int __real_##name(type o);                                                                  \
    cl_int __wrap_##name(type o);                                                                  \
    cl_int __wrap_##name(type o)                                                                   \
    {                                                                                              \
        calls[F_##name]++;                                                                         \
        cl_int r = __real_##name(o);                                                               \
        if (r == CL_SUCCESS) live[k]--;                                                            \
        return r;                                                                                  \
    }

typedef void(CL_CALLBACK *ctx_notify_fn)(const char *, const void *, size_t, void *);
typedef void(CL_CALLBACK *build_notify_fn)(cl_program, void *);

WRAP_INT(clGetPlatformIDs, (cl_uint n, cl_platform_id *p, cl_uint *np), (n, p, np), 0)
WRAP_INT(clGetPlatformInfo, (cl_platform_id p, cl_platform_info i, size_t sz, void *v, size_t *r),
         (p, i, sz, v, r), 1)
WRAP_INT(clGetDeviceIDs,
         (cl_platform_id p, cl_device_type t, cl_uint n, cl_device_id *d, cl_uint *nd),
         (p, t, n, d, nd), d == NULL)
/* clGetDeviceInfo, with an optional fake device: `fake_c_version` replaces the
 * CL_DEVICE_OPENCL_C_VERSION answer, `fake_no_compiler` makes CL_DEVICE_COMPILER_AVAILABLE false
 * (test_unsupported_device). */
static const char *fake_c_version;
static int fake_no_compiler;
cl_int __real_clGetDeviceInfo(cl_device_id d, cl_device_info i, size_t sz, void *v, size_t *r);
cl_int __wrap_clGetDeviceInfo(cl_device_id d, cl_device_info i, size_t sz, void *v, size_t *r);
cl_int __wrap_clGetDeviceInfo(cl_device_id d, cl_device_info i, size_t sz, void *v, size_t *r)
{
    cl_int e;
    if (hit(F_clGetDeviceInfo, RA, i == CL_DEVICE_NAME, &e)) return e;
    if (i == CL_DEVICE_OPENCL_C_VERSION && fake_c_version) {
        const size_t n = strlen(fake_c_version) + 1;
        if (r) *r = n;
        if (v && sz < n) return CL_INVALID_VALUE;
        if (v) memcpy(v, fake_c_version, n);
        return CL_SUCCESS;
    }
    if (i == CL_DEVICE_COMPILER_AVAILABLE && fake_no_compiler) {
        if (r) *r = sizeof(cl_bool);
        if (v && sz < sizeof(cl_bool)) return CL_INVALID_VALUE;
        if (v) *(cl_bool *)v = CL_FALSE;
        return CL_SUCCESS;
    }
    return __real_clGetDeviceInfo(d, i, sz, v, r);
}
cl_int __real_clRetainContext(cl_context c);
cl_int __wrap_clRetainContext(cl_context c);
cl_int __wrap_clRetainContext(cl_context c)
{
    cl_int e;
    if (hit(F_clRetainContext, RA, 0, &e)) return e;
    e = __real_clRetainContext(c);
    if (e == CL_SUCCESS) live[K_CONTEXT]++; /* a new reference, released by ckp_context_free */
    return e;
}
WRAP_INT(clBuildProgram,
         (cl_program p, cl_uint n, const cl_device_id *d, const char *o, build_notify_fn fn,
          void *u),
         (p, n, d, o, fn, u), 0)
WRAP_INT(clGetProgramBuildInfo,
         (cl_program p, cl_device_id d, cl_program_build_info i, size_t sz, void *v, size_t *r),
         (p, d, i, sz, v, r), 1)
WRAP_INT(clSetKernelArg, (cl_kernel k, cl_uint i, size_t sz, const void *v), (k, i, sz, v), 0)
WRAP_INT(clGetCommandQueueInfo,
         (cl_command_queue q, cl_command_queue_info i, size_t sz, void *v, size_t *r),
         (q, i, sz, v, r), 0)
WRAP_INT(clGetKernelWorkGroupInfo,
         (cl_kernel k, cl_device_id d, cl_kernel_work_group_info i, size_t sz, void *v, size_t *r),
         (k, d, i, sz, v, r), 0)
WRAP_INT(clEnqueueNDRangeKernel,
         (cl_command_queue q, cl_kernel k, cl_uint dim, const size_t *off, const size_t *g,
          const size_t *l, cl_uint ne, const cl_event *ev, cl_event *e),
         (q, k, dim, off, g, l, ne, ev, e), 0)
WRAP_INT(clEnqueueWriteBuffer,
         (cl_command_queue q, cl_mem m, cl_bool b, size_t off, size_t sz, const void *p, cl_uint ne,
          const cl_event *ev, cl_event *e),
         (q, m, b, off, sz, p, ne, ev, e), 0)
WRAP_INT(clEnqueueReadBuffer,
         (cl_command_queue q, cl_mem m, cl_bool b, size_t off, size_t sz, void *p, cl_uint ne,
          const cl_event *ev, cl_event *e),
         (q, m, b, off, sz, p, ne, ev, e), 0)
WRAP_INT(clFinish, (cl_command_queue q), (q), in_free_phase)

WRAP_OBJ(cl_context, clCreateContext,
         (const cl_context_properties *pr, cl_uint n, const cl_device_id *d, ctx_notify_fn fn,
          void *u, cl_int *er),
         (pr, n, d, fn, u, er), er, K_CONTEXT)
WRAP_OBJ(cl_program, clCreateProgramWithSource,
         (cl_context c, cl_uint n, const char **s, const size_t *l, cl_int *er), (c, n, s, l, er),
         er, K_PROGRAM)
WRAP_OBJ(cl_command_queue, clCreateCommandQueue,
         (cl_context c, cl_device_id d, cl_command_queue_properties pr, cl_int *er), (c, d, pr, er),
         er, K_QUEUE)
WRAP_OBJ(cl_kernel, clCreateKernel, (cl_program p, const char *n, cl_int *er), (p, n, er), er,
         K_KERNEL)
WRAP_OBJ(cl_mem, clCreateBuffer, (cl_context c, cl_mem_flags fl, size_t sz, void *h, cl_int *er),
         (c, fl, sz, h, er), er, K_MEM)
WRAP_OBJ(cl_mem, clCreateSubBuffer,
         (cl_mem m, cl_mem_flags fl, cl_buffer_create_type t, const void *rg, cl_int *er),
         (m, fl, t, rg, er), er, K_MEM)

WRAP_REL(cl_mem, clReleaseMemObject, K_MEM)
WRAP_REL(cl_kernel, clReleaseKernel, K_KERNEL)
WRAP_REL(cl_program, clReleaseProgram, K_PROGRAM)
WRAP_REL(cl_command_queue, clReleaseCommandQueue, K_QUEUE)
WRAP_REL(cl_context, clReleaseContext, K_CONTEXT)

/* ---- stages ---------------------------------------------------------------------------------- */
enum { S_CONTEXT, S_INTEROP, S_MODEL, S_SESSION, S_WORKSPACE, S_RUN, S_COUNT };
static const char *const stage_name[S_COUNT] = {"context", "interop",   "model",
                                                "session", "workspace", "run"};

typedef struct outputs {
    float roi[16], xl[6 * 16], yl[6 * 16], seg[2 * 64 * 64];
    int32_t xi[16], yi[16];
} outputs;

typedef struct fixture {
    ckpw_file file;
    ckp_weights *w; /* opened once: stage M uploads it */
    float *x;
    ckp_context *ctx;  /* shared by stages M, S and R */
    ckp_model *model;  /* shared by stages S and R */
    ckp_session *sess; /* shared by stage R */
    cl_context own_cl; /* the "caller's" context of stage I (created with __real_ calls) */
    cl_device_id own_dev;
    outputs ref, out;
} fixture;

static ckp_status run_stage(fixture *fx, int stage)
{
    ckp_status st = CKP_OK;
    in_free_phase = 0;
    switch (stage) {
    case S_CONTEXT:
    case S_INTEROP: {
        ckp_context *ctx = NULL;
        st = stage == S_CONTEXT ? ckp_context_create(NULL, &ctx)
                                : ckp_context_create_from_cl(NULL, fx->own_cl, fx->own_dev, &ctx);
        if (st != CKP_OK && ctx) fail_msg("%s: handle not NULL on error", stage_name[stage]);
        in_free_phase = 1;
        ckp_context_free(ctx);
        break;
    }
    case S_MODEL: {
        ckp_model *m = NULL;
        st = ckp_model_create(fx->ctx, fx->w, &m);
        if (st != CKP_OK && m) fail_msg("model handle not NULL on error");
        in_free_phase = 1;
        ckp_model_free(m);
        break;
    }
    case S_SESSION: {
        ckp_session *s = NULL;
        st = ckp_session_create(fx->model, &s);
        if (st != CKP_OK && s) fail_msg("session handle not NULL on error");
        in_free_phase = 1;
        ckp_session_free(s);
        break;
    }
    case S_WORKSPACE: {
        ckp_workspace *ws = NULL;
        ckp_session *s = NULL;
        st = ckp_workspace_create(fx->ctx, &fx->model, 1, &ws);
        if (st != CKP_OK && ws) fail_msg("workspace handle not NULL on error");
        if (st == CKP_OK) st = ckp_session_create_in_workspace(fx->model, ws, &s);
        if (st != CKP_OK && s) fail_msg("workspace session handle not NULL on error");
        in_free_phase = 1;
        ckp_session_free(s);
        ckp_workspace_free(ws);
        break;
    }
    case S_RUN: {
        outputs *o = &fx->out;
        memset(o, 0, sizeof *o);
        ckp_net_outputs no = {o->roi, o->xl, o->yl, o->seg, o->xi, o->yi};
        st = ckp_session_run_tensor(fx->sess, fx->x, 1, &no);
        break;
    }
    default:
        break;
    }
    in_free_phase = 0;
    return st;
}

static ckp_status mapped(int f, cl_int code)
{
    if (f == F_clBuildProgram) return CKP_E_CL_BUILD;
    if (f == F_clGetPlatformIDs && code == -1001) return CKP_E_CL_NO_PLATFORM;
    if (code == CL_DEVICE_NOT_FOUND) return CKP_E_CL_NO_DEVICE;
    if (code == CL_OUT_OF_HOST_MEMORY) return CKP_E_NOMEM;
    if (code == CL_OUT_OF_RESOURCES || code == CL_MEM_OBJECT_ALLOCATION_FAILURE)
        return CKP_E_CL_RESOURCES;
    return CKP_E_CL;
}

typedef struct totals {
    long injected, tolerated, failures, leaks, per_stage[S_COUNT];
} totals;

/* One injected pass: returns 0 when it behaved. */
static int inject_once(fixture *fx, int stage, int f, long idx, cl_int code, int sticky, totals *t)
{
    long before[K_COUNT];
    memcpy(before, live, sizeof before);
    memset(calls, 0, sizeof calls);
    inj_f = f, inj_idx = idx, inj_code = code, inj_sticky = sticky, inj_hits = 0;
    hit_tolerated = 0, hit_site = -1;
    ckp_status st = run_stage(fx, stage);
    const long hits = inj_hits;
    inj_f = -1;
    int bad = 0;
    char why[512] = "";
    if (hits == 0) {
        snprintf(why, sizeof why, "the call was never reached");
        bad = 1;
    } else {
        const ckp_status want = hit_tolerated && !sticky ? CKP_OK : mapped(f, code);
        if (st != want) {
            snprintf(why, sizeof why, "expected %s, got %s: %s", ckp_status_name(want),
                     ckp_status_name(st), ckp_last_error_message());
            bad = 1;
        } else if (st != CKP_OK) {
            const char *msg = ckp_last_error_message();
            if (!msg[0]) snprintf(why, sizeof why, "empty error message"), bad = 1;
            if (want != CKP_E_CL_NO_PLATFORM && want != CKP_E_CL_NO_DEVICE) {
                if (ckp_last_cl_error() != code)
                    snprintf(why, sizeof why, "ckp_last_cl_error() %d, injected %d",
                             (int)ckp_last_cl_error(), (int)code),
                        bad = 1;
                else if (!strstr(msg, ckp__cl_error_name(code)))
                    snprintf(why, sizeof why, "message lacks the symbolic error name: %s", msg),
                        bad = 1;
            }
        }
        if (hit_site >= 0) sites[hit_site].covered = 1;
    }
    for (int k = 0; k < K_COUNT; ++k)
        if (live[k] != before[k]) {
            size_t o = strlen(why);
            snprintf(why + o, sizeof why - o, "%s%s: %ld live, baseline %ld", o ? "; " : "",
                     kname[k], live[k], before[k]);
            if (!bad) t->leaks++;
            bad = 1;
            live[k] = before[k]; /* report once */
        }
    t->injected++;
    t->per_stage[stage]++;
    if (hit_tolerated && st == CKP_OK) t->tolerated++;
    if (bad) {
        t->failures++;
        if (t->failures <= 40)
            fprintf(stderr, "FAIL stage %s: %s call #%ld (%s%s): %s\n", stage_name[stage], fname[f],
                    idx, sticky ? "and all later, " : "", ckp__cl_error_name(code), why);
    }
    return bad;
}

static int full_mode;

/* An uninjected pass that records every call and its site. */
static void count_pass(fixture *fx, int stage, call_log *logs)
{
    memset(logs, 0, F_COUNT * sizeof *logs);
    memset(calls, 0, sizeof calls);
    recording = logs;
    ckp_status st = run_stage(fx, stage);
    recording = NULL;
    if (st != CKP_OK)
        fail_msg("uninjected %s pass: %s: %s", stage_name[stage], ckp_status_name(st),
                 ckp_last_error_message());
}

static void test_cl_faults(void **state)
{
    (void)state;
    static const cl_int codes[4] = {CL_OUT_OF_RESOURCES, CL_OUT_OF_HOST_MEMORY, CL_INVALID_VALUE,
                                    CL_MEM_OBJECT_ALLOCATION_FAILURE};
    fixture *fx = (fixture *)calloc(1, sizeof *fx);
    assert_non_null(fx);
    ckp_model_config cfg;
    ckpw_small64_config(&cfg);
    assert_int_equal(ckpw_build(&cfg, NULL, 0, 4, &fx->file), 0);
    assert_int_equal(ckp_weights_open_memory(fx->file.buf, fx->file.size, 0, &fx->w), CKP_OK);
    const size_t n_in = 3u * 64 * 64;
    fx->x = (float *)malloc(n_in * sizeof(float));
    assert_non_null(fx->x);
    uint32_t r = 99;
    for (size_t i = 0; i < n_in; ++i) {
        r = r * 1664525u + 1013904223u;
        fx->x[i] = (float)((r >> 9) & 0xffff) / 32768.0f - 1.0f;
    }
    /* The "caller's" OpenCL context for stage I: made with the real functions, not counted. */
    cl_platform_id plat;
    cl_int err;
    assert_int_equal(__real_clGetPlatformIDs(1, &plat, NULL), CL_SUCCESS);
    assert_int_equal(__real_clGetDeviceIDs(plat, CL_DEVICE_TYPE_ALL, 1, &fx->own_dev, NULL),
                     CL_SUCCESS);
    fx->own_cl = __real_clCreateContext(NULL, 1, &fx->own_dev, NULL, NULL, &err);
    assert_int_equal(err, CL_SUCCESS);

    totals t = {0};
    long fcalls[F_COUNT] = {0}, finj[F_COUNT] = {0};
    double secs[S_COUNT] = {0};
    call_log *logs = (call_log *)calloc(F_COUNT, sizeof *logs);
    assert_non_null(logs);
    for (int stage = 0; stage < S_COUNT; ++stage) {
        const double t0 = now_s();
        if (stage == S_MODEL) assert_int_equal(ckp_context_create(NULL, &fx->ctx), CKP_OK);
        if (stage == S_SESSION)
            assert_int_equal(
                ckp_model_load_memory(fx->ctx, fx->file.buf, fx->file.size, 0, &fx->model), CKP_OK);
        if (stage == S_RUN) assert_int_equal(ckp_session_create(fx->model, &fx->sess), CKP_OK);
        count_pass(fx, stage, logs);
        if (stage == S_RUN) fx->ref = fx->out;
        for (int f = 0; f < F_COUNT; ++f)
            fcalls[f] += calls[f];
        for (int f = 0; f < F_INJECTABLE; ++f) {
            const long n = logs[f].n;
            for (long idx = 0; idx < n; ++idx) {
                const int sid = logs[f].site_of[idx];
                if (!(full_mode || idx < 50 || idx % 37 == 0 || idx == n - 1 ||
                      !sites[sid].covered))
                    continue;
                inject_once(fx, stage, f, idx, codes[t.injected % 4], 0, &t);
                finj[f]++;
            }
        }
        for (int f = 0; f < F_COUNT; ++f)
            free(logs[f].site_of);
        if (stage == S_CONTEXT) {
            /* O1/O2 through the call results: no ICD, no device. */
            inject_once(fx, stage, F_clGetPlatformIDs, 0, -1001, 0, &t);
            inject_once(fx, stage, F_clGetDeviceIDs, 0, CL_DEVICE_NOT_FOUND, 1, &t);
            finj[F_clGetPlatformIDs]++, finj[F_clGetDeviceIDs]++;
        }
        if (stage == S_RUN) {
            /* failed passes leave the session usable: an uninjected pass reproduces the reference
             */
            memset(calls, 0, sizeof calls);
            assert_int_equal(run_stage(fx, S_RUN), CKP_OK);
            assert_memory_equal(&fx->out, &fx->ref, sizeof fx->ref);
            ckp_session_free(fx->sess);
            ckp_model_free(fx->model);
        }
        secs[stage] = now_s() - t0;
    }
    ckp_context_free(fx->ctx);
    ckp_weights_free(fx->w);
    __real_clReleaseContext(fx->own_cl);
    for (int k = 0; k < K_COUNT; ++k)
        if (live[k] != 0) {
            fprintf(stderr, "FAIL: %ld %s still live at the end\n", live[k], kname[k]);
            t.leaks++, t.failures++;
        }

    printf("%-26s %8s %9s\n", "function", "calls", "injected");
    for (int f = 0; f < F_COUNT; ++f) {
        if (f < F_INJECTABLE)
            printf("%-26s %8ld %9ld\n", fname[f], fcalls[f], finj[f]);
        else
            printf("%-26s %8ld %9s\n", fname[f], fcalls[f], "(counted)");
    }
    int y = 0, x = 0, err_only = 0;
    for (int i = 0; i < n_sites; ++i) {
        if (sites[i].f >= F_INJECTABLE) continue;
        if (!sites[i].success_path) {
            err_only++;
            continue;
        }
        y++;
        x += sites[i].covered;
    }
    for (int s = 0; s < S_COUNT; ++s)
        printf("stage %-14s %5ld injections %6.1f s\n", stage_name[s], t.per_stage[s], secs[s]);
    printf("tolerated by design (status OK, no leak): %ld injections\n", t.tolerated);
    printf("call sites reached only on error paths (not injected): %d\n", err_only);
    printf(
        "cl fault sites covered: %d / %d distinct call sites, %ld injected failures, %ld leaks\n",
        x, y, t.injected, t.leaks);
    free(logs);
    ckpw_free(&fx->file);
    free(fx->x);
    free(fx);
    if (t.failures) fail_msg("%ld injected failure(s) misbehaved (first ones above)", t.failures);
    if (x != y) fail_msg("%d call site(s) never injected", y - x);
}

/* One context creation on the fake device: the status, and the message must contain `want`. */
static void create_on_fake(int how, ckp_status want_st, const char *want_msg)
{
    long before[K_COUNT];
    memcpy(before, live, sizeof before);
    ckp_context_params p;
    ckp_context_params_init(&p);
    if (how == 1) p.platform_index = 0, p.device_index = 0;
    ckp_context *ctx = (ckp_context *)&p; /* must be overwritten with NULL on failure */
    ckp_status st;
    cl_platform_id plat;
    cl_device_id dev;
    cl_context own = NULL;
    if (how == 2) {
        cl_int err;
        assert_int_equal(__real_clGetPlatformIDs(1, &plat, NULL), CL_SUCCESS);
        assert_int_equal(__real_clGetDeviceIDs(plat, CL_DEVICE_TYPE_ALL, 1, &dev, NULL),
                         CL_SUCCESS);
        own = __real_clCreateContext(NULL, 1, &dev, NULL, NULL, &err);
        assert_int_equal(err, CL_SUCCESS);
        st = ckp_context_create_from_cl(&p, own, dev, &ctx);
    } else {
        st = ckp_context_create(&p, &ctx);
    }
    static const char *const how_name[3] = {"automatic", "by index", "from_cl"};
    if (st != want_st)
        fail_msg("%s, version '%s', compiler %s: expected %s, got %s: %s", how_name[how],
                 fake_c_version ? fake_c_version : "(real)", fake_no_compiler ? "no" : "yes",
                 ckp_status_name(want_st), ckp_status_name(st), ckp_last_error_message());
    if (st != CKP_OK) {
        assert_null(ctx);
        if (!strstr(ckp_last_error_message(), want_msg))
            fail_msg("%s: message lacks '%s': %s", how_name[how], want_msg,
                     ckp_last_error_message());
        printf("  %-9s %-26s -> %s: %s\n", how_name[how],
               fake_c_version ? fake_c_version : "(no compiler)", ckp_status_name(st),
               ckp_last_error_message());
    }
    ckp_context_free(st == CKP_OK ? ctx : NULL);
    if (own) __real_clReleaseContext(own);
    for (int k = 0; k < K_COUNT; ++k)
        if (live[k] != before[k])
            fail_msg("%s: %ld %s live, baseline %ld", how_name[how], live[k], kname[k], before[k]);
}

static void test_unsupported_device(void **state)
{
    (void)state;
    static const char *const old[] = {"OpenCL C 1.1 ", "OpenCL C 1.0 pocl", "OpenCL C", "garbage"};
    for (size_t i = 0; i < sizeof old / sizeof old[0]; ++i)
        for (int how = 0; how < 3; ++how) {
            fake_c_version = old[i];
            create_on_fake(how, CKP_E_UNSUPPORTED, "needs OpenCL C 1.2 or later");
        }
    fake_c_version = NULL;
    fake_no_compiler = 1;
    for (int how = 0; how < 3; ++how)
        create_on_fake(how, CKP_E_UNSUPPORTED, "no OpenCL C compiler");
    fake_no_compiler = 0;
    static const char *const ok[] = {"OpenCL C 1.2 pocl", "OpenCL C 3.0 "};
    for (size_t i = 0; i < sizeof ok / sizeof ok[0]; ++i) {
        fake_c_version = ok[i];
        create_on_fake(0, CKP_OK, "");
    }
    fake_c_version = NULL;
}

int main(int argc, char **argv)
{
    if (argc > 1 && strcmp(argv[1], "full") == 0) full_mode = 1;
    const struct CMUnitTest tests[] = {cmocka_unit_test(test_unsupported_device),
                                       cmocka_unit_test(test_cl_faults)};
    return cmocka_run_group_tests_name("cl_faults", tests, NULL, NULL);
}
