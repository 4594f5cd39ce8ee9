/*
 * knn.h — exact k-nearest-neighbour graph over 3D points (the static EdgeConv graph,
 * doc/network.md §2.3), used at model load to cross-check the stored `keypoints.knn`.
 *
 * Ordering is fully deterministic and independent of the search backend (FLANN linear index
 * when built with CKP_WITH_FLANN, a brute-force loop otherwise): row i starts with i itself,
 * then the other points by increasing float64 squared distance, ties broken by smaller index.
 */
#ifndef CKP_KNN_H
#define CKP_KNN_H

#include <stdint.h>

#include "ckp_internal.h"

/* For each of the `n` points `pts` (n × 3 floats, row-major), writes the `k` nearest point
 * indices to `out` (n × k int32): self first, then by (float64 squared distance, index).
 * Errors: CKP_E_INVALID_ARG (NULL, n < 1, k < 1, k > n, a non-finite coordinate),
 * CKP_E_NOMEM, CKP_E_INTERNAL (the FLANN search failed). `out` is unspecified on error. */
ckp_status ckp__knn_build(const float *pts, int32_t n, int32_t k, int32_t *out);

/* Same result, always by brute force in float64 (the reference for the FLANN path). */
ckp_status ckp__knn_build_brute(const float *pts, int32_t n, int32_t k, int32_t *out);

/* "flann" or "brute": the backend ckp__knn_build uses in this build. */
const char *ckp__knn_backend(void);

/* Compares two n × k neighbour tables row by row as sets (order-independent; repeated
 * indices count as a multiset). Returns the number of rows whose sets differ: 0 means every
 * row has the same set; -1 for NULL tables or n < 0 or k < 0. No allocation. */
int ckp__knn_same_sets(const int32_t *a, const int32_t *b, int32_t n, int32_t k);

#endif /* CKP_KNN_H */
