/*
 * decode.c — network outputs to 2D keypoints (doc/network.md §4.3–4.4).
 *
 * u = B_x + x_id · B_w / G, v = B_y + y_id · B_h / G with G = 2^code_bits: the top-left corner
 * of the cell, as the official code decodes (its training encoding is x_id = int((u − B_x) /
 * (B_w / G)), so decoding is biased by half a cell; kept by default for parity).
 *
 * The mask filter policy CKP_MASK_AUTO needs the model's self-occlusion measure, so it is
 * resolved per object by ckp_resolve_mask_filter (the estimate path does); decoding alone
 * reads it as CKP_MASK_NONE.
 */
#include <math.h>
#include <string.h>

#include "ckp_internal.h"

/* The sizes decoding and ckp_keypoint_confidence accept. */
#define MAX_KEYPOINTS (1 << 20)
#define MAX_CODE_BITS 12

void ckp_decode_params_init(ckp_decode_params *p)
{
    if (!p) return;
    memset(p, 0, sizeof *p);
    p->struct_size = (uint32_t)sizeof *p;
    p->mask_filter = CKP_MASK_NONE;
}

int32_t ckp_resolve_mask_filter(const ckp_model_config *cfg, int32_t obj_index, int32_t mask_filter)
{
    if (mask_filter != CKP_MASK_AUTO) return mask_filter;
    if (!cfg || obj_index < 0 || (uint32_t)obj_index >= cfg->n_objects ||
        obj_index >= CKP_MAX_OBJECTS)
        return CKP_MASK_NONE;
    /* >= fails for NaN (a validated config has none) */
    return cfg->self_occlusion[obj_index][CKP_SELF_OCCLUSION_POLICY_INDEX] >=
                   CKP_SELF_OCCLUSION_SEVERE
               ? CKP_MASK_VISIBLE
               : CKP_MASK_NONE;
}

static double sigmoid(double a)
{
    return 1.0 / (1.0 + exp(-a));
}

/* The position of keypoint i inside its decoded cell `id` under CKP_CELL_SUBCELL (0 = the
 * cell's first edge, 1 = its last): every bit replaced by its probability (the logits are not
 * NaN here), clamped to the cell. */
static double subcell_offset(const float *logits, int32_t n, int32_t i, int32_t bits, int32_t id)
{
    double o = 0.5;
    for (int32_t j = 0; j < bits; ++j) {
        const int32_t shift = bits - 1 - j;
        o += (sigmoid((double)logits[(size_t)j * n + i]) - ((id >> shift) & 1)) * (1 << shift);
    }
    return o < 0.0 ? 0.0 : o > 1.0 ? 1.0 : o;
}

ckp_status ckp_decode_keypoints(const ckp_net_outputs *net, int32_t n, int32_t code_bits,
                                const double box[4], const ckp_decode_params *p, double *uv,
                                uint8_t *valid, int32_t *n_valid)
{
    ckp_decode_params defaults;
    if (n_valid) *n_valid = 0;
    if (n < 1 || n > MAX_KEYPOINTS)
        return ckp__fail(CKP_E_INVALID_ARG, "n_keypoints %d out of range", n);
    if (uv) memset(uv, 0, sizeof(double) * 2 * (size_t)n);
    if (valid) memset(valid, 0, (size_t)n);
    if (!net || !box || !uv || !valid || !n_valid || !net->roi_logits || !net->x_id || !net->y_id)
        return ckp__fail(CKP_E_INVALID_ARG, "ckp_decode_keypoints: NULL argument");
    if (code_bits < 1 || code_bits > MAX_CODE_BITS)
        return ckp__fail(CKP_E_INVALID_ARG, "code_bits %d out of range", code_bits);
    if (!p) {
        ckp_decode_params_init(&defaults);
        p = &defaults;
    }
    if (p->struct_size != sizeof *p)
        return ckp__fail(CKP_E_INVALID_ARG, "ckp_decode_params.struct_size is wrong");
    if (p->cell_centre < CKP_CELL_CORNER || p->cell_centre > CKP_CELL_SUBCELL)
        return ckp__fail(CKP_E_INVALID_ARG, "cell_centre %d is not a CKP_CELL_* value",
                         p->cell_centre);
    if (p->cell_centre == CKP_CELL_SUBCELL && (!net->x_logits || !net->y_logits))
        return ckp__fail(CKP_E_INVALID_ARG, "sub-cell decoding needs x_logits and y_logits");
    if (p->mask_filter < CKP_MASK_NONE || p->mask_filter > CKP_MASK_AUTO)
        return ckp__fail(CKP_E_INVALID_ARG, "mask_filter %d is not a CKP_MASK_* value",
                         p->mask_filter);
    /* AUTO without a model (no self-occlusion to resolve it with) is the official NONE */
    const int32_t filter = p->mask_filter == CKP_MASK_AUTO ? CKP_MASK_NONE : p->mask_filter;
    if (filter != CKP_MASK_NONE && !net->seg_logits)
        return ckp__fail(CKP_E_INVALID_ARG, "a mask filter needs seg_logits");
    for (int i = 0; i < 4; ++i)
        if (!isfinite(box[i]) || fabs(box[i]) > CKP_MAX_BBOX_COORD)
            return ckp__fail(CKP_E_BBOX, "crop box[%d] is not finite or beyond %g px", i,
                             CKP_MAX_BBOX_COORD);
    if (!(box[2] > 0) || !(box[3] > 0))
        return ckp__fail(CKP_E_BBOX, "crop box width/height must be > 0");
    const int32_t G = 1 << code_bits;
    const double cw = box[2] / G, ch = box[3] / G;
    const double off = p->cell_centre == CKP_CELL_CORNER ? 0.0 : 0.5;
    const float *seg = filter == CKP_MASK_FULL ? net->seg_logits + (size_t)G * G : net->seg_logits;
    int32_t nv = 0, n_nan_roi = 0;
    for (int32_t i = 0; i < n; ++i) {
        const float r = net->roi_logits[i];
        const int32_t x = net->x_id[i], y = net->y_id[i];
        if (isnan(r)) ++n_nan_roi;
        int ok = r > 0.0f && x >= 0 && x < G && y >= 0 && y < G;
        for (int32_t l = 0; ok && l < code_bits; ++l) {
            if (net->x_logits && isnan(net->x_logits[(size_t)l * n + i])) ok = 0;
            if (net->y_logits && isnan(net->y_logits[(size_t)l * n + i])) ok = 0;
        }
        if (ok && filter != CKP_MASK_NONE) ok = seg[(size_t)y * G + x] > 0.0f; /* NaN fails too */
        if (!ok) continue;
        double ox = off, oy = off;
        if (p->cell_centre == CKP_CELL_SUBCELL) {
            ox = subcell_offset(net->x_logits, n, i, code_bits, x);
            oy = subcell_offset(net->y_logits, n, i, code_bits, y);
        }
        /* float32 arithmetic as the official code stores it, then widened */
        uv[2 * i] = (double)(float)(box[0] + (x + ox) * cw);
        uv[2 * i + 1] = (double)(float)(box[1] + (y + oy) * ch);
        valid[i] = 1;
        ++nv;
    }
    if (n_nan_roi == n) {
        memset(uv, 0, sizeof(double) * 2 * (size_t)n);
        memset(valid, 0, (size_t)n);
        return ckp__fail(CKP_E_NUMERIC, "every roi logit is NaN (non-finite network output)");
    }
    *n_valid = nv;
    return CKP_OK;
}

ckp_status ckp_keypoint_confidence(const ckp_net_outputs *net, int32_t n, int32_t code_bits,
                                   double *conf)
{
    if (n < 1 || n > MAX_KEYPOINTS)
        return ckp__fail(CKP_E_INVALID_ARG, "n_keypoints %d out of range", n);
    if (conf) memset(conf, 0, sizeof(double) * (size_t)n);
    if (!net || !conf || !net->x_logits || !net->y_logits)
        return ckp__fail(CKP_E_INVALID_ARG, "ckp_keypoint_confidence: NULL argument");
    if (code_bits < 1 || code_bits > MAX_CODE_BITS)
        return ckp__fail(CKP_E_INVALID_ARG, "code_bits %d out of range", code_bits);
    for (int32_t i = 0; i < n; ++i) {
        double log_p = 0.0; /* log sigmoid(|l|) = -log1p(exp(-|l|)): no underflow to 0 */
        int nan = 0;
        for (int32_t l = 0; l < code_bits; ++l) {
            const double a = net->x_logits[(size_t)l * n + i], b = net->y_logits[(size_t)l * n + i];
            nan |= isnan(a) || isnan(b);
            log_p -= log1p(exp(-fabs(a))) + log1p(exp(-fabs(b)));
        }
        conf[i] = nan ? 0.0 : exp(log_p);
    }
    return CKP_OK;
}
