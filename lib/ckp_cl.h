/*
 * ckp_cl.h — private OpenCL helpers: the context struct and checked-call helpers.
 */
#ifndef CKP_CL_H
#define CKP_CL_H

#ifndef CL_TARGET_OPENCL_VERSION
#define CL_TARGET_OPENCL_VERSION 120
#endif
#include <CL/cl.h>

#include "ckp_internal.h"
#include "checkerpose/checkerpose_cl.h"
#include "tuning.h" /* ckp__tuning, the per-device-class tuning row */

struct ckp_context {
    cl_platform_id platform;
    cl_device_id device;
    cl_context cl;
    cl_program program;
    int owns_cl;           /* 0 when adopted from the caller */
    ckp_log_fn log_fn;
    void *log_user;
    ckp_log_level log_level;
    uint32_t flags;
    cl_device_type device_type;
    cl_uint native_float_width; /* CL_DEVICE_NATIVE_VECTOR_WIDTH_FLOAT (picks the CPU tuning row) */
    ckp__tuning tuning; /* the row the program was built with (tuning.h), overrides applied */
    cl_ulong max_alloc;
    cl_ulong global_mem;
    char platform_name[128];
    char device_name[128];
};

/* Symbolic name of an OpenCL error code ("CL_OUT_OF_RESOURCES"). */
const char *ckp__cl_error_name(cl_int code);
/* Records a failing call: sets the last cl error and a message "what: CL_NAME (code)" and returns
 * the mapped status (CKP_E_NOMEM for CL_OUT_OF_HOST_MEMORY, CKP_E_CL_RESOURCES for
 * CL_OUT_OF_RESOURCES / CL_MEM_OBJECT_ALLOCATION_FAILURE / CL_INVALID_BUFFER_SIZE, CKP_E_CL
 * otherwise). */
ckp_status ckp__cl_fail(cl_int code, const char *what);
/* Sets mems[0..nm) then ints[0..ni) then (if fl) one float as the arguments of k, in that order;
 * a failure is reported by ckp__cl_fail as "clSetKernelArg(name)". */
ckp_status ckp__set_kernel_args(cl_kernel k, const char *name, const cl_mem *mems, size_t nm, const cl_int *ints,
                                size_t ni, const cl_float *fl);
/* Sends a message to the context's log callback if its level passes the filter. */
void ckp__log(const ckp_context *ctx, ckp_log_level level, const char *fmt, ...) CKP__PRINTF(3, 4);

#endif /* CKP_CL_H */
