"""PLY reading and the official FPS rule (bbox-centre seed kept in the set, first-index ties)."""
import struct

import numpy as np
import pytest

from checkerpose_weights.convert.fps import farthest_point_sampling
from checkerpose_weights.convert.ply import PlyError, read_ply, read_ply_vertices


def _brute_force_fps(xyz, n):
    """Literal reading of the rule: the set starts as {bbox centre}; each step picks the first
    vertex with the largest distance to the set; picks join the set (the centre stays)."""
    xyz = [tuple(float(c) for c in p) for p in xyz]
    lo = [min(p[i] for p in xyz) for i in range(3)]
    hi = [max(p[i] for p in xyz) for i in range(3)]
    chosen = [tuple((a + b) / 2 for a, b in zip(lo, hi))]
    ids = []
    for _ in range(n):
        best, best_d = None, -1.0
        for j, p in enumerate(xyz):
            d = min(np.sqrt((p[0] - q[0]) ** 2 + (p[1] - q[1]) ** 2 + (p[2] - q[2]) ** 2) for q in chosen)
            if d > best_d:
                best, best_d = j, d
        ids.append(best)
        chosen.append(xyz[best])
    return ids


def test_fps_matches_brute_force():
    rng = np.random.default_rng(5)
    pts = rng.uniform(-50, 80, (60, 3))
    pts = np.concatenate([pts, pts[:5]])  # duplicates
    ids, sel = farthest_point_sampling(pts, 30)
    assert list(ids) == _brute_force_fps(pts, 30)
    np.testing.assert_array_equal(sel, pts[ids])
    centre = (pts.max(0) + pts.min(0)) / 2
    assert ids[0] == int(np.argmax(np.linalg.norm(pts - centre, axis=1)))
    # more picks than vertices: the official loop keeps going (repeats), like the reference
    ids, _ = farthest_point_sampling(pts[:4], 6)
    assert list(ids) == _brute_force_fps(pts[:4], 6)


def test_fps_seed_stays_in_the_set():
    # 1-D cloud on x: centre 0. With the centre in the set the order is 0, 1, 3, 2;
    # a sampler that forgets the seed after the first pick would give 0, 1, 2, 3.
    pts = np.array([[-10, 0, 0], [10, 0, 0], [0.5, 0, 0], [6, 0, 0]], dtype=np.float64)
    ids, _ = farthest_point_sampling(pts, 4)
    assert list(ids) == [0, 1, 3, 2]
    # ties go to the lowest index
    ids, _ = farthest_point_sampling(np.array([[1.0, 0, 0], [-1.0, 0, 0]]), 1)
    assert list(ids) == [0]


def _header(fmt, n_vert, vprops, extra=""):
    lines = ["ply", "format %s 1.0" % fmt, "comment made by test_fps", "element vertex %d" % n_vert]
    lines += ["property %s %s" % (t, n) for t, n in vprops]
    lines += [extra] if extra else []
    lines.append("end_header")
    return ("\n".join(lines) + "\n").encode("ascii")


PTS = np.array([[0.1, 2.5, -3.25], [1e3, -7.125, 0.0], [3.3333, 4.4444, 5.5555]])
VPROPS = [("float", "x"), ("float", "y"), ("float", "z"), ("float", "nx"), ("float", "ny"),
          ("float", "nz"), ("uchar", "red"), ("uchar", "green"), ("uchar", "blue")]


def test_ascii_ply():
    body = "".join("%.17g %.17g %.17g 0 0 1 255 128 0\n" % tuple(p) for p in PTS)
    face = "element face 1\nproperty list uchar int vertex_indices"
    data = _header("ascii", 3, VPROPS, face) + body.encode() + b"3 0 1 2\n"
    xyz = read_ply_vertices(data)
    np.testing.assert_array_equal(xyz, PTS.astype(np.float32).astype(np.float64))
    assert xyz.dtype == np.float64
    with pytest.raises(PlyError, match="more lines"):
        read_ply_vertices(_header("ascii", 5, VPROPS) + body.encode().rstrip(b"\n"))
    with pytest.raises(PlyError, match="values"):
        read_ply_vertices(_header("ascii", 3, VPROPS) + body.replace(" 0 0 1", " 0 1").encode())


def _binary_body(pts):
    out = b""
    for p in pts:
        out += struct.pack("<3f3f3B", *p, 0.0, 0.0, 1.0, 255, 128, 0)
    return out


def test_binary_ply(tmp_path):
    face = "element face 1\nproperty list uchar int vertex_indices"
    data = _header("binary_little_endian", 3, VPROPS, face) + _binary_body(PTS) + struct.pack("<B3i", 3, 0, 1, 2)
    path = tmp_path / "m.ply"
    path.write_bytes(data)
    np.testing.assert_array_equal(read_ply_vertices(str(path)), PTS.astype(np.float32).astype(np.float64))
    # double coordinates, and an element with a list property before the vertices
    hdr = ("ply\nformat binary_little_endian 1.0\nelement tag 2\nproperty list uchar short v\n"
           "element vertex 3\nproperty double x\nproperty double y\nproperty double z\nend_header\n").encode()
    tags = struct.pack("<B2h", 2, 1, 2) + struct.pack("<B", 0)
    xyz = read_ply_vertices(hdr + tags + PTS.astype("<f8").tobytes())
    np.testing.assert_array_equal(xyz, PTS)


def test_binary_ply_rejects():
    good = _header("binary_little_endian", 3, VPROPS) + _binary_body(PTS)
    with pytest.raises(PlyError, match="remain"):
        read_ply_vertices(good[:-1])
    with pytest.raises(PlyError, match="remain"):
        read_ply_vertices(_header("binary_little_endian", 10 ** 9, VPROPS) + _binary_body(PTS))
    with pytest.raises(PlyError, match="not supported"):
        read_ply_vertices(_header("binary_big_endian", 3, VPROPS) + _binary_body(PTS))
    with pytest.raises(PlyError, match="'z'"):
        read_ply_vertices(_header("binary_little_endian", 1, [("float", "x"), ("float", "y")]) + bytes(8))
    with pytest.raises(PlyError, match="float or double"):
        read_ply_vertices(_header("binary_little_endian", 1, [("int", "x"), ("int", "y"), ("int", "z")]) + bytes(12))
    with pytest.raises(PlyError, match="magic"):
        read_ply_vertices(b"PK\x03\x04 not a ply")
    bad = _header("binary_little_endian", 1, [("float", "x"), ("float", "y"), ("float", "z")])
    with pytest.raises(PlyError, match="NaN"):
        read_ply_vertices(bad + struct.pack("<3f", 0.0, float("nan"), 1.0))


def test_fps_on_ply_points():
    rng = np.random.default_rng(11)
    pts = rng.uniform(-40, 40, (200, 3)).astype(np.float32)
    hdr = _header("binary_little_endian", 200, [("float", "x"), ("float", "y"), ("float", "z")])
    xyz = read_ply_vertices(hdr + pts.astype("<f4").tobytes())
    ids, sel = farthest_point_sampling(xyz, 16)
    assert list(ids) == _brute_force_fps(xyz, 16)
    assert sel.dtype == np.float64


def test_read_ply_vertex_properties_and_faces(tmp_path):
    face = "element face 2\nproperty list uchar int vertex_indices"
    tris = struct.pack("<B3i", 3, 0, 1, 2) + struct.pack("<B3i", 3, 2, 1, 0)
    binary = _header("binary_little_endian", 3, VPROPS, face) + _binary_body(PTS) + tris
    body = "".join("%.17g %.17g %.17g 0 0 1 255 128 0\n" % tuple(p) for p in PTS) + "3 0 1 2\n3 2 1 0\n"
    ascii_ = _header("ascii", 3, VPROPS, face) + body.encode()
    for data in (binary, ascii_):
        v, f = read_ply(data)
        assert list(v) == [n for _, n in VPROPS]
        assert v["x"].dtype == np.float32 and v["red"].dtype == np.uint8 and (v["red"] == 255).all()
        np.testing.assert_array_equal(np.stack([v["x"], v["y"], v["z"]], 1), PTS.astype(np.float32))
        assert f.dtype == np.int64 and f.tolist() == [[0, 1, 2], [2, 1, 0]]
        np.testing.assert_array_equal(read_ply_vertices(data), PTS.astype(np.float32).astype(np.float64))
    path = tmp_path / "m.ply"
    path.write_bytes(binary)
    assert read_ply(str(path))[1].shape == (2, 3)
    # no face element: no faces; a face list before the vertices is skipped by read_ply_vertices
    assert read_ply(_header("binary_little_endian", 3, VPROPS) + _binary_body(PTS))[1].shape == (0, 3)
    quad = _header("binary_little_endian", 3, VPROPS, face.replace("face 2", "face 1")) + _binary_body(PTS)
    with pytest.raises(PlyError, match="not triangles"):
        read_ply(quad + struct.pack("<B4i", 4, 0, 1, 2, 0)[:13])
    with pytest.raises(PlyError, match="outside the 3 vertices"):
        read_ply(quad + struct.pack("<B3i", 3, 0, 1, 3))
    with pytest.raises(PlyError, match="remain"):
        read_ply(quad + struct.pack("<B3i", 3, 0, 1, 2)[:-1])
    with pytest.raises(PlyError, match="not triangles"):
        read_ply(_header("ascii", 3, VPROPS, face) + body.replace("3 2 1 0", "2 1 0").encode())
    np.testing.assert_array_equal(read_ply_vertices(quad), PTS.astype(np.float32).astype(np.float64))
