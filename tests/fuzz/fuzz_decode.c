/*
 * fuzz_decode.c — libFuzzer harness for ckp_decode_keypoints, then the decoded 2D points into
 * ckp_solve_pnp_ransac with intrinsics K read from the input.
 *
 * Input bytes → n, code_bits, the crop box (raw doubles: NaN, Inf, 1e300, negative ...), the
 * decode parameters, then the network outputs (roi logits, ids, per-bit logits, segmentation
 * logits; raw floats incl. NaN) and K. Asserts: on CKP_OK, n_valid equals the number of
 * valid[] flags, every valid keypoint has an id in range (so its uv is box + id·cell) and
 * every invalid keypoint is (0, 0); on error every output is zero.
 */
#include <math.h>

#include "checkerpose/checkerpose.h"
#include "fuzz_common.h"

#define MAX_KP 512

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    fz f = {data, size, 0};
    uint8_t mode = fz_u8(&f);
    int32_t n = 1 + (int32_t)(fz_u16(&f) % MAX_KP);
    /* Range checks: n <= 0 only (the API zeroes n outputs before checking, so a larger n must
     * come with arrays that big). */
    if ((mode & 0xC0) == 0xC0) n = -(int32_t)(fz_u32(&f) & 0x7fffffff);
    int32_t code_bits = (mode & 0x20) ? (int32_t)(int8_t)fz_u8(&f) : 1 + fz_u8(&f) % 8;
    double box[4];
    for (int i = 0; i < 4; ++i)
        box[i] = (mode & 0x10) ? fz_f64(&f) : fz_num(&f, 512);
    ckp_decode_params p;
    ckp_decode_params_init(&p);
    uint8_t pm = fz_u8(&f);
    p.cell_centre = pm & 1;
    p.mask_filter = (pm >> 1) % 3;
    if (pm & 0x80) p.mask_filter = (int32_t)(int8_t)fz_u8(&f);
    if (pm & 0x40) p.struct_size = fz_u8(&f);

    const int32_t nn = n >= 1 && n <= MAX_KP ? n : 0; /* values read for the n keypoints */
    const int cb = code_bits >= 1 && code_bits <= 8 ? code_bits : 8;
    const size_t G = (size_t)1 << cb;
    static float roi[MAX_KP], xl[8 * MAX_KP], yl[8 * MAX_KP], seg[2 * 256 * 256];
    static int32_t xid[MAX_KP], yid[MAX_KP];
    for (int32_t i = 0; i < nn; ++i) {
        uint8_t k = fz_u8(&f);
        roi[i] = (k & 1) ? fz_f32(&f) : (k & 2) ? 1.0f : -1.0f;
        if (k & 4)
            xid[i] = (int32_t)fz_u32(&f), yid[i] = (int32_t)fz_u32(&f);
        else
            xid[i] = (int32_t)(fz_u16(&f) % (G + 2)) - 1,
            yid[i] = (int32_t)(fz_u16(&f) % (G + 2)) - 1;
    }
    for (size_t i = 0; i < (size_t)cb * (size_t)nn; ++i) {
        xl[i] = (mode & 8) ? fz_f32(&f) : 0.5f;
        yl[i] = (mode & 8) ? fz_f32(&f) : -0.5f;
    }
    /* seg (only when a mask filter will read it): a byte per cell (sign; 0xFF = NaN), visible
     * map then full map, the remaining input bytes repeated */
    const int small =
        code_bits == cb; /* code_bits 9..12: valid, but no per-bit/seg arrays that big */
    const int use_seg = small && (mode & 1) && p.mask_filter != CKP_MASK_NONE;
    if (use_seg) {
        const size_t left = f.n - f.i;
        for (size_t i = 0, k = 0; i < 2 * G * G; ++i) {
            uint8_t b = left ? f.d[f.i + k] : 0;
            if (left && ++k == left) k = 0;
            seg[i] = b == 0xFF ? NAN : (float)((int)b - 100);
        }
    }
    ckp_net_outputs net = {roi,
                           (small && (mode & 4)) ? xl : NULL,
                           (small && (mode & 2)) ? yl : NULL,
                           use_seg ? seg : NULL,
                           xid,
                           yid};
    if ((pm & 0x30) == 0x30) net.roi_logits = NULL; /* API misuse */
    static double uv[2 * MAX_KP];
    static uint8_t valid[MAX_KP];
    memset(uv, 0x7F, sizeof uv);
    memset(valid, 0xCC, sizeof valid);
    int32_t n_valid = -7;
    ckp_status st = ckp_decode_keypoints(&net, n, code_bits, box, &p, uv, valid, &n_valid);
    if (st != CKP_OK) {
        FZ_CHECK(n_valid == 0, "n_valid %d on error", n_valid);
        if (n >= 1 && n <= MAX_KP)
            for (int32_t i = 0; i < n; ++i)
                FZ_CHECK(!valid[i] && uv[2 * i] == 0 && uv[2 * i + 1] == 0, "output %d not zeroed",
                         i);
        return 0;
    }
    FZ_CHECK(n >= 1 && n <= MAX_KP && code_bits >= 1 && code_bits <= 12, "OK for n %d code_bits %d",
             n, code_bits);
    int32_t c = 0;
    for (int32_t i = 0; i < n; ++i) {
        if (!valid[i]) {
            FZ_CHECK(uv[2 * i] == 0 && uv[2 * i + 1] == 0, "invalid keypoint %d has uv", i);
            continue;
        }
        FZ_CHECK(valid[i] == 1, "valid[%d] = %u", i, valid[i]);
        const int64_t GG = (int64_t)1 << code_bits;
        FZ_CHECK(xid[i] >= 0 && xid[i] < GG && yid[i] >= 0 && yid[i] < GG,
                 "id out of range accepted");
        FZ_CHECK(roi[i] > 0, "keypoint %d valid with roi logit %g", i, (double)roi[i]);
        ++c;
    }
    FZ_CHECK(c == n_valid, "n_valid %d, flags %d", n_valid, c);

    /* The decoded points go into PnP with K from the input and the model points from bytes. */
    if (c >= 1 && (mode & 0x40)) {
        ckp_camera cam = {fz_num(&f, 2000), fz_num(&f, 2000), fz_num(&f, 1000), fz_num(&f, 1000),
                          0};
        static double p3[3 * MAX_KP];
        for (int32_t i = 0; i < n; ++i)
            for (int a = 0; a < 3; ++a)
                p3[3 * i + a] = (int8_t)fz_u8(&f) * 0.8;
        ckp_ransac_params rp;
        ckp_ransac_params_init(&rp);
        rp.max_iterations = 1 + fz_u8(&f) % 20;
        ckp_pnp_result r;
        st = ckp_solve_pnp_ransac(p3, uv, valid, n, &cam, &rp, &r, NULL);
        if (st == CKP_OK) {
            FZ_CHECK(r.pose.t[2] > 0 && isfinite(r.pose.t[0]) && isfinite(r.pose.t[1]), "bad t");
            double det = r.pose.R[0] * (r.pose.R[4] * r.pose.R[8] - r.pose.R[5] * r.pose.R[7]) -
                         r.pose.R[1] * (r.pose.R[3] * r.pose.R[8] - r.pose.R[5] * r.pose.R[6]) +
                         r.pose.R[2] * (r.pose.R[3] * r.pose.R[7] - r.pose.R[4] * r.pose.R[6]);
            FZ_CHECK(fabs(det - 1) < 1e-6, "det %g", det);
        }
    }
    return 0;
}
