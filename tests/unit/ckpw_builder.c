/* ckpw_builder.c — see ckpw_builder.h. */
#define _POSIX_C_SOURCE 200809L
#include "ckpw_builder.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

void put32(unsigned char *p, uint32_t v)
{
    for (int i = 0; i < 4; ++i)
        p[i] = (unsigned char)(v >> (8 * i));
}
void put64(unsigned char *p, uint64_t v)
{
    for (int i = 0; i < 8; ++i)
        p[i] = (unsigned char)(v >> (8 * i));
}
uint32_t get32(const unsigned char *p)
{
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}
uint64_t get64(const unsigned char *p)
{
    return (uint64_t)get32(p) | (uint64_t)get32(p + 4) << 32;
}
uint64_t f32_bits(float f)
{
    uint32_t u;
    memcpy(&u, &f, 4);
    return u;
}
uint64_t f64_bits(double d)
{
    uint64_t u;
    memcpy(&u, &d, 8);
    return u;
}

static void putf(unsigned char *p, float f)
{
    uint32_t u;
    memcpy(&u, &f, 4);
    put32(p, u);
}

static uint32_t rng(uint32_t *s)
{
    *s ^= *s << 13;
    *s ^= *s >> 17;
    *s ^= *s << 5;
    return *s;
}

void ckpw_official_config(ckp_model_config *c, uint32_t backbone)
{
    memset(c, 0, sizeof *c);
    c->config_size = 1024;
    c->arch = 1;
    c->backbone = backbone;
    c->n_keypoints = 512;
    c->graph_k = 20;
    c->init_bits = 3;
    c->code_bits = 6;
    c->local_k = 2;
    c->num_filters = 256;
    c->init_gnn_layers = 2;
    c->refine_gnn_layers = 3;
    c->query_dims[0] = 256;
    c->query_dims[1] = 256;
    c->query_dims[2] = 64;
    c->input_size = 256;
    c->channel_order = 1;
    c->n_objects = 1;
    c->edge_slope = 0.2f;
    c->mlp_slope = 0.01f;
    c->padding_ratio = 1.5f;
    c->mean[0] = 0.485f, c->mean[1] = 0.456f, c->mean[2] = 0.406f;
    c->std[0] = 0.229f, c->std[1] = 0.224f, c->std[2] = 0.225f;
    c->obj_ids[0] = 1;
    c->diameter_mm[0] = 100.f;
    strcpy(c->converter_version, "ckpw_builder");
}

void ckpw_small_config(ckp_model_config *c)
{
    ckpw_official_config(c, CKP_BACKBONE_HRNET_W18);
    c->n_keypoints = 16;
    c->graph_k = 4;
    c->num_filters = 8;
    c->query_dims[0] = 8;
    c->query_dims[1] = 8;
    c->query_dims[2] = 4;
    c->n_objects = 2;
    c->obj_ids[1] = 5;
    c->diameter_mm[1] = 50.f;
}

void ckpw_small64_config(ckp_model_config *c)
{
    ckpw_small_config(c);
    c->input_size = 64, c->init_bits = 1, c->code_bits = 4;
}

void ckpw_resnet18_small_config(ckp_model_config *c)
{
    ckpw_official_config(c, CKP_BACKBONE_RESNET18);
    c->backbone_width = 32;
    c->input_size = 128;
    c->init_bits = 2;
    c->code_bits = 5;
    c->n_keypoints = 64;
    c->graph_k = 12;
    c->num_filters = 64;
    c->query_dims[0] = 64;
    c->query_dims[1] = 64;
    c->query_dims[2] = 32;
}

void ckpw_write_config(unsigned char *d, const ckp_model_config *c)
{
    memset(d, 0, 1024);
    const uint32_t u[] = {c->arch,
                          c->backbone,
                          c->n_keypoints,
                          c->graph_k,
                          c->init_bits,
                          c->code_bits,
                          c->local_k,
                          c->num_filters,
                          c->init_gnn_layers,
                          c->refine_gnn_layers,
                          c->query_dims[0],
                          c->query_dims[1],
                          c->query_dims[2],
                          c->input_size,
                          c->channel_order,
                          c->n_objects,
                          c->flags};
    put32(d, c->config_size);
    for (size_t i = 0; i < sizeof u / sizeof u[0]; ++i)
        put32(d + 4 + 4 * i, u[i]);
    putf(d + 72, c->edge_slope);
    putf(d + 76, c->mlp_slope);
    putf(d + 80, c->padding_ratio);
    for (int i = 0; i < 3; ++i) {
        putf(d + 84 + 4 * i, c->mean[i]);
        putf(d + 96 + 4 * i, c->std[i]);
    }
    put32(d + 108, c->backbone_width);
    for (int i = 0; i < 32; ++i) {
        put32(d + 112 + 4 * i, (uint32_t)c->obj_ids[i]);
        putf(d + 240 + 4 * i, c->diameter_mm[i]);
    }
    memcpy(d + 368, c->converter_version, strnlen(c->converter_version, 32));
    memcpy(d + 400, c->torch_version, strnlen(c->torch_version, 32));
    memcpy(d + 432, c->source_sha256, 32);
    for (int i = 0; i < 32; ++i)
        for (int j = 0; j < 3; ++j)
            putf(d + 464 + 12 * i + 4 * j, c->self_occlusion[i][j]);
}

static size_t esize(ckp_dtype d)
{
    return d == CKP_DTYPE_F16 ? 2 : 4;
}

static void fill_keypoints(const ckp_model_config *c, unsigned char *mm, unsigned char *nrm,
                           unsigned char *knn, uint32_t seed)
{
    const uint32_t N = c->n_keypoints, K = c->graph_k;
    double *p = (double *)malloc(sizeof(double) * N * 3);
    for (uint32_t o = 0; o < c->n_objects; ++o) {
        double mean[3] = {0, 0, 0}, r = 0;
        for (uint32_t i = 0; i < N * 3; ++i) {
            p[i] = ((double)(rng(&seed) % 20001) - 10000.0) / 100.0;
            mean[i % 3] += p[i] / N;
        }
        for (uint32_t i = 0; i < N; ++i) {
            double d = 0;
            for (int a = 0; a < 3; ++a)
                d += (p[3 * i + a] - mean[a]) * (p[3 * i + a] - mean[a]);
            if (sqrt(d) > r) r = sqrt(d);
        }
        for (uint32_t i = 0; i < N * 3; ++i) {
            putf(mm + 4 * ((size_t)o * N * 3 + i), (float)p[i]);
            putf(nrm + 4 * ((size_t)o * N * 3 + i), (float)((p[i] - mean[i % 3]) / r));
        }
        for (uint32_t i = 0; i < N; ++i) {
            /* k nearest by brute force (selection), self first. */
            unsigned char *row = knn + 4 * ((size_t)o * N + i) * K;
            uint8_t *taken = (uint8_t *)calloc(N, 1);
            for (uint32_t k = 0; k < K; ++k) {
                double best = INFINITY;
                uint32_t bj = 0;
                for (uint32_t j = 0; j < N; ++j) {
                    if (taken[j]) continue;
                    double d = 0;
                    for (int a = 0; a < 3; ++a)
                        d += (p[3 * i + a] - p[3 * j + a]) * (p[3 * i + a] - p[3 * j + a]);
                    if (d < best) best = d, bj = j;
                }
                taken[bj] = 1;
                put32(row + 4 * k, bj);
            }
            free(taken);
        }
    }
    free(p);
}

#define SLOT_HEAD 16u
#define SLOT_SIZE 1280u

static void putd(unsigned char *p, double d)
{
    uint64_t u;
    memcpy(&u, &d, 8);
    put64(p, u);
}

void ckpw_object_full(ckp_object_info *o, int mask_filter, const char *name)
{
    memset(o, 0, sizeof *o);
    o->decode_set = CKP_DECODE_SET_ALL;
    o->cell_centre = 1;
    o->mask_filter = mask_filter;
    o->ransac_iterations = 1000;
    o->ransac_px = 5.0;
    o->ransac_confidence = 0.995;
    snprintf(o->name, sizeof o->name, "%s", name);
}

void ckpw_write_slot(unsigned char *d, const ckp_object_info *o)
{
    memset(d, 0, SLOT_SIZE);
    put32(d, o->decode_set);
    put32(d + 4, (uint32_t)o->cell_centre);
    put32(d + 8, (uint32_t)o->mask_filter);
    put32(d + 12, (uint32_t)o->ransac_iterations);
    putd(d + 16, o->ransac_px);
    putd(d + 24, o->ransac_confidence);
    memcpy(d + 32, o->name, strnlen(o->name, 64));
    put32(d + 96, (uint32_t)o->n_sym_discrete);
    put32(d + 100, (uint32_t)o->n_sym_continuous);
    for (int k = 0; k < o->n_sym_discrete && k < CKP_MAX_SYM_DISCRETE; ++k)
        for (int i = 0; i < 16; ++i)
            putf(d + 112 + 64 * k + 4 * i, o->sym_discrete[k][i]);
    for (int k = 0; k < o->n_sym_continuous && k < CKP_MAX_SYM_CONTINUOUS; ++k)
        for (int i = 0; i < 6; ++i)
            putf(d + 1136 + 24 * k + 4 * i, o->sym_continuous[k][i]);
}

size_t ckpw_slot_offset(const ckpw_file *f, uint32_t i)
{
    return (size_t)f->config_offset + 1024 + SLOT_HEAD + (size_t)SLOT_SIZE * i;
}

static int build(const ckp_model_config *cfg_in, const ckp__tensor_spec *specs, int32_t n_specs,
                 uint32_t seed, uint16_t minor, const ckp_object_info *objs, ckpw_file *out)
{
    ckp_model_config cfgv = *cfg_in;
    const ckp_model_config *cfg = &cfgv;
    const uint64_t cfg_size =
        minor ? 1024 + SLOT_HEAD + (uint64_t)SLOT_SIZE * cfg->n_objects : 1024;
    cfgv.config_size = (uint32_t)cfg_size;
    ckp__schema sc = {0};
    memset(out, 0, sizeof *out);
    if (!specs) {
        if (ckp__schema_build(cfg, &sc) != CKP_OK) return -1;
        specs = sc.items;
        n_specs = sc.n;
    }
    const uint64_t A = 64;
    uint64_t dir_off = 128, dir_size = 128ull * (uint64_t)n_specs, cfg_off = dir_off + dir_size;
    uint64_t data_off = (cfg_off + cfg_size + A - 1) / A * A, data = 0;
    uint64_t *offs = (uint64_t *)calloc((size_t)n_specs, sizeof *offs);
    for (int32_t i = 0; i < n_specs; ++i) {
        uint64_t nb = esize(specs[i].dtype);
        for (int32_t d = 0; d < specs[i].ndim; ++d)
            nb *= specs[i].dims[d];
        offs[i] = data;
        data = (data + nb + A - 1) / A * A;
    }
    out->size = (size_t)(data_off + data);
    out->buf = (unsigned char *)calloc(1, out->size);
    out->n_tensors = (uint32_t)n_specs;
    out->dir_offset = dir_off;
    out->config_offset = cfg_off;
    out->config_size = cfg_size;
    out->data_offset = data_off;
    out->version_minor = minor;
    unsigned char *h = out->buf;
    memcpy(h,
           "\x89"
           "CKW\r\n\x1a\n",
           8);
    put32(h + 8, 0x01020304u);
    put32(h + 12, 1u | (uint32_t)minor << 16); /* major 1 */
    put32(h + 16, 128);
    put32(h + 20, (uint32_t)A);
    put64(h + 24, out->size);
    put32(h + 32, (uint32_t)n_specs);
    put64(h + 40, dir_off);
    put64(h + 48, dir_size);
    put64(h + 56, cfg_off);
    put64(h + 64, cfg_size);
    put64(h + 72, data_off);
    put64(h + 80, data);
    ckpw_write_config(out->buf + cfg_off, cfg);
    if (minor) {
        unsigned char *sh = out->buf + cfg_off + 1024;
        put32(sh, SLOT_SIZE);
        put32(sh + 4, cfg->n_objects);
        for (uint32_t o = 0; o < cfg->n_objects; ++o) {
            ckp_object_info empty;
            memset(&empty, 0, sizeof empty);
            ckpw_write_slot(sh + SLOT_HEAD + (size_t)SLOT_SIZE * o, objs ? &objs[o] : &empty);
        }
    }
    unsigned char *kmm = NULL, *knrm = NULL, *kknn = NULL;
    for (int32_t i = 0; i < n_specs; ++i) {
        unsigned char *r = out->buf + dir_off + 128 * (size_t)i;
        memcpy(r, specs[i].name, strlen(specs[i].name));
        put32(r + 64, (uint32_t)specs[i].dtype);
        put32(r + 68, (uint32_t)specs[i].ndim);
        uint64_t cnt = 1;
        for (int32_t d = 0; d < specs[i].ndim; ++d) {
            put64(r + 72 + 8 * d, specs[i].dims[d]);
            cnt *= specs[i].dims[d];
        }
        put64(r + 104, offs[i]);
        put64(r + 112, cnt * esize(specs[i].dtype));
        unsigned char *t = out->buf + data_off + offs[i];
        /* The keypoint tables only when they have their dtypes (a test may retype them). */
        const int f32 = specs[i].dtype == CKP_DTYPE_F32;
        if (f32 && !strcmp(specs[i].name, "keypoints.mm"))
            kmm = t;
        else if (f32 && !strcmp(specs[i].name, "keypoints.normalized"))
            knrm = t;
        else if (specs[i].dtype == CKP_DTYPE_I32 && !strcmp(specs[i].name, "keypoints.knn"))
            kknn = t;
        else if (specs[i].dtype == CKP_DTYPE_F32) {
            uint32_t s = seed * 2654435761u + (uint32_t)i + 1;
            for (uint64_t k = 0; k < cnt; ++k)
                putf(t + 4 * k, (float)((int)(rng(&s) % 2001) - 1000) * 1e-4f);
        } else if (specs[i].dtype == CKP_DTYPE_F16) {
            /* Element k: finite half number j = (k + offset) mod 63488 (sign = bit 0 of j, the
             * rest the 15-bit magnitude 0 .. 0x7BFF), so a tensor of ≥ 63488 elements holds
             * every finite half, subnormals and both zeros included. */
            uint32_t j0 = (seed * 977u + (uint32_t)i) % CKPW_F16_FINITE;
            for (uint64_t k = 0; k < cnt; ++k) {
                uint32_t j = (uint32_t)((j0 + k) % CKPW_F16_FINITE);
                uint32_t bits = (j & 1u) << 15 | j >> 1;
                t[2 * k] = (unsigned char)bits;
                t[2 * k + 1] = (unsigned char)(bits >> 8);
            }
        }
    }
    if (kmm && knrm && kknn) fill_keypoints(cfg, kmm, knrm, kknn, seed + 17);
    free(offs);
    ckp__schema_free(&sc);
    ckpw_fix_tensor_crcs(out);
    ckpw_fix_meta_crc(out);
    ckpw_fix_header_crc(out);
    return 0;
}

int ckpw_build(const ckp_model_config *cfg, const ckp__tensor_spec *specs, int32_t n_specs,
               uint32_t seed, ckpw_file *out)
{
    return build(cfg, specs, n_specs, seed, 0, NULL, out);
}

int ckpw_build_v11(const ckp_model_config *cfg, const ckp__tensor_spec *specs, int32_t n_specs,
                   uint32_t seed, const ckp_object_info *objs, ckpw_file *out)
{
    return build(cfg, specs, n_specs, seed, 1, objs, out);
}

ckp_status ckpw_read(const char *path, ckpw_file *f, ckp_model_config *cfg)
{
    memset(f, 0, sizeof *f);
    ckp_status st = ckp__read_input(path, UINT64_MAX, "weight file", &f->buf, &f->size);
    ckp_weights *w = NULL;
    if (st == CKP_OK) st = ckp_weights_open_memory(f->buf, f->size, 0, &w);
    if (st == CKP_OK) st = ckp_weights_config(w, cfg);
    ckp_weights_free(w);
    return st;
}

void ckpw_free(ckpw_file *f)
{
    free(f->buf);
    memset(f, 0, sizeof *f);
}

void ckpw_fix_header_crc(ckpw_file *f)
{
    put32(f->buf + 124, ckp_crc32c(0, f->buf, 124));
}

void ckpw_fix_meta_crc(ckpw_file *f)
{
    put32(f->buf + 88, ckp_crc32c(0, f->buf + f->dir_offset,
                                  (size_t)(f->config_offset + f->config_size - f->dir_offset)));
}

void ckpw_fix_tensor_crcs(ckpw_file *f)
{
    for (uint32_t i = 0; i < f->n_tensors; ++i) {
        unsigned char *r = f->buf + f->dir_offset + 128 * (size_t)i;
        uint64_t off = get64(r + 104), nb = get64(r + 112);
        if (f->data_offset + off + nb <= f->size)
            put32(r + 120, ckp_crc32c(0, f->buf + f->data_offset + off, (size_t)nb));
    }
}
