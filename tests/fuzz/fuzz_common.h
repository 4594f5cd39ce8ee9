/* fuzz_common.h — a bounded byte reader shared by the libFuzzer harnesses (fuzz-only code). */
#ifndef CKP_FUZZ_COMMON_H
#define CKP_FUZZ_COMMON_H

#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef struct fz {
    const uint8_t *d;
    size_t n, i;
} fz;

/* Next `len` bytes into dst; past the end the missing bytes read as 0. */
static inline void fz_bytes(fz *f, void *dst, size_t len)
{
    size_t left = f->n - f->i, k = len < left ? len : left;
    if (k) memcpy(dst, f->d + f->i, k);
    if (k < len) memset((uint8_t *)dst + k, 0, len - k);
    f->i += k;
}
static inline uint8_t fz_u8(fz *f)
{
    uint8_t v;
    fz_bytes(f, &v, 1);
    return v;
}
static inline uint16_t fz_u16(fz *f)
{
    uint16_t v;
    fz_bytes(f, &v, 2);
    return v;
}
static inline uint32_t fz_u32(fz *f)
{
    uint32_t v;
    fz_bytes(f, &v, 4);
    return v;
}
static inline uint64_t fz_u64(fz *f)
{
    uint64_t v;
    fz_bytes(f, &v, 8);
    return v;
}
static inline float fz_f32(fz *f)
{
    float v;
    fz_bytes(f, &v, 4);
    return v;
}
static inline double fz_f64(fz *f)
{
    double v;
    fz_bytes(f, &v, 8);
    return v;
}
/* A double that is mostly "reasonable": the selector byte picks raw bits, a small value, or a
 * special (so that both the exotic and the ordinary paths are reached). */
static inline double fz_num(fz *f, double scale)
{
    uint8_t sel = fz_u8(f);
    switch (sel & 3) {
    case 0:
        return fz_f64(f); /* any bit pattern */
    case 1:
        return (double)(int16_t)fz_u16(f) * scale / 32768.0; /* ±scale */
    case 2:
        return (double)fz_f32(f);
    default:
        return (double)(int8_t)fz_u8(f) * scale / 128.0;
    }
}

#define FZ_CHECK(cond, ...)                                                                        \
    do {                                                                                           \
        if (!(cond)) {                                                                             \
            fprintf(stderr, "fuzz assertion failed: %s (%s:%d): ", #cond, __FILE__, __LINE__);     \
            fprintf(stderr, __VA_ARGS__);                                                          \
            fputc('\n', stderr);                                                                   \
            abort();                                                                               \
        }                                                                                          \
    } while (0)

#endif
