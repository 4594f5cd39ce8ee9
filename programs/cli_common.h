/* cli_common.h — shared pieces of the `checkerpose` command-line tool. */
#ifndef CKP_CLI_COMMON_H
#define CKP_CLI_COMMON_H
#include <stdio.h>

#include "checkerpose/checkerpose.h"
#include "cli_options.h"

/* --K fx,fy,cx,cy (a cli_list of 4) -> camera (skew 0); the library validates it. */
void cli_camera_from_list(const cli_list *K, ckp_camera *cam);
void cli_print_pose_json(FILE *f, const ckp_pose *pose);
/* The opening of a --json result of estimate / solve-pnp (doc/bad-inputs.md F7): {"status":
 * NAME, then for a failure "message": msg; followed by ", " when `more` fields follow, else
 * the closing brace and a newline. */
void cli_print_json_status(FILE *f, ckp_status st, const char *msg, int more);
/* s as a JSON string literal (control and non-ASCII bytes as \u00XX). */
void cli_print_json_string(FILE *f, const char *s);
/* CKP_MASK_* -> its --mask-filter name ("?" for others). */
const char *cli_mask_filter_name(int32_t f);
/* ckp_decode_params.cell_centre (CKP_CELL_*) -> its --cell name: "corner", "centre", "subcell";
 * "?" for others. */
const char *cli_cell_name(int32_t cell_centre);
/* The object slot of --obj-id `obj_id` (-1: not given) in a model file: the slot of that id;
 * without --obj-id the only object of a single-object file. Never guesses: a file with several
 * objects needs --obj-id, and an id the file does not hold is refused; both messages (stderr,
 * "checkerpose CMD: ...") name the file and list the ids it holds. Returns the slot, or -1. */
int32_t cli_object_slot(const char *cmd, const char *path, const ckp_model_config *cfg,
                        int32_t obj_id);
/* The decoding options of estimate and bop-run: the decode and RANSAC settings and
 * --official-decoding (nonzero when given). */
typedef struct cli_decoding {
    ckp_estimate_params ep;
    int32_t official;
} cli_decoding;
/* cli_decoding: cli_decode_options, cli_ransac_options, --official-decoding. */
extern const cli_option cli_decoding_options[];
/* The defaults the decoding options start from: the official preset, --official-decoding off. */
void cli_decoding_init(cli_decoding *d);
/* The decoding and RANSAC settings of a run on object slot `obj_index` of `m` (estimate,
 * bop-run): each of cell mode, mask filter, RANSAC threshold, iterations and confidence is the
 * option's value when it was given on the command line (cli_option_given), else the model's
 * recommendation (ckp_estimate_params_init_for_model; none with --official-decoding), else the
 * official default. Every other field is taken from `cmdline->ep` (the parsed struct). `report`
 * receives one line naming each value and where it came from (flag / model / official
 * default). */
void cli_decoding_resolve(const ckp_model *m, int32_t obj_index, const cli_decoding *cmdline,
                          ckp_estimate_params *out, char *report, size_t cap);
/* The library's error: "checkerpose: STATUS: message" on stderr; returns 1. */
int cli_fail(ckp_status st);
/* ,\n "keypoints": {"uv_px": [[u, v] or null, ...], "inlier": [0/1, ...], "confidence": [...]}
 * for n keypoints (decoded point or null where decoding dropped it, RANSAC inlier flag, the
 * probability that all of its code bits are right). */
void cli_print_keypoints_json(FILE *f, int32_t n, const double *uv, const uint8_t *valid,
                              const uint8_t *inl, const double *conf);
/* --program-cache DIR, stored as a const char * (NULL while not given). */
extern const cli_option cli_program_cache_option[];
/* ckp_context_create with program_cache_dir and extra_build_options (each may be NULL). */
ckp_status cli_context_create(const char *program_cache, const char *build_options, uint32_t flags,
                              ckp_context **out);
/* With a program cache whose entry the context did not load: one ckp_session_warmup on s, which
 * writes the entry (a forward pass's time; the next process loads it). CKP_OK otherwise. */
ckp_status cli_fill_program_cache(ckp_context *ctx, ckp_session *s, const char *program_cache);
/* CLOCK_MONOTONIC in milliseconds. */
double cli_now_ms(void);
#endif
