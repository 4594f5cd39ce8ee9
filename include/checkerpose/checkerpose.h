/*
 * checkerpose.h — the public C API of checkerpose, and its manual.
 *
 * checkerpose estimates the 6-DoF pose (R, t) of a known rigid object from one RGB image with
 * the CheckerPose network (Lian & Ling, ICCV 2023), running converted official checkpoints
 * (`.ckpw` files written by weights_tool) through hand-written OpenCL kernels.
 *
 * This header is the whole C API: after its own declarations it includes checkerpose_geometry.h,
 * checkerpose_image.h and checkerpose_pose.h (each of which can also be included on its own).
 * The optional OpenCL interop is checkerpose_cl.h.
 *
 * ---------------------------------------------------------------------------------------------
 * Conventions that hold for every function
 * ---------------------------------------------------------------------------------------------
 * - Every fallible function returns a `ckp_status`. CKP_OK (0) is success; every error is
 *   negative. On error a human-readable explanation naming the offending field is available
 *   from ckp_last_error_message() in the same thread, and every output is zeroed or NULL.
 * - The library never prints, never calls exit()/abort(), never asserts on input, and reads no
 *   environment variable. Diagnostics go to the per-context log callback, if one is set.
 * - Objects are opaque handles with _create/_free (or _load/_free) pairs. Every _free accepts
 *   NULL and is idempotent with respect to NULL (calling it twice on the same pointer is a
 *   use-after-free, as with free()).
 * - Units: lengths in millimetres, image coordinates in pixels with the centre of the top-left
 *   pixel at (0, 0), rotations as row-major 3×3 matrices (model frame → camera frame).
 * - Byte sizes are size_t, counts and dimensions int32_t.
 * - Input structs carry a `struct_size` field set by their _init() function; the library
 *   rejects a struct whose struct_size it does not know (CKP_E_INVALID_ARG).
 *
 * Thread safety
 * - A context and a model are immutable after creation and may be used from several threads.
 * - A session is not thread-safe: use one session per thread (sessions may share a model).
 * - Sessions created in one ckp_workspace share its memory: use them, and the workspace, from
 *   one thread at a time, one forward pass after another.
 * - Functions that take no handle are reentrant and touch no global state.
 * - The error text is thread-local. The log callback may be called from any calling thread.
 */
#ifndef CHECKERPOSE_H
#define CHECKERPOSE_H

#include <stddef.h>
#include <stdint.h>

#include "checkerpose/checkerpose_version.h"

#if defined(_WIN32) && defined(CKP_SHARED)
#ifdef CKP_BUILDING
#define CKP_API __declspec(dllexport)
#else
#define CKP_API __declspec(dllimport)
#endif
#elif defined(__GNUC__)
#define CKP_API __attribute__((visibility("default")))
#else
#define CKP_API
#endif

#ifdef __cplusplus
extern "C" {
#endif

/* ============================================================================================
 * Version
 * ========================================================================================== */

/* The library's version as MAJOR*10000 + MINOR*100 + PATCH. Compare it with CKP_VERSION_NUMBER
 * (from checkerpose_version.h) to detect a header/library mismatch. */
CKP_API uint32_t ckp_version_number(void);
/* "MAJOR.MINOR.PATCH", static storage. */
CKP_API const char *ckp_version_string(void);

/* ============================================================================================
 * Status codes
 * ============================================================================================
 * Values are pinned: they never change once released. */
typedef enum ckp_status {
    CKP_OK = 0,
    CKP_E_INVALID_ARG = -1,  /* NULL pointer, bad struct_size, value out of its range, misuse */
    CKP_E_NOMEM = -2,        /* a host allocation failed */
    CKP_E_IO = -3,           /* a file could not be opened/read (message has strerror text) */
    CKP_E_FORMAT = -4,       /* a weight file is malformed (magic, sizes, offsets, names, ...) */
    CKP_E_VERSION = -5,      /* a weight file's version is not supported by this library */
    CKP_E_LIMIT = -6,        /* an input exceeds a documented cap (tensor count, data size, ...) */
    CKP_E_SCHEMA = -7,       /* config/tensors do not describe a supported network */
    CKP_E_CHECKSUM = -8,     /* a CRC32C mismatch; the message names the section or tensor */
    CKP_E_NUMERIC = -9,      /* NaN/Inf where finite values are required */
    CKP_E_UNSUPPORTED = -10, /* a valid request this build or device cannot serve */
    CKP_E_IMAGE = -20,       /* an image is malformed or not decodable */
    CKP_E_BBOX = -21,        /* a detection box is invalid (size <= 0, non-finite, outside) */
    CKP_E_INTRINSICS = -22,  /* camera intrinsics are invalid */
    CKP_E_PNP_TOO_FEW = -30, /* fewer valid correspondences than the solver's minimum */
    CKP_E_PNP_DEGENERATE = -31,   /* correspondences are degenerate (collinear, repeated, ...) */
    CKP_E_PNP_NO_CONSENSUS = -32, /* RANSAC found no pose supported by enough inliers */
    CKP_E_CL_NO_PLATFORM = -40,   /* no OpenCL platform (ICD) found */
    CKP_E_CL_NO_DEVICE = -41,     /* no OpenCL device of the requested kind/index */
    CKP_E_CL_BUILD = -42,         /* kernel compilation failed; see ckp_last_build_log() */
    CKP_E_CL_RESOURCES = -43,     /* the device cannot hold a buffer/work size we need */
    CKP_E_CL = -44,               /* any other OpenCL error; ckp_last_cl_error() has the cl_int */
    CKP_E_INTERNAL = -99          /* a bug in checkerpose; please report it */
} ckp_status;

/* Symbolic name of a status ("CKP_E_FORMAT"), static storage; "CKP_E_UNKNOWN" for others. */
CKP_API const char *ckp_status_name(ckp_status s);
/* One-line description of a status code, static storage. */
CKP_API const char *ckp_status_string(ckp_status s);
/* Detail of the last failure in the calling thread ("" if none since the last success of a
 * call that clears it). Valid until the next checkerpose call in this thread. */
CKP_API const char *ckp_last_error_message(void);
/* The raw OpenCL error code of the last failing OpenCL call in this thread (0 if none). */
CKP_API int32_t ckp_last_cl_error(void);

/* ============================================================================================
 * Host services: logging
 * ========================================================================================== */
typedef enum ckp_log_level {
    CKP_LOG_ERROR = 0,
    CKP_LOG_WARN = 1,
    CKP_LOG_INFO = 2,
    CKP_LOG_DEBUG = 3
} ckp_log_level;
/* A log sink. `message` is NUL-terminated, valid only during the call. */
typedef void (*ckp_log_fn)(void *user, ckp_log_level level, const char *message);

/* ============================================================================================
 * Weight files (.ckpw): parsing and validation on the host, no OpenCL
 * ============================================================================================
 * A `ckp_weights` is a fully validated, read-only host copy of a `.ckpw` file: header,
 * config, tensor directory and data. Opening it checks everything the format defines
 * (weights_tool/FORMAT.md): magic, endianness, version, every size/offset (by subtraction,
 * with overflow-checked products), exact tiling and zero padding, names, dtypes, the config
 * ranges, the schema of the architecture it declares, and all CRC32C checksums. Nothing is
 * allocated from a file field before that field has passed its cap and the "fits in the
 * file" test.
 *
 * Errors: CKP_E_INVALID_ARG (NULL arguments, unknown flags), CKP_E_IO (open/stat/read; the
 * message has the strerror text), CKP_E_FORMAT, CKP_E_VERSION, CKP_E_LIMIT, CKP_E_SCHEMA,
 * CKP_E_CHECKSUM, CKP_E_NUMERIC (an F16 weight that is Inf or NaN; with CKP_LOAD_CHECK_FINITE,
 * also an F32 one), CKP_E_NOMEM.
 *
 * Half-precision files: every float weight tensor may be stored as F16 (FORMAT.md §6; the
 * keypoint tensors stay F32 / I32). The loader expands them exactly to float32 (each half is a
 * float), so a model built from an F16 file computes in float32 like any other; the directory
 * and ckp_weights_tensor_data still show the tensor as stored.
 */

/* Load flags. */
#define CKP_LOAD_CHECK_FINITE 0x1u /* also reject any NaN/Inf weight (one pass over the data) */

/* Documented caps (FORMAT.md, R15). */
#define CKP_MAX_TENSORS 1024u
#define CKP_MAX_CONFIG_SIZE 65536u
#define CKP_MAX_DATA_SIZE (1ull << 30)
#define CKP_MAX_OBJECTS 32

/* The self-occlusion thresholds τ of ckp_model_config.self_occlusion, and the default policy:
 * an object is severely self-occluded when r_so(τ = 0.4) >= 0.5. */
#define CKP_SELF_OCCLUSION_TAU                                                                     \
    {                                                                                              \
        0.2f, 0.3f, 0.4f                                                                           \
    }
#define CKP_SELF_OCCLUSION_POLICY_INDEX 2 /* τ = 0.4 */
#define CKP_SELF_OCCLUSION_SEVERE 0.5f

typedef struct ckp_weights ckp_weights;

/* Tensor element types. */
typedef enum ckp_dtype { CKP_DTYPE_F32 = 1, CKP_DTYPE_F16 = 2, CKP_DTYPE_I32 = 3 } ckp_dtype;

/* Backbones (config field `backbone`). The ResNets are timm's `resnet18` / `resnet34` layouts
 * (BasicBlocks [2,2,2,2] / [3,4,6,3], base width from ckp_model_config.backbone_width). */
typedef enum ckp_backbone {
    CKP_BACKBONE_HRNET_W18 = 1,
    CKP_BACKBONE_RESNET34 = 2,
    CKP_BACKBONE_RESNET18 = 3
} ckp_backbone;

/* The fixed header fields of a file, as stored. */
typedef struct ckp_file_header {
    uint16_t version_major, version_minor;
    uint32_t header_size, alignment, n_tensors, flags;
    uint64_t file_size, dir_offset, dir_size, config_offset, config_size, data_offset, data_size;
    uint32_t meta_crc32c, header_crc32c;
} ckp_file_header;

/* The model configuration (the config block, FORMAT.md §4). Fields not described here are
 * described there. Arrays hold n_objects valid entries. */
typedef struct ckp_model_config {
    uint32_t config_size;
    uint32_t arch;              /* 1 = CheckerPose PoseNet_GNNskip */
    uint32_t backbone;          /* ckp_backbone */
    uint32_t n_keypoints;       /* N, a power of two */
    uint32_t graph_k;           /* k of the static k-NN graph, self included */
    uint32_t init_bits;         /* bits per axis decided by the init head (official 3) */
    uint32_t code_bits;         /* total bits per axis (official 6: final 64×64 grid) */
    uint32_t local_k;           /* patch generator kernel (2) */
    uint32_t num_filters;       /* decoder / refinement width (official 256) */
    uint32_t init_gnn_layers;   /* EdgeConv layers in the init net (official 2) */
    uint32_t refine_gnn_layers; /* EdgeConv layers per refinement stage (official 3) */
    uint32_t query_dims[3];     /* bit-head MLP widths (official 256, 256, 64) */
    uint32_t input_size;        /* square RoI side in pixels (official 256) */
    uint32_t channel_order;     /* 0: tensor channel 0 is R; 1: it is B (official) */
    uint32_t n_objects;         /* keypoint sets (1, or several for the LM multi-object model) */
    uint32_t flags;
    float edge_slope;        /* LeakyReLU slope in EdgeConv (0.2) */
    float mlp_slope;         /* LeakyReLU slope in the MLPs (0.01) */
    float padding_ratio;     /* RoI padding (1.5) */
    float mean[3], std[3];   /* per tensor channel, applied after /255 */
    uint32_t backbone_width; /* ResNet base width w, as stored: 0 = the backbone's official
                              * width (64 for resnet18/resnet34); otherwise a multiple of 8 in
                              * 8..256, and the features F1..F4 have w, 2w, 4w, 8w channels.
                              * Must be 0 for hrnet_w18. */
    int32_t obj_ids[CKP_MAX_OBJECTS];
    float diameter_mm[CKP_MAX_OBJECTS]; /* 0 = unknown */
    /* Self-occlusion r_so of each object slot (CheckerPose §3.5), computed by weights_tool from
     * the object mesh: self_occlusion[i][j] is the fraction of the mesh vertices whose overall
     * visibility V(P) (Hidden Point Removal over 2,562 sphere viewpoints) is below τ_j, with
     * τ = 0.2, 0.3, 0.4 (CKP_SELF_OCCLUSION_TAU). Each in [0, 1], non-decreasing in j; all
     * three 0 = not computed (files converted without a mesh, or written before the field).
     * An object with self_occlusion[i][CKP_SELF_OCCLUSION_POLICY_INDEX] >=
     * CKP_SELF_OCCLUSION_SEVERE is severely self-occluded: CKP_MASK_AUTO filters its keypoints
     * by the visible mask. */
    float self_occlusion[CKP_MAX_OBJECTS][3];
    char converter_version[33]; /* informational, NUL-terminated */
    char torch_version[33];     /* informational, NUL-terminated */
    uint8_t source_sha256[32];  /* informational */
} ckp_model_config;

/* Per object slot metadata of a v1.1 file (FORMAT.md §4.1): the object's name, its symmetries
 * in the BOP models_info.json form, and the decoding settings recommended by whoever converted
 * or trained the model. A v1.0 file (or a slot written without them) has an empty name, no
 * symmetries and decode_set 0: every setting is then the official default of
 * ckp_estimate_params_init. */
#define CKP_MAX_OBJECT_NAME 63 /* printable ASCII characters of ckp_object_info.name */
#define CKP_MAX_SYM_DISCRETE 16
#define CKP_MAX_SYM_CONTINUOUS 3
/* Bits of ckp_object_info.decode_set: which recommended settings the slot carries. */
#define CKP_DECODE_SET_CELL_MODE 0x01u         /* cell_centre */
#define CKP_DECODE_SET_MASK_FILTER 0x02u       /* mask_filter */
#define CKP_DECODE_SET_RANSAC_PX 0x04u         /* ransac_px */
#define CKP_DECODE_SET_RANSAC_ITERATIONS 0x08u /* ransac_iterations */
#define CKP_DECODE_SET_RANSAC_CONFIDENCE 0x10u /* ransac_confidence */
#define CKP_DECODE_SET_ALL 0x1fu

typedef struct ckp_object_info {
    int32_t obj_id;
    float diameter_mm;                  /* 0 = unknown */
    char name[CKP_MAX_OBJECT_NAME + 1]; /* NUL-terminated printable ASCII; "" = unknown */
    uint32_t decode_set;                /* CKP_DECODE_SET_* bits; a field whose bit is clear is 0 */
    int32_t cell_centre;                /* CKP_CELL_CORNER (official), _CENTRE or _SUBCELL */
    int32_t mask_filter;                /* CKP_MASK_NONE / VISIBLE / FULL / AUTO */
    int32_t ransac_iterations;          /* 1 .. 1000000 */
    double ransac_px;                   /* (0, 1000] */
    double ransac_confidence;           /* (0, 1) */
    int32_t n_sym_discrete;             /* 0 .. CKP_MAX_SYM_DISCRETE */
    /* BOP symmetries_discrete: 4×4 row-major [R t; 0 0 0 1], R a proper rotation, t in mm */
    float sym_discrete[CKP_MAX_SYM_DISCRETE][16];
    int32_t n_sym_continuous; /* 0 .. CKP_MAX_SYM_CONTINUOUS */
    /* BOP symmetries_continuous: axis x, y, z (unit length), then offset x, y, z (mm) */
    float sym_continuous[CKP_MAX_SYM_CONTINUOUS][6];
} ckp_object_info;

/* One directory record. */
typedef struct ckp_tensor_info {
    char name[64]; /* NUL-terminated, [a-z0-9_.] */
    ckp_dtype dtype;
    int32_t ndim;     /* 1..4 */
    uint64_t dims[4]; /* outermost first; dims[ndim..3] are 0 */
    uint64_t offset;  /* relative to the data section */
    uint64_t nbytes;
    uint32_t crc32c;
} ckp_tensor_info;

/* Opens and validates a weight file. `flags`: 0 or CKP_LOAD_CHECK_FINITE. Reads through a
 * bounded reader (the file must be a regular file; FIFOs and devices are refused). On
 * success *out owns a host copy of the file; on failure *out is NULL. */
CKP_API ckp_status ckp_weights_open_file(const char *path, uint32_t flags, ckp_weights **out);
/* Same from memory. The bytes are copied; the caller keeps ownership of `data`. */
CKP_API ckp_status ckp_weights_open_memory(const void *data, size_t size, uint32_t flags,
                                           ckp_weights **out);
/* Releases a weights object; NULL is a no-op. */
CKP_API void ckp_weights_free(ckp_weights *w);
/* Accessors (never fail on a valid handle; return CKP_E_INVALID_ARG on NULL). */
CKP_API ckp_status ckp_weights_header(const ckp_weights *w, ckp_file_header *out);
CKP_API ckp_status ckp_weights_config(const ckp_weights *w, ckp_model_config *out);
/* The metadata of object slot `obj_index` (0..n_objects-1; CKP_E_INVALID_ARG otherwise). */
CKP_API ckp_status ckp_weights_object(const ckp_weights *w, int32_t obj_index,
                                      ckp_object_info *out);
CKP_API int32_t ckp_weights_tensor_count(const ckp_weights *w);
/* Directory record `index` (0-based, in file order); CKP_E_INVALID_ARG if out of range. */
CKP_API ckp_status ckp_weights_tensor(const ckp_weights *w, int32_t index, ckp_tensor_info *out);
/* Finds a tensor by name: its index, or -1. */
CKP_API int32_t ckp_weights_find(const ckp_weights *w, const char *name);
/* Pointer to a tensor's bytes inside the weights object, as stored (an F16 tensor: little-endian
 * IEEE binary16), valid until ckp_weights_free. */
CKP_API const void *ckp_weights_tensor_data(const ckp_weights *w, int32_t index);
/* Name of a backbone ("hrnet_w18", "resnet34", "resnet18"), or "unknown". */
CKP_API const char *ckp_backbone_name(uint32_t backbone);
/* Computes the CRC32C (Castagnoli) of a byte range; `crc` is the running value, start with 0. */
CKP_API uint32_t ckp_crc32c(uint32_t crc, const void *data, size_t n);

/* ============================================================================================
 * Context: one OpenCL device and the compiled program
 * ========================================================================================== */
typedef struct ckp_context ckp_context;

/* Device kinds (bit mask). */
#define CKP_DEVICE_GPU 0x1u
#define CKP_DEVICE_CPU 0x2u
#define CKP_DEVICE_ACCELERATOR 0x4u
#define CKP_DEVICE_ANY 0x7u

/* Context flags. */
#define CKP_CTX_FAST_MATH 0x1u /* build kernels with -cl-mad-enable -cl-fast-relaxed-math */
#define CKP_CTX_PROFILING 0x2u /* queues with CL_QUEUE_PROFILING_ENABLE */
/* Sessions give every intermediate buffer memory of its own instead of the planned arena (see
 * ckp_model_activation_bytes): several times the device memory, the same results bit for bit.
 * For checking the planner. */
#define CKP_CTX_NO_ACTIVATION_PLAN 0x4u
/* 3x3 convolutions run directly, never as Winograd F(2x2,3x3) (as -DCKP_WINO=0 does): the
 * weights on the device are then the size of the file's float32 tensors, where Winograd keeps 16
 * transformed values per 9 weights of the layers it runs (official hrnet_w18: 81.4 MiB on the
 * device against 98.2). For many object models in little memory; the forward pass is slower on
 * the layers Winograd would take (doc/performance.md §8). Results within float32 rounding of the
 * Winograd ones. */
#define CKP_CTX_DIRECT_CONV 0x8u

typedef struct ckp_context_params {
    uint32_t struct_size; /* set by ckp_context_params_init */
    ckp_log_fn log_fn;    /* NULL: no logging */
    void *log_user;
    ckp_log_level log_level;         /* messages above this level are dropped (default WARN) */
    int32_t platform_index;          /* -1: automatic */
    int32_t device_index;            /* -1: automatic; else index among the platform's devices
                                        of the kinds in device_types */
    uint32_t device_types;           /* CKP_DEVICE_* mask; automatic choice prefers a GPU, then
                                        a CPU, then anything else within the mask */
    const char *kernel_dir;          /* NULL: embedded kernels; else read the same .cl files
                                        from this directory (kernel development) */
    const char *extra_build_options; /* appended to the build options (e.g. "-DCKP_UTIL_VEC=8");
                                        a -D of a tuning value (CKP_CONV_PX, CKP_CONV_CO, ...,
                                        CKP_WG_TILE, ..., CKP_WINO=0 for direct 3x3 convolutions
                                        instead of Winograd F(2x2,3x3)) overrides the device
                                        class's row, and the host follows it (decimal integers
                                        in range, else CKP_E_INVALID_ARG); results do not change
                                        with tile sizes, only with CKP_WINO (within float32
                                        rounding) */
    uint32_t flags;                  /* CKP_CTX_* */
    const char *program_cache_dir;   /* NULL: none. An existing directory where the compiled
                                        program is kept (one file per library version, kernel
                                        sources, build options, platform, device and driver:
                                        ckp-program-<hash>.bin). The first ckp_session_warmup of
                                        a context built from source writes it; a later context
                                        on the same device loads it and skips the OpenCL C
                                        compile and, on drivers whose binaries keep the code
                                        generated for each launched kernel (PoCL), the first
                                        forward pass's code generation too. An entry is read
                                        only if it is a regular file owned by this user and not
                                        writable by others, and is checked (CRC-32C, the whole
                                        key) before the driver sees it; a bad, stale or refused
                                        entry means a build from source (never an error) and
                                        is rewritten by the next warm-up. Entries are written to
                                        a new temporary file renamed over them; nothing else in
                                        the directory is touched. A binary is code: name a
                                        directory only this user can write. */
} ckp_context_params;

/* Fills defaults: automatic device, embedded kernels, no logging. */
CKP_API void ckp_context_params_init(ckp_context_params *p);
/* Chooses a platform/device, creates the OpenCL context and builds the program with
 * -cl-std=CL1.2. The device must report OpenCL C 1.2 or later (CL_DEVICE_OPENCL_C_VERSION) and
 * an online compiler: the automatic choice skips devices that do not, and a device chosen by
 * index that does not gives CKP_E_UNSUPPORTED (so does an automatic choice that finds only such
 * devices; the message names the device and what it lacks). Errors: CKP_E_INVALID_ARG,
 * CKP_E_CL_NO_PLATFORM, CKP_E_CL_NO_DEVICE (the message lists the platforms seen),
 * CKP_E_UNSUPPORTED, CKP_E_CL_BUILD (the log is in ckp_last_build_log() and sent to the log
 * callback at ERROR; a successful build whose log is not empty sends it at WARN; the kernels build
 * without warnings on every device class's tuning row, so only extra_build_options can cause that),
 * CKP_E_IO (kernel_dir unreadable, program_cache_dir not a directory), CKP_E_CL, CKP_E_NOMEM. */
CKP_API ckp_status ckp_context_create(const ckp_context_params *p, ckp_context **out);
/* Releases the context; every model and session created from it must be freed first. */
CKP_API void ckp_context_free(ckp_context *ctx);
/* 1 when the context's program came from its program_cache_dir entry, 0 when it was built
 * from source (the entry was missing, stale or refused, or no directory was named). */
CKP_API int32_t ckp_context_program_from_cache(const ckp_context *ctx);
/* "platform name / device name" into buf (truncated, always NUL-terminated). */
CKP_API ckp_status ckp_context_device_name(const ckp_context *ctx, char *buf, size_t cap);
/* The tuning row the context's kernels were built with, chosen by the device class and, for
 * CPUs, the native float vector width: "cpu" (16 lanes, AVX-512), "cpu-narrow" (4 or 8 lanes:
 * AVX2, SSE, NEON), "gpu" or "accelerator"; the caller's extra_build_options may have changed
 * single values of it. A static string; "" for a NULL ctx. */
CKP_API const char *ckp_context_tuning_row(const ckp_context *ctx);
/* The build log of the last failed (or, if none, last) program build in the calling thread;
 * "" if none. Valid until the next build in this thread. */
CKP_API const char *ckp_last_build_log(void);

/* ============================================================================================
 * Model: a validated weight file uploaded to the device
 * ========================================================================================== */
typedef struct ckp_model ckp_model;

/* Creates a model from validated weights: uploads every tensor to device buffers (checked
 * against CL_DEVICE_MAX_MEM_ALLOC_SIZE first: CKP_E_CL_RESOURCES). The weights object may be
 * freed afterwards. */
CKP_API ckp_status ckp_model_create(ckp_context *ctx, const ckp_weights *w, ckp_model **out);
/* ckp_weights_open_file + ckp_model_create + ckp_weights_free. */
CKP_API ckp_status ckp_model_load_file(ckp_context *ctx, const char *path, uint32_t flags,
                                       ckp_model **out);
/* ckp_weights_open_memory + ckp_model_create + ckp_weights_free. */
CKP_API ckp_status ckp_model_load_memory(ckp_context *ctx, const void *data, size_t size,
                                         uint32_t flags, ckp_model **out);
/* Releases the model and its device buffers; NULL is a no-op. */
CKP_API void ckp_model_free(ckp_model *m);
/* The model's configuration. */
CKP_API ckp_status ckp_model_get_config(const ckp_model *m, ckp_model_config *out);
/* The metadata of object slot `obj_index` (name, symmetries, recommended decoding; see
 * ckp_object_info and ckp_estimate_params_init_for_model). */
CKP_API ckp_status ckp_model_get_object(const ckp_model *m, int32_t obj_index,
                                        ckp_object_info *out);
/* Bytes of device memory held by the model's weight buffers. */
CKP_API size_t ckp_model_device_bytes(const ckp_model *m);
/* The activation memory of each session of the model, planned at model creation: an
 * intermediate buffer needs memory only from the first op of the forward pass that uses it to
 * the last (the input and the outputs for the whole pass), so buffers that are never live at
 * the same time share memory in one arena, or in a few where one would exceed the device's
 * largest allocation. *planned: the bytes a session allocates (ckp_session_device_bytes, unless
 * the context has CKP_CTX_NO_ACTIVATION_PLAN); *lower_bound: the largest sum of the sizes of
 * buffers live at the same op, which no placement can beat (the planner's greedy placement and
 * the device's base-address alignment add the difference). Either pointer may be NULL.
 * Errors: CKP_E_INVALID_ARG (NULL model). */
CKP_API ckp_status ckp_model_activation_bytes(const ckp_model *m, size_t *planned,
                                              size_t *lower_bound);
/* The 3D keypoints of object slot `obj_index` (0..n_objects-1), n_keypoints × 3 floats in mm,
 * model frame, FPS order; NULL if out of range. Valid until ckp_model_free. */
CKP_API const float *ckp_model_keypoints_mm(const ckp_model *m, int32_t obj_index);
/* The static k-NN graph of object slot `obj_index`: n_keypoints × graph_k indices (self
 * included, nearest first); NULL if out of range. */
CKP_API const int32_t *ckp_model_knn(const ckp_model *m, int32_t obj_index);
/* The load-time cross-check of the static k-NN graph: ckp_model_create recomputes each
 * object's graph from the stored normalised keypoints (exact search, k = graph_k, the point
 * itself included; FLANN or, with CKP_WITH_FLANN=OFF, brute force) and compares it row by row,
 * as neighbour sets, with the stored table (torch.topk, written by the converter). Writes to
 * *n_rows_differing how many rows, summed over all objects, had a different set: 0 normally.
 * A non-zero count was logged as a WARN at load; the stored table is used either way.
 * Errors: CKP_E_INVALID_ARG (NULL argument; *n_rows_differing is then -1 if writable). */
CKP_API ckp_status ckp_model_knn_check(const ckp_model *m, int32_t *n_rows_differing);

/* ============================================================================================
 * Session: per-thread inference state (one per thread; sessions may share a model)
 * ============================================================================================
 * A session owns a command queue, its own kernel objects and every intermediate buffer of the
 * network, allocated once at creation in the model's activation arena (buffers that are not
 * live at the same time share memory: ckp_model_activation_bytes); a forward pass only
 * enqueues kernels.
 */
typedef struct ckp_session ckp_session;

/* Raw network outputs, in caller-owned buffers (any pointer may be NULL to skip it). With
 * N = n_keypoints, B = code_bits, G = 2^code_bits:
 *   roi_logits [N]        the roi (visibility) bit logit of each keypoint
 *   x_logits   [B][N]     x bit logits: rows 0..init_bits-1 from the init head (MSB first),
 *                         then one row per refinement stage
 *   y_logits   [B][N]     same for y
 *   seg_logits [2][G][G]  channel 0 visible mask, channel 1 full mask (logits)
 *   x_id, y_id [N]        final cell ids in [0, G): id = Σ (bit_l > 0) << (B-1-l) */
typedef struct ckp_net_outputs {
    float *roi_logits;
    float *x_logits;
    float *y_logits;
    float *seg_logits;
    int32_t *x_id;
    int32_t *y_id;
} ckp_net_outputs;

/* Creates a session on a model (the model must outlive it) that runs one RoI per forward pass
 * (ckp_session_create_batched with max_batch 1). Errors: CKP_E_INVALID_ARG,
 * CKP_E_CL_RESOURCES (a buffer over the device limit), CKP_E_CL, CKP_E_NOMEM. */
CKP_API ckp_status ckp_session_create(ckp_model *m, ckp_session **out);
/* The most RoIs of one forward pass (ckp_session_create_batched). */
#define CKP_MAX_BATCH 256
/* Creates a session whose forward pass takes up to max_batch RoIs (1..CKP_MAX_BATCH) of one object
 * slot at once (ckp_session_run_tensors, ckp_session_estimate_poses): every kernel launch then
 * covers the whole batch, with the weights read once for all of it. Its activation memory is
 * max_batch times a single-RoI session's. A batch gives the same outputs, bit for bit, as the
 * RoIs run one at a time. Where it pays: on a GPU, where one RoI leaves most of the device idle;
 * on a CPU the gain is small (doc/performance.md, "Batches"). Errors as ckp_session_create. */
CKP_API ckp_status ckp_session_create_batched(ckp_model *m, int32_t max_batch, ckp_session **out);
/* The session's max_batch (1 for ckp_session_create and workspace sessions); 0 for NULL. */
CKP_API int32_t ckp_session_max_batch(const ckp_session *s);
/* Releases the session; NULL is a no-op. */
CKP_API void ckp_session_free(ckp_session *s);
/* Bytes of device memory held by the session's activation buffers (the input and outputs
 * included; see ckp_model_activation_bytes); 0 for a session in a workspace, whose memory is
 * the workspace's. */
CKP_API size_t ckp_session_device_bytes(const ckp_session *s);

/* A workspace: activation memory that sessions of several models share, for a process that runs
 * one network at a time over several object models (one CheckerPose network per object, as in
 * LM-O and YCB-V). Its arenas are as large as the largest planned arena of the models it was
 * made for, so N models cost N × their weights + one arena instead of N arenas. Sessions in it
 * must run one after another from one thread (each forward pass overwrites the others'
 * intermediate buffers; the outputs a pass returns are copied to the caller first). A session
 * keeps its workspace alive: the two may be freed in any order. */
typedef struct ckp_workspace ckp_workspace;
/* Creates a workspace in `ctx` sized for `models` (n_models of them, 1..1024, each loaded in
 * ctx). Errors: CKP_E_INVALID_ARG (NULL, count, a model of another context, a context with
 * CKP_CTX_NO_ACTIVATION_PLAN), CKP_E_CL_RESOURCES / CKP_E_CL, CKP_E_NOMEM. */
CKP_API ckp_status ckp_workspace_create(ckp_context *ctx, ckp_model *const *models,
                                        int32_t n_models, ckp_workspace **out);
/* Drops the caller's reference; the memory goes with the last session in it. NULL: no-op. */
CKP_API void ckp_workspace_free(ckp_workspace *ws);
/* Bytes of device memory of the workspace's arenas. */
CKP_API size_t ckp_workspace_device_bytes(const ckp_workspace *ws);
/* ckp_session_create, with the activation buffers in `ws`. Any model of ws's context whose plan
 * fits the workspace's arenas may use it, not only those it was made for. Errors as
 * ckp_session_create, and CKP_E_INVALID_ARG for a model of another context or one whose plan
 * does not fit (the message names the arena). */
CKP_API ckp_status ckp_session_create_in_workspace(ckp_model *m, ckp_workspace *ws,
                                                   ckp_session **out);
/* Runs the network on a prepared RoI tensor: CHW float32 [3][S][S] with S = input_size,
 * already normalised as the model's config says (channel order, mean/std). `obj_index` is the
 * object slot (0 for per-object models; 0..n_objects-1 for the LM multi-object model). Blocks
 * until the outputs are written. Errors: CKP_E_INVALID_ARG, CKP_E_CL*. */
CKP_API ckp_status ckp_session_run_tensor(ckp_session *s, const float *chw, int32_t obj_index,
                                          ckp_net_outputs *out);
/* ckp_session_run_tensor on n RoIs of object slot `obj_index` in one forward pass, n in
 * 1..ckp_session_max_batch(s): chw holds n tensors [n][3][S][S], and every array of `out` n
 * results one after another (roi_logits [n][N], x_logits [n][B][N], seg_logits [n][2][G][G],
 * ...). Errors as ckp_session_run_tensor, and CKP_E_INVALID_ARG for n out of range. */
CKP_API ckp_status ckp_session_run_tensors(ckp_session *s, const float *chw, int32_t n,
                                           int32_t obj_index, ckp_net_outputs *out);

/* Compiles everything a forward pass needs, ahead of the first frame: runs one forward pass of
 * object slot 0 on a zero input and discards it. On drivers that generate code per kernel at its
 * first launch (PoCL: most of a cold start, ~10 s on a 2-core CPU against ~0.2 s warm) the
 * first real frame then runs at warm speed. With a program_cache_dir, the first warm-up of a
 * context whose program was built from source then writes the cache entry (on PoCL taking the
 * binary costs a few more seconds, once); a failure to write it is logged at WARN, not
 * returned. Errors as ckp_session_run_tensor, and CKP_E_NOMEM. */
CKP_API ckp_status ckp_session_warmup(ckp_session *s);

/* Per-stage timing of one forward pass (the pass waits at every stage boundary, so the total
 * is slightly above an untimed pass). */
typedef struct ckp_profile {
    int32_t n_groups;
    char group_name[16][24];
    double group_ms[16];
    double total_ms;
} ckp_profile;
CKP_API ckp_status ckp_session_profile(ckp_session *s, const float *chw, int32_t obj_index,
                                       ckp_profile *out);

/* ============================================================================================
 * Decoding: network outputs -> 2D keypoints (pure C, no OpenCL, reentrant)
 * ============================================================================================ */
#define CKP_MASK_NONE 0 /* keep every keypoint whose roi bit is set (official default) */
#define CKP_MASK_VISIBLE                                                                           \
    1                   /* also require the visible-mask logit > 0 at the keypoint's final cell */
#define CKP_MASK_FULL 2 /* also require the full-mask logit > 0 at the keypoint's final cell */
#define CKP_MASK_AUTO                                                                              \
    3 /* per object, from the model's stored self-occlusion: CKP_MASK_VISIBLE                      \
         when r_so(0.4) >= 0.5 (ckp_resolve_mask_filter), else CKP_MASK_NONE.                      \
         The default of ckp_estimate_params_init. ckp_decode_keypoints has no                      \
         model and decodes AUTO as CKP_MASK_NONE: resolve it first. */

/* Where inside its final cell a keypoint is placed (ckp_decode_params.cell_centre). */
#define CKP_CELL_CORNER 0 /* official: the top-left corner, u = B_x + x_id·B_w/G */
#define CKP_CELL_CENTRE 1 /* the cell centre, half a cell further */
#define CKP_CELL_SUBCELL                                                                           \
    2 /* the expected position under the code bits' probabilities, kept inside the decoded     \
         cell: bit j of the id (weight w_j = 2^(code_bits-1-j) cells) is replaced by           \
         sigmoid(logit_j), u = B_x + (x_id + 1/2 + sum_j (sigmoid(l_j) - bit_j)·w_j)·B_w/G     \
         with the sum clamped to [-1/2, 1/2]: a keypoint whose bits are sure sits at the cell   \
         centre, one whose bits are unsure moves towards the cells it could also be in. Needs  \
         x_logits and y_logits. */

typedef struct ckp_decode_params {
    uint32_t struct_size; /* set by ckp_decode_params_init */
    int32_t cell_centre;  /* CKP_CELL_*: CKP_CELL_CORNER (0, default, official), CKP_CELL_CENTRE
                             (1) or CKP_CELL_SUBCELL (2); other values are refused */
    int32_t mask_filter;  /* CKP_MASK_* (default CKP_MASK_NONE here; the estimate parameters
                             default to CKP_MASK_AUTO) */
} ckp_decode_params;
CKP_API void ckp_decode_params_init(ckp_decode_params *p);

/* The mask filter decoding object slot `obj_index` of a model with config `cfg` should use:
 * CKP_MASK_AUTO becomes CKP_MASK_VISIBLE when the slot's stored
 * self_occlusion[obj_index][CKP_SELF_OCCLUSION_POLICY_INDEX] >= CKP_SELF_OCCLUSION_SEVERE,
 * otherwise (not severe, not computed, NULL cfg, obj_index outside 0..n_objects-1)
 * CKP_MASK_NONE. Every other value is returned unchanged (an explicit choice overrides the
 * policy; invalid values are left for ckp_decode_keypoints to reject). Pure and reentrant. */
CKP_API int32_t ckp_resolve_mask_filter(const ckp_model_config *cfg, int32_t obj_index,
                                        int32_t mask_filter);

/* Turns network outputs into 2D image points. `box_xywh` is the final crop box B = [x, y, w, h]
 * in image pixels (the square actually cropped). Reads net->roi_logits, x_id, y_id, and
 * seg_logits when a mask filter is on; x_logits/y_logits are checked for NaN when given.
 * Writes uv[2i], uv[2i+1] (px) and valid[i] for i < n_keypoints; *n_valid counts valid ones.
 * A keypoint is invalid when its roi logit is not > 0 or is NaN (P15), an id is out of
 * [0, 2^code_bits), any of its logits is NaN, or the mask filter rejects it. CKP_MASK_AUTO
 * decodes as CKP_MASK_NONE here (no model, so no self-occlusion; see ckp_resolve_mask_filter).
 * Errors: CKP_E_INVALID_ARG (NULL, sizes, struct_size), CKP_E_BBOX (box not finite, beyond
 * CKP_MAX_BBOX_COORD, or w/h <= 0),
 * CKP_E_NUMERIC (every roi logit is NaN). Outputs are zeroed on error. */
CKP_API ckp_status ckp_decode_keypoints(const ckp_net_outputs *net, int32_t n_keypoints,
                                        int32_t code_bits, const double box_xywh[4],
                                        const ckp_decode_params *p, double *uv, uint8_t *valid,
                                        int32_t *n_valid);

/* How sure the network is of each keypoint's cell: conf[i] = the product over the 2·code_bits
 * code bits of keypoint i (x and y) of sigmoid(|logit|), the probability that every bit is as
 * decoded if the bits were independent and their sigmoids calibrated; in (0, 1], 0 for a
 * keypoint with a NaN logit. The roi bit is not part of it (decoding keeps a keypoint by that
 * bit). Reads net->x_logits and net->y_logits ([code_bits][n_keypoints], coarsest bit first).
 * Errors: CKP_E_INVALID_ARG (NULL, sizes); conf is zeroed on error. Pure and reentrant. */
CKP_API ckp_status ckp_keypoint_confidence(const ckp_net_outputs *net, int32_t n_keypoints,
                                           int32_t code_bits, double *conf);

#ifdef __cplusplus
}
#endif

/* The rest of the API, each part once and in dependency order: geometry and images need only the
 * declarations above; the pose pipeline needs all three. */
#include "checkerpose/checkerpose_geometry.h"
#include "checkerpose/checkerpose_image.h"
#include "checkerpose/checkerpose_pose.h"

#endif /* CHECKERPOSE_H */
