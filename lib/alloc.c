/*
 * alloc.c — every host allocation of the library, with a fault-injection hook for tests.
 *
 * The hook is a hidden, test-only symbol (ckp__alloc_fail_after): when it is >= 0, the
 * allocation with that 0-based index (counted from the moment it was set) fails, once.
 */
#include <stdlib.h>

#include "ckp_internal.h"

/* Test hooks; -1 disables injection. Sessions in several threads allocate concurrently (e.g.
 * ckp_session_estimate_pose), so the counter and the hook are accessed with relaxed atomic
 * builtins: no data race, and plain loads/stores from single-threaded tests stay valid. */
long ckp__alloc_fail_after = -1;
long ckp__alloc_count = 0;

static int inject(void)
{
    const long idx = __atomic_fetch_add(&ckp__alloc_count, 1, __ATOMIC_RELAXED);
    const long fail_at = __atomic_load_n(&ckp__alloc_fail_after, __ATOMIC_RELAXED);
    return fail_at >= 0 && idx == fail_at;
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
