/*
 * alloc.c — every host allocation of the library, with a fault-injection hook for tests.
 *
 * The hook is a hidden, test-only symbol (ckp__alloc_fail_after): when it is >= 0, the
 * allocation with that 0-based index (counted from the moment it was set) fails, once.
 */
#include <stdlib.h>

#include "ckp_internal.h"

/* Test hook; -1 disables injection. Not thread-safe by design (tests are single-threaded). */

long ckp__alloc_fail_after = -1;

long ckp__alloc_count = 0;

static int inject(void)
{
    long idx = ckp__alloc_count++;
    if (ckp__alloc_fail_after >= 0 && idx == ckp__alloc_fail_after) return 1;
    return 0;
}

void *ckp__malloc(size_t n)
{
    if (inject()) return NULL;
    return malloc(n ? n : 1);
}

void *ckp__calloc(size_t count, size_t size)
{
    if (inject()) return NULL;
    if (count == 0 || size == 0) return calloc(1, 1);
    return calloc(count, size);
}

void ckp__free(void *p) { free(p); }
