/*
 * fuzz_bop_json.c — libFuzzer harness for the BOP dataset JSON readers of `checkerpose bop-run`
 * (programs/bop_io.c): models_info.json (bop_parse_models_info) and one scene's
 * scene_camera.json + scene_gt.json + scene_gt_info.json (bop_parse_scene).
 *
 * Input: byte 0 selects the reader (bit 0 clear: models_info, set: scene); the rest is the
 * models_info text, or the three scene texts in that order separated by NUL bytes (a NUL is
 * never valid JSON, so no text loses anything; missing parts are empty texts).
 *
 * Invariants on success: models: 1 <= n <= BOP_MAX_MODELS, obj_ids in [0, BOP_MAX_ID] and
 * unique, diameter finite and > 0, symmetry counts within their caps with their arrays present,
 * every number finite, no zero continuous axis. Scene: n_images <= BOP_SCENE_MAX_IMAGES,
 * n_inst <= BOP_SCENE_MAX_INSTANCES, images strictly sorted by im_id, their [first, first+count)
 * ranges tile inst[] in order, each instance names its image and its gt_index counts from 0,
 * obj_id in [0, BOP_MAX_ID], K/R/t/bbox finite, visib_fract in [0, 1]. On failure: the output
 * struct is zeroed and a NUL-terminated message naming one of the files was written.
 */
#include <math.h>

#include "bop_io.h"
#include "fuzz_common.h"

static int all_finite(const double *v, size_t n)
{
    for (size_t i = 0; i < n; ++i)
        if (!isfinite(v[i])) return 0;
    return 1;
}

static void check_models(const bop_models_info *mi)
{
    FZ_CHECK(mi->n >= 1 && mi->n <= BOP_MAX_MODELS && mi->models, "model count %d", (int)mi->n);
    for (int32_t i = 0; i < mi->n; ++i) {
        const bop_model_info *m = &mi->models[i];
        FZ_CHECK(m->obj_id >= 0 && m->obj_id <= BOP_MAX_ID, "obj_id %d", (int)m->obj_id);
        FZ_CHECK(isfinite(m->diameter_mm) && m->diameter_mm > 0, "object %d: diameter %g",
                 (int)m->obj_id, m->diameter_mm);
        FZ_CHECK(bop_models_info_find(mi, m->obj_id) == m, "obj_id %d not unique", (int)m->obj_id);
        FZ_CHECK(m->n_sym_discrete >= 0 && m->n_sym_discrete <= BOP_MAX_SYM_DISCRETE,
                 "discrete count");
        FZ_CHECK(m->n_sym_continuous >= 0 && m->n_sym_continuous <= BOP_MAX_SYM_CONTINUOUS,
                 "continuous count");
        FZ_CHECK(
            m->n_sym_discrete == 0 ||
                (m->sym_discrete && all_finite(m->sym_discrete, 16 * (size_t)m->n_sym_discrete)),
            "object %d: discrete symmetries", (int)m->obj_id);
        FZ_CHECK(m->n_sym_continuous == 0 || (m->sym_axis && m->sym_offset), "continuous arrays");
        for (int32_t k = 0; k < m->n_sym_continuous; ++k) {
            const double *a = m->sym_axis + 3 * k;
            FZ_CHECK(all_finite(a, 3) && all_finite(m->sym_offset + 3 * k, 3),
                     "continuous %d not finite", (int)k);
            FZ_CHECK(a[0] != 0 || a[1] != 0 || a[2] != 0, "continuous %d: zero axis", (int)k);
        }
    }
}

static void check_scene(const bop_scene *s)
{
    FZ_CHECK(s->scene_id == 7, "scene id %d", (int)s->scene_id);
    FZ_CHECK(s->n_images >= 0 && s->n_images <= BOP_SCENE_MAX_IMAGES && s->images, "image count %d",
             (int)s->n_images);
    FZ_CHECK(s->n_inst >= 0 && s->n_inst <= BOP_SCENE_MAX_INSTANCES && s->inst, "instance count %d",
             (int)s->n_inst);
    int32_t next = 0;
    for (int32_t i = 0; i < s->n_images; ++i) {
        const bop_image *im = &s->images[i];
        FZ_CHECK(im->im_id >= 0 && im->im_id <= BOP_MAX_ID, "im_id %d", (int)im->im_id);
        FZ_CHECK(i == 0 || s->images[i - 1].im_id < im->im_id, "images not strictly sorted at %d",
                 (int)i);
        FZ_CHECK(all_finite(im->K, 9), "image %d: K", (int)im->im_id);
        FZ_CHECK(im->first == next && im->count >= 0 && im->count <= s->n_inst - next,
                 "image %d: range %d+%d", (int)im->im_id, (int)im->first, (int)im->count);
        for (int32_t j = 0; j < im->count; ++j) {
            const bop_instance *in = &s->inst[im->first + j];
            FZ_CHECK(in->im_id == im->im_id && in->gt_index == j, "instance %d of image %d", (int)j,
                     (int)im->im_id);
            FZ_CHECK(in->obj_id >= 0 && in->obj_id <= BOP_MAX_ID, "obj_id %d", (int)in->obj_id);
            FZ_CHECK(all_finite(in->R, 9) && all_finite(in->t, 3) && all_finite(in->bbox_obj, 4),
                     "image %d, instance %d: not finite", (int)im->im_id, (int)j);
            FZ_CHECK(in->visib_fract >= 0 && in->visib_fract <= 1, "visib_fract %g",
                     in->visib_fract);
        }
        next += im->count;
    }
    FZ_CHECK(next == s->n_inst, "image ranges cover %d of %d instances", (int)next, (int)s->n_inst);
}

static int zeroed(const void *p, size_t n)
{
    const unsigned char *b = (const unsigned char *)p;
    for (size_t i = 0; i < n; ++i)
        if (b[i]) return 0;
    return 1;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    if (size == 0) return 0;
    const int scene = data[0] & 1;
    ++data, --size;
    /* exact-size copies, so that any read past a part's end is an ASan finding */
    char *part[3] = {NULL, NULL, NULL};
    size_t len[3] = {0, 0, 0};
    size_t at = 0;
    for (int i = 0; i < (scene ? 3 : 1); ++i) {
        const uint8_t *nul =
            scene && i < 2 ? (const uint8_t *)memchr(data + at, 0, size - at) : NULL;
        len[i] = nul ? (size_t)(nul - (data + at)) : size - at;
        part[i] = (char *)malloc(len[i] ? len[i] : 1);
        if (len[i]) memcpy(part[i], data + at, len[i]);
        at += len[i] + (nul ? 1 : 0);
    }
    char err[512];
    memset(err, 'x', sizeof err);
    if (!scene) {
        bop_models_info mi;
        memset(&mi, 0x5a, sizeof mi);
        if (bop_parse_models_info(part[0], len[0], "fuzz_models_info.json", &mi, err, sizeof err)) {
            check_models(&mi);
            bop_models_info_free(&mi);
            FZ_CHECK(zeroed(&mi, sizeof mi), "free did not clear the struct");
        } else {
            FZ_CHECK(zeroed(&mi, sizeof mi), "outputs not cleared on failure");
            FZ_CHECK(memchr(err, 0, sizeof err) != NULL && err[0] != 0, "error text missing");
            FZ_CHECK(strstr(err, "fuzz_models_info.json") != NULL,
                     "message does not name the file: %s", err);
        }
    } else {
        static const char *const names[3] = {"fz/scene_camera.json", "fz/scene_gt.json",
                                             "fz/scene_gt_info.json"};
        const char *const texts[3] = {part[0], part[1], part[2]};
        bop_scene s;
        memset(&s, 0x5a, sizeof s);
        if (bop_parse_scene(texts, len, names, 7, &s, err, sizeof err)) {
            check_scene(&s);
            bop_scene_free(&s);
        } else {
            FZ_CHECK(zeroed(&s, sizeof s), "outputs not cleared on failure");
            FZ_CHECK(memchr(err, 0, sizeof err) != NULL && err[0] != 0, "error text missing");
            FZ_CHECK(strstr(err, "fz/scene_") != NULL, "message does not name a file: %s", err);
        }
    }
    for (int i = 0; i < 3; ++i)
        free(part[i]);
    return 0;
}
