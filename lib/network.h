/*
 * network.h — private: the CheckerPose network as an execution plan.
 *
 * At model creation the plan is built once from the config: every layer's weights are packed
 * for its kernel and uploaded, and the forward pass is recorded as an ordered list of ops that
 * refer to intermediate buffers by index. A session allocates those buffers once and a forward
 * pass is only enqueues.
 */
#ifndef CKP_NETWORK_H
#define CKP_NETWORK_H

#include "ckp_cl.h"
#include "conv.h"

typedef enum ckp__op_kind {
    CKP__OP_CONV, CKP__OP_CONVT, CKP__OP_MAXPOOL, CKP__OP_ADDUP, CKP__OP_BILINEAR, CKP__OP_CHW2HWC,
    CKP__OP_HWC2CHW, CKP__OP_LINEAR, CKP__OP_EDGE, CKP__OP_PATCH, CKP__OP_TRANSPOSE, CKP__OP_INITDEC,
    CKP__OP_BITUPD, CKP__OP_COPYCOLS, CKP__OP_WINO_IN, CKP__OP_WINO_OUT, CKP__OP_COUNT
} ckp__op_kind;

/* Timing groups reported by the benchmark. */
typedef enum ckp__op_group {
    CKP__G_BACKBONE, CKP__G_INIT, CKP__G_DEC0, CKP__G_DEC1, CKP__G_DEC2, CKP__G_REF0, CKP__G_REF1,
    CKP__G_REF2, CKP__G_SEG, CKP__G_COUNT
} ckp__op_group;

/* Fixed buffer ids of the plan's inputs/outputs. */
enum {
    CKP__B_INPUT = 0, /* CHW float input tensor */
    CKP__B_ROI_LOGITS, CKP__B_X_LOGITS, CKP__B_Y_LOGITS, CKP__B_SEG, CKP__B_X_ID, CKP__B_Y_ID, CKP__B_ROI,
    CKP__B_KNN, /* the object's k-NN table: bound per run */
    CKP__B_FIXED
};

typedef struct ckp__op {
    uint8_t kind, group;
    int32_t in, in2, out, res; /* buffer ids, -1 = none */
    int32_t d[8];              /* dims, meaning per kind */
    ckp__conv_desc conv;       /* CONV */
    int32_t act;
    float slope;
    cl_mem w, b; /* owned by the plan (model) */
} ckp__op;

typedef struct ckp__plan {
    ckp__op *ops;
    int32_t n_ops, cap_ops;
    size_t *buf_bytes; /* per buffer id; 0 for ids bound at run time */
    int32_t n_bufs, cap_bufs;
    cl_mem *knn;       /* per object */
    int32_t n_objects;
    size_t weight_bytes;     /* device bytes of packed weights */
    size_t activation_bytes; /* device bytes a session allocates */
} ckp__plan;

/* Builds the plan for validated weights (packs + uploads every layer). */
ckp_status ckp__plan_build(ckp_context *ctx, const ckp_weights *w, ckp__plan **out);
void ckp__plan_free(ckp__plan *p);

extern const char *const ckp__op_kernel_names[CKP__OP_COUNT];
extern const char *const ckp__op_group_names[CKP__G_COUNT];

#endif /* CKP_NETWORK_H */
