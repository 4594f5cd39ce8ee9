/*
 * fuzz_detections.c — libFuzzer harness for the detection-file reader of `checkerpose bop-run`
 * (programs/bop_io.c, bop_parse_detections: both formats, the CheckerPose/GDR-Net dict and the
 * BOP'22 list). Invariants: on success n <= BOP_MAX_DETECTIONS, format is 1 (object) or 2
 * (list) as the top level says, every id in [0, BOP_MAX_ID], bbox and score finite, the array
 * sorted by (scene, image, object, descending score), and bop_best_detection finds each
 * (scene, image, object)'s first entry; on failure the struct is zeroed and a message naming
 * the file was written.
 */
#include <math.h>

#include "bop_io.h"
#include "fuzz_common.h"

static int first_non_ws(const uint8_t *d, size_t n)
{
    for (size_t i = 0; i < n; ++i)
        if (d[i] != ' ' && d[i] != '\t' && d[i] != '\n' && d[i] != '\r') return d[i];
    return 0;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    char *text = (char *)malloc(size ? size : 1);
    if (size) memcpy(text, data, size);
    char err[256];
    memset(err, 'x', sizeof err);
    bop_detections d;
    memset(&d, 0x5a, sizeof d);
    if (bop_parse_detections(text, size, "fuzz_det.json", &d, err, sizeof err)) {
        const int c = first_non_ws(data, size);
        FZ_CHECK(d.format == (c == '{' ? 1 : 2) && (c == '{' || c == '['), "format %d for '%c'",
                 d.format, c);
        FZ_CHECK(d.n >= 0 && d.n <= BOP_MAX_DETECTIONS, "count %d", (int)d.n);
        FZ_CHECK(d.det != NULL, "NULL array");
        for (int32_t i = 0; i < d.n; ++i) {
            const bop_detection *e = &d.det[i];
            FZ_CHECK(e->scene_id >= 0 && e->scene_id <= BOP_MAX_ID && e->im_id >= 0 &&
                         e->im_id <= BOP_MAX_ID && e->obj_id >= 0 && e->obj_id <= BOP_MAX_ID,
                     "detection %d: ids %d %d %d", (int)i, (int)e->scene_id, (int)e->im_id,
                     (int)e->obj_id);
            for (int q = 0; q < 4; ++q)
                FZ_CHECK(isfinite(e->bbox[q]), "detection %d: bbox[%d]", (int)i, q);
            FZ_CHECK(isfinite(e->score), "detection %d: score", (int)i);
            if (i > 0) {
                const bop_detection *p = &d.det[i - 1];
                const int order = p->scene_id != e->scene_id ? p->scene_id < e->scene_id
                                  : p->im_id != e->im_id     ? p->im_id < e->im_id
                                  : p->obj_id != e->obj_id   ? p->obj_id < e->obj_id
                                                             : p->score >= e->score;
                FZ_CHECK(order, "detections %d and %d out of order", (int)i - 1, (int)i);
            }
            const bop_detection *b =
                bop_best_detection(&d, e->scene_id, e->im_id, e->obj_id, -INFINITY);
            FZ_CHECK(b != NULL && b->scene_id == e->scene_id && b->im_id == e->im_id &&
                         b->obj_id == e->obj_id && b->score >= e->score,
                     "best detection lookup of %d", (int)i);
        }
        bop_detections_free(&d);
    } else {
        FZ_CHECK(d.n == 0 && d.det == NULL && d.format == 0, "outputs not cleared on failure");
        FZ_CHECK(memchr(err, 0, sizeof err) != NULL && err[0] != 0, "error text missing");
        FZ_CHECK(strstr(err, "fuzz_det.json") != NULL, "message does not name the file: %s", err);
    }
    free(text);
    return 0;
}
