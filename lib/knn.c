/*
 * knn.c — exact static k-NN graph over the normalised 3D keypoints (doc/network.md §2.3).
 *
 * The reference computes the graph once with torch.topk of −‖p_i−p_j‖² over float32 points,
 * self included; the converter stores that table (`keypoints.knn`). This file recomputes it so
 * that model load can cross-check the stored table.
 *
 * Search: FLANN's exact linear index (C API, float L2²) proposes kc ≥ k candidates per point;
 * they are re-ranked by float64 squared distance with ties broken by index, the point itself
 * forced first. The result is then *proven* equal to a float64 brute force: every point FLANN
 * left out has a float distance ≥ the largest candidate distance D, hence a float64 distance
 * ≥ D·(1 − tol); if the k-th kept distance is not strictly below that, kc is doubled for that
 * row (at kc = n the row is ranked over all points). So FLANN and the brute-force fallback
 * (CKP_WITH_FLANN=OFF) give identical tables, including with duplicate points.
 */
#include "knn.h"

#include <math.h>
#include <string.h>

#ifdef CKP_WITH_FLANN
#include <flann/flann.h>
#endif

/* Relative bound on FLANN's float L2² error (a few ulps: 3 differences, squares, 2 adds). */
#define KNN_REL_TOL 1e-5

static double dist2(const float *pts, int32_t i, int32_t j)
{
    const float *a = pts + 3 * (size_t)i, *b = pts + 3 * (size_t)j;
    double dx = (double)a[0] - (double)b[0], dy = (double)a[1] - (double)b[1],
           dz = (double)a[2] - (double)b[2];
    return dx * dx + dy * dy + dz * dz;
}

/* A sorted list of the best m = k−1 non-self neighbours of one row. */
typedef struct knn_row {
    double *d;
    int32_t *j;
    int32_t m, len;
} knn_row;

static void row_insert(knn_row *r, double d, int32_t j)
{
    int32_t p = r->len;
    if (p == r->m) {
        /* Full: only a strictly better (d, j) replaces the worst. */
        if (r->m == 0 || d > r->d[p - 1] || (d == r->d[p - 1] && j > r->j[p - 1])) return;
        --p;
    } else {
        r->len++;
    }
    while (p > 0 && (r->d[p - 1] > d || (r->d[p - 1] == d && r->j[p - 1] > j))) {
        r->d[p] = r->d[p - 1];
        r->j[p] = r->j[p - 1];
        --p;
    }
    r->d[p] = d;
    r->j[p] = j;
}

static void row_emit(const knn_row *r, int32_t i, int32_t *out)
{
    out[0] = i;
    for (int32_t t = 0; t < r->len; ++t)
        out[1 + t] = r->j[t];
}

static void row_brute(const float *pts, int32_t n, int32_t i, knn_row *r)
{
    r->len = 0;
    for (int32_t j = 0; j < n; ++j)
        if (j != i) row_insert(r, dist2(pts, i, j), j);
}

static ckp_status check_args(const float *pts, int32_t n, int32_t k, const int32_t *out)
{
    if (!pts || !out) return ckp__fail(CKP_E_INVALID_ARG, "knn: NULL argument");
    if (n < 1 || k < 1 || k > n)
        return ckp__fail(CKP_E_INVALID_ARG, "knn: need 1 <= k <= n (n=%d, k=%d)", n, k);
    for (size_t t = 0; t < 3 * (size_t)n; ++t)
        if (!isfinite(pts[t]))
            return ckp__fail(CKP_E_INVALID_ARG, "knn: point %zu has a non-finite coordinate",
                             t / 3);
    return CKP_OK;
}

static ckp_status row_alloc(knn_row *r, int32_t k)
{
    r->m = k - 1;
    r->len = 0;
    r->d = (double *)ckp__malloc(sizeof(double) * (size_t)k);
    r->j = (int32_t *)ckp__malloc(sizeof(int32_t) * (size_t)k);
    if (!r->d || !r->j) {
        ckp__free(r->d);
        ckp__free(r->j);
        r->d = NULL;
        r->j = NULL;
        return ckp__fail(CKP_E_NOMEM, "knn: out of memory");
    }
    return CKP_OK;
}

static void row_release(knn_row *r)
{
    ckp__free(r->d);
    ckp__free(r->j);
}

ckp_status ckp__knn_build_brute(const float *pts, int32_t n, int32_t k, int32_t *out)
{
    ckp_status st = check_args(pts, n, k, out);
    knn_row r;
    if (st == CKP_OK) st = row_alloc(&r, k);
    if (st != CKP_OK) return st;
    for (int32_t i = 0; i < n; ++i) {
        row_brute(pts, n, i, &r);
        row_emit(&r, i, out + (size_t)i * k);
    }
    row_release(&r);
    return CKP_OK;
}

int ckp__knn_same_sets(const int32_t *a, const int32_t *b, int32_t n, int32_t k)
{
    if (!a || !b || n < 0 || k < 0) return -1;
    int differing = 0;
    for (int32_t i = 0; i < n; ++i) {
        const int32_t *ra = a + (size_t)i * k, *rb = b + (size_t)i * k;
        int same = 1;
        for (int32_t s = 0; s < k && same; ++s) {
            int32_t ca = 0, cb = 0;
            for (int32_t t = 0; t < k; ++t) {
                ca += ra[t] == ra[s];
                cb += rb[t] == ra[s];
            }
            same = ca == cb;
        }
        differing += !same;
    }
    return differing;
}

#ifndef CKP_WITH_FLANN

const char *ckp__knn_backend(void)
{
    return "brute";
}

ckp_status ckp__knn_build(const float *pts, int32_t n, int32_t k, int32_t *out)
{
    return ckp__knn_build_brute(pts, n, k, out);
}

#else /* CKP_WITH_FLANN */

const char *ckp__knn_backend(void)
{
    return "flann";
}

/* Re-ranks FLANN's `kc` candidates of row i into r. Returns 1 when the row is proven equal to
 * the brute-force row, 0 when more candidates are needed, -1 when FLANN's answer does not look
 * like float L2² (then only a brute-force row is trustworthy). `seen` is n stamps. */
static int row_from_candidates(const float *pts, int32_t n, int32_t i, const int *idx,
                               const float *dst, int32_t kc, int32_t *seen, int32_t stamp,
                               knn_row *r)
{
    r->len = 0;
    double bound = 0.0;
    int clean = 1;
    for (int32_t t = 0; t < kc; ++t) {
        int32_t j = idx[t];
        if (j < 0 || j >= n || seen[j] == stamp) {
            clean = 0; /* an unfilled slot or a repeat: the candidate set is incomplete */
            continue;
        }
        seen[j] = stamp;
        double d = dist2(pts, i, j), df = (double)dst[t];
        if (!(fabs(df - d) <= KNN_REL_TOL * d + 1e-30)) return -1;
        if (df > bound) bound = df;
        if (j != i) row_insert(r, d, j);
    }
    if (!clean || r->len < r->m) return 0;
    if (r->m == 0) return 1; /* k = 1: the row is the point itself */
    return r->d[r->m - 1] < bound * (1.0 - KNN_REL_TOL) ? 1 : 0;
}

ckp_status ckp__knn_build(const float *pts, int32_t n, int32_t k, int32_t *out)
{
    ckp_status st = check_args(pts, n, k, out);
    if (st != CKP_OK) return st;
    if (n > INT32_MAX / 64) return ckp__fail(CKP_E_INVALID_ARG, "knn: too many points (%d)", n);
    const int32_t kc0 = k + 8 < n ? k + 8 : n;
    knn_row r = {0};
    float *data = (float *)ckp__malloc(sizeof(float) * 3 * (size_t)n);
    int *idx = (int *)ckp__malloc(sizeof(int) * (size_t)n * kc0);
    float *dst = (float *)ckp__malloc(sizeof(float) * (size_t)n * kc0);
    int *idx1 = (int *)ckp__malloc(sizeof(int) * (size_t)n);
    float *dst1 = (float *)ckp__malloc(sizeof(float) * (size_t)n);
    int32_t *seen = (int32_t *)ckp__calloc((size_t)n, sizeof(int32_t));
    flann_index_t index = NULL;
    struct FLANNParameters fp = DEFAULT_FLANN_PARAMETERS;
    fp.algorithm = FLANN_INDEX_LINEAR; /* exact search */
    fp.cores = 1;
    fp.log_level = FLANN_LOG_NONE;
    fp.random_seed = 1;
    if (!data || !idx || !dst || !idx1 || !dst1 || !seen)
        st = ckp__fail(CKP_E_NOMEM, "knn: out of memory");
    if (st == CKP_OK) st = row_alloc(&r, k);
    if (st == CKP_OK) {
        memcpy(data, pts, sizeof(float) * 3 * (size_t)n);
        float speedup = 0.0f;
        index = flann_build_index_float(data, n, 3, &speedup, &fp);
        if (!index) st = ckp__fail(CKP_E_INTERNAL, "knn: flann_build_index_float failed");
    }
    if (st == CKP_OK &&
        flann_find_nearest_neighbors_index_float(index, data, n, idx, dst, kc0, &fp) < 0)
        st = ckp__fail(CKP_E_INTERNAL, "knn: flann_find_nearest_neighbors_index_float failed");
    int32_t stamp = 0;
    for (int32_t i = 0; st == CKP_OK && i < n; ++i) {
        int32_t kc = kc0;
        int ok = row_from_candidates(pts, n, i, idx + (size_t)i * kc0, dst + (size_t)i * kc0, kc,
                                     seen, ++stamp, &r);
        while (ok == 0 && kc < n) {
            kc = kc > n / 2 ? n : 2 * kc;
            if (flann_find_nearest_neighbors_index_float(index, data + 3 * (size_t)i, 1, idx1, dst1,
                                                         kc, &fp) < 0) {
                st = ckp__fail(CKP_E_INTERNAL,
                               "knn: flann_find_nearest_neighbors_index_float failed");
                break;
            }
            ok = row_from_candidates(pts, n, i, idx1, dst1, kc, seen, ++stamp, &r);
        }
        if (st != CKP_OK) break;
        /* Not proven even with every point as a candidate (ties at the boundary, or an
         * unexpected FLANN answer): rank the row over all points, which is what kc = n means. */
        if (ok != 1) row_brute(pts, n, i, &r);
        row_emit(&r, i, out + (size_t)i * k);
    }
    if (index) flann_free_index_float(index, &fp);
    row_release(&r);
    ckp__free(data);
    ckp__free(idx);
    ckp__free(dst);
    ckp__free(idx1);
    ckp__free(dst1);
    ckp__free(seen);
    return st;
}

#endif /* CKP_WITH_FLANN */
