/*
 * ckp_cl.h — private OpenCL helpers: the context struct, the kernel launcher and logging.
 */
#ifndef CKP_CL_H
#define CKP_CL_H

#ifndef CL_TARGET_OPENCL_VERSION
#define CL_TARGET_OPENCL_VERSION 120
#endif
#include <CL/cl.h>
#include <stdatomic.h>

#include "ckp_internal.h"
#include "checkerpose/checkerpose_cl.h"
#include "tuning.h" /* ckp__tuning, the per-device-class tuning row */

struct ckp_context {
    cl_platform_id platform;
    cl_device_id device;
    cl_context cl;
    cl_program program;
    int owns_cl; /* 0 when adopted from the caller */
    ckp_log_fn log_fn;
    void *log_user;
    ckp_log_level log_level;
    uint32_t flags;
    cl_device_type device_type;
    cl_uint native_float_width; /* CL_DEVICE_NATIVE_VECTOR_WIDTH_FLOAT (picks the CPU tuning row) */
    ckp__tuning tuning; /* the row the program was built with (tuning.h), overrides applied */
    cl_ulong max_alloc;
    size_t base_align; /* CL_DEVICE_MEM_BASE_ADDR_ALIGN in bytes (sub-buffer origins) */
    cl_ulong global_mem;
    char platform_name[128];
    char device_name[128];
    /* program cache (program_cache.c): NULL paths when the caller named no directory */
    char *cache_path, *cache_key;
    size_t cache_key_len;
    int program_from_cache; /* the program was made from a cache entry */
    atomic_int cache_done;  /* the entry was loaded or written: nothing more to store */
};

/* One kernel argument, as clSetKernelArg takes it: its size and address. */
typedef struct ckp__karg {
    size_t size;
    const void *value;
} ckp__karg;
/* The argument held in the lvalue v (a cl_mem, cl_int / int32_t or cl_float object). */
#define CKP__KARG(v)                                                                               \
    {                                                                                              \
        sizeof(v), &(v)                                                                            \
    }
/* The number of entries of an array (of arguments, of sizes). */
#define CKP__COUNT(a) (sizeof(a) / sizeof((a)[0]))

/* The one kernel launch of the library: sets args[0..n_args) as the arguments 0.. of `k` (a
 * kernel object not shared between threads, named `name` in messages), then enqueues one
 * `dims`-dimensional launch of items[0..dims) work-items on `q` and does not wait. Local size:
 * with wg > 0, (lx, 1, 1) with lx = ckp__tuning_local_size(q, k, items[0], wg), and the global
 * size along dim 0 rounded up to a multiple of lx (the kernels return past their range); with
 * wg == 0, the runtime's choice (a NULL local size, global = items). Errors via ckp__cl_fail,
 * prefixed with the kernel: "ckp_linear_pm: clSetKernelArg(arg 3) failed: CL_INVALID_ARG_SIZE
 * (-51)", likewise clGetKernelWorkGroupInfo and clEnqueueNDRangeKernel. */
ckp_status ckp__launch(cl_command_queue q, cl_kernel k, const char *name, const ckp__karg *args,
                       size_t n_args, cl_uint dims, const size_t *items, int32_t wg);
/* CKP_OK when 1 <= nb <= CKP_MAX_BATCH, else CKP_E_INVALID_ARG naming `who`. */
ckp_status ckp__check_batch(const char *who, int32_t nb);
/* ---- program_cache.c ------------------------------------------------------------------------ */
/* Checks that dir is a directory (IO otherwise) and sets the context's cache key (library, the
 * ns kernel sources as built, build options, platform, device, driver) and entry path. */
ckp_status ckp__program_cache_init(ckp_context *ctx, const char *dir, const char *options,
                                   const char *const *srcs, const size_t *lens, size_t ns);
/* Makes ctx->program from the cache entry and builds it with `options`: 1 on success; 0 on a miss
 * of any kind (logged at INFO, or WARN when the driver refuses the binary; no error set). */
int ckp__program_cache_load(ckp_context *ctx, const char *options);
/* Writes the program's binary to the entry, once per context and only when the program was not
 * loaded from it; called after a warm-up forward pass, when the binary of drivers that keep the
 * generated code of each launched kernel in it (PoCL) is complete. Failures are logged at WARN,
 * never returned. No-op without a cache. */
void ckp__program_cache_store(ckp_context *ctx);

/* Sends a message to the context's log callback if its level passes the filter. */
void ckp__log(const ckp_context *ctx, ckp_log_level level, const char *fmt, ...) CKP__PRINTF(3, 4);

#endif /* CKP_CL_H */
