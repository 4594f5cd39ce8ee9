/*
 * gen_weights_seed.c — writes the structured seeds of fuzz_weights into a directory (run by
 * run_fuzzers.sh; nothing large is committed): for the small hrnet_w18 test config and the
 * official resnet34 config, "everything before data_offset" + the keypoint tensors (the end of
 * the data section), the format fuzz_weights synthesizes a whole file from.
 *   gen_weights_seed OUT_DIR
 */
#include <stdio.h>
#include <string.h>

#include "ckpw_builder.h"

static int write_seed(const char *dir, const char *name, const ckp_model_config *cfg)
{
    ckpw_file f;
    if (ckpw_build(cfg, NULL, 0, 7, &f) != 0) return 1;
    /* the first keypoint tensor starts the tail */
    uint64_t kp = f.size - f.data_offset;
    for (uint32_t i = 0; i < f.n_tensors; ++i) {
        const unsigned char *r = f.buf + f.dir_offset + 128 * (size_t)i;
        if (strncmp((const char *)r, "keypoints.", 10) == 0 && get64(r + 104) < kp)
            kp = get64(r + 104);
    }
    char path[4096];
    snprintf(path, sizeof path, "%s/%s", dir, name);
    FILE *o = fopen(path, "wb");
    if (!o) return 1;
    size_t ok = fwrite(f.buf, 1, (size_t)f.data_offset, o);
    ok += fwrite(f.buf + f.data_offset + kp, 1, (size_t)(f.size - f.data_offset - kp), o);
    fclose(o);
    printf("%s: %u tensors, file %zu bytes, seed %zu bytes\n", name, f.n_tensors, f.size, ok);
    ckpw_free(&f);
    return 0;
}

int main(int argc, char **argv)
{
    if (argc != 2) {
        fprintf(stderr, "usage: %s OUT_DIR\n", argv[0]);
        return 2;
    }
    ckp_model_config c;
    ckpw_small_config(&c);
    if (write_seed(argv[1], "small_hrnet_w18.seed", &c)) return 1;
    ckpw_official_config(&c, CKP_BACKBONE_RESNET34);
    c.n_keypoints = 16; /* keep the data section small enough for the synthesizer */
    c.graph_k = 4;
    c.num_filters = 8;
    c.query_dims[0] = 8, c.query_dims[1] = 8, c.query_dims[2] = 4;
    if (write_seed(argv[1], "small_resnet34.seed", &c)) return 1;
    return 0;
}
