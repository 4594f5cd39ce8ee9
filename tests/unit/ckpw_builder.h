/*
 * ckpw_builder.h — test helper: writes valid (or deliberately broken) .ckpw files in memory,
 * independently of weights_tool, from the library's own schema. Used by the C tests to build
 * fixtures and mutate them field by field.
 */
#ifndef CKPW_BUILDER_H
#define CKPW_BUILDER_H

#include <stddef.h>
#include <stdint.h>

#include "ckp_internal.h"

typedef struct ckpw_file {
    unsigned char *buf;
    size_t size;
    uint32_t n_tensors;
    uint64_t dir_offset, config_offset, config_size, data_offset;
    uint16_t version_minor; /* 0: v1.0 layout; 1: v1.1 (object slots after the 1024-byte block) */
} ckpw_file;

/* A small but complete hrnet_w18 config (N = 16, k = 4, F = 8, 2 objects). */
void ckpw_small_config(ckp_model_config *c);
/* The small hrnet_w18 config at the smallest input the schema allows: 64x64, init_bits 1,
 * code_bits 4 (the same ops and call sites as ckpw_small_config, a 16x cheaper pass). */
void ckpw_small64_config(ckp_model_config *c);
/* The small resnet18 config: backbone_width 32 (features 32/64/128/256), input 128, init_bits
 * 2, code_bits 5 (3 refinement stages), N = 64, k = 12, F = 64, query dims 64/64/32, 1 object. */
void ckpw_resnet18_small_config(ckp_model_config *c);
/* The official default config for a backbone. */
void ckpw_official_config(ckp_model_config *c, uint32_t backbone);

/* The number of finite IEEE half values (both zeros counted): 2 signs × 31 exponents × 1024. */
#define CKPW_F16_FINITE 63488u

/* Builds a valid file for `cfg` from the given tensor specs (NULL: the schema of cfg); weights
 * are a deterministic pattern seeded by `seed` (F16 tensors: a sweep over every finite half,
 * see ckpw_builder.c); keypoints random in ±100 mm, knn brute force. Returns 0 on success. */
int ckpw_build(const ckp_model_config *cfg, const ckp__tensor_spec *specs, int32_t n_specs,
               uint32_t seed, ckpw_file *out);
/* Same, in the v1.1 layout (FORMAT.md §4.1): the config block gains the slot header and one
 * 1280-byte slot per object, written from objs[0..n_objects-1] (NULL: empty slots: no name, no
 * symmetries, decode_set 0). obj_id and diameter_mm of objs are not written (the v1.0 part of the
 * config holds them). */
int ckpw_build_v11(const ckp_model_config *cfg, const ckp__tensor_spec *specs, int32_t n_specs,
                   uint32_t seed, const ckp_object_info *objs, ckpw_file *out);
/* Byte offset in f->buf of object slot i of a v1.1 file (its slot header is 16 bytes before
 * slot 0). */
size_t ckpw_slot_offset(const ckpw_file *f, uint32_t i);
/* Fills *o (zeroed first) with a slot that recommends every decoding setting: cell centres,
 * mask filter `mask_filter`, 1000 RANSAC iterations, 5 px, confidence 0.995, and the name
 * `name`; no symmetries. */
void ckpw_object_full(ckp_object_info *o, int mask_filter, const char *name);
/* Serialises one slot record (1280 bytes) at dst. */
void ckpw_write_slot(unsigned char *dst, const ckp_object_info *o);
void ckpw_free(ckpw_file *f);
/* Reads the weight file at `path` (e.g. the shipped demo model) into f->buf / f->size (the rest
 * of *f zero; free f->buf with ckp__free) and its config into *cfg. Returns CKP_OK or the
 * library's status (its message names the file). */
ckp_status ckpw_read(const char *path, ckpw_file *f, ckp_model_config *cfg);
/* Recomputes the header CRC / the meta CRC / every tensor CRC after a mutation. */
void ckpw_fix_header_crc(ckpw_file *f);
void ckpw_fix_meta_crc(ckpw_file *f);
void ckpw_fix_tensor_crcs(ckpw_file *f);
/* Serialises a config into 1024 bytes at dst. */
void ckpw_write_config(unsigned char *dst, const ckp_model_config *c);

/* Little-endian stores at an offset. */
void put32(unsigned char *p, uint32_t v);
void put64(unsigned char *p, uint64_t v);
uint32_t get32(const unsigned char *p);
uint64_t get64(const unsigned char *p);
/* The bits of a float / double, for writing raw field values. */
uint64_t f32_bits(float f);
uint64_t f64_bits(double d);

#endif
