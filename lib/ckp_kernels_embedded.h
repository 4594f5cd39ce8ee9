/* ckp_kernels_embedded.h — the table of embedded OpenCL sources (a generated .c in the build
 * tree). */
#ifndef CKP_KERNELS_EMBEDDED_H
#define CKP_KERNELS_EMBEDDED_H
#include <stddef.h>

typedef struct ckp__kernel_source {
    const char *name;           /* file name in kernels/ */
    const unsigned char *bytes; /* NUL-terminated source */
    size_t size;                /* bytes, without the NUL */
} ckp__kernel_source;

extern const ckp__kernel_source ckp__kernel_sources[];
extern const size_t ckp__kernel_source_count;
extern const char ckp__kernel_sources_sha256[];

#endif
