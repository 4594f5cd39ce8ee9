/* test_timing.h — wall-clock helpers for the benchmark modes of the kernel tests (not part of
 * ctest). Include after defining _POSIX_C_SOURCE (clock_gettime). */
#ifndef CKP_TEST_TIMING_H
#define CKP_TEST_TIMING_H

#include <time.h>

/* Monotonic time in seconds. */
static inline double now_s(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

/* qsort comparator for doubles (ascending). */
static inline int cmp_d(const void *a, const void *b)
{
    const double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

#endif
