/* cli_common.h — shared pieces of the `checkerpose` command-line tool. */
#ifndef CKP_CLI_COMMON_H
#define CKP_CLI_COMMON_H
#include <stdio.h>

#include "checkerpose/checkerpose.h"

int cli_usage(void);
/* "fx,fy,cx,cy" -> camera (skew 0); 1 on success. */
int cli_parse_K(const char *s, ckp_camera *cam);
void cli_print_pose_json(FILE *f, const ckp_pose *pose);
/* "auto" | "none" | "visible" | "full" -> CKP_MASK_*; 1 on success. */
int cli_parse_mask_filter(const char *s, int32_t *out);
/* The decoding / RANSAC options of estimate and bop-run, applied to *ep: --cell-centre (decode a
 * keypoint to its cell centre instead of the official top-left corner), --mask-filter
 * auto|none|visible|full, --ransac-px P (inlier threshold, > 0; official 2), --ransac-iters N
 * (1..10^6; official 150), --ransac-refine 0|1 (LM on the inliers, default 1),
 * --ransac-confidence C (0 < C < 1; official 0.99). Returns 1 when
 * argv[*i] is one of them (*i then indexes its last word), 0 when it is not, -1 on a bad value. */
int cli_decode_option(int argc, char **argv, int *i, ckp_estimate_params *ep);
/* CKP_MASK_* -> its --mask-filter name ("?" for others). */
const char *cli_mask_filter_name(int32_t f);
int cli_solve_pnp(int argc, char **argv);
int cli_estimate(int argc, char **argv);
#endif
