/*
 * malformed_gen.h — deterministic generator of malformed .ckpw and PNG files (doc/bad-inputs.md
 * §3.1 / §3.2), each with the status the loaders must return, derived from FORMAT.md §8's
 * validation order. Files are produced one at a time through a callback (the weights base file
 * is ~44 MB: each case is a mutation of one buffer, reverted after the callback), so the whole
 * set costs one base file of memory.
 */
#ifndef CKP_MALFORMED_GEN_H
#define CKP_MALFORMED_GEN_H

#include <stddef.h>
#include <stdint.h>

#include "checkerpose/checkerpose.h"

typedef struct mf_case {
    const char *name;          /* e.g. "hdr.n_tensors=0x80000000 crc-fixed" */
    const unsigned char *data; /* the file (valid until the callback returns) */
    size_t size;
    uint32_t flags;  /* load flags (CKP_LOAD_CHECK_FINITE for W18) */
    long fail_alloc; /* >= 0: make that allocation fail (W21 / I10); -1: none */
    int copy;        /* 1: pass an exact-size copy (so ASan sees any over-read) */
    ckp_status expect;
    int past_last; /* set by the sink: fail_alloc was past the last allocation
                    * (the load succeeded); the generator then stops the W21 loop */
} mf_case;

typedef void (*mf_sink)(void *ctx, mf_case *c);

/* Emits every malformed weight file (plus the valid base and valid variants, expect CKP_OK).
 * Returns the number of cases, or -1 if the base file cannot be built. */
long mf_weights_cases(mf_sink sink, void *ctx);
/* Emits every PNG case (bases for each colour type expect CKP_OK). Returns the count or -1. */
long mf_png_cases(mf_sink sink, void *ctx);

#endif
