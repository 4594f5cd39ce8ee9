/*
 * pnp_internal.h — private: what the PnP sources share (not installed). camera.c validates the
 * intrinsics and normalises image points, epnp.c is the EPnP solver, ransac.c holds the
 * working set (pnp_ctx), the RANSAC driver, Levenberg-Marquardt, the public solvers and the
 * reprojection statistics. The working set is built by ransac.c and read by the EPnP solver:
 * model points centred on their centroid and scaled to unit RMS, image points multiplied by
 * K⁻¹; poses inside the solvers are in that normalised frame.
 */
#ifndef CKP_PNP_INTERNAL_H
#define CKP_PNP_INTERNAL_H

#include <stdint.h>

#include "ckp_internal.h"

#define CKP__PNP_SAMPLE_SIZE 5         /* points per RANSAC hypothesis (minimal EPnP sample) */
#define CKP__PNP_DEGENERATE_RATIO 1e-6 /* σ2/σ1 below this: rank <= 1                     */

typedef struct ckp__pnp_ctx {
    int32_t m;                 /* usable correspondences                              */
    int32_t *orig;             /* m: index in the caller's arrays                     */
    double *X, *Y, *Z;         /* m: normalised model points (centred, unit RMS)      */
    double *xn, *yn;           /* m: normalised image points K⁻¹·(u, v, 1)            */
    double *alpha;             /* 4m: EPnP barycentric coordinates (scratch)          */
    int32_t *sel;              /* m: index list of a subset (scratch)                 */
    uint8_t *inl, *tmp, *best; /* m: inlier flags (scratch)                          */
    double centre[3], scale;   /* model point = scale·normalised + centre             */
    double fx, fy, skew;       /* pixel error = [fx skew; 0 fy]·(normalised error)    */
    double thr2;               /* squared inlier threshold, px²                       */
    void *block;               /* the single allocation                               */
} ckp__pnp_ctx;

/* Accumulates the upper triangle of a 3×3 scatter matrix (row-major). */
static inline void ckp__cov3_add(double *cov, double dx, double dy, double dz)
{
    cov[0] += dx * dx;
    cov[1] += dx * dy;
    cov[2] += dx * dz;
    cov[4] += dy * dy;
    cov[5] += dy * dz;
    cov[8] += dz * dz;
}

/* Copies the upper triangle of a 3×3 matrix into the lower one. */
static inline void ckp__cov3_symmetrize(double *cov)
{
    cov[3] = cov[1];
    cov[6] = cov[2];
    cov[7] = cov[5];
}

/* ---- camera.c -------------------------------------------------------------------------------- */

/* 1 and (*xn, *yn) = K⁻¹·(p2, 1) when the model point p3 (mm) is finite and within range and
 * the image point p2 (px) is finite and its normalised coordinates are within range; else 0
 * (the outputs are then untouched). */
int ckp__pnp_usable_point(const double *p3, const double *p2, const ckp_camera *cam, double *xn,
                          double *yn);
/* Sum of squared pixel errors of (R, t) (normalised frame) over the subset sel[0..k) (sel NULL:
 * the first k points); +Inf if a point is at depth <= 0. */
double ckp__pnp_subset_cost(const ckp__pnp_ctx *c, const int32_t *sel, int32_t k, const double *R,
                            const double *t);

/* ---- epnp.c ---------------------------------------------------------------------------------- */

/* ckp__epnp_solve's null-space modes: REDUCED eliminates the x, y coordinates of the control
 * points (RANSAC hypotheses), FULL takes the eigenvectors of the whole MᵀM (final fits). */
enum { CKP__EPNP_REDUCED = 0, CKP__EPNP_FULL = 1 };

/* EPnP on the subset sel[0..k) of the working set (sel NULL: the first k points). Returns 0 and
 * the pose in the normalised frame, or -1 (degenerate subset, numerical failure, no candidate
 * in front). Writes c->alpha[0 .. 4k) and nothing else of *c. */
int ckp__epnp_solve(const ckp__pnp_ctx *c, const int32_t *sel, int32_t k, int mode, double R[9],
                    double t[3]);

/* The rotation maximising tr(Rᵀ·H) by SVD: R = U·diag(1, 1, ±1)·Vᵀ for H = U·S·Vᵀ (det R = +1).
 * H may be R itself (then R is re-orthonormalised: its polar factor). */
void ckp__pnp_svd_rotation(const double H[9], double R[9]);

#endif /* CKP_PNP_INTERNAL_H */
