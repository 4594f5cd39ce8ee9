"""`.ckpw` writer and independent reader: round trip, determinism, and every rejection of
FORMAT §8 with the code both readers must give (doc/bad-inputs.md W1-W19, and the v1.1 object
slots W23-W27 with the C reader's messages)."""
import json
import math
import os
import struct

import numpy as np
import pytest

from checkerpose_weights import __main__ as cli
from checkerpose_weights.convert.converter import keypoint_arrays
from checkerpose_weights.format import schema
from checkerpose_weights.format.crc32c import crc32c
from checkerpose_weights.format.reader import CkpwError, read_bytes, read_file
from checkerpose_weights.format.writer import build_ckpw, write_ckpw
from listings import read_listing

# A small but complete config: hrnet_w18 backbone (fixed size), tiny heads, 2 stages, 2 objects.
SMALL = dict(n_keypoints=8, graph_k=4, init_bits=1, code_bits=3, input_size=64, num_filters=4,
             query_dims=[4, 4, 4], init_gnn_layers=1, refine_gnn_layers=1, n_objects=2,
             obj_ids=[3, 7], diameter_mm=[102.5, 0.0], torch_version="2.15.0",
             source_sha256="ab" * 32)


def small_tensors(cfg, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for name, dt, shape in schema.expected_tensors(cfg)[:-3]:
        out.append((name, (rng.standard_normal(shape, dtype=np.float32) * 0.1)))
    sets = [rng.uniform(-60, 60, (20, 3)) for _ in range(cfg["n_objects"])]
    mm, nrm, knn = keypoint_arrays(sets, cfg["n_keypoints"], cfg["graph_k"])
    return out + [("keypoints.mm", mm), ("keypoints.normalized", nrm), ("keypoints.knn", knn)]


@pytest.fixture(scope="module")
def small():
    cfg = schema.default_config("hrnet_w18", **SMALL)
    tensors = small_tensors(cfg)
    data = build_ckpw(cfg, tensors)
    f = read_bytes(data)
    return cfg, tensors, data, f


# ---- byte surgery helpers (independent of the reader) --------------------------------------

def hdr_field(buf, off, fmt):
    return struct.unpack_from(fmt, buf, off)[0]


def n_tensors(buf):
    return hdr_field(buf, 32, "<I")


def rec(i):
    return 128 + 128 * i


def fix_header(buf):
    struct.pack_into("<I", buf, 124, crc32c(bytes(buf[:124])))
    return buf


def fix_meta(buf):
    n = n_tensors(buf)
    end = 128 + 128 * n + hdr_field(buf, 64, "<Q")
    struct.pack_into("<I", buf, 88, crc32c(bytes(buf[128:end])))
    return fix_header(buf)


def fix_tensor(buf, i):
    d0 = hdr_field(buf, 72, "<Q")
    off, nb = struct.unpack_from("<QQ", buf, rec(i) + 104)
    struct.pack_into("<I", buf, rec(i) + 120, crc32c(bytes(buf[d0 + off:d0 + off + nb])))
    return fix_meta(buf)


def patch(data, off, fmt, *values):
    buf = bytearray(data)
    struct.pack_into(fmt, buf, off, *values)
    return buf


def expect(buf, code, match=None, **kw):
    with pytest.raises(CkpwError) as e:
        read_bytes(buf, **kw)
    assert e.value.code == code, str(e.value)
    if match:
        assert match in e.value.message, e.value.message
    assert "\n" not in str(e.value)
    return e.value


def index_of(f, name):
    return f.info(name).index


# ---- round trip and determinism --------------------------------------------------------------

def test_round_trip_and_identical_rewrite(small, tmp_path):
    cfg, tensors, data, f = small
    assert f.names() == [n for n, _ in tensors]
    for name, a in tensors:
        np.testing.assert_array_equal(f.array(name), a)
        assert f.array(name).dtype == a.dtype
    c = f.config
    for k in ("n_keypoints", "graph_k", "init_bits", "code_bits", "num_filters", "query_dims", "input_size",
              "n_objects", "obj_ids", "backbone", "channel_order", "torch_version", "source_sha256"):
        assert c[k] == cfg[k], k
    for k in ("edge_slope", "mlp_slope", "padding_ratio"):
        assert c[k] == float(np.float32(cfg[k]))
    assert c["mean"] == [float(np.float32(x)) for x in cfg["mean"]]
    assert c["diameter_mm"] == [102.5, 0.0]
    h = f.header
    assert h["file_size"] == len(data) and h["data_offset"] % 64 == 0 and h["alignment"] == 64
    # identical input -> identical bytes; the parsed file rewrites to the same bytes
    assert build_ckpw(cfg, tensors) == data
    assert build_ckpw(f.config, [(n, f.array(n)) for n in f.names()]) == data
    path = tmp_path / "m.ckpw"
    write_ckpw(str(path), cfg, tensors)
    assert path.read_bytes() == data
    assert read_file(str(path)).to_json_dict() == f.to_json_dict()


def test_inspect_cli(small, tmp_path, capsys):
    cfg, tensors, data, f = small
    path = tmp_path / "m.ckpw"
    path.write_bytes(data)
    assert cli.main(["inspect", "--json", str(path)]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert set(doc) == {"header", "config", "tensors"}
    assert doc == json.loads(json.dumps(f.to_json_dict()))
    assert doc["config"]["backbone"] == "hrnet_w18" and doc["config"]["channel_order"] == "BGR"
    assert build_ckpw(doc["config"], tensors) == data  # the JSON config is writer input as it is
    t = doc["tensors"][-1]
    assert t == {"name": "keypoints.knn", "dtype": "I32", "shape": [2, 8, 4], "offset": f.info("keypoints.knn").offset,
                 "nbytes": 256, "crc32c": f.info("keypoints.knn").crc32c}
    assert all(isinstance(v, int) for v in doc["header"].values())
    assert cli.main(["inspect", str(path)]) == 0
    text = capsys.readouterr().out
    assert "keypoints.knn" in text and "0x%08x" % t["crc32c"] in text and "backbone             1 (hrnet_w18)" in text
    bad = tmp_path / "bad.ckpw"
    bad.write_bytes(data[:-1])
    assert cli.main(["inspect", str(bad)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "CKP_E_FORMAT" in err
    with pytest.raises(SystemExit) as e:
        cli.main(["inspect"])
    assert e.value.code == 2


# ---- steps 1-3: size, magic, endianness, version, header -----------------------------------

def test_every_truncation_up_to_end_of_config(small):
    cfg, tensors, data, f = small
    mv = memoryview(data)
    end = f.header["config_offset"] + f.header["config_size"]
    cuts = list(range(0, end + 1)) + [f.header["data_offset"] + t.offset + d for t in f.tensors[:50:7]
                                      for d in (-1, 0, 1)] + [len(data) - 1]
    for n in cuts:
        with pytest.raises(CkpwError) as e:
            read_bytes(mv[:n])
        assert e.value.code == "FORMAT", (n, str(e.value))
        if n < 8:
            assert "too small" in e.value.message
        elif n < 128:
            assert "truncated header" in e.value.message
        else:
            assert "file_size" in e.value.message


@pytest.mark.parametrize("head,hint", [
    (b"PK\x03\x04\x14\x00\x00\x00", "zip"),
    (b"\x80\x02}q\x00(X\x10\x00", "pickle"),
    (b"\x89PNG\r\n\x1a\n", "PNG"),
    (b"GGUF\x03\x00\x00\x00", "GGUF"),
    (struct.pack("<Q", 100) + b'{"__metadata__"', "safetensors"),
    (b"hello world, this is text", "bad magic 'hello wo'"),
    (b"\x00\x01\x02\xff\xfe\xfd\x80\x81", "bad magic '\\x00\\x01\\x02\\xff"),
])
def test_bad_magic_hints(head, hint):
    e = expect(head + bytes(300), "FORMAT", hint)
    assert "not a .ckpw file" in e.message


def test_text_mode_mangled_magic(small):
    data = small[2]
    expect(data[:4] + b"\n\x1a\n" + data[8:], "FORMAT", "CRLF -> LF")
    expect(data[:4] + b"\r\r\n\x1a\r\n" + data[8:], "FORMAT", "LF -> CRLF")
    expect(data[:5], "FORMAT", "too small")


def test_byte_swapped(small):
    buf = fix_header(patch(small[2], 8, ">I", 0x01020304))
    expect(buf, "FORMAT", "byte-swapped")
    expect(fix_header(patch(small[2], 8, "<I", 0x01020305)), "FORMAT", "endian_tag")


@pytest.mark.parametrize("major,msg", [(0, "invalid"), (2, "v2.1"), (0xFFFF, "v65535.1")])
def test_versions(small, major, msg):
    expect(patch(small[2], 12, "<H", major), "VERSION", msg)  # checked before the header CRC
    expect(fix_header(patch(small[2], 12, "<H", major)), "VERSION", msg)


def test_any_minor_is_accepted(small):
    f = read_bytes(fix_header(patch(small[2], 14, "<H", 7)))
    assert f.header["version_minor"] == 7


@pytest.mark.parametrize("off", [14, 16, 20, 24, 40, 64, 88, 100, 124])
def test_header_crc(small, off):
    buf = bytearray(small[2])
    buf[off] ^= 0x10
    expect(buf, "CHECKSUM", "header CRC32C")


def _hdr_cases(h):
    n = h["n_tensors"]
    return [
        (16, "<I", 64, "FORMAT", "header_size"),
        (20, "<I", 0, "FORMAT", "alignment"),
        (20, "<I", 1, "FORMAT", "alignment"),
        (20, "<I", 13, "FORMAT", "alignment"),
        (20, "<I", 32, "FORMAT", "alignment"),
        (20, "<I", 8192, "FORMAT", "alignment"),
        (20, "<I", 1 << 31, "FORMAT", "alignment"),
        (20, "<I", 4096, "FORMAT", "data_offset"),
        (24, "<Q", h["file_size"] + 1, "FORMAT", "file_size"),
        (24, "<Q", h["file_size"] - 64, "FORMAT", "file_size"),
        (32, "<I", 0, "FORMAT", "n_tensors is 0"),
        (32, "<I", 1025, "LIMIT", "n_tensors"),
        (32, "<I", 0xFFFFFFFF, "LIMIT", "n_tensors"),
        (32, "<I", n + 1, "FORMAT", "dir_size"),
        (36, "<I", 1, "FORMAT", "flags"),
        (40, "<Q", 256, "FORMAT", "dir_offset"),
        (48, "<Q", 128 * n + 128, "FORMAT", "dir_size"),
        (48, "<Q", (1 << 64) - 128, "FORMAT", "dir_size"),
        (56, "<Q", h["config_offset"] + 64, "FORMAT", "config_offset"),
        (64, "<Q", 0, "FORMAT", "config_size"),
        (64, "<Q", 512, "FORMAT", "config_size"),
        (64, "<Q", 65537, "FORMAT", "config_size"),
        (64, "<Q", (1 << 64) - 1, "FORMAT", "config_size"),
        (64, "<Q", 2048, "FORMAT", "data_offset"),
        (72, "<Q", h["data_offset"] + 64, "FORMAT", "data_offset"),
        (80, "<Q", (1 << 30) + 64, "LIMIT", "data_size"),
        (80, "<Q", h["data_size"] - 64, "FORMAT", "data section"),
        (96, "<B", 1, "FORMAT", "reserved"),
    ]


def test_header_fields(small):
    data, h = small[2], small[3].header
    for off, fmt, value, code, msg in _hdr_cases(h):
        e = expect(fix_header(patch(data, off, fmt, value)), code, msg)
        assert e  # (off, value) in the assertion message above on failure
    expect(data + bytes(64), "FORMAT", "trailing bytes")


def test_meta_crc(small):
    data = small[2]
    for off in (128 + 3, 128 + 128 * 5 + 70, small[3].header["config_offset"] + 13):
        buf = bytearray(data)
        buf[off] ^= 1
        expect(buf, "CHECKSUM", "directory/config")


# ---- step 5: records ---------------------------------------------------------------------------

def _name_patch(name_bytes):
    return name_bytes + bytes(64 - len(name_bytes))


def test_record_names(small):
    data, f = small[2], small[3]
    r = rec(3)
    cases = [
        (b"", "FORMAT", "empty name"),
        (b"Backbone.conv1.weight", "FORMAT", "outside [a-z0-9_.]"),
        (b"backbone.conv\xff.weight", "FORMAT", "\\xff"),
        (b"back\x01bone", "FORMAT", "\\x01"),
        (b"back bone", "FORMAT", "outside"),
        (b"a" * 64, "FORMAT", "NUL-terminated"),
    ]
    for raw, code, msg in cases:
        buf = bytearray(data)
        buf[r:r + 64] = raw if len(raw) == 64 else _name_patch(raw)
        expect(fix_meta(buf), code, msg)
    buf = bytearray(data)
    buf[r + 60] = 0x41
    expect(fix_meta(buf), "FORMAT", "after the name's NUL")
    buf = bytearray(data)
    buf[rec(5):rec(5) + 64] = buf[rec(2):rec(2) + 64]
    expect(fix_meta(buf), "FORMAT", "appears twice")


def test_record_fields(small):
    data, f = small[2], small[3]
    i = index_of(f, "backbone.conv1.weight")      # 4-D
    j = index_of(f, "backbone.conv1.bias")        # 1-D
    k = index_of(f, "keypoints.knn")              # last
    t_i, t_k = f.tensors[i], f.tensors[k]
    cases = [
        (rec(i) + 64, "<I", (0,), "dtype 0"),
        (rec(i) + 64, "<I", (7,), "dtype 7"),
        (rec(i) + 64, "<I", (0xFFFFFFFF,), "dtype 4294967295"),
        (rec(i) + 68, "<I", (0,), "ndim 0"),
        (rec(i) + 68, "<I", (5,), "ndim 5"),
        (rec(i) + 72, "<Q", (0,), "dims[0] is 0"),
        (rec(j) + 80, "<Q", (1,), "beyond ndim"),
        (rec(i) + 72, "<QQ", (1 << 32, 1 << 32), "overflows 64 bits"),
        (rec(i) + 72, "<QQQQ", ((1 << 42) + 1, (1 << 42) + 1, 1, 1), "overflows 64 bits"),
        (rec(i) + 72, "<QQQQ", ((1 << 62) + 1, 1, 1, 1), "byte size overflows"),
        (rec(i) + 112, "<Q", (t_i.nbytes + 4,), "nbytes"),
        (rec(i) + 124, "<I", (1,), "reserved"),
        (rec(i + 2) + 104, "<Q", (f.tensors[i + 2].offset + 4,), "multiple of the alignment"),
        (rec(i + 2) + 104, "<Q", (f.tensors[i + 1].offset,), "expected"),           # overlap
        (rec(i + 2) + 104, "<Q", (f.tensors[i + 2].offset + 64,), "expected"),      # gap
        (rec(i + 2) + 104, "<Q", ((1 << 64) - 64,), "expected"),                    # wrap-around
        (rec(k) + 72, "<Q", (3000,), "nbytes"),
        (rec(k) + 72, "<QQQQ", (3000, 8, 4, 0), "nbytes"),
    ]
    for off, fmt, vals, msg in cases:
        expect(fix_meta(patch(data, off, fmt, *vals)), "FORMAT", msg)
    # consistent dims + nbytes that run past the data section / end before it
    big = patch(data, rec(k) + 72, "<Q", 3000)
    struct.pack_into("<Q", big, rec(k) + 112, 3000 * 8 * 4 * 4)
    expect(fix_meta(big), "FORMAT", "runs past the data section")
    short = patch(data, rec(k) + 72, "<Q", 1)
    struct.pack_into("<Q", short, rec(k) + 112, 8 * 4 * 4)
    expect(fix_meta(short), "FORMAT", "the tensors end at")


# ---- step 6: config and schema ------------------------------------------------------------------

CONFIG_CASES = [
    (4, "<I", 2, "arch"), (8, "<I", 0, "backbone"), (8, "<I", 4, "backbone"),
    (12, "<I", 0, "n_keypoints"), (12, "<I", 3, "n_keypoints"), (12, "<I", 1 << 20, "n_keypoints"),
    (16, "<I", 0, "graph_k"), (16, "<I", 9, "graph_k"),
    (20, "<I", 2, "2^init_bits"), (24, "<I", 0, "code_bits"), (24, "<I", 5, "refinement stages"),
    (28, "<I", 4, "local_k"), (32, "<I", 6, "num_filters"), (36, "<I", 9, "init_gnn_layers"),
    (48, "<I", 0, "query_dims[1]"), (44, "<I", 8, "query_dims[0]"),
    (56, "<I", 0, "input_size"), (56, "<I", 7, "input_size"), (56, "<I", 65536, "input_size"),
    (56, "<I", 128, "2^init_bits"), (60, "<I", 2, "channel_order"), (64, "<I", 0, "n_objects"),
    (64, "<I", 33, "n_objects"), (68, "<I", 1, "reserved flags"),
    (72, "<f", 1.0, "edge_slope"), (76, "<f", -0.1, "mlp_slope"), (80, "<f", 0.5, "padding_ratio"),
    (84, "<f", float("nan"), "mean[0]"), (100, "<f", 0.0, "std[1]"), (104, "<f", float("inf"), "std[2]"),
    (108, "<I", 8, "backbone_width"), (108, "<I", 64, "not allowed for hrnet_w18"), (112, "<i", 7, "repeats"), (112, "<i", 0, "obj_ids[0]"),
    (120, "<i", 5, "beyond n_objects"), (248, "<f", 1.0, "beyond n_objects"),
    (240, "<f", -1.0, "diameter_mm[0]"), (848, "<B", 1, "reserved bytes [848, 1024)"),
    (1023, "<B", 1, "reserved bytes"), (0, "<I", 1025, "size field"),
    # self_occlusion f32[32][3] at 464 (2 objects here; the fixture stores zeros)
    (464, "<f", float("nan"), "self_occlusion[0][0] = nan is not a finite value in [0, 1]"),
    (468, "<f", float("inf"), "self_occlusion[0][1] = inf"), (476, "<f", -0.25, "self_occlusion[1][0] = -0.25"),
    (484, "<f", 1.5, "self_occlusion[1][2] = 1.5"),
    (464, "<f", 0.5, "self_occlusion[0][1] = 0 is below self_occlusion[0][0] = 0.5"),
    (488, "<f", 0.1, "self_occlusion[2][0] beyond n_objects must be 0"),
    (844, "<I", 1, "self_occlusion[31][2] beyond n_objects"),
]


def test_config_values(small):
    data, f = small[2], small[3]
    c0 = f.header["config_offset"]
    for off, fmt, value, msg in CONFIG_CASES:
        expect(fix_meta(patch(data, c0 + off, fmt, value)), "SCHEMA", msg)
    # provenance fields are informational: odd bytes are not an error for either reader
    buf = bytearray(data)
    buf[c0 + 368:c0 + 372] = b"\x01\xff\x00\x00"
    assert read_bytes(fix_meta(buf)).config["converter_version"] == "\\x01\\xff"


# ---- v1.1 object slots (FORMAT §4.1; doc/bad-inputs.md W23-W27, as tests/unit/test_weights.c) --

ROT_Z180 = [-1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1, 5, 0, 0, 0, 1]
OBJECTS = [
    {"name": "duck", "decode": {"cell_mode": "centre", "mask_filter": "none", "ransac_px": 5.0,
                                "ransac_iterations": 1000, "ransac_confidence": 0.995},
     "symmetries_discrete": [ROT_Z180]},
    {"decode": {"ransac_px": 3.5}, "symmetries_continuous": [{"axis": [0, 1, 0], "offset": [0, 0, 12.5]}]},
]


@pytest.fixture(scope="module")
def slotted(small):
    cfg = dict(small[0], objects=OBJECTS)
    data = build_ckpw(cfg, small[1])
    f = read_bytes(data)
    return data, f, f.header["config_offset"] + 1040


def test_slots_round_trip(small, slotted):
    data, f, _ = slotted
    assert f.header["version_minor"] == 1 and f.header["config_size"] == 1040 + 2 * 1280
    o = f.config["objects"]
    assert o[0]["name"] == "duck" and o[0]["decode"] == OBJECTS[0]["decode"]
    assert o[0]["symmetries_discrete"] == [[float(x) for x in ROT_Z180]]
    assert o[1] == {"name": "", "decode": {"ransac_px": 3.5}, "symmetries_discrete": [],
                    "symmetries_continuous": [{"axis": [0.0, 1.0, 0.0], "offset": [0.0, 0.0, 12.5]}]}
    # the default writer output (no objects given) has empty slots
    assert small[3].config["objects"][1] == {"name": "", "decode": {}, "symmetries_discrete": [],
                                             "symmetries_continuous": []}
    # relabelled 1.0 it reads as a v1.0 file (slots ignored); a later minor is accepted
    assert read_bytes(fix_header(patch(data, 14, "<H", 0))).config["objects"][0]["name"] == ""
    assert read_bytes(fix_header(patch(data, 14, "<H", 3))).config["objects"][0]["name"] == "duck"


S1 = 1280  # offset of slot 1 from slot 0
SLOT_CASES = [  # (offset from slot 0, struct format, value, C reader's message)
    (-16, "<I", 1279, "slot_size 1279, expected 1280 for v1.1"),
    (-12, "<I", 1, "n_slots 1, expected n_objects = 2"),
    (-12, "<I", 0xFFFFFFFF, "n_slots 4294967295"),
    (-8, "<B", 1, "reserved bytes [1032, 1040) are not zero"),
    (-1, "<B", 1, "reserved bytes [1032, 1040) are not zero"),
    (0, "<I", 0x3F, "object slot 0: decode_set 0x3f has unknown bits (known: 0x1f)"),
    (4, "<I", 3, "object slot 0: cell_mode 3"),
    (8, "<I", 4, "object slot 0: mask_filter 4"),
    (12, "<I", 0, "ransac_iterations 0 is not in 1..1000000"),
    (12, "<I", 1000001, "ransac_iterations 1000001"),
    (16, "<d", 0.0, "ransac_px 0 is not a finite value in (0, 1000]"),
    (16, "<d", 1000.5, "ransac_px 1000.5"),
    (16, "<d", float("nan"), "ransac_px nan"),
    (24, "<d", 1.0, "ransac_confidence 1 is not a finite value in (0, 1)"),
    (S1 + 4, "<I", 1, "object slot 1: cell_mode 1"),
    (S1 + 12, "<I", 150, "object slot 1: ransac_iterations 150"),
    (S1 + 24, "<d", 0.99, "object slot 1: ransac_confidence 0.99"),
    (S1, "<I", 0, "object slot 1: ransac_px 3.5"),
    (104, "<B", 1, "object slot 0: reserved bytes are not zero"),
    (S1 + 1279, "<B", 1, "object slot 1: reserved bytes are not zero"),
    (34, "<B", 0x0A, "outside printable ASCII"),
    (36, "<B", 0xE9, "outside printable ASCII"),
    (52, "<B", 0x41, "name: bytes after its NUL are not zero"),
    (96, "<I", 17, "n_symmetries_discrete 17 exceeds 16"),
    (96, "<I", 0, "symmetries_discrete[0] beyond the count is not 0"),
    (96, "<I", 2, "symmetries_discrete[1]: the last row is not 0 0 0 1"),
    (112 + 20, "<f", float("nan"), "object slot 0: symmetries_discrete[0][5] is not finite"),
    (112 + 60, "<f", 2.0, "the last row is not 0 0 0 1"),
    (112, "<f", -1.01, "R is not orthonormal (R R^T [0][0]"),
    (112 + 40, "<f", -1.0, "det R = -1 is not +1"),
    (112 + 12, "<f", 10001.0, "translation 10001 mm is beyond 10000"),
    (S1 + 100, "<I", 4, "n_symmetries_continuous 4 exceeds 3"),
    (S1 + 100, "<I", 0, "object slot 1: symmetries_continuous[0] beyond the count is not 0"),
    (S1 + 100, "<I", 2, "symmetries_continuous[1]: |axis| = 0 is not 1"),
    (S1 + 1136 + 4, "<f", 1.01, "|axis| = 1.01 is not 1"),
    (S1 + 1136 + 20, "<f", float("nan"), "symmetries_continuous[0][5] is not finite"),
    (S1 + 1136 + 12, "<f", -10001.0, "offset -10001 mm is beyond 10000"),
]


@pytest.mark.parametrize("off,fmt,value,msg", SLOT_CASES)
def test_slot_rejections(slotted, off, fmt, value, msg):
    data, _, s0 = slotted
    expect(fix_meta(patch(data, s0 + off, fmt, value)), "SCHEMA", msg)


def test_slot_limits_accepted(slotted):
    data, _, s0 = slotted
    for off, fmt, value in [(12, "<I", 1000000), (16, "<d", 1000.0), (112, "<f", -1.0004),
                            (112 + 44, "<f", -10000.0), (S1 + 1136 + 4, "<f", -1.0)]:
        read_bytes(fix_meta(patch(data, s0 + off, fmt, value)))
    # 63 name characters fit, 64 do not
    for n, ok in [(63, True), (64, False)]:
        buf = bytearray(data)
        buf[s0 + 32:s0 + 96] = b"a" * n + b"\0" * (64 - n)
        if ok:
            assert read_bytes(fix_meta(buf)).config["objects"][0]["name"] == "a" * 63
        else:
            expect(fix_meta(buf), "SCHEMA", "object slot 0: name is not NUL-terminated within 64 bytes")
    # config_size 8 bytes longer: exact for v1.1, "at least" for a later minor
    buf = patch(data, 64, "<Q", 1040 + 2 * 1280 + 8)
    struct.pack_into("<I", buf, slotted[1].header["config_offset"], 1040 + 2 * 1280 + 8)
    expect(fix_meta(buf), "SCHEMA", "config: 3608 bytes, expected 3600 for 2 slots of 1280 bytes")
    read_bytes(fix_meta(patch(buf, 14, "<H", 2)))
    # a v1.0 layout labelled 1.1 lacks the slots
    head = bytearray(_v10_layout(data, slotted[1]))
    expect(fix_header(patch(head, 14, "<H", 1)), "SCHEMA", "a v1.1 config needs at least 1040")


def _v10_layout(data, f):
    """The same file in the v1.0 layout: config cut to 1024 bytes, data section moved up."""
    h = f.header
    c0, d0 = h["config_offset"], h["data_offset"]
    new_d0 = (c0 + 1024 + h["alignment"] - 1) // h["alignment"] * h["alignment"]
    buf = bytearray(data[:c0 + 1024]) + bytearray(new_d0 - c0 - 1024) + bytearray(data[d0:])
    struct.pack_into("<HH", buf, 12, 1, 0)
    struct.pack_into("<QQQ", buf, 64, 1024, new_d0, len(buf) - new_d0)
    struct.pack_into("<Q", buf, 24, len(buf))
    struct.pack_into("<I", buf, c0, 1024)
    return fix_meta(buf)


def test_v10_layout_reads_with_empty_slots(slotted):
    f = read_bytes(_v10_layout(slotted[0], slotted[1]))
    assert f.header["version_minor"] == 0
    assert all(o == {"name": "", "decode": {}, "symmetries_discrete": [], "symmetries_continuous": []}
               for o in f.config["objects"])


def test_self_occlusion_round_trip(small):
    cfg, tensors = small[0], small[1]
    # absent (None) or all zeros: the "not computed" file, byte-identical to the fixture
    assert build_ckpw(dict(cfg, self_occlusion=None), tensors) == small[2]
    assert small[3].config["self_occlusion"] == [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
    occl = [[0.1, 0.25, 0.6], [0.0, 0.0, 1.0]]
    f = read_bytes(build_ckpw(dict(cfg, self_occlusion=occl), tensors))
    assert f.config["self_occlusion"] == [[float(np.float32(x)) for x in r] for r in occl]
    keys = list(f.config)
    assert keys.index("self_occlusion") == keys.index("diameter_mm") + 1
    assert f.to_json_dict()["config"]["self_occlusion"] == f.config["self_occlusion"]
    # rewrites identically from the parsed config; the writer refuses what the readers refuse
    assert build_ckpw(f.config, tensors) == build_ckpw(dict(cfg, self_occlusion=occl), tensors)
    with pytest.raises(CkpwError, match=r"self_occlusion\[0\]\[2\] = 0.3 is below"):
        build_ckpw(dict(cfg, self_occlusion=[[0.1, 0.4, 0.3]]), tensors)
    with pytest.raises(CkpwError, match=r"self_occlusion\[1\]\[0\] = -0.1 is not"):
        build_ckpw(dict(cfg, self_occlusion=[[0, 0, 0], [-0.1, 0, 0]]), tensors)
    with pytest.raises(CkpwError, match=r"self_occlusion\[2\]\[1\] beyond n_objects"):
        build_ckpw(dict(cfg, self_occlusion=[[0, 0, 0], [0, 0, 0], [0, 0.5, 0.5]]), tensors)
    with pytest.raises(ValueError, match="rows of 3"):
        build_ckpw(dict(cfg, self_occlusion=[[0.1, 0.2]]), tensors)


def test_schema_mismatches(small):
    cfg, tensors = small[0], small[1]
    drop = [t for t in tensors if t[0] != "seg_block.bias"]
    expect(build_ckpw(cfg, drop, _validate=False), "SCHEMA", "tensor 'seg_block.bias' is missing")
    extra = tensors[:-3] + [("extra.weight", np.zeros(3, np.float32))] + tensors[-3:]
    expect(build_ckpw(cfg, extra, _validate=False), "SCHEMA", "unexpected tensor 'extra.weight'")
    shaped = [(n, np.zeros((2, 5, 1, 1), np.float32) if n == "seg_block.weight" else a) for n, a in tensors]
    expect(build_ckpw(cfg, shaped, _validate=False), "SCHEMA",
           "tensor 'seg_block.weight': expected F32 [2, 4, 1, 1], found F32 [2, 5, 1, 1]")
    # F16 stands in for F32 weights only (FORMAT §6): not for the keypoints, nor the I32 graph
    half = [(n, a.astype(np.float16) if n == "keypoints.mm" else a) for n, a in tensors]
    expect(build_ckpw(cfg, half, _validate=False), "SCHEMA",
           "tensor 'keypoints.mm': expected F32 [2, 8, 3], found F16 [2, 8, 3]")
    half = [(n, a.astype(np.float16) if n == "keypoints.knn" else a) for n, a in tensors]
    expect(build_ckpw(cfg, half, _validate=False), "SCHEMA", "expected I32 [2, 8, 4], found F16")
    ints = [(n, a.astype(np.int32) if n == "seg_block.bias" else a) for n, a in tensors]
    expect(build_ckpw(cfg, ints, _validate=False), "SCHEMA",
           "tensor 'seg_block.bias': expected F32 or F16 [2], found I32 [2]")
    knnf = [(n, a.astype(np.float32) if n == "keypoints.knn" else a) for n, a in tensors]
    expect(build_ckpw(cfg, knnf, _validate=False), "SCHEMA", "expected I32")
    # directory order is a writer obligation (FORMAT §6); the readers match by name
    swapped = list(tensors)
    swapped[0], swapped[1] = swapped[1], swapped[0]
    assert read_bytes(build_ckpw(cfg, swapped, _validate=False)).names()[0] == "backbone.conv1.bias"
    with pytest.raises(ValueError, match="order"):
        build_ckpw(cfg, swapped)


# ---- step 7: padding, CRCs, keypoint values, finite weights -------------------------------------

def test_nonzero_padding(small):
    cfg, tensors, data, f = small
    t = next(t for t in f.tensors if t.nbytes % 64)
    buf = bytearray(data)
    buf[f.header["data_offset"] + t.offset + t.nbytes] = 1
    expect(fix_header(buf), "FORMAT", "padding after tensor '%s'" % t.name)
    last = f.tensors[-1]
    assert last.nbytes % 64 == 0
    wide = build_ckpw(cfg, tensors, alignment=4096)
    g = read_bytes(wide).header
    gap = g["data_offset"] - (g["config_offset"] + g["config_size"])
    assert gap > 0
    buf = bytearray(wide)
    buf[g["data_offset"] - 1] = 0x20
    expect(buf, "FORMAT", "between the config and the data")


def test_tensor_crc(small):
    data, f = small[2], small[3]
    d0 = f.header["data_offset"]
    for t in (f.tensors[0], f.tensors[len(f.tensors) // 2], f.info("keypoints.mm"), f.tensors[-1]):
        buf = bytearray(data)
        buf[d0 + t.offset + t.nbytes // 2] ^= 0x04
        expect(buf, "CHECKSUM", "tensor '%s': CRC32C mismatch" % t.name)
        if not t.name.startswith("keypoints."):  # the FUZZING-build analogue skips CRCs
            assert read_bytes(buf, verify_crc=False, check_finite=False).info(t.name).crc32c == t.crc32c


def _set_value(data, f, name, index, fmt, value):
    t = f.info(name)
    buf = bytearray(data)
    struct.pack_into(fmt, buf, f.header["data_offset"] + t.offset + struct.calcsize(fmt) * index, value)
    return fix_tensor(buf, t.index)


def test_keypoint_values(small):
    data, f = small[2], small[3]
    expect(_set_value(data, f, "keypoints.mm", 5, "<f", float("nan")), "NUMERIC", "'keypoints.mm': element 5")
    expect(_set_value(data, f, "keypoints.mm", 2, "<f", 20000.0), "SCHEMA", "out of range")
    expect(_set_value(data, f, "keypoints.normalized", 0, "<f", -1.5), "SCHEMA", "out of range")
    expect(_set_value(data, f, "keypoints.normalized", 1, "<f", float("inf")), "NUMERIC", "not finite")
    expect(_set_value(data, f, "keypoints.knn", 9, "<i", 8), "SCHEMA", "outside [0, 8)")
    expect(_set_value(data, f, "keypoints.knn", 33, "<i", -1), "SCHEMA", "object 1 row 0")
    knn = f.array("keypoints.knn")
    row = [int(x) for x in knn[0, 2]]
    other = next(v for v in range(8) if v not in row and v != 2)
    pos = row.index(2)
    expect(_set_value(data, f, "keypoints.knn", 2 * 4 + pos, "<i", other), "SCHEMA", "the point itself")


def test_finite_weights(small):
    data, f = small[2], small[3]
    buf = _set_value(data, f, "up_net.0.3.weight", 17, "<f", float("nan"))
    expect(buf, "NUMERIC", "tensor 'up_net.0.3.weight': element 17 is not finite")
    assert read_bytes(buf, check_finite=False).header["n_tensors"] == len(f.tensors)


# ---- F16 weights (FORMAT §6, doc/bad-inputs.md W28) -----------------------------------------

def test_f16_round_trip(small, tmp_path):
    from checkerpose_weights.convert.dtype import cast_weights, recast
    cfg, tensors, data = small[0], small[1], small[2]
    half = cast_weights(tensors, "f16")
    by = dict(half)
    assert by["keypoints.mm"].dtype == np.float32 and by["keypoints.knn"].dtype == np.int32
    assert by["keypoints.normalized"].dtype == np.float32
    assert all(a.dtype == np.float16 for n, a in half[:-3])
    buf = build_ckpw(cfg, half)
    f = read_bytes(buf)
    assert [t.dtype_name for t in f.tensors] == ["F16"] * (len(half) - 3) + ["F32", "F32", "I32"]
    for (n, a), t in zip(tensors, f.tensors):
        want = a if n.startswith("keypoints.") else a.astype(np.float16)  # round to nearest even
        assert f.array(n).dtype == want.dtype and f.array(n).tobytes() == want.tobytes(), n
        assert t.nbytes == want.nbytes
    assert len(buf) < 0.55 * len(data)
    # the file rewritten by `recast` is the same bytes; back to f32 gives the widened values
    src = tmp_path / "a.ckpw"
    src.write_bytes(data)
    assert cli.main(["recast", str(src), "--dtype", "f16", "--out", str(tmp_path / "h.ckpw")]) == 0
    assert (tmp_path / "h.ckpw").read_bytes() == buf
    g = recast(str(tmp_path / "h.ckpw"), str(tmp_path / "w.ckpw"), "f32")
    for n, a in half:
        assert g.array(n).tobytes() == a.astype(a.dtype if n.startswith("keypoints.") else np.float32).tobytes()
    # a mixed file (some weights F16, the rest F32) is valid too
    mixed = [(n, a.astype(np.float16) if n == "seg_block.weight" else a) for n, a in tensors]
    g = read_bytes(build_ckpw(cfg, mixed))
    assert (g.info("seg_block.weight").dtype_name, g.info("seg_block.bias").dtype_name) == ("F16", "F32")


def test_f16_rounding_and_range():
    from checkerpose_weights.convert.dtype import DtypeError, cast_weights
    x = np.array([1 + 2 ** -11, 1 + 3 * 2 ** -11, 2 ** -25, 3 * 2 ** -26, 65504, -65504, 1e-8, -0.0],
                 np.float32)
    (_, h), = cast_weights([("w", x)], "f16")  # ties to even; subnormals; the range ends
    assert h.tolist() == [1.0, 1 + 2 ** -9, 0.0, 2 ** -24, 65504.0, -65504.0, 0.0, -0.0]
    assert np.signbit(h[-1])
    for bad in (65504.01, -70000.0, np.inf, np.nan):
        with pytest.raises(DtypeError, match=r"tensor 'w': element 1 = .* does not fit in F16"):
            cast_weights([("w", np.array([0, bad], np.float32))], "f16")
    with pytest.raises(DtypeError, match="weight dtype"):
        cast_weights([], "bf16")


def test_f16_non_finite_refused(small):
    cfg, tensors = small[0], small[1]
    buf = build_ckpw(cfg, [(n, a if n.startswith("keypoints.") else a.astype(np.float16)) for n, a in tensors])
    f = read_bytes(buf)
    for bits in (0x7C00, 0xFC00, 0x7E00, 0xFFFF):
        bad = _set_value(buf, f, "up_net.0.3.weight", 5, "<H", bits)
        for check in (True, False):  # refused whatever check_finite says
            expect(bad, "NUMERIC", "tensor 'up_net.0.3.weight': F16 element 5 is not finite (0x%04x)" % bits,
                   check_finite=check)


def test_io_errors(tmp_path):
    with pytest.raises(CkpwError) as e:
        read_file(str(tmp_path / "missing.ckpw"))
    assert e.value.code == "IO" and "No such file" in e.value.message
    with pytest.raises(CkpwError) as e:
        read_file(str(tmp_path))
    assert e.value.code == "IO" and "not a regular file" in e.value.message
    fifo = tmp_path / "fifo"
    os.mkfifo(str(fifo))
    with pytest.raises(CkpwError) as e:
        read_file(str(fifo))  # must not block waiting for a writer
    assert e.value.code == "IO"


def test_writer_rejects(small):
    cfg, tensors = small[0], small[1]
    with pytest.raises(ValueError, match="float32"):
        build_ckpw(cfg, [(n, a.astype(np.float64) if i == 0 else a) for i, (n, a) in enumerate(tensors)])
    with pytest.raises(ValueError, match="duplicate"):
        build_ckpw(cfg, tensors + [tensors[0]])
    with pytest.raises(ValueError, match="63"):
        build_ckpw(cfg, [("x" * 64, np.zeros(1, np.float32))])
    with pytest.raises(CkpwError) as e:
        build_ckpw(cfg, [("A" + n[1:] if i == 0 else n, a) for i, (n, a) in enumerate(tensors)])
    assert e.value.code == "FORMAT"
    nan = [(n, a.copy()) for n, a in tensors]
    nan[4][1].reshape(-1)[0] = np.nan
    with pytest.raises(CkpwError) as e:
        build_ckpw(cfg, nan)
    assert e.value.code == "NUMERIC"
    with pytest.raises(CkpwError) as e:
        build_ckpw(dict(cfg, std=[0.2, 0.0, 0.2]), tensors)
    assert e.value.code == "SCHEMA"


# ---- the schema itself ----------------------------------------------------------------------------

def _listing(name):
    return read_listing(name)[0]


@pytest.mark.parametrize("backbone,n_ckpw", [("hrnet_w18", 723), ("resnet34", 153)])
def test_schema_against_listing(backbone, n_ckpw):
    cfg = schema.default_config(backbone)
    spec = schema.official_state_dict_spec(cfg)
    assert spec == _listing(backbone)
    exp = schema.expected_tensors(cfg)
    assert len(exp) == n_ckpw
    names = [n for n, _, _ in exp]
    assert len(set(names)) == len(names)
    assert not any("running_" in n or "num_batches" in n or n.startswith("init_net.img_backbone") for n in names)
    bn_fed = {schema.rename(schema.bn_source_layer(b)) for b in schema.bn_prefixes([k for k, _, _ in spec])}
    for layer in bn_fed:
        i = names.index(layer + ".weight")
        assert names[i + 1] == layer + ".bias"
    shapes = {n: s for n, _, s in exp}
    assert shapes["up_net.0.0.bias"] == (256,)
    assert shapes["init_net.pre_query_block.1.conv.0.bias"] == (64,)
    n_params = sum(math.prod(s) for k, s, dt in spec if dt == "float32" and "running_" not in k)
    assert n_params == {"hrnet_w18": 21332259, "resnet34": 29342223}[backbone]  # listing headers
