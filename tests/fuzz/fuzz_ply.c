/*
 * fuzz_ply.c — libFuzzer harness for the model PLY vertex reader of `checkerpose bop-run`
 * (programs/bop_io.c, bop_parse_ply_vertices: the in-memory core of bop_read_ply_vertices).
 * Invariants: on success 1 <= n <= BOP_PLY_MAX_VERTICES, the array is non-NULL and all 3n
 * coordinates are finite; on failure the outputs are NULL/0 and a NUL-terminated message that
 * names the input was written. Leaks are LSan findings.
 */
#include <math.h>

#include "bop_io.h"
#include "fuzz_common.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    /* exact-size copy, so that any read past `size` is an ASan finding */
    unsigned char *buf = (unsigned char *)malloc(size ? size : 1);
    if (size) memcpy(buf, data, size);
    char err[256];
    memset(err, 'x', sizeof err);
    double *xyz = (double *)(uintptr_t)1;
    int32_t n = -1;
    if (bop_parse_ply_vertices(buf, size, "fuzz.ply", &xyz, &n, err, sizeof err)) {
        FZ_CHECK(n >= 1 && n <= BOP_PLY_MAX_VERTICES, "vertex count %d", (int)n);
        FZ_CHECK(xyz != NULL, "NULL vertices with n = %d", (int)n);
        for (int64_t i = 0; i < 3 * (int64_t)n; ++i)
            FZ_CHECK(isfinite(xyz[i]), "coordinate %lld not finite", (long long)i);
        free(xyz);
    } else {
        FZ_CHECK(xyz == NULL && n == 0, "outputs not cleared on failure");
        FZ_CHECK(memchr(err, 0, sizeof err) != NULL && err[0] != 0, "error text missing");
        FZ_CHECK(strstr(err, "fuzz.ply") != NULL, "message does not name the file: %s", err);
    }
    free(buf);
    return 0;
}
