"""Independent reader and validator of `.ckpw` files (FORMAT.md; checks in the order of §8).

This module parses the bytes on its own; it shares no parsing code with `writer` (only the
constants, the CRC and the tensor schema), so that the writer's self-check means something.

    f = read_file("model.ckpw")          # or read_bytes(buf)
    f.header, f.config, f.tensors        # dicts / list of TensorInfo
    f.array("keypoints.mm")              # read-only numpy view

Every failure raises `CkpwError(code, message)`. `code` is one of the C library's status names
without the `CKP_E_` prefix (FORMAT, VERSION, LIMIT, SCHEMA, CHECKSUM, NUMERIC, IO), chosen as
FORMAT §8 says so that this reader and `lib/weights.c` give the same code for the same file;
the message names the field or tensor, with non-printable name bytes escaped as \\xNN.
"""

import math
import os
import stat
import struct

import numpy as np

from . import (ARCH_POSENET_GNNSKIP, BACKBONE_HRNET_W18, BACKBONE_NAMES, CELL_MODES, CONFIG_SIZE_V1,
               DECODE_FIELDS, DTYPE_F16, DTYPE_F32, DTYPE_NAMES, MASK_FILTERS, MAX_OBJECT_NAME, MAX_SYM_CONTINUOUS,
               MAX_SYM_DISCRETE, OBJECTS_HEAD_SIZE, RANSAC_MAX_ITERATIONS, RANSAC_MAX_PX, SLOT_SIZE_V11,
               SYM_MAX_MM, SYM_TOLERANCE, DTYPE_NUMPY, DTYPE_SIZES, ENDIAN_TAG, ENDIAN_TAG_SWAPPED, HEADER_SIZE,
               KEYPOINT_MAX_ABS_MM, KEYPOINTS_KNN, KEYPOINTS_MM, KEYPOINTS_NORMALIZED, LOCAL_K,
               MAGIC, MAX_ALIGNMENT, MAX_CONFIG_SIZE, MAX_DATA_SIZE, MAX_NDIM, MAX_OBJECTS,
               MAX_TENSORS, MIN_ALIGNMENT, RECORD_SIZE, SUPPORTED_MAJORS)
from . import schema as _schema
from .crc32c import crc32c

__all__ = ["CkpwError", "CkpwFile", "TensorInfo", "read_file", "read_bytes", "escape_bytes",
           "NORMALIZED_MAX_ABS"]

_U64_MAX = (1 << 64) - 1
_NAME_CHARS = frozenset(b"abcdefghijklmnopqrstuvwxyz0123456789_.")
NORMALIZED_MAX_ABS = 1.0001  # bound on |keypoints.normalized| (pc_normalize gives <= 1)


class CkpwError(Exception):
    """A rejected file: `code` is the status name, `message` a one-line reason."""

    def __init__(self, code, message):
        super().__init__("%s: %s" % (code, message))
        self.code = code
        self.message = message


class TensorInfo:
    __slots__ = ("index", "name", "dtype", "shape", "offset", "nbytes", "crc32c")

    def __init__(self, index, name, dtype, shape, offset, nbytes, crc):
        self.index = index
        self.name = name
        self.dtype = dtype
        self.shape = shape
        self.offset = offset
        self.nbytes = nbytes
        self.crc32c = crc

    @property
    def dtype_name(self):
        return DTYPE_NAMES[self.dtype]

    def __repr__(self):
        return "TensorInfo(%r, %s, %r, offset=%d, nbytes=%d)" % (
            self.name, self.dtype_name, self.shape, self.offset, self.nbytes)


class CkpwFile:
    """A fully validated file: header and config dicts, tensor table, the data section."""

    def __init__(self, header, config, tensors, data):
        self.header = header
        self.config = config
        self.tensors = tensors
        self._data = data
        self._by_name = {t.name: t for t in tensors}

    def info(self, name):
        return self._by_name[name]

    def names(self):
        return [t.name for t in self.tensors]

    def array(self, name):
        """The tensor as a read-only numpy array (a view of the file bytes)."""
        t = self._by_name[name]
        return _array(self._data, t).reshape(t.shape)

    def to_json_dict(self):
        """The `inspect --json` document (the same keys as the C `checkerpose inspect --json`).

        Integers stay integers; f32 fields are the exact float32 values as Python floats;
        `backbone` is the backbone name and `channel_order` "RGB"/"BGR" (the enum names).
        """
        cfg = dict(self.config)
        cfg["backbone"] = BACKBONE_NAMES[cfg["backbone"]]
        cfg["channel_order"] = "BGR" if cfg["channel_order"] else "RGB"
        return {
            "header": dict(self.header),
            "config": cfg,
            "tensors": [{"name": t.name, "dtype": t.dtype_name, "shape": list(t.shape),
                         "offset": t.offset, "nbytes": t.nbytes, "crc32c": t.crc32c}
                        for t in self.tensors],
        }


def escape_bytes(b):
    """Printable ASCII as is, backslash and every other byte as \\xNN (as lib/status.c does)."""
    out = []
    for c in bytes(b):
        if 0x20 <= c < 0x7F and c != 0x5C:
            out.append(chr(c))
        else:
            out.append("\\x%02x" % c)
    return "".join(out)


def _fail(code, fmt, *args):
    raise CkpwError(code, fmt % args if args else fmt)


def _align_up(x, a):
    return (x + a - 1) // a * a


# ---- byte sources with bounded reads (R17) -----------------------------------------------

class _BytesSource:
    def __init__(self, data):
        self._mv = memoryview(data).cast("B")
        self.size = len(self._mv)

    def read_exact(self, off, n):
        if off > self.size or n > self.size - off:
            _fail("FORMAT", "read of %d bytes at offset %d is beyond the end (%d bytes)", n, off, self.size)
        return self._mv[off:off + n]


class _FileSource:
    def __init__(self, fd, size):
        self._fd = fd
        self.size = size

    def read_exact(self, off, n):
        if off > self.size or n > self.size - off:
            _fail("FORMAT", "read of %d bytes at offset %d is beyond the end (%d bytes)", n, off, self.size)
        buf = bytearray(n)
        mv = memoryview(buf)
        got = 0
        while got < n:
            try:
                k = os.preadv(self._fd, [mv[got:]], off + got)
            except InterruptedError:
                continue
            except OSError as e:
                _fail("IO", "read at offset %d failed: %s", off + got, e.strerror or e)
            if k == 0:
                _fail("IO", "short read at offset %d: the file shrank while being read", off + got)
            got += k
        return mv


# ---- step 1: size, magic, endianness, version ---------------------------------------------

def _sniff(head):
    if head[:4] == b"PK\x03\x04":
        what = "a zip archive (a PyTorch checkpoint?): convert it with `python -m checkerpose_weights convert`"
    elif head[:1] == b"\x80":
        what = "a Python pickle: convert it with `python -m checkerpose_weights convert`"
    elif head[:4] == b"\x89PNG":
        what = "a PNG image"
    elif head[:4] == b"GGUF":
        what = "a GGUF model file"
    elif len(head) >= 9 and head[8:9] == b"{" and struct.unpack_from("<Q", head)[0] < (1 << 32):
        what = "a safetensors file"
    elif head[:4] == MAGIC[:4] and len(head) >= 5:
        if head[4:6] == b"\n\x1a":
            what = "a CKPW file damaged by a text-mode transfer (CRLF -> LF)"
        elif head[4:7] == b"\r\r\n":
            what = "a CKPW file damaged by a text-mode transfer (LF -> CRLF)"
        else:
            what = "a CKPW file damaged by a text-mode (CRLF/LF) transfer"
    else:
        _fail("FORMAT", "not a .ckpw file: bad magic '%s'", escape_bytes(head[:8]))
    _fail("FORMAT", "not a .ckpw file: this looks like %s", what)


def _check_identity(src):
    size = src.size
    if size < 8:
        _fail("FORMAT", "file too small (%d bytes): not a .ckpw file", size)
    hdr = bytes(src.read_exact(0, min(size, HEADER_SIZE)))
    if hdr[:8] != MAGIC:
        _sniff(hdr)
    if size < HEADER_SIZE:
        _fail("FORMAT", "truncated header: the file has %d bytes, the header needs %d", size, HEADER_SIZE)
    (tag,) = struct.unpack_from("<I", hdr, 8)
    if tag == ENDIAN_TAG_SWAPPED:
        _fail("FORMAT", "byte-swapped file (endian_tag reads 0x%08x; big-endian writer?)", tag)
    if tag != ENDIAN_TAG:
        _fail("FORMAT", "bad endian_tag 0x%08x, expected 0x%08x", tag, ENDIAN_TAG)
    major, minor = struct.unpack_from("<HH", hdr, 12)
    if major == 0:
        _fail("VERSION", "file version 0.%d is invalid (version_major 0)", minor)
    if major not in SUPPORTED_MAJORS:
        _fail("VERSION", "file is v%d.%d, this reader supports v%d.x", major, minor, max(SUPPORTED_MAJORS))
    return hdr


# ---- steps 2-3: header CRC, fields, caps, relations ---------------------------------------

_HEADER_FIELDS = ("magic", "endian_tag", "version_major", "version_minor", "header_size",
                  "alignment", "file_size", "n_tensors", "flags", "dir_offset", "dir_size",
                  "config_offset", "config_size", "data_offset", "data_size", "meta_crc32c",
                  "reserved", "header_crc32c")
_HEADER_STRUCT = struct.Struct("<8sIHHIIQIIQQQQQQI32sI")
assert _HEADER_STRUCT.size == HEADER_SIZE
# Keys of the header dict, in the order of the C inspector's JSON.
HEADER_KEYS = ("version_major", "version_minor", "header_size", "alignment", "file_size",
               "n_tensors", "flags", "dir_offset", "dir_size", "config_offset", "config_size",
               "data_offset", "data_size", "meta_crc32c", "header_crc32c")


def _check_header(hdr, real_size, verify_crc):
    h = dict(zip(_HEADER_FIELDS, _HEADER_STRUCT.unpack(hdr)))
    got = crc32c(hdr[:124])
    if verify_crc and got != h["header_crc32c"]:
        _fail("CHECKSUM", "header CRC32C mismatch: stored 0x%08x, computed 0x%08x", h["header_crc32c"], got)
    if h["header_size"] != HEADER_SIZE:
        _fail("FORMAT", "header_size %d, expected %d", h["header_size"], HEADER_SIZE)
    a = h["alignment"]
    if a < MIN_ALIGNMENT or a > MAX_ALIGNMENT or a & (a - 1):
        _fail("FORMAT", "alignment %d is not a power of two in %d..%d", a, MIN_ALIGNMENT, MAX_ALIGNMENT)
    if h["flags"] != 0:
        _fail("FORMAT", "header flags 0x%08x: reserved bits must be 0", h["flags"])
    if any(h["reserved"]):
        _fail("FORMAT", "header reserved bytes [92, 124) are not all zero")
    n = h["n_tensors"]
    if n == 0:
        _fail("FORMAT", "n_tensors is 0")
    if n > MAX_TENSORS:
        _fail("LIMIT", "n_tensors %d exceeds the limit %d", n, MAX_TENSORS)
    cs = h["config_size"]
    if cs > MAX_CONFIG_SIZE:
        _fail("FORMAT", "config_size %d exceeds the limit %d", cs, MAX_CONFIG_SIZE)
    if h["data_size"] > MAX_DATA_SIZE:
        _fail("LIMIT", "data_size %d exceeds the limit %d", h["data_size"], MAX_DATA_SIZE)
    if h["dir_offset"] != HEADER_SIZE:
        _fail("FORMAT", "dir_offset %d, expected %d", h["dir_offset"], HEADER_SIZE)
    if h["dir_size"] != RECORD_SIZE * n:
        _fail("FORMAT", "dir_size %d, expected n_tensors x 128 = %d", h["dir_size"], RECORD_SIZE * n)
    if h["config_offset"] != h["dir_offset"] + h["dir_size"]:
        _fail("FORMAT", "config_offset %d, expected %d", h["config_offset"], h["dir_offset"] + h["dir_size"])
    if cs < CONFIG_SIZE_V1:
        _fail("FORMAT", "config_size %d is below the v1 minimum %d", cs, CONFIG_SIZE_V1)
    want = _align_up(h["config_offset"] + cs, a)
    if h["data_offset"] != want:
        _fail("FORMAT", "data_offset %d, expected %d", h["data_offset"], want)
    if h["file_size"] != real_size:
        _fail("FORMAT", "file_size field says %d bytes but the file has %d (%s)", h["file_size"],
              real_size, "truncated" if real_size < h["file_size"] else "trailing bytes")
    if h["data_offset"] > real_size or h["data_size"] != real_size - h["data_offset"]:
        _fail("FORMAT", "data section [%d, +%d) does not end at the file end %d", h["data_offset"],
              h["data_size"], real_size)
    return {k: h[k] for k in HEADER_KEYS}


# ---- step 5: records, duplicates, tiling --------------------------------------------------

_RECORD_STRUCT = struct.Struct("<64sII4QQQII")
assert _RECORD_STRUCT.size == RECORD_SIZE


def _parse_name(raw, i):
    nul = raw.find(b"\x00")
    if nul == 0:
        _fail("FORMAT", "tensor %d: empty name", i)
    if nul < 0:
        _fail("FORMAT", "tensor %d: name '%s' is not NUL-terminated within 64 bytes", i, escape_bytes(raw))
    name = raw[:nul]
    if any(c not in _NAME_CHARS for c in name):
        _fail("FORMAT", "tensor %d: name '%s' has a byte outside [a-z0-9_.]", i, escape_bytes(name))
    if any(raw[nul:]):
        _fail("FORMAT", "tensor %d ('%s'): bytes after the name's NUL are not zero", i, name.decode("ascii"))
    return name.decode("ascii")


def _check_records(dirbuf, h):
    n = h["n_tensors"]
    align = h["alignment"]
    data_size = h["data_size"]
    tensors = []
    expected_off = 0
    for i in range(n):
        raw, dtype, ndim, d0, d1, d2, d3, off, nbytes, crc, reserved = _RECORD_STRUCT.unpack_from(
            dirbuf, i * RECORD_SIZE)
        name = _parse_name(raw, i)
        where = "tensor '%s'" % name
        if dtype not in DTYPE_SIZES:
            _fail("FORMAT", "%s: unknown dtype %d (1 = F32, 2 = F16, 3 = I32)", where, dtype)
        if ndim < 1 or ndim > MAX_NDIM:
            _fail("FORMAT", "%s: ndim %d is not in 1..4", where, ndim)
        dims = (d0, d1, d2, d3)
        count = 1
        for k in range(MAX_NDIM):
            if k < ndim:
                if dims[k] == 0:
                    _fail("FORMAT", "%s: dims[%d] is 0", where, k)
                count *= dims[k]
                if count > _U64_MAX:
                    _fail("FORMAT", "%s: the product of dims overflows 64 bits", where)
            elif dims[k] != 0:
                _fail("FORMAT", "%s: dims[%d] beyond ndim is %d, not 0", where, k, dims[k])
        want = count * DTYPE_SIZES[dtype]
        if want > _U64_MAX:
            _fail("FORMAT", "%s: the byte size overflows 64 bits", where)
        if reserved != 0:
            _fail("FORMAT", "%s: reserved field is 0x%08x, not zero", where, reserved)
        if nbytes != want:
            _fail("FORMAT", "%s: nbytes %d, expected prod(dims) x %d = %d", where, nbytes,
                  DTYPE_SIZES[dtype], want)
        if off % align:
            _fail("FORMAT", "%s: offset %d is not a multiple of the alignment %d", where, off, align)
        if off != expected_off:
            _fail("FORMAT", "%s: offset %d, expected %d (tensors must tile the data section in order)",
                  where, off, expected_off)
        if off > data_size or nbytes > data_size - off:
            _fail("FORMAT", "%s: [%d, +%d) runs past the data section (%d bytes)", where, off, nbytes,
                  data_size)
        expected_off = _align_up(off + nbytes, align)
        tensors.append(TensorInfo(i, name, dtype, tuple(dims[:ndim]), off, nbytes, crc))
    first = {}
    for t in tensors:
        if t.name in first:
            _fail("FORMAT", "tensor name '%s' appears twice (records %d and %d)", t.name, first[t.name], t.index)
        first[t.name] = t.index
    if expected_off != data_size:
        _fail("FORMAT", "the tensors end at %d (padded) but data_size is %d", expected_off, data_size)
    return tensors


# ---- step 6: config and schema ------------------------------------------------------------

_SELF_OCCLUSION_OFFSET = 464  # f32[32][3]: r_so at tau = 0.2, 0.3, 0.4 per object slot
_RESERVED_OFFSET = 848


def _text_field(raw):
    nul = raw.find(b"\x00")
    return escape_bytes(raw if nul < 0 else raw[:nul])


def _parse_config(cbuf, h):
    """The config dict (FORMAT §4 names; the C inspector's key order). Checks the raw fields."""
    u = struct.unpack_from("<17I", cbuf, 0)
    f = struct.unpack_from("<9f", cbuf, 72)
    if u[0] != h["config_size"]:
        _fail("SCHEMA", "config: its size field says %d bytes, the header %d", u[0], h["config_size"])
    c = {
        "config_size": u[0], "arch": u[1], "backbone": u[2], "n_keypoints": u[3], "graph_k": u[4],
        "init_bits": u[5], "code_bits": u[6], "local_k": u[7], "num_filters": u[8],
        "init_gnn_layers": u[9], "refine_gnn_layers": u[10], "query_dims": [u[11], u[12], u[13]],
        "input_size": u[14], "channel_order": u[15], "n_objects": u[16],
        "flags": struct.unpack_from("<I", cbuf, 68)[0],
        "edge_slope": f[0], "mlp_slope": f[1], "padding_ratio": f[2],
        "mean": list(f[3:6]), "std": list(f[6:9]),
    }
    c["backbone_width"] = struct.unpack_from("<I", cbuf, 108)[0]
    ids = list(struct.unpack_from("<32i", cbuf, 112))
    diam = list(struct.unpack_from("<32f", cbuf, 240))
    so = struct.unpack_from("<96f", cbuf, _SELF_OCCLUSION_OFFSET)
    occl = [list(so[3 * i:3 * i + 3]) for i in range(MAX_OBJECTS)]
    if any(cbuf[_RESERVED_OFFSET:CONFIG_SIZE_V1]):
        _fail("SCHEMA", "config: reserved bytes [%d, %d) are not zero", _RESERVED_OFFSET, CONFIG_SIZE_V1)
    _check_config_values(c, ids, diam, occl)
    no = c["n_objects"]
    c["obj_ids"] = ids[:no]
    c["diameter_mm"] = diam[:no]
    c["self_occlusion"] = occl[:no]
    c["converter_version"] = _text_field(bytes(cbuf[368:400]))
    c["torch_version"] = _text_field(bytes(cbuf[400:432]))
    c["source_sha256"] = bytes(cbuf[432:464]).hex()
    why = _schema.structural_problem(c)
    if why:  # never reached for a config that passed the checks above (kept as a guard)
        _fail("SCHEMA", "config: %s", why)
    return c


def _finite_in(v, lo, hi, hi_open):
    return math.isfinite(v) and v >= lo and (v < hi if hi_open else v <= hi)


def _check_config_values(c, ids, diam, occl):
    def bad(fmt, *args):
        _fail("SCHEMA", "config: " + fmt, *args)

    if c["arch"] != ARCH_POSENET_GNNSKIP:
        bad("unknown arch %d (1 = CheckerPose PoseNet_GNNskip)", c["arch"])
    if c["backbone"] not in BACKBONE_NAMES:
        bad("unknown backbone %d (1 = hrnet_w18, 2 = resnet34, 3 = resnet18)", c["backbone"])
    bw = c["backbone_width"]
    if c["backbone"] == BACKBONE_HRNET_W18 and bw:
        bad("backbone_width %d is not allowed for hrnet_w18 (must be 0)", bw)
    if bw and (bw % 8 or not 8 <= bw <= 256):
        bad("backbone_width %d is not 0 or a multiple of 8 in 8..256", bw)
    n = c["n_keypoints"]
    if not (8 <= n <= 4096 and n & (n - 1) == 0):
        bad("n_keypoints %d is not a power of two in 8..4096", n)
    if not 1 <= c["graph_k"] <= min(64, n):
        bad("graph_k %d is not in 1..min(64, n_keypoints)", c["graph_k"])
    s = c["input_size"]
    if not (64 <= s <= 512 and s % 32 == 0):
        bad("input_size %d is not a multiple of 32 in 64..512", s)
    ib, cb = c["init_bits"], c["code_bits"]
    if not 1 <= ib <= 8:
        bad("init_bits %d is not in 1..8", ib)
    if not ib <= cb <= 10:
        bad("code_bits %d is not in init_bits..10", cb)
    if not 1 <= cb - ib <= _schema.MAX_STAGES:
        bad("%d refinement stages (code_bits - init_bits); v1 supports 1..%d", cb - ib, _schema.MAX_STAGES)
    if (1 << ib) != s // 32:
        bad("2^init_bits = %d must equal input_size/32 = %d", 1 << ib, s // 32)
    if c["local_k"] != LOCAL_K:
        bad("local_k %d (v1 supports %d)", c["local_k"], LOCAL_K)
    fl = c["num_filters"]
    if not (4 <= fl <= 4096 and fl % 4 == 0):
        bad("num_filters %d is not a multiple of 4 in 4..4096", fl)
    if c["init_gnn_layers"] > 8:
        bad("init_gnn_layers %d > 8", c["init_gnn_layers"])
    if c["refine_gnn_layers"] > 8:
        bad("refine_gnn_layers %d > 8", c["refine_gnn_layers"])
    for i, q in enumerate(c["query_dims"]):
        if not 1 <= q <= 4096:
            bad("query_dims[%d] = %d is not in 1..4096", i, q)
    if c["query_dims"][0] != fl:
        bad("query_dims[0] = %d must equal num_filters = %d", c["query_dims"][0], fl)
    if c["channel_order"] > 1:
        bad("channel_order %d (0 = RGB, 1 = BGR)", c["channel_order"])
    no = c["n_objects"]
    if not 1 <= no <= MAX_OBJECTS:
        bad("n_objects %d is not in 1..%d", no, MAX_OBJECTS)
    if c["flags"]:
        bad("reserved flags 0x%x are not zero", c["flags"])
    if not _finite_in(c["edge_slope"], 0.0, 1.0, True):
        bad("edge_slope %r is not a finite value in [0, 1)", c["edge_slope"])
    if not _finite_in(c["mlp_slope"], 0.0, 1.0, True):
        bad("mlp_slope %r is not a finite value in [0, 1)", c["mlp_slope"])
    if not _finite_in(c["padding_ratio"], 1.0, 4.0, False):
        bad("padding_ratio %r is not a finite value in [1, 4]", c["padding_ratio"])
    for i in range(3):
        if not math.isfinite(c["mean"][i]):
            bad("mean[%d] is not finite", i)
        if not (math.isfinite(c["std"][i]) and c["std"][i] > 0):
            bad("std[%d] is not finite and > 0", i)
    for i in range(MAX_OBJECTS):
        if i < no:
            if ids[i] < 1:
                bad("obj_ids[%d] = %d is not >= 1", i, ids[i])
            if ids[i] in ids[:i]:
                bad("obj_ids[%d] = %d repeats", i, ids[i])
            if not (math.isfinite(diam[i]) and diam[i] >= 0):
                bad("diameter_mm[%d] is not finite and >= 0", i)
        elif ids[i] != 0 or diam[i] != 0.0:
            bad("obj_ids/diameter_mm[%d] beyond n_objects must be 0", i)
    # r_so at tau = 0.2, 0.3, 0.4: fractions, so non-decreasing in tau; all 0 = not computed
    for i in range(MAX_OBJECTS):
        for j in range(3):
            v = occl[i][j]
            if i >= no:
                if v != 0.0:
                    bad("self_occlusion[%d][%d] beyond n_objects must be 0", i, j)
            elif not _finite_in(v, 0.0, 1.0, False):
                bad("self_occlusion[%d][%d] = %g is not a finite value in [0, 1]", i, j, v)
            elif j > 0 and v < occl[i][j - 1]:
                bad("self_occlusion[%d][%d] = %g is below self_occlusion[%d][%d] = %g (must not decrease "
                    "with the threshold)", i, j, v, i, j - 1, occl[i][j - 1])


# ---- step 6b: the v1.1 object slots (FORMAT §4.1) -------------------------------------------

def _slot_fail(slot, fmt, *args):
    _fail("SCHEMA", "config: object slot %d: " + fmt, slot, *args)


def _check_discrete(m, slot, k):
    if not all(math.isfinite(x) for x in m):
        i = next(i for i, x in enumerate(m) if not math.isfinite(x))
        _slot_fail(slot, "symmetries_discrete[%d][%d] is not finite", k, i)
    if m[12:16] != [0.0, 0.0, 0.0, 1.0]:
        _slot_fail(slot, "symmetries_discrete[%d]: the last row is not 0 0 0 1", k)
    for i in range(3):
        if abs(m[4 * i + 3]) > SYM_MAX_MM:
            _slot_fail(slot, "symmetries_discrete[%d]: translation %g mm is beyond %g", k, m[4 * i + 3],
                       SYM_MAX_MM)
        for j in range(3):
            d = sum(m[4 * i + c] * m[4 * j + c] for c in range(3))
            if abs(d - (1.0 if i == j else 0.0)) > SYM_TOLERANCE:
                _slot_fail(slot, "symmetries_discrete[%d]: R is not orthonormal (R R^T [%d][%d] = %g)",
                           k, i, j, d)
    det = (m[0] * (m[5] * m[10] - m[6] * m[9]) - m[1] * (m[4] * m[10] - m[6] * m[8])
           + m[2] * (m[4] * m[9] - m[5] * m[8]))
    if abs(det - 1.0) > SYM_TOLERANCE:
        _slot_fail(slot, "symmetries_discrete[%d]: det R = %g is not +1 (a reflection?)", k, det)


def _parse_slot(raw, slot, obj):
    bits, cell, mask, iters = struct.unpack_from("<4I", raw, 0)
    px, conf = struct.unpack_from("<2d", raw, 16)
    if bits & ~((1 << len(DECODE_FIELDS)) - 1):
        _slot_fail(slot, "decode_set 0x%x has unknown bits (known: 0x%x)", bits, (1 << len(DECODE_FIELDS)) - 1)
    has = {k: bool(bits >> i & 1) for i, k in enumerate(DECODE_FIELDS)}
    if (cell > 2) if has["cell_mode"] else cell:
        _slot_fail(slot, "cell_mode %d (0 = corner, 1 = centre, 2 = subcell; 0 when not set)", cell)
    if (mask > 3) if has["mask_filter"] else mask:
        _slot_fail(slot, "mask_filter %d (0 none, 1 visible, 2 full, 3 auto; 0 when not set)", mask)
    if (not 1 <= iters <= RANSAC_MAX_ITERATIONS) if has["ransac_iterations"] else iters:
        _slot_fail(slot, "ransac_iterations %d is not in 1..1000000 (0 when not set)", iters)
    if (not (math.isfinite(px) and 0.0 < px <= RANSAC_MAX_PX)) if has["ransac_px"] else px != 0.0:
        _slot_fail(slot, "ransac_px %g is not a finite value in (0, 1000] (0 when not set)", px)
    if (not (math.isfinite(conf) and 0.0 < conf < 1.0)) if has["ransac_confidence"] else conf != 0.0:
        _slot_fail(slot, "ransac_confidence %g is not a finite value in (0, 1) (0 when not set)", conf)
    values = {"cell_mode": CELL_MODES[cell] if cell <= 2 else cell,
              "mask_filter": MASK_FILTERS[mask] if mask <= 3 else mask,
              "ransac_px": px, "ransac_iterations": iters, "ransac_confidence": conf}
    obj["decode"] = {k: values[k] for k in DECODE_FIELDS if has[k]}
    nm = bytes(raw[32:96])
    n = nm.find(b"\x00")
    if n < 0 or n > MAX_OBJECT_NAME:
        _slot_fail(slot, "name is not NUL-terminated within 64 bytes")
    if any(c < 0x20 or c > 0x7E for c in nm[:n]):
        _slot_fail(slot, "name \"%s\" has a byte outside printable ASCII", escape_bytes(nm[:n]))
    if any(nm[n:]):
        _slot_fail(slot, "name: bytes after its NUL are not zero")
    obj["name"] = nm[:n].decode("ascii")
    nd, nc = struct.unpack_from("<2I", raw, 96)
    if nd > MAX_SYM_DISCRETE:
        _slot_fail(slot, "n_symmetries_discrete %d exceeds %d", nd, MAX_SYM_DISCRETE)
    if nc > MAX_SYM_CONTINUOUS:
        _slot_fail(slot, "n_symmetries_continuous %d exceeds %d", nc, MAX_SYM_CONTINUOUS)
    if any(raw[104:112]) or any(raw[1208:SLOT_SIZE_V11]):
        _slot_fail(slot, "reserved bytes are not zero")
    obj["symmetries_discrete"] = []
    for k in range(MAX_SYM_DISCRETE):
        if k >= nd:
            if any(raw[112 + 64 * k:176 + 64 * k]):
                _slot_fail(slot, "symmetries_discrete[%d] beyond the count is not 0", k)
            continue
        m = list(struct.unpack_from("<16f", raw, 112 + 64 * k))
        _check_discrete(m, slot, k)
        obj["symmetries_discrete"].append(m)
    obj["symmetries_continuous"] = []
    for k in range(MAX_SYM_CONTINUOUS):
        off = 1136 + 24 * k
        if k >= nc:
            if any(raw[off:off + 24]):
                _slot_fail(slot, "symmetries_continuous[%d] beyond the count is not 0", k)
            continue
        v = list(struct.unpack_from("<6f", raw, off))
        for i, x in enumerate(v):
            if not math.isfinite(x):
                _slot_fail(slot, "symmetries_continuous[%d][%d] is not finite", k, i)
            if i >= 3 and abs(x) > SYM_MAX_MM:
                _slot_fail(slot, "symmetries_continuous[%d]: offset %g mm is beyond %g", k, x, SYM_MAX_MM)
        norm = math.sqrt(sum(float(np.float32(x)) ** 2 for x in v[:3]))
        if abs(norm - 1.0) > SYM_TOLERANCE:
            _slot_fail(slot, "symmetries_continuous[%d]: |axis| = %g is not 1", k, norm)
        obj["symmetries_continuous"].append({"axis": v[:3], "offset": v[3:]})


def _parse_objects(cbuf, h, config):
    """config["objects"]: one dict per slot; a v1.0 file has empty slots (official defaults)."""
    objs = [{"name": "", "decode": {}, "symmetries_discrete": [], "symmetries_continuous": []}
            for _ in range(config["n_objects"])]
    config["objects"] = objs
    minor, cs = h["version_minor"], h["config_size"]
    if minor == 0:
        return
    head_end = CONFIG_SIZE_V1 + OBJECTS_HEAD_SIZE
    if cs < head_end:
        _fail("SCHEMA", "config: %d bytes, a v1.%d config needs at least %d", cs, minor, head_end)
    slot_size, n_slots = struct.unpack_from("<2I", cbuf, CONFIG_SIZE_V1)
    if (slot_size != SLOT_SIZE_V11) if minor == 1 else not SLOT_SIZE_V11 <= slot_size <= MAX_CONFIG_SIZE:
        _fail("SCHEMA", "config: slot_size %d, expected %d for v1.%d", slot_size, SLOT_SIZE_V11, minor)
    if n_slots != config["n_objects"]:
        _fail("SCHEMA", "config: n_slots %d, expected n_objects = %d", n_slots, config["n_objects"])
    if any(cbuf[CONFIG_SIZE_V1 + 8:head_end]):
        _fail("SCHEMA", "config: reserved bytes [%d, %d) are not zero", CONFIG_SIZE_V1 + 8, head_end)
    want = head_end + n_slots * slot_size
    if cs != want if minor == 1 else cs < want:
        _fail("SCHEMA", "config: %d bytes, %s%d for %d slots of %d bytes", cs,
              "expected " if minor == 1 else "expected at least ", want, n_slots, slot_size)
    for i in range(n_slots):
        start = head_end + i * slot_size
        _parse_slot(bytes(cbuf[start:start + SLOT_SIZE_V11]), i, objs[i])


def _shape_str(dtype, shape):
    """"F32 [2, 3]", or "[2, 3]" for dtype None."""
    dims = "[%s]" % ", ".join(str(d) for d in shape)
    return dims if dtype is None else "%s %s" % (DTYPE_NAMES.get(dtype, "dtype%d" % dtype), dims)


def _check_schema(tensors, config):
    expected = _schema.expected_tensors(config)
    by_name = {t.name: t for t in tensors}
    bb = BACKBONE_NAMES[config["backbone"]]
    for name, dt, shape in expected:
        if name not in by_name:
            _fail("SCHEMA", "tensor '%s' is missing (expected %s for %s)", name, _shape_str(dt, shape), bb)
    want = {name: (dt, tuple(shape)) for name, dt, shape in expected}
    for t in tensors:
        if t.name not in want:
            _fail("SCHEMA", "unexpected tensor '%s' (not part of the %s architecture)", t.name, bb)
    for t in tensors:
        dt, shape = want[t.name]
        dtype_ok = _schema.dtype_accepted(t.name, dt, t.dtype)
        if not dtype_ok or t.shape != shape:
            alt = " or F16" if not dtype_ok and dt == DTYPE_F32 and _schema.f16_allowed(t.name) else ""
            _fail("SCHEMA", "tensor '%s': expected %s%s %s, found %s", t.name, DTYPE_NAMES[dt], alt,
                  _shape_str(None, shape), _shape_str(t.dtype, t.shape))


# ---- step 7: padding, CRCs, keypoint values, finite weights --------------------------------

def _array(data, t):
    return np.frombuffer(data, dtype=DTYPE_NUMPY[t.dtype], count=t.nbytes // DTYPE_SIZES[t.dtype],
                         offset=t.offset)


def _check_padding(gap, data, tensors):
    if any(gap):
        _fail("FORMAT", "padding between the config and the data section is not zero")
    for i, t in enumerate(tensors):
        end = t.offset + t.nbytes
        nxt = tensors[i + 1].offset if i + 1 < len(tensors) else len(data)
        if nxt > end and np.frombuffer(data, dtype=np.uint8, count=nxt - end, offset=end).any():
            _fail("FORMAT", "padding after tensor '%s' is not zero", t.name)


def _check_crcs(data, tensors):
    for t in tensors:
        got = crc32c(data[t.offset:t.offset + t.nbytes])
        if got != t.crc32c:
            _fail("CHECKSUM", "tensor '%s': CRC32C mismatch: stored 0x%08x, computed 0x%08x",
                  t.name, t.crc32c, got)


def _check_keypoints(data, tensors, config):
    by = {t.name: t for t in tensors}
    for name, limit in ((KEYPOINTS_MM, KEYPOINT_MAX_ABS_MM), (KEYPOINTS_NORMALIZED, NORMALIZED_MAX_ABS)):
        a = _array(data, by[name])
        with np.errstate(invalid="ignore"):
            bad = ~np.isfinite(a) | (np.abs(a) > np.float32(limit))
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            v = float(a[k])
            if not math.isfinite(v):
                _fail("NUMERIC", "tensor '%s': element %d is not finite", name, k)
            _fail("SCHEMA", "tensor '%s': element %d = %g is out of range (|v| <= %g)", name, k, v, limit)
    n = config["n_keypoints"]
    knn = _array(data, by[KEYPOINTS_KNN]).reshape(config["n_objects"], n, config["graph_k"])
    bad = (knn < 0) | (knn >= n)
    if bad.any():
        o, i, k = (int(x) for x in np.argwhere(bad)[0])
        _fail("SCHEMA", "tensor 'keypoints.knn': object %d row %d has index %d outside [0, %d)",
              o, i, int(knn[o, i, k]), n)
    has_self = (knn == np.arange(n, dtype=np.int32)[None, :, None]).any(axis=2)
    if not has_self.all():
        o, i = (int(x) for x in np.argwhere(~has_self)[0])
        _fail("SCHEMA", "tensor 'keypoints.knn': object %d row %d does not contain the point itself", o, i)


def _check_finite(data, tensors, dtype):
    """NUMERIC for the first NaN/Inf in the tensors of `dtype`: every F16 one whatever
    check_finite says (the C loader widens each value), the F32 ones under check_finite."""
    for t in tensors:
        if t.dtype != dtype:
            continue
        a = _array(data, t)
        bad = ~np.isfinite(a)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            if dtype == DTYPE_F16:
                _fail("NUMERIC", "tensor '%s': F16 element %d is not finite (0x%04x)", t.name, k,
                      int(a[k:k + 1].view("<u2")[0]))
            _fail("NUMERIC", "tensor '%s': element %d is not finite", t.name, k)


# ---- driver -------------------------------------------------------------------------------

def _read(src, check_finite, verify_crc):
    hdr = _check_identity(src)                                       # 1
    h = _check_header(hdr, src.size, verify_crc)                     # 2, 3
    meta_size = h["dir_size"] + h["config_size"]
    meta = src.read_exact(h["dir_offset"], meta_size)                # 4
    got = crc32c(meta)
    if verify_crc and got != h["meta_crc32c"]:
        _fail("CHECKSUM", "directory/config CRC32C mismatch: stored 0x%08x, computed 0x%08x",
              h["meta_crc32c"], got)
    tensors = _check_records(meta[:h["dir_size"]], h)                # 5
    config = _parse_config(meta[h["dir_size"]:], h)                  # 6
    _check_schema(tensors, config)
    _parse_objects(meta[h["dir_size"]:], h, config)                  # 6b
    gap_start = h["config_offset"] + h["config_size"]                # 7
    gap = src.read_exact(gap_start, h["data_offset"] - gap_start)
    data = src.read_exact(h["data_offset"], h["data_size"])
    _check_padding(gap, data, tensors)
    if verify_crc:
        _check_crcs(data, tensors)
    _check_keypoints(data, tensors, config)
    _check_finite(data, tensors, DTYPE_F16)
    if check_finite:
        _check_finite(data, tensors, DTYPE_F32)
    return CkpwFile(h, config, tensors, data)


def read_bytes(data, check_finite=True, verify_crc=True):
    """Validate a complete file held in memory; returns a CkpwFile or raises CkpwError.

    `check_finite` is the CKP_LOAD_CHECK_FINITE pass over every F32 tensor (on by default
    here); `verify_crc=False` mirrors the C fuzzing build, which skips CRC comparisons.
    """
    return _read(_BytesSource(data), check_finite, verify_crc)


def read_file(path, check_finite=True, verify_crc=True):
    """Open (O_NONBLOCK, so a FIFO cannot block), fstat (regular files only), validate."""
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
    except OSError as e:
        _fail("IO", "cannot open '%s': %s", path, e.strerror or e)
    try:
        try:
            st = os.fstat(fd)
        except OSError as e:
            _fail("IO", "cannot stat '%s': %s", path, e.strerror or e)
        if not stat.S_ISREG(st.st_mode):
            _fail("IO", "'%s' is not a regular file", path)
        return _read(_FileSource(fd, st.st_size), check_finite, verify_crc)
    finally:
        os.close(fd)
