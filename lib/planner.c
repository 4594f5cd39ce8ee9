/*
 * planner.c — the activation memory plan: where each intermediate buffer of the execution plan
 * (network.h) lives in a session's device memory, so that buffers never live at the same time
 * share it (the role of TFLite's arena planner and ncnn's blob allocator).
 *
 * Live ranges. A session's queue is in order and a forward pass is the op list in order, so a
 * buffer holds a value only from the first op that names it to the last (ckp__op_buffers: in,
 * in2, out, res and the fixed ids PATCH, INITDEC and BITUPD use). An op that reads and writes
 * the same buffer (the HRNet fuse accumulator, ADDUP with out == in) or writes one in parts
 * (PATCH and COPYCOLS into a refinement stage's concatenation) lies inside that buffer's range.
 * The fixed ids are live over the whole pass: the host writes the input before op 0 and reads
 * the outputs back after the last op, and every pass rewrites the ids in place. The k-NN id is
 * bound per run to a model buffer (size 0 here), and a buffer no op names (the Winograd storage
 * ids, network.c scratch_buf, used only without the planner) gets no memory.
 *
 * Placement: buffers largest first (then by first op, then id) each take the smallest aligned
 * gap that holds them among the buffers already placed whose live ranges overlap theirs, else
 * the first aligned address above those; a buffer never crosses an arena boundary (a multiple
 * of `cap`, the device's largest allocation rounded down to the alignment), so the address
 * space splits into arenas of at most `cap` bytes. A buffer larger than `cap` gets an arena of
 * its own (session creation then reports it, as without the planner). The lower bound is the
 * largest sum of the sizes of the buffers live at one op.
 */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "network.h"

typedef struct item {
    size_t bytes, addr;
    int32_t id, first, last;
} item;

static int by_size(const void *a, const void *b)
{
    const item *x = (const item *)a, *y = (const item *)b;
    if (x->bytes != y->bytes) return x->bytes > y->bytes ? -1 : 1;
    if (x->first != y->first) return x->first < y->first ? -1 : 1;
    return x->id < y->id ? -1 : x->id > y->id;
}

static int by_addr(const void *a, const void *b)
{
    const item *x = *(const item *const *)a, *y = *(const item *const *)b;
    if (x->addr != y->addr) return x->addr < y->addr ? -1 : 1;
    return x->id < y->id ? -1 : x->id > y->id;
}

static int overlap(const item *a, const item *b)
{
    return a->first <= b->last && b->first <= a->last;
}

/* The first address >= a where `bytes` do not cross a multiple of cap. */
static size_t fit(size_t a, size_t bytes, size_t cap)
{
    return a / cap == (a + bytes - 1) / cap ? a : (a / cap + 1) * cap;
}

static size_t align_up(size_t a, size_t align)
{
    return (a + align - 1) / align * align;
}

/* Best fit for it among the placed items it overlaps (conf: scratch, at least n_placed). */
static size_t place(const item *it, const item *placed, int32_t n_placed, const item **conf,
                    size_t align, size_t cap)
{
    int32_t n = 0;
    for (int32_t j = 0; j < n_placed; ++j)
        if (placed[j].addr != SIZE_MAX && overlap(it, &placed[j])) conf[n++] = &placed[j];
    qsort(conf, (size_t)n, sizeof *conf, by_addr);
    size_t cand = 0, best = SIZE_MAX, best_gap = SIZE_MAX;
    for (int32_t j = 0; j < n; ++j) {
        cand = fit(cand, it->bytes, cap);
        if (cand + it->bytes <= conf[j]->addr && conf[j]->addr - cand < best_gap)
            best = cand, best_gap = conf[j]->addr - cand;
        const size_t end = align_up(conf[j]->addr + conf[j]->bytes, align);
        if (end > cand) cand = end;
    }
    return best != SIZE_MAX ? best : fit(cand, it->bytes, cap);
}

/* The lower bound: the largest sum of live bytes over the ops (delta: scratch, n_ops + 1). */
static size_t lower_bound(const item *it, int32_t n, int32_t n_ops, size_t *delta_in,
                          size_t *delta_out)
{
    memset(delta_in, 0, (size_t)(n_ops + 1) * sizeof *delta_in);
    memset(delta_out, 0, (size_t)(n_ops + 1) * sizeof *delta_out);
    for (int32_t i = 0; i < n; ++i)
        delta_in[it[i].first] += it[i].bytes, delta_out[it[i].last] += it[i].bytes;
    size_t live = 0, most = 0;
    for (int32_t j = 0; j < n_ops; ++j) {
        live += delta_in[j];
        if (live > most) most = live;
        live -= delta_out[j];
    }
    return most;
}

/* The live range of every buffer with storage into it[] (returns the count). */
static int32_t live_ranges(const ckp__plan *p, item *it, int32_t *first, int32_t *last)
{
    for (int32_t i = 0; i < p->n_bufs; ++i)
        first[i] = INT32_MAX, last[i] = -1;
    for (int32_t j = 0; j < p->n_ops; ++j) {
        int32_t ids[CKP__OP_MAX_BUFS];
        const int n = ckp__op_buffers(&p->ops[j], ids);
        for (int k = 0; k < n; ++k) {
            if (j < first[ids[k]]) first[ids[k]] = j;
            if (j > last[ids[k]]) last[ids[k]] = j;
        }
    }
    int32_t n = 0;
    for (int32_t i = 0; i < p->n_bufs; ++i) {
        if (i < CKP__B_FIXED) first[i] = 0, last[i] = p->n_ops - 1;
        if (p->buf_bytes[i] == 0 || last[i] < 0) continue;
        it[n++] = (item){p->buf_bytes[i], SIZE_MAX, i, first[i], last[i]};
    }
    return n;
}

ckp_status ckp__plan_memory(ckp__plan *p, size_t align, size_t cap)
{
    const int32_t nb = p->n_bufs;
    cap = cap / align * align;
    if (cap == 0) cap = align;
    p->buf_arena = (int32_t *)ckp__calloc((size_t)nb, sizeof *p->buf_arena);
    p->buf_offset = (size_t *)ckp__calloc((size_t)nb, sizeof *p->buf_offset);
    item *it = (item *)ckp__calloc((size_t)nb, sizeof *it);
    const item **conf = (const item **)ckp__calloc((size_t)nb, sizeof *conf);
    int32_t *range = (int32_t *)ckp__calloc(2 * (size_t)nb, sizeof *range);
    size_t *delta = (size_t *)ckp__calloc(2 * ((size_t)p->n_ops + 1), sizeof *delta);
    ckp_status st = CKP_OK;
    if (!p->buf_arena || !p->buf_offset || !it || !conf || !range || !delta) {
        st = ckp__fail(CKP_E_NOMEM, "plan: out of memory for the activation plan");
        goto done;
    }
    const int32_t n = live_ranges(p, it, range, range + nb);
    p->lower_bound_bytes = lower_bound(it, n, p->n_ops, delta, delta + p->n_ops + 1);
    qsort(it, (size_t)n, sizeof *it, by_size);
    int32_t n_arenas = 0, n_big = 0;
    for (int32_t i = 0; i < n; ++i) {
        if (it[i].bytes > cap) {
            ++n_big;
            continue;
        }
        it[i].addr = place(&it[i], it, i, conf, align, cap);
        const int32_t a = (int32_t)(it[i].addr / cap) + 1;
        if (a > n_arenas) n_arenas = a;
    }
    p->arena_bytes = (size_t *)ckp__calloc((size_t)(n_arenas + n_big) + 1, sizeof *p->arena_bytes);
    if (!p->arena_bytes) {
        st = ckp__fail(CKP_E_NOMEM, "plan: out of memory for the activation plan");
        goto done;
    }
    for (int32_t i = 0; i < nb; ++i)
        p->buf_arena[i] = -1;
    p->n_arenas = n_arenas;
    for (int32_t i = 0; i < n; ++i) {
        const int32_t id = it[i].id;
        if (it[i].addr == SIZE_MAX) { /* over the largest allocation: an arena of its own */
            p->buf_arena[id] = p->n_arenas;
            p->arena_bytes[p->n_arenas++] = it[i].bytes;
            continue;
        }
        const int32_t a = (int32_t)(it[i].addr / cap);
        p->buf_arena[id] = a;
        p->buf_offset[id] = it[i].addr - (size_t)a * cap;
        if (p->buf_offset[id] + it[i].bytes > p->arena_bytes[a])
            p->arena_bytes[a] = p->buf_offset[id] + it[i].bytes;
    }
    /* the invariant the sessions rely on: live together -> apart in memory */
    for (int32_t i = 0; i < n; ++i)
        for (int32_t j = i + 1; j < n; ++j)
            if (overlap(&it[i], &it[j]) && it[i].addr != SIZE_MAX && it[j].addr != SIZE_MAX &&
                it[i].addr < it[j].addr + it[j].bytes && it[j].addr < it[i].addr + it[i].bytes) {
                st = ckp__fail(CKP_E_INTERNAL, "plan: buffers %d and %d overlap", it[i].id,
                               it[j].id);
                goto done;
            }
    p->planned_bytes = p->unplanned_bytes = 0;
    for (int32_t a = 0; a < p->n_arenas; ++a)
        p->planned_bytes += p->arena_bytes[a];
    for (int32_t i = 0; i < nb; ++i)
        if (p->buf_share[i] == i && i != CKP__B_KNN) p->unplanned_bytes += p->buf_bytes[i];
done:
    ckp__free(it);
    ckp__free(conf);
    ckp__free(range);
    ckp__free(delta);
    return st;
}
