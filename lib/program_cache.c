/*
 * program_cache.c — compiled program binaries kept in a directory the caller names
 * (ckp_context_params.program_cache_dir), so that a new process on the same device skips the
 * OpenCL C compile (and, where the driver's binary carries them, the per-kernel code generation
 * of the first forward pass).
 *
 * One file per (library, kernel sources as built, build options, platform, device, driver):
 * DIR/ckp-program-<FNV-1a 64 of the key, hex>.bin. The key text itself is stored in the file
 * and compared in full, so a hash collision or a renamed file is a miss, never a wrong program.
 *
 * File layout (host byte order; the file is only ever read by the machine that wrote it):
 *   0  char[8] "CKPPROG1"
 *   8  u32     format version (1)
 *  12  u32     0 (reserved)
 *  16  u32     key length K (1..65536)
 *  20  u32     0
 *  24  u64     binary length L (1..CKP__PROGRAM_CACHE_MAX)
 *  32  K bytes key, L bytes binary
 *  end u32     CRC-32C of every byte before it
 *
 * A binary is code the driver runs, so the cache is trusted only as far as its directory: a
 * file is read only when it is a regular file owned by the process's effective user and not
 * writable by group or others. Anything wrong with an entry (missing, foreign, truncated, bad
 * CRC, other key, or a driver that refuses the binary) is a miss: the program is built from
 * source and the entry rewritten. Writes go to a new temporary file renamed over the entry;
 * nothing else in the directory is opened, changed or removed.
 */
#define _POSIX_C_SOURCE 200809L
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "ckp_cl.h"

#define CACHE_MAGIC "CKPPROG1"
#define CACHE_VERSION 1u
#define CACHE_HEADER 32u
#define CACHE_MAX_KEY 65536u
#define FNV_BASIS 1469598103934665603ull
/* the largest entry read back: PoCL's binaries of this program are a few MiB */
#define CKP__PROGRAM_CACHE_MAX ((uint64_t)1 << 30)

static uint64_t fnv1a64(uint64_t h, const char *s, size_t n)
{
    for (size_t i = 0; i < n; ++i) {
        h ^= (uint8_t)s[i];
        h *= 1099511628211ull;
    }
    return h;
}

static void info_string(cl_device_id d, cl_platform_id p, cl_uint what, int is_platform, char *buf,
                        size_t cap)
{
    buf[0] = '\0';
    cl_int err = is_platform ? clGetPlatformInfo(p, (cl_platform_info)what, cap - 1, buf, NULL)
                             : clGetDeviceInfo(d, (cl_device_info)what, cap - 1, buf, NULL);
    if (err != CL_SUCCESS) buf[0] = '\0';
    buf[cap - 1] = '\0';
}

ckp_status ckp__program_cache_init(ckp_context *ctx, const char *dir, const char *options,
                                   const char *const *srcs, const size_t *lens, size_t ns)
{
    /* the sources as built: the embedded ones, or kernel_dir's files (kernel development) */
    uint64_t src_hash = FNV_BASIS;
    for (size_t i = 0; i < ns; ++i)
        src_hash = fnv1a64(src_hash, srcs[i], lens[i]);
    struct stat sb;
    if (stat(dir, &sb) != 0)
        return ckp__fail(CKP_E_IO, "program_cache_dir '%s': %s", dir, strerror(errno));
    if (!S_ISDIR(sb.st_mode))
        return ckp__fail(CKP_E_IO, "program_cache_dir '%s' is not a directory", dir);
    char pver[256], dver[256], drv[256];
    info_string(NULL, ctx->platform, CL_PLATFORM_VERSION, 1, pver, sizeof pver);
    info_string(ctx->device, NULL, CL_DEVICE_VERSION, 0, dver, sizeof dver);
    info_string(ctx->device, NULL, CL_DRIVER_VERSION, 0, drv, sizeof drv);
    const char *fmt = "checkerpose program cache %u\nlibrary %s\nsources %016llx\noptions %s\n"
                      "platform %s | %s\ndevice %s | %s | driver %s\n";
    const int n =
        snprintf(NULL, 0, fmt, CACHE_VERSION, ckp_version_string(), (unsigned long long)src_hash,
                 options, ctx->platform_name, pver, ctx->device_name, dver, drv);
    if (n <= 0 || (unsigned)n >= CACHE_MAX_KEY)
        return ckp__fail(CKP_E_INVALID_ARG, "program cache key too long (%d bytes)", n);
    ctx->cache_key = (char *)ckp__malloc((size_t)n + 1);
    const size_t path_cap = strlen(dir) + 40;
    ctx->cache_path = (char *)ckp__malloc(path_cap);
    if (!ctx->cache_key || !ctx->cache_path) return ckp__fail(CKP_E_NOMEM, "out of memory");
    snprintf(ctx->cache_key, (size_t)n + 1, fmt, CACHE_VERSION, ckp_version_string(),
             (unsigned long long)src_hash, options, ctx->platform_name, pver, ctx->device_name,
             dver, drv);
    ctx->cache_key_len = (size_t)n;
    const size_t dl = strlen(dir);
    snprintf(ctx->cache_path, path_cap, "%s%sckp-program-%016llx.bin", dir,
             dl && dir[dl - 1] == '/' ? "" : "/",
             (unsigned long long)fnv1a64(FNV_BASIS, ctx->cache_key, ctx->cache_key_len));
    return CKP_OK;
}

static uint32_t rd32(const uint8_t *p)
{
    uint32_t v;
    memcpy(&v, p, 4);
    return v;
}

/* Reads and checks the entry: CKP_OK with the binary (a pointer into *file, which the caller
 * frees) or a status with the reason as the error message. */
static ckp_status read_entry(const ckp_context *ctx, uint8_t **file, const uint8_t **bin,
                             size_t *bin_len)
{
    *file = NULL;
    int fd;
    uint64_t size;
    ckp_status st = ckp__open_input(ctx->cache_path, CKP__PROGRAM_CACHE_MAX + CACHE_MAX_KEY + 64,
                                    "the program cache's 1 GiB limit", &fd, &size);
    if (st != CKP_OK) return st;
    struct stat sb;
    if (fstat(fd, &sb) != 0 || sb.st_uid != geteuid() || (sb.st_mode & 022)) {
        close(fd);
        return ckp__fail(CKP_E_IO,
                         "'%s' is not owned by this user or is writable by others: not trusted",
                         ctx->cache_path);
    }
    size_t n = 0;
    st = ckp__read_fd(fd, size, ctx->cache_path, file, &n); /* closes fd */
    if (st != CKP_OK) return st;
    const uint8_t *b = *file;
    uint64_t bl = 0;
    if (n >= CACHE_HEADER) memcpy(&bl, b + 24, 8);
    const uint32_t kl = n >= CACHE_HEADER ? rd32(b + 16) : 0;
    if (n < CACHE_HEADER + 4 || memcmp(b, CACHE_MAGIC, 8) != 0 || rd32(b + 8) != CACHE_VERSION)
        return ckp__fail(CKP_E_FORMAT, "'%s' is not a checkerpose program cache entry",
                         ctx->cache_path);
    if (kl == 0 || kl > CACHE_MAX_KEY || bl == 0 || bl > CKP__PROGRAM_CACHE_MAX ||
        (uint64_t)n != CACHE_HEADER + (uint64_t)kl + bl + 4 || rd32(b + 12) != 0 ||
        rd32(b + 20) != 0)
        return ckp__fail(CKP_E_FORMAT, "'%s': sizes do not match the file (%zu bytes)",
                         ctx->cache_path, n);
    if (ckp_crc32c(0, b, n - 4) != rd32(b + n - 4))
        return ckp__fail(CKP_E_FORMAT, "'%s': CRC mismatch", ctx->cache_path);
    if (kl != ctx->cache_key_len || memcmp(b + CACHE_HEADER, ctx->cache_key, kl) != 0)
        return ckp__fail(CKP_E_FORMAT, "'%s' was written for another build or device",
                         ctx->cache_path);
    *bin = b + CACHE_HEADER + kl;
    *bin_len = (size_t)bl;
    return CKP_OK;
}

int ckp__program_cache_load(ckp_context *ctx, const char *options)
{
    uint8_t *file = NULL;
    const uint8_t *bin = NULL;
    size_t bin_len = 0;
    ckp_status st = read_entry(ctx, &file, &bin, &bin_len);
    if (st != CKP_OK) {
        ckp__log(ctx, CKP_LOG_INFO, "program cache miss: %s", ckp_last_error_message());
        ckp__free(file);
        ckp__clear_error();
        return 0;
    }
    cl_int err, bin_status = CL_SUCCESS;
    cl_program prog =
        clCreateProgramWithBinary(ctx->cl, 1, &ctx->device, &bin_len, &bin, &bin_status, &err);
    if (err != CL_SUCCESS) prog = NULL;
    ckp__free(file);
    if (err == CL_SUCCESS && bin_status == CL_SUCCESS)
        err = clBuildProgram(prog, 1, &ctx->device, options, NULL, NULL);
    if (err != CL_SUCCESS || bin_status != CL_SUCCESS) {
        ckp__log(ctx, CKP_LOG_WARN,
                 "program cache entry '%s' refused by the driver (%s): rebuilding", ctx->cache_path,
                 ckp__cl_error_name(err != CL_SUCCESS ? err : bin_status));
        if (prog) clReleaseProgram(prog);
        return 0;
    }
    ctx->program = prog;
    ctx->program_from_cache = 1;
    atomic_store(&ctx->cache_done, 1);
    ckp__log(ctx, CKP_LOG_INFO, "program loaded from the cache: %s", ctx->cache_path);
    return 1;
}

static ckp_status write_entry(const ckp_context *ctx, const uint8_t *bin, size_t bin_len)
{
    uint8_t head[CACHE_HEADER] = {0};
    const uint32_t v = CACHE_VERSION, kl = (uint32_t)ctx->cache_key_len;
    const uint64_t bl = bin_len;
    memcpy(head, CACHE_MAGIC, 8);
    memcpy(head + 8, &v, 4);
    memcpy(head + 16, &kl, 4);
    memcpy(head + 24, &bl, 8);
    uint32_t crc = ckp_crc32c(0, head, sizeof head);
    crc = ckp_crc32c(crc, ctx->cache_key, kl);
    crc = ckp_crc32c(crc, bin, bin_len);
    ckp__output o;
    ckp_status st = ckp__output_open(ctx->cache_path, &o);
    if (st != CKP_OK) return st;
    /* private to this user: read_entry refuses an entry others could have written */
    int ok = fchmod(fileno(o.f), 0600) == 0 && fwrite(head, 1, sizeof head, o.f) == sizeof head &&
             fwrite(ctx->cache_key, 1, kl, o.f) == kl && fwrite(bin, 1, bin_len, o.f) == bin_len &&
             fwrite(&crc, 1, 4, o.f) == 4;
    return ckp__output_close(&o, ok);
}

void ckp__program_cache_store(ckp_context *ctx)
{
    /* one writer per context (sessions of several threads may warm up at once). Not at build
     * time: PoCL's binary is taken once and then kept, so a binary taken before the first
     * launches lacks their generated code, and taking it costs PoCL a generic compile of every
     * kernel (about 6 s here) that a context which is never warmed up would pay for nothing. */
    if (!ctx->cache_path || atomic_exchange(&ctx->cache_done, 1)) return;
    size_t bin_len = 0;
    cl_int err =
        clGetProgramInfo(ctx->program, CL_PROGRAM_BINARY_SIZES, sizeof bin_len, &bin_len, NULL);
    if (err != CL_SUCCESS || bin_len == 0 || (uint64_t)bin_len > CKP__PROGRAM_CACHE_MAX) {
        ckp__log(ctx, CKP_LOG_INFO, "program cache: the driver gives no program binary (%s)",
                 err != CL_SUCCESS ? ckp__cl_error_name(err) : "size 0 or over 1 GiB");
        return;
    }
    uint8_t *bin = (uint8_t *)ckp__malloc(bin_len);
    if (!bin) {
        ckp__log(ctx, CKP_LOG_WARN, "program cache: out of memory for a %zu-byte binary", bin_len);
        return;
    }
    err = clGetProgramInfo(ctx->program, CL_PROGRAM_BINARIES, sizeof bin, &bin, NULL);
    ckp_status st = err == CL_SUCCESS ? write_entry(ctx, bin, bin_len)
                                      : ckp__cl_fail(err, "clGetProgramInfo(CL_PROGRAM_BINARIES)");
    if (st != CKP_OK) {
        ckp__log(ctx, CKP_LOG_WARN, "program cache not written: %s", ckp_last_error_message());
        ckp__clear_error();
    } else {
        ckp__log(ctx, CKP_LOG_INFO, "program cache written: %s (%zu bytes)", ctx->cache_path,
                 bin_len);
    }
    ckp__free(bin);
}
