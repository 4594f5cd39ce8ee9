/*
 * net_outs.h — test helper: the outputs of one forward pass (ckp_net_outputs) in host memory,
 * compared byte for byte, and the random input tensors the network tests feed.
 */
#ifndef NET_OUTS_H
#define NET_OUTS_H

#include <stddef.h>
#include <stdint.h>

#include "checkerpose/checkerpose.h"
#include "ckpw_builder.h"

typedef struct net_outs {
    float *roi, *xl, *yl, *seg;
    int32_t *xi, *yi;
    size_t n, nb, ng; /* N = n_keypoints, B = code_bits, 2 G^2 seg logits */
} net_outs;

/* Allocates every output of a model of config c; returns 0, or -1 when out of memory. */
int net_outs_alloc(net_outs *o, const ckp_model_config *c);
void net_outs_free(net_outs *o);
/* The view ckp_session_run_tensor writes through. */
ckp_net_outputs net_outs_view(net_outs *o);
/* The name of the first output in which a and b differ (bytes), NULL if none. */
const char *net_outs_diff(const net_outs *a, const net_outs *b);
/* Fills x[0..n) with values in [-1, 1) from the LCG state *r. */
void net_random_input(float *x, size_t n, uint32_t *r);

/* The OpenCL side of the test fixtures (ckpw_builder.c stays OpenCL-free for the fuzz seeds):
 * a context with `flags` and `options` (its extra_build_options; 0 / NULL for none) and the
 * model of f in it (free both). Returns CKP_OK or the library's status. */
ckp_status ckpw_open_model(const ckpw_file *f, uint32_t flags, const char *options,
                           ckp_context **ctx, ckp_model **m);

#endif
