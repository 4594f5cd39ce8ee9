/*
 * alloc.c — every host allocation of the library, with a fault-injection hook for tests.
 *
 * The hook is a hidden, test-only symbol (ckp__alloc_fail_after): when it is >= 0, the
 * allocation with that 0-based index (counted from the moment it was set) fails, once.
 */
#define _DEFAULT_SOURCE /* madvise */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <unistd.h>

#include "ckp_internal.h"

/* Test hooks; -1 disables injection. Sessions in several threads allocate concurrently (e.g.
 * ckp_session_estimate_pose), so the counters and the hook are accessed with relaxed atomic
 * builtins: no data race, and plain loads/stores from single-threaded tests stay valid. */
long ckp__alloc_fail_after = -1;
long ckp__alloc_count = 0;
long ckp__alloc_live = 0;
void *ckp__alloc_fail_site = NULL;

/* `site` is the caller's return address (ckp__malloc/ckp__calloc are never inlined into other
 * translation units), so a test can tell the allocation sites apart. */
static int inject(void *site)
{
    const long idx = __atomic_fetch_add(&ckp__alloc_count, 1, __ATOMIC_RELAXED);
    const long fail_at = __atomic_load_n(&ckp__alloc_fail_after, __ATOMIC_RELAXED);
    if (fail_at < 0 || idx != fail_at) return 0;
    __atomic_store_n(&ckp__alloc_fail_site, site, __ATOMIC_RELAXED);
    return 1;
}

static void *counted(void *p)
{
    if (p) __atomic_fetch_add(&ckp__alloc_live, 1, __ATOMIC_RELAXED);
    return p;
}

void *ckp__malloc(size_t n)
{
    if (inject(__builtin_return_address(0))) return NULL;
    return counted(malloc(n ? n : 1));
}

void *ckp__calloc(size_t count, size_t size)
{
    if (inject(__builtin_return_address(0))) return NULL;
    if (count == 0 || size == 0) return counted(calloc(1, 1));
    return counted(calloc(count, size));
}

void ckp__free(void *p)
{
    if (p) __atomic_fetch_sub(&ckp__alloc_live, 1, __ATOMIC_RELAXED);
    free(p);
}

int ckp__grow(void **items, int32_t n, int32_t *cap, int32_t first, size_t size)
{
    if (n < *cap) return 0;
    if (*cap > INT32_MAX / 2) return -1;
    const int32_t nc = *cap ? *cap * 2 : first;
    void *ni = ckp__calloc((size_t)nc, size);
    if (!ni) return -1;
    if (n) memcpy(ni, *items, (size_t)n * size);
    ckp__free(*items);
    *items = ni;
    *cap = nc;
    return 0;
}

void ckp__release_pages(const void *p, size_t n)
{
#ifdef MADV_DONTNEED
    const long page = sysconf(_SC_PAGESIZE);
    if (page <= 0 || !p || n == 0) return;
    const uintptr_t a = ((uintptr_t)p + (uintptr_t)page - 1) & ~((uintptr_t)page - 1);
    const uintptr_t e = ((uintptr_t)p + n) & ~((uintptr_t)page - 1);
    if (e > a) (void)madvise((void *)a, e - a, MADV_DONTNEED);
#else
    (void)p, (void)n;
#endif
}
