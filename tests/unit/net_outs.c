/* net_outs.c — see net_outs.h. */
#include "net_outs.h"

#include <stdlib.h>
#include <string.h>

int net_outs_alloc(net_outs *o, const ckp_model_config *c)
{
    o->n = c->n_keypoints, o->nb = c->code_bits;
    const size_t g = (size_t)1 << c->code_bits; /* seg_logits [2][G][G], G = 2^code_bits */
    o->ng = 2 * g * g;
    o->roi = calloc(o->n, sizeof(float)), o->xl = calloc(o->n * o->nb, sizeof(float));
    o->yl = calloc(o->n * o->nb, sizeof(float)), o->seg = calloc(o->ng, sizeof(float));
    o->xi = calloc(o->n, sizeof(int32_t)), o->yi = calloc(o->n, sizeof(int32_t));
    return o->roi && o->xl && o->yl && o->seg && o->xi && o->yi ? 0 : -1;
}

void net_outs_free(net_outs *o)
{
    free(o->roi), free(o->xl), free(o->yl), free(o->seg), free(o->xi), free(o->yi);
}

ckp_net_outputs net_outs_view(net_outs *o)
{
    return (ckp_net_outputs){o->roi, o->xl, o->yl, o->seg, o->xi, o->yi};
}

const char *net_outs_diff(const net_outs *a, const net_outs *b)
{
    if (memcmp(a->roi, b->roi, a->n * sizeof(float))) return "roi_logits";
    if (memcmp(a->xl, b->xl, a->n * a->nb * sizeof(float))) return "x_logits";
    if (memcmp(a->yl, b->yl, a->n * a->nb * sizeof(float))) return "y_logits";
    if (memcmp(a->seg, b->seg, a->ng * sizeof(float))) return "seg_logits";
    if (memcmp(a->xi, b->xi, a->n * sizeof(int32_t))) return "x_id";
    if (memcmp(a->yi, b->yi, a->n * sizeof(int32_t))) return "y_id";
    return NULL;
}

void net_random_input(float *x, size_t n, uint32_t *r)
{
    for (size_t i = 0; i < n; ++i) {
        *r = *r * 1664525u + 1013904223u;
        x[i] = (float)((*r >> 9) & 0xffff) / 32768.0f - 1.0f;
    }
}

ckp_status ckpw_open_model(const ckpw_file *f, uint32_t flags, const char *options,
                           ckp_context **ctx, ckp_model **m)
{
    ckp_context_params p;
    ckp_context_params_init(&p);
    p.flags = flags;
    p.extra_build_options = options;
    *m = NULL;
    ckp_status st = ckp_context_create(&p, ctx);
    if (st == CKP_OK) st = ckp_model_load_memory(*ctx, f->buf, f->size, 0, m);
    return st;
}
