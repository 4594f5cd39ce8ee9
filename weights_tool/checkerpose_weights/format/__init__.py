"""The `.ckpw` weight file: constants, CRC-32C, tensor schema, reader and writer.

    constants   here (the numbers of FORMAT.md, next to this package)
    crc32c      CRC-32C (Castagnoli), table-driven numpy, as the C library computes it
    schema      which tensors a config implies (FORMAT §5, §6), the official state_dict list
    reader      independent reader and validator (FORMAT §8; `inspect`)
    writer      deterministic writer, checked by the reader before it returns

Nothing in this subpackage imports torch; importing it alone imports nothing but this file.
"""

# ---- file identity (FORMAT §2) -------------------------------------------------------------
MAGIC = b"\x89CKW\r\n\x1a\n"
ENDIAN_TAG = 0x01020304
ENDIAN_TAG_SWAPPED = 0x04030201
VERSION_MAJOR = 1
VERSION_MINOR = 1  # 1.1: the object slots of FORMAT §4.1; 1.0 files still read
SUPPORTED_MAJORS = (1,)

# ---- sizes and caps (FORMAT §2, §3, §4; R15) ---------------------------------------------
HEADER_SIZE = 128
RECORD_SIZE = 128
NAME_SIZE = 64
CONFIG_SIZE_V1 = 1024
OBJECTS_HEAD_SIZE = 16    # v1.1: slot_size, n_slots, 8 reserved bytes at config offset 1024
SLOT_SIZE_V11 = 1280      # one object slot record (FORMAT §4.1)
MAX_CONFIG_SIZE = 64 * 1024
MIN_ALIGNMENT = 64
MAX_ALIGNMENT = 4096
DEFAULT_ALIGNMENT = 64
MAX_TENSORS = 1024
MAX_DATA_SIZE = 1 << 30
MAX_NDIM = 4

# ---- tensor dtypes (FORMAT §3) ------------------------------------------------------------
DTYPE_F32 = 1
DTYPE_F16 = 2
DTYPE_I32 = 3
DTYPE_NAMES = {DTYPE_F32: "F32", DTYPE_F16: "F16", DTYPE_I32: "I32"}
DTYPE_IDS = {v: k for k, v in DTYPE_NAMES.items()}
DTYPE_SIZES = {DTYPE_F32: 4, DTYPE_F16: 2, DTYPE_I32: 4}
DTYPE_NUMPY = {DTYPE_F32: "<f4", DTYPE_F16: "<f2", DTYPE_I32: "<i4"}

# ---- config enums (FORMAT §4) -------------------------------------------------------------
ARCH_POSENET_GNNSKIP = 1
ARCH_NAMES = {ARCH_POSENET_GNNSKIP: "PoseNet_GNNskip"}
BACKBONE_HRNET_W18 = 1
BACKBONE_RESNET34 = 2
BACKBONE_RESNET18 = 3
BACKBONE_NAMES = {BACKBONE_HRNET_W18: "hrnet_w18", BACKBONE_RESNET34: "resnet34",
                  BACKBONE_RESNET18: "resnet18"}
# timm ResNet layouts: BasicBlocks per layer; the base width w (F1..F4 = w, 2w, 4w, 8w) is the
# config's backbone_width (0 = the official 64).
RESNET_BLOCKS = {BACKBONE_RESNET34: (3, 4, 6, 3), BACKBONE_RESNET18: (2, 2, 2, 2)}
RESNET_DEFAULT_WIDTH = 64
BACKBONE_IDS = {v: k for k, v in BACKBONE_NAMES.items()}
CHANNEL_ORDER_RGB = 0
CHANNEL_ORDER_BGR = 1
MAX_OBJECTS = 32
LOCAL_K = 2
PROVENANCE_SIZE = 32  # converter_version, torch_version, source_sha256

# ---- object slots (FORMAT §4.1) ----------------------------------------------------------
MAX_OBJECT_NAME = 63
MAX_SYM_DISCRETE = 16
MAX_SYM_CONTINUOUS = 3
SYM_TOLERANCE = 1e-3      # |R Rᵀ − I|, |det R − 1|, |‖axis‖ − 1|
SYM_MAX_MM = 10000.0
CELL_MODES = ("corner", "centre", "subcell")  # stored 0, 1, 2
MASK_FILTERS = ("none", "visible", "full", "auto")  # stored 0..3 (CKP_MASK_*)
# decode_set bits, in the order of the stored fields; the dict keys of config["objects"][i]["decode"]
DECODE_FIELDS = ("cell_mode", "mask_filter", "ransac_px", "ransac_iterations", "ransac_confidence")
RANSAC_MAX_ITERATIONS = 1000000
RANSAC_MAX_PX = 1000.0

# ---- error codes (the C library's ckp_status names, without the CKP_E_ prefix) -----------
ERROR_CODES = ("FORMAT", "VERSION", "LIMIT", "SCHEMA", "CHECKSUM", "NUMERIC", "IO")

# ---- keypoint tensors (FORMAT §6) ---------------------------------------------------------
KEYPOINTS_MM = "keypoints.mm"
KEYPOINTS_NORMALIZED = "keypoints.normalized"
KEYPOINTS_KNN = "keypoints.knn"
KEYPOINT_MAX_ABS_MM = 10000.0
