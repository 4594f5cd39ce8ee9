/*
 * network.h — private: the CheckerPose network as an execution plan.
 *
 * At model creation the plan is built once from the config: every layer's weights are packed
 * for its kernel and uploaded, and the forward pass is recorded as an ordered list of ops that
 * refer to intermediate buffers by index, each with the named parameters of its kind (the op
 * table CKP__OP_KINDS below). The buffers' device memory is planned then too (planner.c:
 * buffers never live at the same op share it); a session allocates it once and a forward pass
 * is only enqueues.
 */
#ifndef CKP_NETWORK_H
#define CKP_NETWORK_H

#include "ckp_cl.h"
#include "conv.h"

/* The op kinds, one row each: X(KIND, member, params, kernel). KIND names CKP__OP_KIND; `member`
 * names the op's parameters (op->member, of type `params`) and the session's enqueue_member();
 * `kernel` is the OpenCL kernel the op launches. The op enum, ckp__op_kernel_names, the
 * parameter union of ckp__op and the session's dispatch are generated from this table. */
#define CKP__OP_KINDS(X)                                                                           \
    X(CONV, conv, ckp__conv_desc, "ckp_conv2d_nhwc")                                               \
    X(CONVT, convt, ckp__convt_op, "ckp_convt3s2")                                                 \
    X(MAXPOOL, maxpool, ckp__map_op, "ckp_maxpool3s2")                                             \
    X(ADDUP, addup, ckp__addup_op, "ckp_add_upsample")                                             \
    X(BILINEAR, bilinear, ckp__bilinear_op, "ckp_upsample_bilinear_concat")                        \
    X(CHW2HWC, chw2hwc, ckp__map_op, "ckp_chw_to_hwc")                                             \
    X(HWC2CHW, hwc2chw, ckp__map_op, "ckp_hwc_to_chw")                                             \
    X(LINEAR, linear, ckp__linear_op, "ckp_linear_pm")                                             \
    X(EDGE, edgeconv, ckp__edgeconv_op, "ckp_edgeconv_max")                                        \
    X(PATCH, patch, ckp__patch_op, "ckp_patch_gather")                                             \
    X(TRANSPOSE, transpose, ckp__transpose_op, "ckp_transpose")                                    \
    X(INITDEC, initdec, ckp__initdec_op, "ckp_init_decode")                                        \
    X(BITUPD, bitupd, ckp__bitupd_op, "ckp_bit_update")                                            \
    X(COPYCOLS, copycols, ckp__copycols_op, "ckp_copy_cols")                                       \
    X(WINO_IN, wino_in, ckp__wino_in_op, "ckp_wino_in")                                            \
    X(WINO_OUT, wino_out, ckp__wino_out_op, "ckp_wino_out")

/* The timing groups reported by the benchmark, in forward order: X(GROUP, name). A group is set
 * per op by the builder (the conv kind, for one, runs in every group). */
#define CKP__OP_GROUPS(X)                                                                          \
    X(BACKBONE, "backbone")                                                                        \
    X(INIT, "init head")                                                                           \
    X(DEC0, "decoder 0")                                                                           \
    X(DEC1, "decoder 1")                                                                           \
    X(DEC2, "decoder 2")                                                                           \
    X(REF0, "refine 0")                                                                            \
    X(REF1, "refine 1")                                                                            \
    X(REF2, "refine 2")                                                                            \
    X(SEG, "seg head")

#define CKP__OP_ENUM(KIND, member, params, kernel) CKP__OP_##KIND,
typedef enum ckp__op_kind { CKP__OP_KINDS(CKP__OP_ENUM) CKP__OP_COUNT } ckp__op_kind;
#undef CKP__OP_ENUM

#define CKP__G_ENUM(GROUP, name) CKP__G_##GROUP,
typedef enum ckp__op_group { CKP__OP_GROUPS(CKP__G_ENUM) CKP__G_COUNT } ckp__op_group;
#undef CKP__G_ENUM

/* Fixed buffer ids of the plan's inputs/outputs. */
enum {
    CKP__B_INPUT = 0, /* CHW float input tensor */
    CKP__B_ROI_LOGITS,
    CKP__B_X_LOGITS,
    CKP__B_Y_LOGITS,
    CKP__B_SEG,
    CKP__B_X_ID,
    CKP__B_Y_ID,
    CKP__B_ROI,
    CKP__B_KNN, /* the object's k-NN table: bound per run */
    CKP__B_FIXED
};

/* ---- the parameters of each op kind ----------------------------------------------------------
 * Buffers: an op reads `in` (and `in2`, `res` where stated) and writes `out`; o->w / o->b are its
 * packed weights and bias. Maps are NHWC, graph tensors point-major [n][c] (map_ops.h,
 * graph_ops.h). `act` and `slope` are an epilogue as in ckp__conv_desc (slope: CKP__ACT_LEAKY
 * only). CONV: ckp__conv_desc (conv.h), in -> out, + res (may be -1), weights w, bias b. */

/* CONVT: ConvTranspose2d k3 s2 p1: in [h][w][ci] -> out [2h][2w][co], weights w, bias b. */
typedef struct ckp__convt_op {
    int32_t h, w, ci, co;
    ckp__conv_act act;
    float slope;
} ckp__convt_op;

/* The input map [h][w][c] (CHW [c][h][w] for CHW2HWC) of the ops that need nothing else:
 * MAXPOOL (3x3 stride 2 pad 1, in -> out [(h-1)/2+1][(w-1)/2+1][c]), CHW2HWC / HWC2CHW
 * (reorders, in -> out).
 */
typedef struct ckp__map_op {
    int32_t h, w, c;
} ckp__map_op;

/* WINO_IN: Winograd input transform of tile rows ty0 .. ty0 + rows - 1 of in [h][w][c] -> out =
 * V [16][rows * ceil(w/2)][c] (conv.h). */
typedef struct ckp__wino_in_op {
    int32_t h, w, c, ty0, rows;
} ckp__wino_in_op;

/* ADDUP: HRNet fuse term: out [h][w][c] = in + in2 [h >> shift][w >> shift][c] upsampled, then
 * ReLU if relu != 0 (out may be in). */
typedef struct ckp__addup_op {
    int32_t h, w, c, shift, relu;
} ckp__addup_op;

/* BILINEAR: decoder upsampling: out [2h][2w][ca+cb] = bilinear x2 of concat(in [h][w][ca],
 * in2 [h][w][cb]). */
typedef struct ckp__bilinear_op {
    int32_t h, w, ca, cb;
} ckp__bilinear_op;

/* LINEAR: point-major Linear: in [n] rows of stride ldx (ci used) -> out [n][co], weights w, bias
 * b (none: 0). */
typedef struct ckp__linear_op {
    int32_t n, ci, co, ldx;
    ckp__conv_act act;
    float slope;
} ckp__linear_op;

/* EDGE: EdgeConv max aggregation: in = [A | B] [n][2c], in2 = the k-NN table [n][k] -> out [n][c]
 * = LReLU_slope(max over the k neighbours of A + B + bias b). */
typedef struct ckp__edgeconv_op {
    int32_t n, c, k;
    float slope;
} ckp__edgeconv_op;

/* PATCH: patch gather: in = the 2x2 patch conv output [grid+1][grid+1][p] -> columns 0..4p-1 of
 * out [n][ldo], at the cells of the current ids (CKP__B_X_ID, CKP__B_Y_ID) times CKP__B_ROI. */
typedef struct ckp__patch_op {
    int32_t n, grid, p, ldo;
} ckp__patch_op;

/* TRANSPOSE: out [cols][rows] = in [rows][cols] transposed. */
typedef struct ckp__transpose_op {
    int32_t rows, cols;
} ckp__transpose_op;

/* INITDEC: init head decode of in [n][1 + 2 bits] into the fixed outputs (logits, ids, roi). */
typedef struct ckp__initdec_op {
    int32_t n, bits;
} ckp__initdec_op;

/* BITUPD: refinement bit update of code level `level` from in [n][2] (logits and ids in place). */
typedef struct ckp__bitupd_op {
    int32_t n, level;
} ckp__bitupd_op;

/* COPYCOLS: columns off .. off+c-1 of out [n][ldd] = in [n][c]. */
typedef struct ckp__copycols_op {
    int32_t n, c, ldd, off;
} ckp__copycols_op;

/* WINO_OUT: Winograd output transform of tile rows ty0 .. ty0 + rows - 1: in = M
 * [16][rows * ceil(ow/2)][co] -> those rows of out [oh][ow][co] = act(bias b + res (may be -1) +
 * A^T M A). */
typedef struct ckp__wino_out_op {
    int32_t oh, ow, co, ty0, rows;
    ckp__conv_act act;
    float slope;
} ckp__wino_out_op;

#define CKP__OP_MEMBER(KIND, member, params, kernel) params member;
typedef struct ckp__op {
    uint8_t kind, group;
    int32_t in, in2, out, res; /* buffer ids, -1 = none */
    cl_mem w, b;               /* owned by the plan (model) */
    union {                    /* the parameters of `kind` */
        CKP__OP_KINDS(CKP__OP_MEMBER)
    };
} ckp__op;
#undef CKP__OP_MEMBER

/* Every buffer id op `o` reads or writes: in, in2, out, res and the fixed ids its kind uses
 * implicitly (PATCH, INITDEC, BITUPD; the k-NN id of EDGE is its in2), written to ids[], -1
 * entries skipped; returns the count (at most CKP__OP_MAX_BUFS). */
#define CKP__OP_MAX_BUFS 10
int ckp__op_buffers(const ckp__op *o, int32_t ids[CKP__OP_MAX_BUFS]);

typedef struct ckp__plan {
    ckp__op *ops;
    int32_t n_ops, cap_ops;
    size_t *buf_bytes;  /* per buffer id; 0 for ids bound at run time */
    int32_t *buf_share; /* per buffer id: the id whose storage it uses without the planner (the
                           Winograd scratch of every layer shares one; else itself) */
    int32_t n_bufs, cap_bufs, cap_share;
    cl_mem *knn; /* per object */
    int32_t n_objects;
    size_t weight_bytes; /* device bytes of packed weights */
    /* The activation memory plan (planner.c): buffer id i lives in arena buf_arena[i] at byte
     * offset buf_offset[i] (-1: no storage, size 0 or bound at run time). */
    int32_t *buf_arena;
    size_t *buf_offset;
    size_t *arena_bytes; /* [n_arenas], each at most the device's max allocation */
    int32_t n_arenas;
    size_t planned_bytes;     /* sum of arena_bytes */
    size_t lower_bound_bytes; /* the largest sum of simultaneously live buffers */
    size_t unplanned_bytes;   /* what a session allocates without the planner */
} ckp__plan;

/* Plans the activation memory of `p` (planner.c): live ranges from the op list, offsets aligned
 * to `align` bytes, arenas of at most `cap` bytes. Fills buf_arena .. unplanned_bytes. */
ckp_status ckp__plan_memory(ckp__plan *p, size_t align, size_t cap);

/* Builds the plan for validated weights (packs + uploads every layer). */
ckp_status ckp__plan_build(ckp_context *ctx, const ckp_weights *w, ckp__plan **out);
void ckp__plan_free(ckp__plan *p);

extern const char *const ckp__op_kernel_names[CKP__OP_COUNT];
extern const char *const ckp__op_group_names[CKP__G_COUNT];

#endif /* CKP_NETWORK_H */
