"""Writer of `.ckpw` files (FORMAT.md).

    data = build_ckpw(config, [(name, array), ...])        # bytes
    write_ckpw(path, config, tensors)                      # same, written atomically

`config` is a dict with the FORMAT §4 field names (see `schema.default_config`; the reader's
`CkpwFile.config` and the `inspect --json` config are accepted as they are); `backbone` may be
given by name and `channel_order` as "RGB"/"BGR". `tensors` is an ordered list of
(name, numpy array) with dtype float32, float16 or int32; the directory keeps that order, which
must be the FORMAT §6 order (`schema.expected_tensors`). The output is a pure function of the input
(zeroed padding and reserved fields, no time stamps), so identical input gives identical
bytes (R19).

Before returning, the bytes are run through the independent reader (`reader.read_bytes`,
all CRCs, schema, keypoint ranges and the finite check), so the writer never emits a file the
reader would reject; its `CkpwError` propagates. API misuse (a name that cannot be encoded, an
unsupported array dtype, a missing config field) raises ValueError before anything is built.
"""

import os
import struct

import numpy as np

from . import (BACKBONE_IDS, CELL_MODES, CONFIG_SIZE_V1, DECODE_FIELDS, DEFAULT_ALIGNMENT, DTYPE_F16,
               DTYPE_F32, DTYPE_I32, ENDIAN_TAG, HEADER_SIZE, MAGIC, MASK_FILTERS, MAX_OBJECT_NAME,
               MAX_OBJECTS, MAX_SYM_CONTINUOUS, MAX_SYM_DISCRETE, OBJECTS_HEAD_SIZE, PROVENANCE_SIZE,
               RECORD_SIZE, SLOT_SIZE_V11, VERSION_MAJOR, VERSION_MINOR)
from . import reader, schema
from .crc32c import crc32c

__all__ = ["build_ckpw", "write_ckpw"]

_NUMPY_TO_DTYPE = {np.dtype("float32"): DTYPE_F32, np.dtype("float16"): DTYPE_F16,
                   np.dtype("int32"): DTYPE_I32}
_LE = {DTYPE_F32: "<f4", DTYPE_F16: "<f2", DTYPE_I32: "<i4"}

# Config block, packed front to back: 11 u32 (config_size .. refine_gnn_layers), query_dims,
# input_size/channel_order/n_objects/flags, 3 slopes/ratio, mean, std, backbone_width, obj_ids,
# diameter_mm, three 32-byte provenance fields, self_occlusion [32][3], 176 reserved bytes.
_CONFIG_PACK = struct.Struct("<11I3I4I3f3f3fI32i32f32s32s32s96f176x")
assert _CONFIG_PACK.size == CONFIG_SIZE_V1
# v1.1 object slot (FORMAT §4.1): decode_set, cell_mode, mask_filter, ransac_iterations,
# ransac_px, ransac_confidence, name, the two symmetry counts, 8 reserved bytes, 16 discrete
# 4x4 matrices, 3 continuous (axis, offset), 72 reserved bytes.
_SLOT_PACK = struct.Struct("<4I2d64s2I8x256f18f72x")
assert _SLOT_PACK.size == SLOT_SIZE_V11
_RECORD_PACK = struct.Struct("<64s2I4Q2Q2I")
assert _RECORD_PACK.size == RECORD_SIZE
_HEADER_PACK = struct.Struct("<8sI2H2IQ2I6QI32x")
assert _HEADER_PACK.size == HEADER_SIZE - 4

_CONFIG_INTS = ("arch", "backbone", "n_keypoints", "graph_k", "init_bits", "code_bits",
                "local_k", "num_filters", "init_gnn_layers", "refine_gnn_layers")


def _text_field(value, field):
    if value is None:
        value = ""
    raw = value.encode("ascii", "replace") if isinstance(value, str) else bytes(value)
    if len(raw) > PROVENANCE_SIZE:
        raise ValueError("config %s is longer than %d bytes" % (field, PROVENANCE_SIZE))
    if any(c < 0x20 or c >= 0x7F for c in raw):
        raise ValueError("config %s must be printable ASCII" % field)
    return raw


def _sha_field(value):
    if value is None:
        return bytes(32)
    if isinstance(value, str):
        raw = bytes.fromhex(value)
    else:
        raw = bytes(value)
    if len(raw) != 32:
        raise ValueError("config source_sha256 must be 32 bytes (64 hex digits)")
    return raw


def _self_occlusion_field(value):
    """96 floats: r_so at the 3 thresholds per object slot (missing slots and None: 0)."""
    rows = [] if value is None else [[float(x) for x in row] for row in value]
    if len(rows) > MAX_OBJECTS or any(len(r) != 3 for r in rows):
        raise ValueError("config self_occlusion must be up to %d rows of 3 values" % MAX_OBJECTS)
    rows += [[0.0, 0.0, 0.0]] * (MAX_OBJECTS - len(rows))
    return [x for r in rows for x in r]


def _enum(value, names, field):
    if isinstance(value, str):
        if value not in names:
            raise ValueError("decode %s must be one of %s, not %r" % (field, ", ".join(names), value))
        return names.index(value)
    v = int(value)
    if not 0 <= v < len(names):
        raise ValueError("decode %s %r is out of range" % (field, value))
    return v


def _pack_slot(obj):
    """One object slot: `obj` has optional name, decode {field: value}, symmetries_discrete
    (lists of 16 floats, BOP form) and symmetries_continuous ({axis, offset}). Values are
    packed as given; the reader's self-check applies the rules."""
    obj = obj or {}
    dec = dict(obj.get("decode") or {})
    unknown = set(dec) - set(DECODE_FIELDS)
    if unknown:
        raise ValueError("unknown decode settings %s" % ", ".join(sorted(unknown)))
    bits = sum(1 << i for i, k in enumerate(DECODE_FIELDS) if k in dec)
    cell = _enum(dec["cell_mode"], CELL_MODES, "cell_mode") if "cell_mode" in dec else 0
    mask = _enum(dec["mask_filter"], MASK_FILTERS, "mask_filter") if "mask_filter" in dec else 0
    name = (obj.get("name") or "").encode("ascii", "replace")
    if len(name) > MAX_OBJECT_NAME or any(c < 0x20 or c >= 0x7F for c in name):
        raise ValueError("object name must be up to %d printable ASCII characters" % MAX_OBJECT_NAME)
    disc = [[float(x) for x in m] for m in obj.get("symmetries_discrete") or []]
    cont = [[float(x) for x in list(c["axis"]) + list(c["offset"])]
            for c in obj.get("symmetries_continuous") or []]
    if len(disc) > MAX_SYM_DISCRETE or any(len(m) != 16 for m in disc):
        raise ValueError("at most %d discrete symmetries of 16 values each" % MAX_SYM_DISCRETE)
    if len(cont) > MAX_SYM_CONTINUOUS or any(len(c) != 6 for c in cont):
        raise ValueError("at most %d continuous symmetries of 3 + 3 values" % MAX_SYM_CONTINUOUS)
    flat_d = [x for m in disc for x in m] + [0.0] * (16 * (MAX_SYM_DISCRETE - len(disc)))
    flat_c = [x for c in cont for x in c] + [0.0] * (6 * (MAX_SYM_CONTINUOUS - len(cont)))
    return _SLOT_PACK.pack(bits, cell, mask, int(dec.get("ransac_iterations", 0)),
                           float(dec.get("ransac_px", 0.0)), float(dec.get("ransac_confidence", 0.0)),
                           name, len(disc), len(cont), *flat_d, *flat_c)


def _pack_objects(cfg):
    """The v1.1 part of the config after its first 1024 bytes: the slot header and one slot
    per object (`config["objects"]`, missing entries: empty slots)."""
    n_obj = int(cfg["n_objects"])
    objs = list(cfg.get("objects") or [])
    if len(objs) > n_obj:
        raise ValueError("config has %d objects entries for %d object slots" % (len(objs), n_obj))
    objs += [{}] * (n_obj - len(objs))
    head = struct.pack("<2I8x", SLOT_SIZE_V11, n_obj)
    assert len(head) == OBJECTS_HEAD_SIZE
    return head + b"".join(_pack_slot(o) for o in objs)


def _pack_config(cfg):
    missing = [k for k in _CONFIG_INTS + ("query_dims", "input_size", "channel_order", "n_objects",
                                          "edge_slope", "mlp_slope", "padding_ratio", "mean", "std",
                                          "obj_ids") if k not in cfg]
    if missing:
        raise ValueError("config is missing %s" % ", ".join(missing))
    backbone = cfg["backbone"]
    if isinstance(backbone, str):
        if backbone not in BACKBONE_IDS:
            raise ValueError("unknown backbone %r" % backbone)
        backbone = BACKBONE_IDS[backbone]
    order = cfg["channel_order"]
    if isinstance(order, str):
        if order not in ("RGB", "BGR"):
            raise ValueError("channel_order must be 0/'RGB' or 1/'BGR', not %r" % order)
        order = 1 if order == "BGR" else 0
    n_obj = int(cfg["n_objects"])
    if not 1 <= n_obj <= MAX_OBJECTS:
        raise ValueError("n_objects must be in 1..%d" % MAX_OBJECTS)
    tail = _pack_objects(cfg)  # this writer produces v1.1 files; config_size follows from n_objects
    ids = [int(x) for x in cfg["obj_ids"]]
    diam = [float(x) for x in cfg.get("diameter_mm", [0.0] * n_obj)]
    if len(ids) > MAX_OBJECTS or len(diam) > MAX_OBJECTS:
        raise ValueError("at most %d objects" % MAX_OBJECTS)
    ids += [0] * (MAX_OBJECTS - len(ids))
    diam += [0.0] * (MAX_OBJECTS - len(diam))
    occl = _self_occlusion_field(cfg.get("self_occlusion"))
    ints = [CONFIG_SIZE_V1 + len(tail)] + [int(backbone if k == "backbone" else cfg[k]) for k in _CONFIG_INTS]
    q = [int(x) for x in cfg["query_dims"]]
    mean = [float(x) for x in cfg["mean"]]
    std = [float(x) for x in cfg["std"]]
    if len(q) != 3 or len(mean) != 3 or len(std) != 3:
        raise ValueError("query_dims, mean and std need 3 values each")
    for v in ints + q:
        if not 0 <= v < 1 << 32:
            raise ValueError("config value %d does not fit a u32" % v)
    return _CONFIG_PACK.pack(
        *ints, *q,
        int(cfg["input_size"]), int(order), n_obj, int(cfg.get("flags", 0)),
        float(cfg["edge_slope"]), float(cfg["mlp_slope"]), float(cfg["padding_ratio"]),
        *mean, *std, int(cfg.get("backbone_width", 0)), *ids, *diam,
        _text_field(cfg.get("converter_version"), "converter_version"),
        _text_field(cfg.get("torch_version"), "torch_version"),
        _sha_field(cfg.get("source_sha256")), *occl) + tail


def _prepare(tensors):
    out = []
    seen = set()
    for name, arr in tensors:
        if not isinstance(name, str) or not name:
            raise ValueError("tensor name must be a non-empty string: %r" % (name,))
        raw = name.encode("ascii", "backslashreplace")
        if len(raw) > 63:
            raise ValueError("tensor name %r is longer than 63 characters" % name)
        if name in seen:
            raise ValueError("duplicate tensor name %r" % name)
        seen.add(name)
        a = np.asarray(arr)
        dt = _NUMPY_TO_DTYPE.get(a.dtype.newbyteorder("="))
        if dt is None:
            raise ValueError("tensor %r: dtype %s is not float32, float16 or int32" % (name, a.dtype))
        if not 1 <= a.ndim <= 4:
            raise ValueError("tensor %r: ndim %d is not in 1..4" % (name, a.ndim))
        a = np.ascontiguousarray(a, dtype=_LE[dt])
        out.append((raw, dt, a))
    if not out:
        raise ValueError("no tensors")
    return out


def _align_up(x, a):
    return -(-x // a) * a


def build_ckpw(config, tensors, alignment=DEFAULT_ALIGNMENT, check_finite=True, _validate=True):
    """The bytes of a `.ckpw` file, validated by the independent reader.

    `_validate=False` skips the reader self-check and the order check; tests use it to build
    deliberately invalid files (bad config values, schema mismatches). Never use it to write
    a file meant to be loaded.
    """
    cfg_bytes = _pack_config(config)
    config_size = len(cfg_bytes)
    items = _prepare(tensors)
    n = len(items)
    dir_offset = HEADER_SIZE
    dir_size = RECORD_SIZE * n
    config_offset = dir_offset + dir_size
    data_offset = _align_up(config_offset + config_size, alignment)
    offsets = []
    pos = 0
    for _, _, a in items:
        offsets.append(pos)
        pos = _align_up(pos + a.nbytes, alignment)
    data_size = pos
    file_size = data_offset + data_size

    buf = bytearray(file_size)
    mv = memoryview(buf)
    records = []
    for (raw, dt, a), off in zip(items, offsets):
        start = data_offset + off
        mv[start:start + a.nbytes] = a.reshape(-1).view(np.uint8)
        dims = list(a.shape) + [0] * (4 - a.ndim)
        records.append(_RECORD_PACK.pack(raw, dt, a.ndim, *dims, off, a.nbytes,
                                         crc32c(mv[start:start + a.nbytes]), 0))
    mv[dir_offset:config_offset] = b"".join(records)
    mv[config_offset:config_offset + config_size] = cfg_bytes
    meta_crc = crc32c(mv[dir_offset:config_offset + config_size])
    head = _HEADER_PACK.pack(MAGIC, ENDIAN_TAG, VERSION_MAJOR, VERSION_MINOR, HEADER_SIZE,
                             alignment, file_size, n, 0, dir_offset, dir_size, config_offset,
                             config_size, data_offset, data_size, meta_crc)
    mv[0:HEADER_SIZE - 4] = head
    struct.pack_into("<I", buf, HEADER_SIZE - 4, crc32c(head))
    del mv
    if not _validate:
        return bytes(buf)
    parsed = reader.read_bytes(buf, check_finite=check_finite)
    want = [name for name, _, _ in schema.expected_tensors(parsed.config)]
    if parsed.names() != want:
        i = next(i for i, (a, b) in enumerate(zip(parsed.names(), want)) if a != b)
        raise ValueError("tensor order: directory entry %d is '%s', FORMAT §6 order wants '%s'"
                         % (i, parsed.names()[i], want[i]))
    return bytes(buf)


def write_ckpw(path, config, tensors, alignment=DEFAULT_ALIGNMENT, check_finite=True):
    """Build, validate and write atomically (temporary file + rename). Returns the bytes."""
    data = build_ckpw(config, tensors, alignment=alignment, check_finite=check_finite)
    tmp = "%s.tmp-%d" % (path, os.getpid())
    try:
        with open(tmp, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    return data
