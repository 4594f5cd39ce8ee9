/* cli_common.h — shared pieces of the `checkerpose` command-line tool. */
#ifndef CKP_CLI_COMMON_H
#define CKP_CLI_COMMON_H
#include <stdio.h>

#include "checkerpose/checkerpose.h"

int cli_usage(void);
/* "fx,fy,cx,cy" -> camera (skew 0); 1 on success. */
int cli_parse_K(const char *s, ckp_camera *cam);
void cli_print_pose_json(FILE *f, const ckp_pose *pose);
int cli_solve_pnp(int argc, char **argv);
int cli_estimate(int argc, char **argv);
#endif
