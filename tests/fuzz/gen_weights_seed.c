/*
 * gen_weights_seed.c — writes the structured seeds of fuzz_weights into a directory (run by
 * run_fuzzers.sh; nothing large is committed): for the small hrnet_w18 test config and the
 * official resnet34 config, "everything before data_offset" + the keypoint tensors (the end of
 * the data section), the format fuzz_weights synthesizes a whole file from; the small config
 * also in the v1.1 layout, with filled object slots (name, decoding, both kinds of symmetry).
 *   gen_weights_seed OUT_DIR
 */
#include <stdio.h>
#include <string.h>

#include "ckpw_builder.h"

static int write_seed(const char *dir, const char *name, const ckp_model_config *cfg,
                      const ckp_object_info *objs)
{
    ckpw_file f;
    if ((objs ? ckpw_build_v11(cfg, NULL, 0, 7, objs, &f) : ckpw_build(cfg, NULL, 0, 7, &f)) != 0)
        return 1;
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
    if (write_seed(argv[1], "small_hrnet_w18.seed", &c, NULL)) return 1;
    ckp_object_info o[2];
    memset(o, 0, sizeof o);
    ckpw_object_full(&o[0], CKP_MASK_VISIBLE, "duck");
    o[0].n_sym_discrete = 2;
    const float id[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1},
                rz[16] = {-1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1, 5, 0, 0, 0, 1};
    memcpy(o[0].sym_discrete[0], id, sizeof id);
    memcpy(o[0].sym_discrete[1], rz, sizeof rz);
    o[1].decode_set = CKP_DECODE_SET_RANSAC_PX;
    o[1].ransac_px = 3.5;
    strcpy(o[1].name, "can");
    o[1].n_sym_continuous = 1;
    const float z[6] = {0, 0, 1, 0, 0, 10};
    memcpy(o[1].sym_continuous[0], z, sizeof z);
    if (write_seed(argv[1], "small_hrnet_w18_v11.seed", &c, o)) return 1;
    ckpw_official_config(&c, CKP_BACKBONE_RESNET34);
    c.n_keypoints = 16; /* keep the data section small enough for the synthesizer */
    c.graph_k = 4;
    c.num_filters = 8;
    c.query_dims[0] = 8, c.query_dims[1] = 8, c.query_dims[2] = 4;
    if (write_seed(argv[1], "small_resnet34.seed", &c, NULL)) return 1;
    return 0;
}
