/*
 * ckp_internal.h — private declarations shared by the library's translation units.
 *
 * Internal non-static functions use the `ckp__` prefix and hidden visibility (the target is
 * built with -fvisibility=hidden). Nothing here is installed.
 */
#ifndef CKP_INTERNAL_H
#define CKP_INTERNAL_H

#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

#include "checkerpose/checkerpose.h"

#if defined(__GNUC__)
#define CKP__PRINTF(f, a) __attribute__((format(printf, f, a)))
#else
#define CKP__PRINTF(f, a)
#endif

/* ---- status.c: thread-local error text, OpenCL error codes ---------------------------------- */

/* Records `s` and a printf-style message as the calling thread's last error; returns `s` so
 * that callers can write `return ckp__fail(CKP_E_FORMAT, "...", ...);`. */
ckp_status ckp__fail(ckp_status s, const char *fmt, ...) CKP__PRINTF(2, 3);
/* Same, with a va_list. */
ckp_status ckp__vfail(ckp_status s, const char *fmt, va_list ap);
/* Prepends "prefix: " to the current last-error text (adds context on the way up). */
void ckp__error_prefix(const char *fmt, ...) CKP__PRINTF(1, 2);
/* Clears the last-error text and the last cl error. */
void ckp__clear_error(void);
/* Records the raw OpenCL code of a failing call. */
void ckp__set_cl_error(int32_t code);
/* Symbolic name of an OpenCL error code (a cl_int: "CL_OUT_OF_RESOURCES"). */
const char *ckp__cl_error_name(int32_t code);
/* Records a failing OpenCL call: sets the last cl error and a message "what failed: CL_NAME (code)"
 * and returns the mapped status (CKP_E_NOMEM for CL_OUT_OF_HOST_MEMORY, CKP_E_CL_RESOURCES for
 * CL_OUT_OF_RESOURCES / CL_MEM_OBJECT_ALLOCATION_FAILURE / CL_INVALID_BUFFER_SIZE, CKP_E_CL
 * otherwise). */
ckp_status ckp__cl_fail(int32_t code, const char *what);

/* Writes `n` bytes of `src` into `dst` (capacity `cap`) with every byte outside printable ASCII
 * escaped as \xNN; always NUL-terminates. Used to quote untrusted names in messages. */
void ckp__escape(char *dst, size_t cap, const void *src, size_t n);

/* ---- alloc.c: allocation with a fault-injection hook --------------------------------------- */

/* All host allocations of the library go through these. Tests can make the N-th call fail. */
void *ckp__malloc(size_t n);
void *ckp__calloc(size_t count, size_t size);
void ckp__free(void *p);
/* Gives the whole pages inside [p, p + n) of a heap block back to the system (madvise
 * MADV_DONTNEED where it exists; otherwise nothing). Their content is lost: they read as zeros
 * afterwards, so only memory that is never read again may be released; the block is still freed
 * with ckp__free. */
void ckp__release_pages(const void *p, size_t n);
/* Makes room for element n of the array *items (capacity *cap elements of `size` bytes): when n ==
 * *cap, moves the n used elements to a zeroed block twice as large (`first` elements the first
 * time). Returns 0, or -1 when out of memory (then nothing changed). */
int ckp__grow(void **items, int32_t n, int32_t *cap, int32_t first, size_t size);
/* Fault injection (tests only): when ckp__alloc_fail_after >= 0, the allocation whose index
 * (counted in ckp__alloc_count since it was last reset) equals it returns NULL, and
 * ckp__alloc_fail_site receives the return address of that ckp__malloc/ckp__calloc call (its
 * call site). ckp__alloc_live counts the blocks allocated and not yet passed to ckp__free. */
extern long ckp__alloc_fail_after;
extern long ckp__alloc_count;
extern long ckp__alloc_live;
extern void *ckp__alloc_fail_site;
/* W20 test hook: called between fstat() and the first read of a weight file. */
extern void (*ckp__io_after_stat_hook)(int fd);

/* ---- file.c: inputs and outputs (doc/bad-inputs.md F1–F6) ---------------------------------- */

/* Opens `path` for reading without blocking (a FIFO cannot hang the call) and accepts only a
 * regular file (symbolic links followed) of at most max_size bytes (LIMIT naming limit_name
 * otherwise); IO with the system's error text or "not a regular file". On success *fd (close
 * it) and *size are set; on failure *fd is -1. */
ckp_status ckp__open_input(const char *path, uint64_t max_size, const char *limit_name, int *fd,
                           uint64_t *size);
/* The same, then reads the whole file into a ckp__malloc block (*data, free with ckp__free). */
ckp_status ckp__read_input(const char *path, uint64_t max_size, const char *limit_name,
                           uint8_t **data, size_t *size);
/* Reads n bytes (the file's size, n < SIZE_MAX) from fd into a ckp__malloc block and closes fd;
 * IO on a short read (named by path), NOMEM. */
ckp_status ckp__read_fd(int fd, uint64_t n, const char *path, uint8_t **data, size_t *size);
/* An output written atomically: ckp__output_open creates a new temporary file beside the target
 * (refusing a target that exists and is not a regular file, IO); write to o->f; then
 * ckp__output_close(o, 1) flushes, checks and renames it over the target (IO on any failure,
 * the temporary file removed, the target untouched), or ckp__output_close(o, 0) removes it. */
typedef struct ckp__output {
    FILE *f;
    char *tmp, *target;
} ckp__output;
ckp_status ckp__output_open(const char *path, ckp__output *o);
ckp_status ckp__output_close(ckp__output *o, int commit);

/* ---- small checked arithmetic ---------------------------------------------------------------- */
static inline int ckp__mul_u64(uint64_t a, uint64_t b, uint64_t *out)
{
    if (a != 0 && b > UINT64_MAX / a) return 0;
    *out = a * b;
    return 1;
}

static inline int ckp__add_u64(uint64_t a, uint64_t b, uint64_t *out)
{
    if (b > UINT64_MAX - a) return 0;
    *out = a + b;
    return 1;
}

/* ---- weights.c: object slots ------------------------------------------------------------------ */
/* *out = objs[obj_index] of a table of n slots (ckp_weights_object, ckp_model_get_object):
 * zeroed, then CKP_E_INVALID_ARG naming `fn` for a NULL objs or out, or an index outside 0..n-1. */
ckp_status ckp__object_slot(const ckp_object_info *objs, uint32_t n, int32_t obj_index,
                            ckp_object_info *out, const char *fn);

/* Tensor `index` of validated weights as float32: an F32 tensor in place, an F16 tensor
 * expanded exactly at load (FORMAT.md §6); NULL for an I32 tensor or a bad index. Valid until
 * ckp_weights_free. */
const float *ckp__weights_tensor_f32(const ckp_weights *w, int32_t index);
/* Lets ckp__weights_release free tensor data: for a weights object that only the library sees
 * (ckp_model_load_file / _load_memory), never one the caller passed to ckp_model_create. */
ckp_status ckp__weights_set_releasable(ckp_weights *w); /* NOMEM, or OK (also for NULL) */
/* The tensor's data (and its float32 expansion) will not be read again: their pages go back to
 * the system, so that a model's device buffers and its file's bytes are not all held at once.
 * Afterwards ckp__weights_tensor_f32 and ckp_weights_tensor_data give NULL for it. A no-op unless
 * the object is releasable. */
void ckp__weights_release(const ckp_weights *w, int32_t index);

/* ---- crc32c.c -------------------------------------------------------------------------------- */
void ckp__crc32c_init(void);

/* ---- schema.c: the tensor set a config implies (FORMAT.md §6.1) ------------------------------ */
typedef struct ckp__tensor_spec {
    char name[64];
    ckp_dtype dtype;
    int32_t f16_ok; /* 1: F16 is accepted in place of the F32 `dtype` (the float weights) */
    int32_t ndim;
    uint64_t dims[4];
} ckp__tensor_spec;

typedef struct ckp__schema {
    ckp__tensor_spec *items;
    int32_t n, cap;
} ckp__schema;

/* Validates the config's ranges and cross-checks (SCHEMA on failure), then fills `out` with
 * the expected tensors. `out` must be zero-initialised; free with ckp__schema_free. */
ckp_status ckp__schema_build(const ckp_model_config *cfg, ckp__schema *out);
void ckp__schema_free(ckp__schema *s);
/* BasicBlocks per stage (layer1..layer4) of a ResNet backbone; NULL for a backbone that is not
 * a ResNet. */
const int *ckp__resnet_blocks(uint32_t backbone);
/* The ResNet base width w of a config (backbone_width, or the official 64 when it is 0); 0 for
 * a backbone that is not a ResNet. */
uint32_t ckp__resnet_width(const ckp_model_config *cfg);
/* Backbone feature channels C4, C3, C2 (level 4, 3, 2; FORMAT §6.1) of a config: 1024/512/256
 * for hrnet_w18, 8w/4w/2w for a ResNet of width w; 0 for an unknown backbone or level. */
uint32_t ckp__backbone_channels(const ckp_model_config *cfg, int level);

#endif /* CKP_INTERNAL_H */
