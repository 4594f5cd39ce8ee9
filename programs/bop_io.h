/*
 * bop_io.h — BOP dataset files for the `checkerpose bop-run` tool (and the geometry tests):
 * models_info.json, scene_camera.json / scene_gt.json / scene_gt_info.json, model PLY vertices
 * and detection files in the two formats in use (doc/conventions.md §6).
 *
 * Every reader treats its input as untrusted: on failure it returns 0 and writes a one-line
 * message naming the file and the field into err (cap bytes); nothing is left allocated and
 * the output struct is zeroed. Each reader has an in-memory twin, bop_parse_* (the same checks
 * and messages, with `name` in place of the path; tests/fuzz drives these).
 *
 * On success: every count is within the caps below, every id is an integer in [0, BOP_MAX_ID]
 * and every number is finite (the JSON reader rejects numbers that overflow a double); every
 * cam_R_m2c is a rotation (bop_rotation_problem).
 */
#ifndef CKP_EXAMPLES_BOP_IO_H
#define CKP_EXAMPLES_BOP_IO_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* ---- model PLY --------------------------------------------------------------------------------
 * `ascii 1.0` and `binary_little_endian 1.0`; the vertex element's x, y, z (any scalar type) are
 * returned as doubles, n×3 interleaved; other properties and elements (faces, lists) are skipped.
 * The vertex count is checked against the bytes the file holds before anything is allocated from
 * it, and capped at BOP_PLY_MAX_VERTICES. */
#define BOP_PLY_MAX_VERTICES 10000000
#define BOP_PLY_MAX_FILE_BYTES (2ull << 30)
int bop_read_ply_vertices(const char *path, double **out_xyz, int32_t *out_n, char *err,
                          size_t cap);
int bop_parse_ply_vertices(const void *data, size_t len, const char *name, double **out_xyz,
                           int32_t *out_n, char *err, size_t cap);

/* Caps of the JSON readers (and the id range: object, scene and image ids). */
#define BOP_MAX_ID 1000000000
#define BOP_MAX_MODELS 100000           /* objects in models_info.json */
#define BOP_MAX_SYM_DISCRETE 10000      /* symmetries_discrete per object */
#define BOP_MAX_SYM_CONTINUOUS 100      /* symmetries_continuous per object */
#define BOP_SCENE_MAX_IMAGES 100000     /* images in one scene_gt.json */
#define BOP_SCENE_MAX_INSTANCES 1000000 /* GT instances in one scene */
#define BOP_MAX_DETECTIONS 5000000      /* detections in one file */

/* ---- models_info.json --------------------------------------------------------------------------
 * Keys are obj_ids (each at most once); every object needs a diameter > 0. */
typedef struct bop_model_info {
    int32_t obj_id;
    double diameter_mm;
    int32_t n_sym_discrete;
    double *sym_discrete; /* n_sym_discrete × 16, row-major 4×4, mm */
    int32_t n_sym_continuous;
    double *sym_axis;   /* n × 3, never the zero vector */
    double *sym_offset; /* n × 3 (zeros when the file has no offset) */
} bop_model_info;

typedef struct bop_models_info {
    int32_t n;
    bop_model_info *models;
} bop_models_info;

/* Reads DIR/models_info.json, or DIR/models/models_info.json when the first does not exist. */
int bop_read_models_info(const char *dataset_dir, bop_models_info *out, char *err, size_t cap);
int bop_parse_models_info(const char *text, size_t len, const char *name, bop_models_info *out,
                          char *err, size_t cap);
const bop_model_info *bop_models_info_find(const bop_models_info *mi, int32_t obj_id);
void bop_models_info_free(bop_models_info *mi);

/* ---- one scene of a split -----------------------------------------------------------------------
 */
typedef struct bop_instance {
    int32_t im_id;
    int32_t gt_index; /* index in the image's scene_gt.json list */
    int32_t obj_id;
    double R[9], t[3]; /* cam_R_m2c (row-major), cam_t_m2c (mm) */
    double bbox_obj[4];
    double visib_fract; /* in [0, 1]; 1 when scene_gt_info.json has none */
} bop_instance;

typedef struct bop_image {
    int32_t im_id;
    double K[9];          /* cam_K, row-major */
    int32_t first, count; /* its instances: scene->inst[first .. first+count) */
} bop_image;

typedef struct bop_scene {
    int32_t scene_id;
    int32_t n_images;
    bop_image *images; /* sorted by im_id */
    int32_t n_inst;
    bop_instance *inst;
} bop_scene;

/* The numeric subdirectories of DIR/SPLIT, sorted; two names of one id (1 and 000001, or a
 * symbolic link) are an error naming both. */
int bop_list_scenes(const char *dataset_dir, const char *split, int32_t **out_ids, int32_t *out_n,
                    char *err, size_t cap);
/* Reads scene_camera.json, scene_gt.json and scene_gt_info.json of DIR/SPLIT/%06d. Every image
 * of scene_gt.json (each image id at most once) must have a cam_K, and scene_gt_info.json the
 * same number of entries. */
int bop_read_scene(const char *dataset_dir, const char *split, int32_t scene_id, bop_scene *out,
                   char *err, size_t cap);
/* The same from the three texts in that order (text[i] of len[i] bytes; name[i] in messages, or
 * the file's usual name when name or name[i] is NULL). */
int bop_parse_scene(const char *const text[3], const size_t len[3], const char *const name[3],
                    int32_t scene_id, bop_scene *out, char *err, size_t cap);
void bop_scene_free(bop_scene *s);

/* NULL when R (row-major 3×3) is a finite rotation: every entry finite, ||RᵀR − I||_F at most
 * BOP_ROTATION_TOL and det R > 0; otherwise the reason, written to buf ("is not a rotation
 * (...)"). Checked for every cam_R_m2c (bop_read_scene) and for estimate's --gt-R. */
#define BOP_ROTATION_TOL 1e-3
const char *bop_rotation_problem(const double R[9], char *buf, size_t cap);

/* ---- detections --------------------------------------------------------------------------------
 * Format detected from the top level: an object is the CheckerPose / GDR-Net dict
 *   {"<scene_id>/<im_id>": [{"obj_id", "bbox_est": [x, y, w, h], "score", ("time")}, ...]}
 * and a list the BOP'22+ COCO-style list
 *   [{"scene_id", "image_id", "category_id", "bbox": [x, y, w, h], "score", ...}, ...]. */
typedef struct bop_detection {
    int32_t scene_id, im_id, obj_id;
    double bbox[4];
    double score;
} bop_detection;

typedef struct bop_detections {
    int32_t n;
    bop_detection *det; /* sorted by scene, image, object, descending score */
    int format;         /* 1: dict (CheckerPose/GDR-Net), 2: BOP list */
} bop_detections;

int bop_read_detections(const char *path, bop_detections *out, char *err, size_t cap);
int bop_parse_detections(const char *text, size_t len, const char *name, bop_detections *out,
                         char *err, size_t cap);
/* The highest-scoring detection of obj_id in (scene, image) with score >= min_score, or NULL. */
const bop_detection *bop_best_detection(const bop_detections *d, int32_t scene_id, int32_t im_id,
                                        int32_t obj_id, double min_score);
void bop_detections_free(bop_detections *d);

#ifdef __cplusplus
}
#endif

#endif
