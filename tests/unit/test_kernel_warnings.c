/*
 * test_kernel_warnings.c — every kernel file compiles on the OpenCL device without a warning.
 *
 * Each file of kernels/ (after the ckp_common.cl prologue, as the host concatenates them) is
 * built on the first OpenCL device with the options the host uses (-cl-std=CL1.2, the device
 * class define) plus -Werror, once per row of the tuning table ("cpu", "cpu-narrow", "gpu":
 * the rows differ in vector widths, which is where the compiler's diagnostics come from). A
 * build failure, or any "warning" in the build log, fails the test and prints the log. The
 * prologue alone is built too. On PoCL this is the check that a first run prints nothing: PoCL
 * writes the compiler's "N warnings generated." to the terminal itself.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "ckp_cl.h"
#include "ckp_kernels_embedded.h"
#include "tuning.h"

typedef struct cl_env {
    cl_platform_id platform;
    cl_device_id device;
    cl_device_type type;
    cl_context ctx;
} cl_env;

static int setup(void **state)
{
    static cl_env e;
    cl_uint n = 0;
    if (clGetPlatformIDs(1, &e.platform, &n) != CL_SUCCESS || n == 0) return -1;
    if (clGetDeviceIDs(e.platform, CL_DEVICE_TYPE_ALL, 1, &e.device, &n) != CL_SUCCESS || n == 0)
        return -1;
    if (clGetDeviceInfo(e.device, CL_DEVICE_TYPE, sizeof e.type, &e.type, NULL) != CL_SUCCESS)
        return -1;
    cl_int err;
    e.ctx = clCreateContext(NULL, 1, &e.device, NULL, NULL, &err);
    if (err != CL_SUCCESS) return -1;
    *state = &e;
    return 0;
}

static int teardown(void **state)
{
    cl_env *e = (cl_env *)*state;
    if (e) clReleaseContext(e->ctx);
    return 0;
}

/* Builds prologue (+ file when file_index > 0) with `row`'s macros and -Werror; fails the test
 * on a build error or a warning in the log. */
static void build_clean(const cl_env *e, size_t file_index, const ckp__tuning *row)
{
    char tune[512], opts[1024];
    assert_true(ckp__tuning_build_options(row, tune, sizeof tune) > 0);
    snprintf(opts, sizeof opts, "-cl-std=CL1.2 -Werror %s %s",
             e->type & CL_DEVICE_TYPE_GPU ? "-DCKP_DEVICE_GPU=1" : "-DCKP_DEVICE_CPU=1", tune);
    const char *srcs[2] = {(const char *)ckp__kernel_sources[0].bytes,
                           (const char *)ckp__kernel_sources[file_index].bytes};
    const size_t lens[2] = {ckp__kernel_sources[0].size, ckp__kernel_sources[file_index].size};
    cl_int err;
    cl_program prog = clCreateProgramWithSource(e->ctx, file_index ? 2 : 1, srcs, lens, &err);
    assert_int_equal(err, CL_SUCCESS);
    const cl_int built = clBuildProgram(prog, 1, &e->device, opts, NULL, NULL);
    size_t len = 0;
    assert_int_equal(clGetProgramBuildInfo(prog, e->device, CL_PROGRAM_BUILD_LOG, 0, NULL, &len),
                     CL_SUCCESS);
    char *log = (char *)calloc(len + 1, 1);
    assert_non_null(log);
    assert_int_equal(clGetProgramBuildInfo(prog, e->device, CL_PROGRAM_BUILD_LOG, len, log, NULL),
                     CL_SUCCESS);
    clReleaseProgram(prog);
    const int warned = strstr(log, "warning") != NULL;
    if (built != CL_SUCCESS || warned) {
        print_message("%s, row %s, options '%s': build %d, log:\n%s\n",
                      ckp__kernel_sources[file_index].name, row->profile, opts, (int)built, log);
        free(log);
        fail_msg("%s does not build warning-free with the %s row",
                 ckp__kernel_sources[file_index].name, row->profile);
    }
    free(log);
}

static void test_every_file_every_row(void **state)
{
    const cl_env *e = (const cl_env *)*state;
    const ckp__tuning *rows[] = {ckp__tuning_for_device(CL_DEVICE_TYPE_CPU, 16),
                                 ckp__tuning_for_device(CL_DEVICE_TYPE_CPU, 8),
                                 ckp__tuning_for_device(CL_DEVICE_TYPE_GPU, 16)};
    assert_true(ckp__kernel_source_count >= 2);
    assert_string_equal(ckp__kernel_sources[0].name, "ckp_common.cl");
    for (size_t r = 0; r < sizeof rows / sizeof rows[0]; ++r)
        for (size_t f = 0; f < ckp__kernel_source_count; ++f) {
            print_message("%-14s %-10s\n", ckp__kernel_sources[f].name, rows[r]->profile);
            build_clean(e, f, rows[r]);
        }
}

int main(void)
{
    const struct CMUnitTest tests[] = {cmocka_unit_test(test_every_file_every_row)};
    return cmocka_run_group_tests(tests, setup, teardown);
}
