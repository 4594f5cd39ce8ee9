/*
 * fuzz_weights.c — libFuzzer harness for the .ckpw reader (ckp_weights_open_memory), built
 * with -DFUZZING_BUILD_MODE_UNSAFE_FOR_PRODUCTION so that CRC comparisons pass and the
 * fuzzer reaches every later check.
 *
 * Each input is tried twice:
 *  1. raw: the bytes as a file (flags 0);
 *  2. synthesized (when the input starts with the magic and its header's data_offset /
 *     data_size are plausible): the input is read as "everything before data_offset" (header,
 *     directory, config, padding) followed by a tail; the harness lays out a whole file of
 *     data_offset + data_size bytes (data_size ≤ 96 MiB) whose data section is zero except for
 *     the tail, placed at its END (where the keypoint tensors live), and whose file_size field
 *     is set to the synthesized size. This reaches the schema, padding, keypoint and
 *     CHECK_FINITE checks without multi-MB seeds: the seed generator (gen_weights_seed)
 *     writes the prefix + keypoint tensors of a valid small model, ~150 KB.
 * On CKP_OK the handle must be consistent (tensor count, data pointers inside the file).
 */
#include "checkerpose/checkerpose.h"
#include "fuzz_common.h"

#define SYN_MAX_DATA (96u << 20)
#define SYN_MAX_PREFIX (1u << 20)

static uint64_t le64(const uint8_t *p)
{
    uint64_t v = 0;
    for (int i = 7; i >= 0; --i)
        v = v << 8 | p[i];
    return v;
}

static void check_handle(ckp_weights *w)
{
    int32_t n = ckp_weights_tensor_count(w);
    FZ_CHECK(n >= 1 && n <= 1024, "tensor count %d", n);
    ckp_file_header h;
    FZ_CHECK(ckp_weights_header(w, &h) == CKP_OK, "header");
    ckp_model_config c;
    FZ_CHECK(ckp_weights_config(w, &c) == CKP_OK, "config");
    /* every accepted object slot obeys FORMAT.md §4.1 */
    for (uint32_t s = 0; s < c.n_objects; ++s) {
        ckp_object_info o;
        FZ_CHECK(ckp_weights_object(w, (int32_t)s, &o) == CKP_OK, "object %u", s);
        FZ_CHECK(o.obj_id == c.obj_ids[s], "object %u id", s);
        FZ_CHECK(!(o.decode_set & ~CKP_DECODE_SET_ALL), "object %u decode_set", s);
        FZ_CHECK(o.cell_centre == 0 || o.cell_centre == 1, "object %u cell", s);
        FZ_CHECK(o.mask_filter >= 0 && o.mask_filter <= CKP_MASK_AUTO, "object %u mask", s);
        FZ_CHECK(o.ransac_iterations >= 0 && o.ransac_iterations <= 1000000, "object %u iters", s);
        FZ_CHECK(o.ransac_px >= 0.0 && o.ransac_px <= 1000.0, "object %u px", s);
        FZ_CHECK(o.ransac_confidence >= 0.0 && o.ransac_confidence < 1.0, "object %u conf", s);
        FZ_CHECK(memchr(o.name, 0, CKP_MAX_OBJECT_NAME + 1) != NULL, "object %u name", s);
        FZ_CHECK(o.n_sym_discrete >= 0 && o.n_sym_discrete <= CKP_MAX_SYM_DISCRETE &&
                     o.n_sym_continuous >= 0 && o.n_sym_continuous <= CKP_MAX_SYM_CONTINUOUS,
                 "object %u symmetry counts", s);
    }
    for (int32_t i = 0; i < n; ++i) {
        ckp_tensor_info t;
        FZ_CHECK(ckp_weights_tensor(w, i, &t) == CKP_OK, "tensor %d", i);
        FZ_CHECK(t.offset <= h.data_size && t.nbytes <= h.data_size - t.offset,
                 "tensor %d outside data", i);
        FZ_CHECK(ckp_weights_find(w, t.name) == i, "find(%s)", t.name);
        const volatile uint8_t *p = (const uint8_t *)ckp_weights_tensor_data(w, i);
        FZ_CHECK(p != NULL, "data %d", i);
        if (t.nbytes) (void)p[t.nbytes - 1];
    }
    ckp_weights_free(w);
}

static void run(const uint8_t *d, size_t n, uint32_t flags)
{
    ckp_weights *w = (ckp_weights *)(uintptr_t)1;
    ckp_status st = ckp_weights_open_memory(d, n, flags, &w);
    static int verbose = -1; /* CKP_FUZZ_VERBOSE=1: print each outcome (to check seeds) */
    if (verbose < 0) verbose = getenv("CKP_FUZZ_VERBOSE") != NULL;
    if (verbose)
        fprintf(stderr, "fuzz_weights: %zu bytes, flags %u -> %s: %s\n", n, flags,
                ckp_status_name(st), st == CKP_OK ? "" : ckp_last_error_message());
    if (st == CKP_OK) {
        check_handle(w);
    } else {
        FZ_CHECK(w == NULL, "handle not NULL on error %d", (int)st);
        FZ_CHECK(st == CKP_E_FORMAT || st == CKP_E_VERSION || st == CKP_E_LIMIT ||
                     st == CKP_E_SCHEMA || st == CKP_E_CHECKSUM || st == CKP_E_NUMERIC ||
                     st == CKP_E_NOMEM,
                 "unexpected status %d", (int)st);
        FZ_CHECK(ckp_last_error_message()[0] != 0, "no error message for status %d", (int)st);
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    run(data, size, 0);

    static const uint8_t magic[8] = {0x89, 'C', 'K', 'W', '\r', '\n', 0x1a, '\n'};
    if (size < 128 || memcmp(data, magic, 8) != 0) return 0;
    const uint64_t doff = le64(data + 72), dsize = le64(data + 80);
    if (doff < 128 || doff > SYN_MAX_PREFIX || dsize > SYN_MAX_DATA) return 0;
    static uint8_t *buf; /* zero between runs, except while in use */
    if (!buf && !(buf = (uint8_t *)calloc(1, SYN_MAX_PREFIX + SYN_MAX_DATA))) abort();
    const size_t total = (size_t)(doff + dsize);
    const size_t pre = size < doff ? size : (size_t)doff;
    memcpy(buf, data, pre);
    size_t tail = size > doff ? size - (size_t)doff : 0, tail_at = total;
    if (tail > dsize) tail = (size_t)dsize;
    if (tail) {
        tail_at = total - tail;
        memcpy(buf + tail_at, data + size - tail, tail);
    }
    for (int i = 0; i < 8; ++i)
        buf[24 + i] = (uint8_t)((uint64_t)total >> (8 * i)); /* file_size */
    run(buf, total, CKP_LOAD_CHECK_FINITE);
    memset(buf, 0, pre);
    if (tail) memset(buf + tail_at, 0, tail);
    return 0;
}
