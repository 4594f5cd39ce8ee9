/*
 * context.c — OpenCL platform/device choice, context creation, program build, the kernel
 * launcher, logging.
 *
 * Device choice: with platform_index/device_index = -1 the first GPU of any platform wins,
 * then the first CPU, then any other device kind allowed by the mask. An explicit index
 * selects exactly that platform/device (among the kinds in the mask) or fails with a message
 * listing what exists. The library reads no environment variable: PoCL's own variables
 * (POCL_DEVICES, POCL_CACHE_DIR) are the caller's business.
 */
#define _POSIX_C_SOURCE 200809L
#include <errno.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "ckp_cl.h"
#include "ckp_kernels_embedded.h"

#define MAX_PLATFORMS 16
#define MAX_DEVICES 32

static _Thread_local char *tl_build_log;

const char *ckp_last_build_log(void)
{
    return tl_build_log ? tl_build_log : "";
}

static void set_build_log(const char *s, size_t n)
{
    free(tl_build_log); /* thread-local scratch; plain malloc so it is not fault-injected */
    tl_build_log = (char *)malloc(n + 1);
    if (!tl_build_log) return;
    memcpy(tl_build_log, s, n);
    tl_build_log[n] = '\0';
}

ckp_status ckp__check_batch(const char *who, int32_t nb)
{
    if (nb >= 1 && nb <= CKP_MAX_BATCH) return CKP_OK;
    return ckp__fail(CKP_E_INVALID_ARG, "%s: batch of %d (1..%d)", who, (int)nb, CKP_MAX_BATCH);
}

ckp_status ckp__launch(cl_command_queue q, cl_kernel k, const char *name, const ckp__karg *args,
                       size_t n_args, cl_uint dims, const size_t *items, int32_t wg)
{
    ckp_status st = CKP_OK;
    cl_int err;
    for (size_t i = 0; st == CKP_OK && i < n_args; ++i)
        if ((err = clSetKernelArg(k, (cl_uint)i, args[i].size, args[i].value)) != CL_SUCCESS) {
            char what[48];
            (void)snprintf(what, sizeof what, "clSetKernelArg(arg %zu)", i);
            st = ckp__cl_fail(err, what);
        }
    size_t lx = 0;
    if (st == CKP_OK && wg > 0) st = ckp__tuning_local_size(q, k, items[0], wg, &lx);
    if (st == CKP_OK) {
        size_t gsz[3] = {1, 1, 1}, lsz[3] = {lx, 1, 1};
        for (cl_uint d = 0; d < dims; ++d)
            gsz[d] = items[d];
        if (lx) gsz[0] = (items[0] + lx - 1) / lx * lx;
        if ((err = clEnqueueNDRangeKernel(q, k, dims, NULL, gsz, lx ? lsz : NULL, 0, NULL, NULL)) !=
            CL_SUCCESS)
            st = ckp__cl_fail(err, "clEnqueueNDRangeKernel");
    }
    if (st != CKP_OK) ckp__error_prefix("%s", name);
    return st;
}

void ckp__log(const ckp_context *ctx, ckp_log_level level, const char *fmt, ...)
{
    if (!ctx || !ctx->log_fn || level > ctx->log_level) return;
    char buf[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    ctx->log_fn(ctx->log_user, level, buf);
}

void ckp_context_params_init(ckp_context_params *p)
{
    if (!p) return;
    memset(p, 0, sizeof *p);
    p->struct_size = (uint32_t)sizeof *p;
    p->log_level = CKP_LOG_WARN;
    p->platform_index = -1;
    p->device_index = -1;
    p->device_types = CKP_DEVICE_ANY;
}

static cl_device_type to_cl_type(uint32_t mask)
{
    cl_device_type t = 0;
    if (mask & CKP_DEVICE_GPU) t |= CL_DEVICE_TYPE_GPU;
    if (mask & CKP_DEVICE_CPU) t |= CL_DEVICE_TYPE_CPU;
    if (mask & CKP_DEVICE_ACCELERATOR) t |= CL_DEVICE_TYPE_ACCELERATOR;
    return t;
}

static void platform_list(cl_platform_id *plats, cl_uint np, char *buf, size_t cap)
{
    size_t o = 0;
    buf[0] = '\0';
    for (cl_uint i = 0; i < np && o + 1 < cap; ++i) {
        char name[128] = "?";
        clGetPlatformInfo(plats[i], CL_PLATFORM_NAME, sizeof name - 1, name, NULL);
        cl_uint nd = 0;
        clGetDeviceIDs(plats[i], CL_DEVICE_TYPE_ALL, 0, NULL, &nd);
        int w = snprintf(buf + o, cap - o, "%s[%u] '%s' (%u device%s)", i ? ", " : "", i, name, nd,
                         nd == 1 ? "" : "s");
        if (w < 0) break;
        o += (size_t)w;
    }
}

/* What the kernels need of a device: OpenCL C 1.2 or later (CL_DEVICE_OPENCL_C_VERSION) and an
 * online compiler (the program is built from source). Returns CKP_OK, CKP_E_UNSUPPORTED with the
 * reason in `why` (no error set), or the status of a failed query (error set). */
static ckp_status device_support(cl_device_id d, char *why, size_t cap)
{
    char cver[128] = "", name[128] = "?";
    cl_int err = clGetDeviceInfo(d, CL_DEVICE_OPENCL_C_VERSION, sizeof cver - 1, cver, NULL);
    if (err != CL_SUCCESS) return ckp__cl_fail(err, "clGetDeviceInfo(CL_DEVICE_OPENCL_C_VERSION)");
    cl_bool compiler = CL_FALSE;
    err = clGetDeviceInfo(d, CL_DEVICE_COMPILER_AVAILABLE, sizeof compiler, &compiler, NULL);
    if (err != CL_SUCCESS)
        return ckp__cl_fail(err, "clGetDeviceInfo(CL_DEVICE_COMPILER_AVAILABLE)");
    clGetDeviceInfo(d, CL_DEVICE_NAME, sizeof name - 1, name, NULL);
    int major = 0, minor = 0;
    cver[sizeof cver - 1] = '\0';
    if (sscanf(cver, "OpenCL C %d.%d", &major, &minor) != 2 || major < 1 ||
        (major == 1 && minor < 2)) {
        snprintf(
            why, cap,
            "device '%s' reports OpenCL C version '%s'; checkerpose needs OpenCL C 1.2 or later",
            name, cver);
        return CKP_E_UNSUPPORTED;
    }
    if (!compiler) {
        snprintf(why, cap,
                 "device '%s' has no OpenCL C compiler (CL_DEVICE_COMPILER_AVAILABLE is false); "
                 "checkerpose builds its kernels from source",
                 name);
        return CKP_E_UNSUPPORTED;
    }
    return CKP_OK;
}

static ckp_status choose_device(const ckp_context_params *p, cl_platform_id *out_plat,
                                cl_device_id *out_dev)
{
    cl_platform_id plats[MAX_PLATFORMS];
    cl_uint np = 0;
    cl_int err = clGetPlatformIDs(MAX_PLATFORMS, plats, &np);
    if (err == -1001 || (err == CL_SUCCESS && np == 0)) {
        ckp__set_cl_error(err);
        return ckp__fail(CKP_E_CL_NO_PLATFORM, "no OpenCL platform (ICD) found");
    }
    if (err != CL_SUCCESS) return ckp__cl_fail(err, "clGetPlatformIDs");
    if (np > MAX_PLATFORMS) np = MAX_PLATFORMS;
    char seen[1024];
    platform_list(plats, np, seen, sizeof seen);
    const cl_device_type mask = to_cl_type(p->device_types);
    char first_unsupported[400] = "";

    if (p->platform_index >= 0 && (cl_uint)p->platform_index >= np)
        return ckp__fail(CKP_E_CL_NO_DEVICE, "platform index %d does not exist; platforms: %s",
                         p->platform_index, seen);

    /* Preference rounds: GPU, CPU, then anything in the mask. */
    const cl_device_type rounds[3] = {CL_DEVICE_TYPE_GPU, CL_DEVICE_TYPE_CPU,
                                      CL_DEVICE_TYPE_ACCELERATOR | CL_DEVICE_TYPE_DEFAULT};
    for (int r = 0; r < 3; ++r) {
        cl_device_type want = (p->device_index >= 0) ? mask : (rounds[r] & mask);
        if (!want) continue;
        for (cl_uint pi = 0; pi < np; ++pi) {
            if (p->platform_index >= 0 && pi != (cl_uint)p->platform_index) continue;
            cl_device_id devs[MAX_DEVICES];
            cl_uint nd = 0;
            err = clGetDeviceIDs(plats[pi], want, MAX_DEVICES, devs, &nd);
            if (err == CL_DEVICE_NOT_FOUND) continue;
            if (err != CL_SUCCESS) return ckp__cl_fail(err, "clGetDeviceIDs");
            if (nd == 0) continue;
            if (nd > MAX_DEVICES) nd = MAX_DEVICES;
            if (p->device_index >= 0) {
                if ((cl_uint)p->device_index >= nd) continue;
                /* an explicit choice is kept: context_init refuses it if unsupported */
                *out_plat = plats[pi];
                *out_dev = devs[p->device_index];
                return CKP_OK;
            }
            /* automatic: the first device of this kind the kernels can run on */
            for (cl_uint di = 0; di < nd; ++di) {
                char why[400];
                ckp_status st = device_support(devs[di], why, sizeof why);
                if (st == CKP_E_UNSUPPORTED) {
                    if (!first_unsupported[0])
                        snprintf(first_unsupported, sizeof first_unsupported, "%s", why);
                    continue;
                }
                if (st != CKP_OK) return st;
                *out_plat = plats[pi];
                *out_dev = devs[di];
                return CKP_OK;
            }
        }
        if (p->device_index >= 0) break;
    }
    if (first_unsupported[0])
        return ckp__fail(CKP_E_UNSUPPORTED,
                         "no supported OpenCL device (platform %d, device %d, kinds 0x%x): %s",
                         p->platform_index, p->device_index, p->device_types, first_unsupported);
    ckp__set_cl_error(CL_DEVICE_NOT_FOUND);
    return ckp__fail(CKP_E_CL_NO_DEVICE,
                     "no OpenCL device matches (platform %d, device %d, kinds 0x%x); platforms: %s",
                     p->platform_index, p->device_index, p->device_types, seen);
}

/* Reads `name` from `dir` into a malloc'ed NUL-terminated buffer. */
static ckp_status read_kernel_file(const char *dir, const char *name, char **out, size_t *len)
{
    char path[4096];
    *out = NULL;
    if ((size_t)snprintf(path, sizeof path, "%s/%s", dir, name) >= sizeof path)
        return ckp__fail(CKP_E_INVALID_ARG, "kernel_dir path too long");
    FILE *f = fopen(path, "rb");
    if (!f) return ckp__fail(CKP_E_IO, "cannot open kernel source '%s': %s", path, strerror(errno));
    char *buf = NULL;
    size_t n = 0, cap = 0;
    for (;;) {
        if (n + 4096 + 1 > cap) {
            size_t ncap = cap ? cap * 2 : 65536;
            if (ncap > (64u << 20)) {
                fclose(f);
                ckp__free(buf);
                return ckp__fail(CKP_E_LIMIT, "kernel source '%s' is larger than 64 MiB", path);
            }
            char *nb = (char *)ckp__malloc(ncap);
            if (!nb) {
                fclose(f);
                ckp__free(buf);
                return ckp__fail(CKP_E_NOMEM, "out of memory reading '%s'", path);
            }
            if (n) memcpy(nb, buf, n);
            ckp__free(buf);
            buf = nb;
            cap = ncap;
        }
        size_t r = fread(buf + n, 1, 4096, f);
        n += r;
        if (r < 4096) break;
    }
    int bad = ferror(f);
    fclose(f);
    if (bad) {
        ckp__free(buf);
        return ckp__fail(CKP_E_IO, "read error in '%s'", path);
    }
    buf[n] = '\0';
    *out = buf;
    *len = n;
    return CKP_OK;
}

/* Builds the program: the sources in kernels/CMakeLists.txt order, one clCreateProgramWithSource.
 * Build options, in order: -cl-std, fast math (flag), the device class, the tuning row of the
 * device class as -D values (lib/tuning.c), then the caller's extra_build_options, so that the
 * caller's -D wins; the host follows the caller's tuning values too (ctx->tuning). */
static ckp_status build_program(ckp_context *ctx, const ckp_context_params *p)
{
    const size_t ns = ckp__kernel_source_count;
    const char *srcs[64];
    size_t lens[64];
    char *owned[64] = {0};
    ckp_status st = CKP_OK;
    if (ns > 64) return ckp__fail(CKP_E_INTERNAL, "too many kernel sources");
    char unparsed[64] = "";
    ctx->tuning = *ckp__tuning_for_device(ctx->device_type, ctx->native_float_width);
    st = ckp__tuning_apply_options(&ctx->tuning, p->extra_build_options, unparsed, sizeof unparsed);
    if (st != CKP_OK) return st;
    if (ctx->flags & CKP_CTX_DIRECT_CONV) ctx->tuning.wino = 0;
    char tune[512];
    if (ckp__tuning_build_options(&ctx->tuning, tune, sizeof tune) < 0)
        return ckp__fail(CKP_E_INTERNAL, "tuning options do not fit");
    for (size_t i = 0; i < ns; ++i) {
        if (p->kernel_dir) {
            st = read_kernel_file(p->kernel_dir, ckp__kernel_sources[i].name, &owned[i], &lens[i]);
            if (st != CKP_OK) goto done;
            srcs[i] = owned[i];
        } else {
            srcs[i] = (const char *)ckp__kernel_sources[i].bytes;
            lens[i] = ckp__kernel_sources[i].size;
        }
    }
    char opts[4096];
    int w = snprintf(
        opts, sizeof opts, "-cl-std=CL1.2%s%s %s%s%s",
        (ctx->flags & CKP_CTX_FAST_MATH) ? " -cl-mad-enable -cl-fast-relaxed-math" : "",
        ctx->device_type & CL_DEVICE_TYPE_GPU ? " -DCKP_DEVICE_GPU=1" : " -DCKP_DEVICE_CPU=1", tune,
        p->extra_build_options ? " " : "", p->extra_build_options ? p->extra_build_options : "");
    if (w < 0 || (size_t)w >= sizeof opts) {
        st = ckp__fail(CKP_E_INVALID_ARG, "extra_build_options is too long (%zu bytes)",
                       p->extra_build_options ? strlen(p->extra_build_options) : (size_t)0);
        goto done;
    }
    if (p->program_cache_dir) {
        st = ckp__program_cache_init(ctx, p->program_cache_dir, opts, srcs, lens, ns);
        if (st != CKP_OK) goto done;
        /* (a tuning value the host cannot mirror is refused after a build from source) */
        if (!unparsed[0] && ckp__program_cache_load(ctx, opts)) goto done;
    }
    cl_int err;
    ctx->program = clCreateProgramWithSource(ctx->cl, (cl_uint)ns, srcs, lens, &err);
    if (err != CL_SUCCESS) {
        ctx->program = NULL;
        st = ckp__cl_fail(err, "clCreateProgramWithSource");
        goto done;
    }
    ckp__log(ctx, CKP_LOG_INFO, "building kernels (sources sha256 %s, tuning '%s') with '%s'",
             ckp__kernel_sources_sha256, ctx->tuning.profile, opts);
    err = clBuildProgram(ctx->program, 1, &ctx->device, opts, NULL, NULL);
    size_t log_len = 0;
    clGetProgramBuildInfo(ctx->program, ctx->device, CL_PROGRAM_BUILD_LOG, 0, NULL, &log_len);
    char *log = log_len ? (char *)malloc(log_len + 1) : NULL;
    if (log) {
        if (clGetProgramBuildInfo(ctx->program, ctx->device, CL_PROGRAM_BUILD_LOG, log_len, log,
                                  NULL) != CL_SUCCESS)
            log_len = 0;
        log[log_len] = '\0';
        set_build_log(log, strlen(log));
    } else {
        set_build_log("", 0);
    }
    if (err != CL_SUCCESS) {
        ckp__set_cl_error(err);
        ckp__log(ctx, CKP_LOG_ERROR, "kernel build failed:\n%s", ckp_last_build_log());
        char first[200] = "";
        const char *bl = ckp_last_build_log();
        size_t k = 0;
        while (bl[k] && bl[k] != '\n' && k < sizeof first - 1) {
            first[k] = bl[k];
            ++k;
        }
        first[k] = '\0';
        st = ckp__fail(
            CKP_E_CL_BUILD,
            "clBuildProgram failed: %s (%d); first log line: %s (full log: ckp_last_build_log())",
            ckp__cl_error_name(err), (int)err, first);
    } else if (unparsed[0]) {
        /* the compiler took a tuning value the host cannot mirror (packing, global sizes) */
        st = ckp__fail(CKP_E_INVALID_ARG,
                       "extra_build_options: %s must be a decimal integer (the host mirrors it)",
                       unparsed);
    } else if (ckp_last_build_log()[strspn(ckp_last_build_log(), " \t\r\n")]) {
        /* a successful build with diagnostics (e.g. from extra_build_options): the log callback
         * gets them; the library never writes them anywhere itself */
        ckp__log(ctx, CKP_LOG_WARN, "kernel build log:\n%s", ckp_last_build_log());
    }
    free(log);
done:
    for (size_t i = 0; i < ns; ++i)
        ckp__free(owned[i]);
    return st;
}

static ckp_status query_device(ckp_context *ctx)
{
    cl_int err = clGetDeviceInfo(ctx->device, CL_DEVICE_TYPE, sizeof ctx->device_type,
                                 &ctx->device_type, NULL);
    if (err != CL_SUCCESS) return ckp__cl_fail(err, "clGetDeviceInfo(CL_DEVICE_TYPE)");
    err = clGetDeviceInfo(ctx->device, CL_DEVICE_MAX_MEM_ALLOC_SIZE, sizeof ctx->max_alloc,
                          &ctx->max_alloc, NULL);
    if (err != CL_SUCCESS)
        return ckp__cl_fail(err, "clGetDeviceInfo(CL_DEVICE_MAX_MEM_ALLOC_SIZE)");
    cl_uint align_bits = 0;
    err = clGetDeviceInfo(ctx->device, CL_DEVICE_MEM_BASE_ADDR_ALIGN, sizeof align_bits,
                          &align_bits, NULL);
    if (err != CL_SUCCESS)
        return ckp__cl_fail(err, "clGetDeviceInfo(CL_DEVICE_MEM_BASE_ADDR_ALIGN)");
    /* bits -> bytes; at least 64 (a float16 vector, the widest load of the kernels) */
    ctx->base_align = align_bits / 8 > 64 ? align_bits / 8 : 64;
    err = clGetDeviceInfo(ctx->device, CL_DEVICE_GLOBAL_MEM_SIZE, sizeof ctx->global_mem,
                          &ctx->global_mem, NULL);
    if (err != CL_SUCCESS) return ckp__cl_fail(err, "clGetDeviceInfo(CL_DEVICE_GLOBAL_MEM_SIZE)");
    err = clGetDeviceInfo(ctx->device, CL_DEVICE_NATIVE_VECTOR_WIDTH_FLOAT,
                          sizeof ctx->native_float_width, &ctx->native_float_width, NULL);
    if (err != CL_SUCCESS)
        return ckp__cl_fail(err, "clGetDeviceInfo(CL_DEVICE_NATIVE_VECTOR_WIDTH_FLOAT)");
    clGetPlatformInfo(ctx->platform, CL_PLATFORM_NAME, sizeof ctx->platform_name - 1,
                      ctx->platform_name, NULL);
    clGetDeviceInfo(ctx->device, CL_DEVICE_NAME, sizeof ctx->device_name - 1, ctx->device_name,
                    NULL);
    char why[400];
    ckp_status st = device_support(ctx->device, why, sizeof why);
    if (st == CKP_E_UNSUPPORTED) return ckp__fail(st, "%s", why);
    return st;
}

static ckp_status check_params(const ckp_context_params *p)
{
    if (p->struct_size != sizeof *p)
        return ckp__fail(
            CKP_E_INVALID_ARG,
            "ckp_context_params.struct_size is %u, expected %zu (call ckp_context_params_init)",
            p->struct_size, sizeof *p);
    if ((p->device_types & CKP_DEVICE_ANY) == 0 || (p->device_types & ~CKP_DEVICE_ANY))
        return ckp__fail(CKP_E_INVALID_ARG,
                         "device_types 0x%x is not a non-empty CKP_DEVICE_* mask", p->device_types);
    if (p->flags &
        ~(CKP_CTX_FAST_MATH | CKP_CTX_PROFILING | CKP_CTX_NO_ACTIVATION_PLAN | CKP_CTX_DIRECT_CONV))
        return ckp__fail(CKP_E_INVALID_ARG, "unknown context flags 0x%x", p->flags);
    if (p->platform_index < -1 || p->device_index < -1)
        return ckp__fail(CKP_E_INVALID_ARG,
                         "platform_index/device_index must be -1 (automatic) or >= 0");
    if ((unsigned)p->log_level > CKP_LOG_DEBUG)
        return ckp__fail(CKP_E_INVALID_ARG, "log_level out of range");
    if (p->program_cache_dir && (!p->program_cache_dir[0] || strlen(p->program_cache_dir) > 4000))
        return ckp__fail(CKP_E_INVALID_ARG, "program_cache_dir is empty or over 4000 bytes");
    return CKP_OK;
}

static ckp_status context_init(ckp_context *ctx, const ckp_context_params *p)
{
    ctx->log_fn = p->log_fn;
    ctx->log_user = p->log_user;
    ctx->log_level = p->log_level;
    ctx->flags = p->flags;
    ckp_status st = query_device(ctx);
    if (st != CKP_OK) return st;
    ckp__log(ctx, CKP_LOG_INFO, "device: %s / %s", ctx->platform_name, ctx->device_name);
    return build_program(ctx, p);
}

/* Shared start of both create functions: defaults for a NULL `*p`, parameter checks, and the
 * zeroed handle. */
static ckp_status new_context(const ckp_context_params **p, ckp_context_params *defaults,
                              ckp_context **ctx)
{
    if (!*p) {
        ckp_context_params_init(defaults);
        *p = defaults;
    }
    ckp_status st = check_params(*p);
    if (st != CKP_OK) return st;
    *ctx = (ckp_context *)ckp__calloc(1, sizeof **ctx);
    if (!*ctx) return ckp__fail(CKP_E_NOMEM, "out of memory");
    return CKP_OK;
}

ckp_status ckp_context_create(const ckp_context_params *p, ckp_context **out)
{
    ckp_context_params defaults;
    if (out) *out = NULL;
    ckp__clear_error();
    if (!out) return ckp__fail(CKP_E_INVALID_ARG, "ckp_context_create: NULL out");
    ckp_context *ctx = NULL;
    ckp_status st = new_context(&p, &defaults, &ctx);
    if (st != CKP_OK) return st;
    ctx->owns_cl = 1;
    st = choose_device(p, &ctx->platform, &ctx->device);
    if (st == CKP_OK) {
        cl_int err;
        cl_context_properties props[] = {CL_CONTEXT_PLATFORM, (cl_context_properties)ctx->platform,
                                         0};
        ctx->cl = clCreateContext(props, 1, &ctx->device, NULL, NULL, &err);
        if (err != CL_SUCCESS) {
            ctx->cl = NULL;
            st = ckp__cl_fail(err, "clCreateContext");
        }
    }
    if (st == CKP_OK) st = context_init(ctx, p);
    if (st != CKP_OK) {
        ckp_context_free(ctx);
        return st;
    }
    *out = ctx;
    return CKP_OK;
}

ckp_status ckp_context_create_from_cl(const ckp_context_params *p, cl_context c, cl_device_id d,
                                      ckp_context **out)
{
    ckp_context_params defaults;
    if (out) *out = NULL;
    ckp__clear_error();
    if (!out || !c || !d)
        return ckp__fail(CKP_E_INVALID_ARG, "ckp_context_create_from_cl: NULL argument");
    ckp_context *ctx = NULL;
    ckp_status st = new_context(&p, &defaults, &ctx);
    if (st != CKP_OK) return st;
    cl_int err = clGetDeviceInfo(d, CL_DEVICE_PLATFORM, sizeof ctx->platform, &ctx->platform, NULL);
    if (err != CL_SUCCESS) {
        ckp__free(ctx);
        return ckp__cl_fail(err, "clGetDeviceInfo(CL_DEVICE_PLATFORM)");
    }
    err = clRetainContext(c);
    if (err != CL_SUCCESS) {
        ckp__free(ctx);
        return ckp__cl_fail(err, "clRetainContext");
    }
    ctx->cl = c;
    ctx->device = d;
    ctx->owns_cl = 0;
    st = context_init(ctx, p);
    if (st != CKP_OK) {
        ckp_context_free(ctx);
        return st;
    }
    *out = ctx;
    return CKP_OK;
}

void ckp_context_free(ckp_context *ctx)
{
    if (!ctx) return;
    if (ctx->program) clReleaseProgram(ctx->program);
    if (ctx->cl) clReleaseContext(ctx->cl); /* adopted contexts were retained: release ours */
    ckp__free(ctx->cache_path);
    ckp__free(ctx->cache_key);
    ckp__free(ctx);
}

const char *ckp_context_tuning_row(const ckp_context *ctx)
{
    return ctx && ctx->tuning.profile ? ctx->tuning.profile : "";
}

int32_t ckp_context_program_from_cache(const ckp_context *ctx)
{
    return ctx ? ctx->program_from_cache : 0;
}

ckp_status ckp_context_device_name(const ckp_context *ctx, char *buf, size_t cap)
{
    if (!ctx || !buf || cap == 0)
        return ckp__fail(CKP_E_INVALID_ARG, "ckp_context_device_name: bad argument");
    snprintf(buf, cap, "%s / %s", ctx->platform_name, ctx->device_name);
    return CKP_OK;
}
