/*
 * cli_pnp.c — `checkerpose solve-pnp --in corr.json --K fx,fy,cx,cy [--json out.json]`:
 * RANSAC-EPnP on correspondences from elsewhere. corr.json =
 * {"points3d_mm": [[x,y,z],...], "points2d_px": [[u,v],...]}.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "checkerpose/checkerpose.h"
#include "cli_common.h"
#include "json.h"

#define MAX_CORR 1000000

int cli_parse_K(const char *s, ckp_camera *cam)
{
    double v[4];
    char *end;
    const char *p = s;
    for (int i = 0; i < 4; ++i) {
        v[i] = strtod(p, &end);
        if (end == p || (i < 3 && *end != ',') || (i == 3 && *end != '\0')) return 0;
        p = end + 1;
    }
    memset(cam, 0, sizeof *cam);
    cam->fx = v[0], cam->fy = v[1], cam->cx = v[2], cam->cy = v[3];
    return 1;
}

void cli_print_pose_json(FILE *f, const ckp_pose *pose)
{
    fprintf(f, "\"R\": [");
    for (int i = 0; i < 9; ++i) fprintf(f, i ? ", %.17g" : "%.17g", pose->R[i]);
    fprintf(f, "], \"t_mm\": [%.17g, %.17g, %.17g]", pose->t[0], pose->t[1], pose->t[2]);
}

static int read_points(const json_value *arr, size_t dim, double **out, size_t *n, const char *field)
{
    if (!arr || arr->type != JSON_ARRAY) {
        fprintf(stderr, "checkerpose: corr.json: '%s' must be an array\n", field);
        return 0;
    }
    if (arr->n > MAX_CORR) {
        fprintf(stderr, "checkerpose: corr.json: '%s' has %zu points, the limit is %d\n", field, arr->n, MAX_CORR);
        return 0;
    }
    *out = (double *)malloc(sizeof(double) * dim * (arr->n ? arr->n : 1));
    if (!*out) return 0;
    for (size_t i = 0; i < arr->n; ++i)
        if (!json_numbers(&arr->items[i], *out + dim * i, dim)) {
            fprintf(stderr, "checkerpose: corr.json: %s[%zu] is not an array of %zu numbers\n", field, i, dim);
            free(*out);
            *out = NULL;
            return 0;
        }
    *n = arr->n;
    return 1;
}

int cli_solve_pnp(int argc, char **argv)
{
    const char *in = NULL, *K = NULL, *json_out = NULL;
    for (int i = 0; i < argc; ++i) {
        if (!strcmp(argv[i], "--in") && i + 1 < argc) in = argv[++i];
        else if (!strcmp(argv[i], "--K") && i + 1 < argc) K = argv[++i];
        else if (!strcmp(argv[i], "--json") && i + 1 < argc) json_out = argv[++i];
        else return cli_usage();
    }
    ckp_camera cam;
    if (!in || !K) return cli_usage();
    if (!cli_parse_K(K, &cam)) {
        fprintf(stderr, "checkerpose: --K must be fx,fy,cx,cy\n");
        return 2;
    }
    char err[256];
    json_value *root = json_parse_file(in, err, sizeof err);
    if (!root) {
        fprintf(stderr, "checkerpose: %s\n", err);
        return 1;
    }
    double *p3 = NULL, *p2 = NULL;
    size_t n3 = 0, n2 = 0;
    int rc = 1;
    if (read_points(json_get(root, "points3d_mm"), 3, &p3, &n3, "points3d_mm") &&
        read_points(json_get(root, "points2d_px"), 2, &p2, &n2, "points2d_px")) {
        if (n3 != n2) {
            fprintf(stderr, "checkerpose: corr.json: %zu 3D points but %zu 2D points\n", n3, n2);
        } else {
            ckp_ransac_params rp;
            ckp_ransac_params_init(&rp);
            ckp_pnp_result res;
            ckp_status st = ckp_solve_pnp_ransac(p3, p2, NULL, (int32_t)n3, &cam, &rp, &res, NULL);
            if (st != CKP_OK) {
                printf("%s\n", ckp_status_name(st));
                fprintf(stderr, "checkerpose: %s: %s\n", ckp_status_name(st), ckp_last_error_message());
            } else {
                printf("CKP_OK: %d of %d correspondences are inliers, reprojection RMSE %.3f px\n", res.n_inliers,
                       res.n_valid, res.reproj_rmse_px);
                printf("R = [%.6f %.6f %.6f; %.6f %.6f %.6f; %.6f %.6f %.6f]\nt = [%.3f %.3f %.3f] mm\n", res.pose.R[0],
                       res.pose.R[1], res.pose.R[2], res.pose.R[3], res.pose.R[4], res.pose.R[5], res.pose.R[6],
                       res.pose.R[7], res.pose.R[8], res.pose.t[0], res.pose.t[1], res.pose.t[2]);
                rc = 0;
            }
            if (json_out) {
                FILE *f = fopen(json_out, "w");
                if (!f) {
                    fprintf(stderr, "checkerpose: cannot write '%s'\n", json_out);
                    rc = 1;
                } else {
                    fprintf(f, "{\"status\": \"%s\", ", ckp_status_name(st));
                    cli_print_pose_json(f, &res.pose);
                    fprintf(f, ", \"n_valid\": %d, \"n_inliers\": %d, \"reproj_rmse_px\": %.9g}\n", res.n_valid,
                            res.n_inliers, res.reproj_rmse_px);
                    fclose(f);
                }
            }
        }
    }
    free(p3);
    free(p2);
    json_free(root);
    return rc;
}
