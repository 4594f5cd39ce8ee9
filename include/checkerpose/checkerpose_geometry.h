/*
 * checkerpose_geometry.h — cameras, poses, RANSAC-EPnP and pose-error metrics; part of the
 * public C API of checkerpose, and its manual. Included by checkerpose.h; it can also be
 * included on its own (it then includes checkerpose.h, so the whole C API).
 *
 * Nothing here needs OpenCL, a context or a model: every function is plain C on caller-owned
 * arrays, reentrant, touches no global state but the thread-local error text, and may be
 * called from any number of threads at once.
 *
 * Conventions (besides those of checkerpose.h): mm and pixels (pixel centres at integers); the
 * camera frame is x right, y down, z forward. Points are interleaved doubles, n×3 (3D) and n×2
 * (2D); a `valid` mask is n bytes, non-zero = use. R is row-major (cv::Mat CV_64F, BOP
 * `cam_R_m2c`; Eigen needs a RowMajor map). n < 0 is CKP_E_INVALID_ARG, n >
 * CKP_GEOMETRY_MAX_POINTS CKP_E_LIMIT. On error every output (masks included) is zeroed and the
 * error text names the argument. Only scratch memory is allocated (CKP_E_NOMEM) and no caller
 * pointer is kept.
 */
/* Before the include guard on purpose: checkerpose.h defines CKP_API and ckp_status, then includes
 * this header and checkerpose_pose.h (which needs this one) itself. Entering through it puts the
 * API in dependency order (checkerpose.h, geometry, image, pose) whichever header comes first. */
#include "checkerpose/checkerpose.h"

#ifndef CHECKERPOSE_GEOMETRY_H
#define CHECKERPOSE_GEOMETRY_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Largest point count accepted by the PnP solvers and the metrics (2^24). */
#define CKP_GEOMETRY_MAX_POINTS 16777216

/* ============================================================================================
 * Camera intrinsics
 * ============================================================================================
 * Pinhole, no distortion (undistort 2D points first), pixels: K = [fx skew cx; 0 fy cy; 0 0 1],
 * u = fx·x/z + skew·y/z + cx, v = fy·y/z + cy. BOP `cam_K`: ckp_camera_from_matrix(). */
typedef struct ckp_camera {
    double fx, fy; /* focal lengths (px), must lie in [1, 1e6]                           */
    double cx, cy; /* principal point (px)                                               */
    double skew;   /* K[0][1] (px); 0 for every common camera; |skew| <= fx required     */
} ckp_camera;

/* Checks intrinsics (doc/bad-inputs.md §3.4). CKP_E_INTRINSICS for: K1 fx or fy <= 0 / NaN / Inf;
 * K2 fx or fy outside [1, 1e6]; K3 |cx − W/2| > 2·W or |cy − H/2| > 2·H (a dimension of 0
 * skips its check; cx, cy must be finite anyway); K4 skew not finite or |skew| > fx.
 * CKP_E_INVALID_ARG for K5 cam == NULL or a negative image size. Every function here that
 * takes a camera runs this check with img_w = img_h = 0. */
CKP_API ckp_status ckp_camera_validate(const ckp_camera *cam, int32_t img_w, int32_t img_h);

/* *out from a row-major K (BOP `cam_K`, cv::Mat data), validated as above; K[3], K[6], K[7]
 * must be 0 and K[8] 1 (within 1e-12), else CKP_E_INTRINSICS (K4). NULL: CKP_E_INVALID_ARG. */
CKP_API ckp_status ckp_camera_from_matrix(const double K[9], ckp_camera *out);

/* ============================================================================================
 * Pose
 * ============================================================================================
 * Model → camera, X_cam = R·X_model + t (t in mm); also used for model → model symmetries.
 * A solver's CKP_OK pose has ||RᵀR − I||_F < 1e-6, det R = +1, finite values, t[2] > 0. */
typedef struct ckp_pose {
    double R[9]; /* row-major rotation */
    double t[3]; /* translation, mm    */
} ckp_pose;

/* ============================================================================================
 * RANSAC-EPnP
 * ============================================================================================
 * The role of cv::solvePnPRansac(..., SOLVEPNP_EPNP) in the CheckerPose reference (150
 * iterations, 2 px, confidence 0.99), with failures reported as status codes:
 *
 *  1. Filtering. A selected correspondence is usable when its 5 coordinates are finite, every
 *     |3D coordinate| <= 1e100 mm and the 2D point lies within 1e6 focal lengths of the
 *     principal point. Others are skipped; none usable -> CKP_E_NUMERIC; fewer than
 *     min_points -> CKP_E_PNP_TOO_FEW.
 *  2. Normalisation: 3D centred and scaled to unit RMS (Hartley-style, so ×1e30 solves like
 *     ×1), 2D mapped through K⁻¹.
 *  3. Degeneracy: σ2/σ1 < 1e-6 for the centred 3D cloud (identical, collinear, two-valued)
 *     -> CKP_E_PNP_DEGENERATE. Coplanar clouds use EPnP's planar variant.
 *  4. Hypotheses. Each iteration draws 5 distinct correspondences with a xoshiro256** generator
 *     seeded from `seed` through splitmix64, solves EPnP on them (β-solutions N = 2…4 — for 5
 *     points the null space is exactly 2-D, so N = 1 is skipped there; fits on more points use
 *     N = 1…4 — each refined by Gauss-Newton, the one with the lowest reprojection error kept)
 *     and counts the inliers: points in front of the camera whose reprojection error is
 *     < reproj_threshold_px.
 *     Degenerate samples are skipped (still counted). A new best is re-fitted by EPnP on its
 *     inliers (local optimisation) while that adds inliers.
 *  5. Adaptive stop (adaptive = 1): budget log(1 − confidence) / log(1 − w⁵), w = best inlier
 *     ratio (OpenCV's RANSACUpdateNumIters), never above max_iterations.
 *  6. Final fit: EPnP on all inliers, then (refine = 1) Levenberg-Marquardt on (rotation, t)
 *     over the squared pixel errors, re-selecting inliers (<= 3 rounds). The pose needs
 *     >= min_points and >= min_inlier_ratio·n_valid inliers, t_z > 0 and every inlier in
 *     front (cheirality), else -> CKP_E_PNP_NO_CONSENSUS.
 *     The ratio rejects what a missed consensus leaves: a pose fitted to its own sample plus
 *     a few chance points (OpenCV returns those as success). Set it to 0 for data with more
 *     than ~90 % outliers, and raise max_iterations then.
 *
 * Determinism: same inputs, parameters and seed give a bit-identical result (same build).
 *
 * Typical cost (512 correspondences, 150 iterations, one x86 core): about 1 ms, 5–10× less
 * than cv::solvePnPRansac with the same settings (tests/geometry/bench_pnp.cpp).
 */
typedef struct ckp_ransac_params {
    uint32_t struct_size;       /* set by ckp_ransac_params_init(); must be sizeof(*this)    */
    int32_t max_iterations;     /* 150; accepted range [1, 1000000]                          */
    double reproj_threshold_px; /* 2.0; a point is an inlier when its error is < this; > 0   */
    double confidence;          /* 0.99; in the open interval (0, 1); used when adaptive = 1 */
    int32_t min_points;         /* 6 (CheckerPose's rule); range [5, 2^24]; minimum number of
                                 * usable correspondences AND of final inliers              */
    uint64_t seed;              /* 0; any value is valid; fixes the sample sequence          */
    int32_t refine;             /* 1: LM refinement on the inliers; 0: EPnP on inliers only  */
    int32_t adaptive;           /* 1: adaptive iteration count; 0: always max_iterations     */
    double min_inlier_ratio;    /* 0.10; in [0, 1]; the final pose must explain at least this
                                 * fraction of the usable points (see step 6)                */
    int32_t sampler;            /* CKP_SAMPLER_PROSAC (default) or CKP_SAMPLER_UNIFORM; used
                                 * only when confidences are given (ckp_solve_pnp_ransac_conf),
                                 * sampling is uniform otherwise                             */
} ckp_ransac_params;

/* How RANSAC draws its 5-point samples (ckp_ransac_params.sampler). */
#define CKP_SAMPLER_UNIFORM 0 /* uniformly from every usable point (official) */
#define CKP_SAMPLER_PROSAC                                                                         \
    1 /* PROSAC (Chum & Matas, CVPR 2005): from the most confident points first, the set       \
         growing on its schedule until it holds every point (then uniform). It stops, besides   \
         the adaptive rule, once a sample from the current set would have been outlier-free    \
         with probability `confidence` at the set's inlier ratio (maximality), provided the     \
         set's inliers are more than chance would give (non-randomness, 5 % level). */

/* Sets struct_size and the defaults listed above. NULL is a no-op. */
CKP_API void ckp_ransac_params_init(ckp_ransac_params *p);

/* P7 outcomes (512 points): 70 % outliers are found in most scenes at 150 iterations and in all
 * with max_iterations = 5000 (the adaptive rule stops near 1900); 90 % outliers give
 * CKP_E_PNP_NO_CONSENSUS unless min_inlier_ratio = 0 and max_iterations ~ 1e5. */

/* Result of a PnP solve. */
typedef struct ckp_pnp_result {
    ckp_pose pose;         /* model → camera                                                */
    int32_t n_valid;       /* usable correspondences after filtering (step 1)               */
    int32_t n_inliers;     /* inliers of the final pose (EPnP: all n_valid points)          */
    double reproj_rmse_px; /* RMS reprojection error over the inliers, pixels               */
    double inlier_ratio;   /* n_inliers / n_valid                                           */
    int32_t iterations;    /* RANSAC iterations run (EPnP: 0)                               */
} ckp_pnp_result;

/* Estimates the pose of an object from 2D-3D correspondences with RANSAC-EPnP (see above).
 *
 *   pts3d_mm         n×3 model points, mm                                   (required)
 *   pts2d_px         n×2 image points, px                                   (required)
 *   valid            n bytes, non-zero = use this correspondence; NULL = use all
 *   n                number of correspondences, 0 <= n <= CKP_GEOMETRY_MAX_POINTS
 *   cam              intrinsics (required; validated as ckp_camera_validate(cam, 0, 0))
 *   p                parameters; NULL = defaults of ckp_ransac_params_init()
 *   out              result (required)
 *   out_inlier_mask  n bytes written with 1 for the final inliers, 0 elsewhere; NULL = skip
 *
 * Returns
 *   CKP_OK                  pose found; every field of *out set
 *   CKP_E_INVALID_ARG       NULL pts3d_mm/pts2d_px/out, n < 0, bad *p: struct_size,
 *                           max_iterations outside [1, 1e6], threshold <= 0 or not finite,
 *                           confidence outside (0, 1) or NaN, min_points outside [5, 2^24],
 *                           refine/adaptive not 0 or 1, min_inlier_ratio outside [0, 1] (K5, P12)
 *   CKP_E_INTRINSICS        cam fails ckp_camera_validate()                    (K1–K4)
 *   CKP_E_LIMIT             n > CKP_GEOMETRY_MAX_POINTS
 *   CKP_E_NUMERIC           selected points exist but none is usable (all NaN/Inf)  (P9, P15)
 *   CKP_E_PNP_TOO_FEW       fewer than min_points usable points                     (P1, P2)
 *   CKP_E_PNP_DEGENERATE    usable 3D points identical, collinear or two-valued     (P3, P5)
 *   CKP_E_PNP_NO_CONSENSUS  no hypothesis reached min_points inliers in front of the camera,
 *                           or the final pose failed the cheirality check           (P6, P10)
 *   CKP_E_NOMEM             scratch allocation failed (one block of about 84 bytes per point)
 * On error *out and out_inlier_mask (if given) are zeroed.
 *
 * Thread safety: reentrant; the arrays are only read (outputs only written). */
CKP_API ckp_status ckp_solve_pnp_ransac(const double *pts3d_mm, const double *pts2d_px,
                                        const uint8_t *valid, int32_t n, const ckp_camera *cam,
                                        const ckp_ransac_params *p, ckp_pnp_result *out,
                                        uint8_t *out_inlier_mask);

/* ckp_solve_pnp_ransac with a confidence per correspondence (n values in [0, 1], e.g.
 * ckp_keypoint_confidence: the probability that the 2D point is right), which orders the
 * PROSAC sampler (p->sampler; with CKP_SAMPLER_UNIFORM, or confidence NULL, this is exactly
 * ckp_solve_pnp_ransac). Errors as there, and CKP_E_INVALID_ARG for a confidence of a usable
 * point that is NaN or outside [0, 1]. Ties keep the input order. */
CKP_API ckp_status ckp_solve_pnp_ransac_conf(const double *pts3d_mm, const double *pts2d_px,
                                             const uint8_t *valid, const double *confidence,
                                             int32_t n, const ckp_camera *cam,
                                             const ckp_ransac_params *p, ckp_pnp_result *out,
                                             uint8_t *out_inlier_mask);

/* EPnP on all usable selected points, no RANSAC (outlier-free data, known inlier sets): same
 * filtering and degeneracy rules, minimum 5 points (4 non-coplanar points defeat EPnP's
 * linearisation), null space of the full 12×12 (planar 9×9)
 * MᵀM, refine = 1 adds LM. t_z <= 0 or a point behind -> CKP_E_PNP_NO_CONSENSUS. No threshold:
 * judge reproj_rmse_px (over all points); n_inliers = n_valid, iterations = 0. */
CKP_API ckp_status ckp_solve_pnp_epnp(const double *pts3d_mm, const double *pts2d_px,
                                      const uint8_t *valid, int32_t n, const ckp_camera *cam,
                                      int32_t refine, ckp_pnp_result *out);

/* Reprojection statistics of a pose on correspondences (e.g. to judge a pose from any source).
 * A point is an inlier when it is in front of the camera (depth > 0) and its pixel error is
 * < threshold_px. */
typedef struct ckp_reproj_stats {
    int32_t n_valid;        /* selected and usable correspondences (same rule as the solver) */
    int32_t n_inliers;      /* inliers among them                                            */
    int32_t n_behind;       /* usable points at depth <= 0                                   */
    double inlier_ratio;    /* n_inliers / n_valid (0 when n_valid = 0)                      */
    double rmse_inliers_px; /* RMS error over the inliers (0 when there are none)            */
    double rmse_all_px;     /* RMS error over the usable points in front of the camera       */
    double max_err_px;      /* largest error over the usable points in front of the camera   */
} ckp_reproj_stats;

/* Computes ckp_reproj_stats for `pose` on the n correspondences (arrays as for the solver).
 * out_inlier_mask (n bytes, nullable) receives 1 for inliers; out_err_px (n doubles, nullable)
 * receives each point's pixel error, +Inf for points behind the camera and NaN for unselected
 * or unusable ones. threshold_px must be > 0 and finite. The pose must be finite
 * (CKP_E_NUMERIC otherwise). Other errors as for ckp_solve_pnp_ransac(). */
CKP_API ckp_status ckp_reprojection_stats(const double *pts3d_mm, const double *pts2d_px,
                                          const uint8_t *valid, int32_t n, const ckp_camera *cam,
                                          const ckp_pose *pose, double threshold_px,
                                          ckp_reproj_stats *out, uint8_t *out_inlier_mask,
                                          double *out_err_px);

/* ============================================================================================
 * Pose-error metrics (BOP toolkit definitions, `bop_toolkit_lib/pose_error.py`)
 * ============================================================================================
 * Inputs: estimated and ground-truth poses, model points pts_mm (n×3; BOP uses all vertices
 * of models/obj_XXXXXX.ply). Errors: CKP_E_INVALID_ARG (NULL, n <= 0), CKP_E_LIMIT, CKP_E_NUMERIC
 * (an input or the result not finite; the official evaluation maps NaN to 10000 mm),
 * CKP_E_INTRINSICS. tests/geometry/test_metrics.c matches tests/data/golden_pose_metrics.json
 * to ~1e-14 relative. */

/* ADD (Hinterstoisser et al.): mean over the points of ||(R_e·p + t_e) − (R_g·p + t_g)||, mm. */
CKP_API ckp_status ckp_add(const ckp_pose *est, const ckp_pose *gt, const double *pts_mm, int32_t n,
                           double *out_mm);

/* ADD-S / ADI: mean over the ground-truth-posed points of the distance to the NEAREST
 * estimate-posed point, mm (BOP `adi`: nearest neighbours from GT to estimate). Exact: a
 * uniform grid over the estimate-posed points is searched ring by ring with a distance bound,
 * so the answer equals brute force. Allocates O(n) scratch (CKP_E_NOMEM possible). */
CKP_API ckp_status ckp_adds(const ckp_pose *est, const ckp_pose *gt, const double *pts_mm,
                            int32_t n, double *out_mm);

/* BOP "proj" (Brachmann et al.): mean 2D distance between the projections of the points under
 * the two poses, pixels. Like BOP, no depth test is made (a point at depth 0 gives a non-finite
 * result -> CKP_E_NUMERIC). */
CKP_API ckp_status ckp_proj_error(const ckp_pose *est, const ckp_pose *gt, const ckp_camera *cam,
                                  const double *pts_mm, int32_t n, double *out_px);

/* Rotation error in degrees, BOP `re`: acos(clamp((trace(R_e·R_gᵀ) − 1)/2, −1, 1)), in
 * [0, 180]. R_gᵀ stands for BOP's inv(R_g) (equal for a rotation). Near 0 the acos form
 * resolves angles down to about 1e-6 degrees only; that is the BOP definition. */
CKP_API ckp_status ckp_rotation_error_deg(const double R_est[9], const double R_gt[9],
                                          double *out_deg);

/* Translation error ||t_e − t_g||, mm (BOP `te`). */
CKP_API ckp_status ckp_translation_error_mm(const double t_est[3], const double t_gt[3],
                                            double *out_mm);

/* ---- Symmetries (BOP models_info.json) ------------------------------------------------------
 * "symmetries_discrete" (4×4 row-major [R t; 0 0 0 1], mm) and "symmetries_continuous"
 * ({axis, offset}) expand as bop_toolkit_lib.misc.get_symmetry_transformations() does:
 * D = {identity, listed matrices...}; each continuous symmetry is sampled at i·2π/k, i = 0…k−1,
 * k = ceil(π / max_sym_disc_step) (BOP uses 0.01: k = 315), R about the normalised axis,
 * t = offset − R·offset, all samples forming C; result: for d in D, for c in C,
 * (R_c·R_d, R_c·t_d + t_c), or just D without continuous symmetries. */

/* Number of transforms ckp_bop_symmetries() will produce:
 * (1 + n_discrete) · (n_continuous > 0 ? n_continuous · k : 1).
 * max_sym_disc_step is only used when n_continuous > 0 and must then be finite and > 0.
 * CKP_E_LIMIT if the count exceeds 2^24 (or k exceeds 1e6). */
CKP_API ckp_status ckp_bop_symmetry_count(int32_t n_discrete, int32_t n_continuous,
                                          double max_sym_disc_step, int32_t *out_count);

/* Expands BOP symmetries (see above) into out_syms[0 .. count-1].
 *   discrete_4x4   n_discrete × 16 doubles (row-major 4×4 each); may be NULL if n_discrete = 0.
 *                  Each must be finite, have last row (0, 0, 0, 1) within 1e-6 and a rotation
 *                  block orthonormal within 1e-3 (det > 0), else CKP_E_INVALID_ARG.
 *   cont_axis      n_continuous × 3 doubles, each axis finite and non-zero.
 *   cont_offset    n_continuous × 3 doubles (mm), finite; NULL = all zero.
 *   out_syms       capacity `cap` entries; cap < count -> CKP_E_LIMIT.
 *   out_count      receives the number written.
 * Use ckp_bop_symmetry_count() to size out_syms. */
CKP_API ckp_status ckp_bop_symmetries(const double *discrete_4x4, int32_t n_discrete,
                                      const double *cont_axis, const double *cont_offset,
                                      int32_t n_continuous, double max_sym_disc_step,
                                      ckp_pose *out_syms, int32_t cap, int32_t *out_count);

/* MSSD (BOP19): min over symmetries S of max over points of
 * ||(R_e·p + t_e) − (R_g·R_S·p + R_g·t_S + t_g)||, mm. syms/n_syms as produced by
 * ckp_bop_symmetries() (identity included); syms == NULL with n_syms == 0 means identity only
 * (an object without symmetries). Every symmetry must be finite (CKP_E_NUMERIC). */
CKP_API ckp_status ckp_mssd(const ckp_pose *est, const ckp_pose *gt, const double *pts_mm,
                            int32_t n, const ckp_pose *syms, int32_t n_syms, double *out_mm);

/* MSPD (BOP19): as MSSD, with the maximum 2D distance between projections, pixels. */
CKP_API ckp_status ckp_mspd(const ckp_pose *est, const ckp_pose *gt, const ckp_camera *cam,
                            const double *pts_mm, int32_t n, const ckp_pose *syms, int32_t n_syms,
                            double *out_px);

/* ---- Aggregate scores -------------------------------------------------------------------- */

/* Area under the accuracy-threshold curve of PoseCNN / YCB-Video as computed by the official
 * CheckerPose `compute_auc_posecnn` (which takes metres and caps at 0.1 m): errors above
 * max_mm are misses, NaN and ±Inf are misses, the curve is the fraction of ALL n errors that
 * are <= d, integrated from 0 to max_mm as a VOC-style step area (the precision at the right
 * end of each interval) and normalised to [0, 1]. Pass max_mm = 100 for the official metric.
 * Where the official function returns NaN (no error within the cap) this returns 0.
 * n >= 1, max_mm > 0 and finite. Allocates n doubles of scratch (CKP_E_NOMEM possible). */
CKP_API ckp_status ckp_auc_posecnn(const double *errors_mm, int32_t n, double max_mm,
                                   double *out_auc);

/* Fraction of errors strictly below fraction·diameter_mm, the ADD(-S) pass rule of the
 * CheckerPose evaluation (fraction 0.02, 0.05, 0.10). NaN errors fail. diameter_mm and
 * fraction must be finite and > 0; n >= 1. */
CKP_API ckp_status ckp_pass_rate(const double *errors_mm, int32_t n, double diameter_mm,
                                 double fraction, double *out_rate);

#ifdef __cplusplus
}
#endif

#endif /* CHECKERPOSE_GEOMETRY_H */
