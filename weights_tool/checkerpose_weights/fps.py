"""Farthest point sampling of model vertices, as the official CheckerPose preprocessing does it.

Official behaviour (doc/network.md §5, `preprocess_data/get_fps_points.py`):

* the vertices of `models/obj_XXXXXX.ply` as float64 (x, y, z), in file order;
* the seed is the bounding-box centre (min + max) / 2, which is usually not a vertex and is
  never output;
* every vertex keeps its distance to the selected set, initialised to 10 x the bbox diagonal
  and lowered with the Euclidean distance to each newly selected point, the seed included:
  so the seed stays in the set and the first pick is the vertex farthest from the centre;
* each step picks the first vertex (lowest index) with the largest kept distance;
* the output is the picks in order; inference uses the first n_keypoints of them.

`read_ply_vertices` is a small PLY reader for that purpose: `ascii` and
`binary_little_endian` files, vertex properties x, y, z of type float or double; other
scalar properties and other elements are skipped by their type sizes. Counts are checked
against the bytes the file holds before anything is allocated from them.
"""

import numpy as np

__all__ = ["PlyError", "read_ply_vertices", "farthest_point_sampling"]

_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}
_MAX_HEADER = 1 << 16


class PlyError(ValueError):
    """A PLY file this reader cannot or will not read; the message says why."""


class _Element:
    def __init__(self, name, count):
        self.name = name
        self.count = count
        self.props = []  # (name, type) or (name, ("list", count_type, item_type))

    def has_lists(self):
        return any(isinstance(t, tuple) for _, t in self.props)

    def scalar_dtype(self, endian):
        return np.dtype([(n, endian + _PLY_TYPES[t]) for n, t in self.props])


def _parse_header(data):
    if not (data.startswith(b"ply\n") or data.startswith(b"ply\r\n")):
        raise PlyError("not a PLY file (no 'ply' magic line)")
    end = data.find(b"end_header", 0, _MAX_HEADER)
    if end < 0:
        raise PlyError("no 'end_header' within the first %d bytes" % _MAX_HEADER)
    nl = data.find(b"\n", end)
    if nl < 0:
        raise PlyError("truncated after 'end_header'")
    try:
        text = data[:end].decode("ascii")
    except UnicodeDecodeError:
        raise PlyError("header is not ASCII") from None
    fmt = None
    elements = []
    for lineno, line in enumerate(text.splitlines()[1:], start=2):
        words = line.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "format":
            if len(words) != 3:
                raise PlyError("line %d: bad format line" % lineno)
            fmt = words[1]
        elif words[0] == "element":
            if len(words) != 3 or not words[2].isdigit():
                raise PlyError("line %d: bad element line %r" % (lineno, line))
            elements.append(_Element(words[1], int(words[2])))
        elif words[0] == "property":
            if not elements:
                raise PlyError("line %d: property before any element" % lineno)
            if len(words) == 5 and words[1] == "list":
                if words[2] not in _PLY_TYPES or words[3] not in _PLY_TYPES:
                    raise PlyError("line %d: unknown list property type" % lineno)
                elements[-1].props.append((words[4], ("list", words[2], words[3])))
            elif len(words) == 3 and words[1] in _PLY_TYPES:
                elements[-1].props.append((words[2], words[1]))
            else:
                raise PlyError("line %d: bad property line %r" % (lineno, line))
        else:
            raise PlyError("line %d: unknown header keyword %r" % (lineno, words[0]))
    if fmt not in ("ascii", "binary_little_endian"):
        raise PlyError("format %r is not supported (ascii or binary_little_endian)" % fmt)
    return fmt, elements, nl + 1


def _vertex_element(elements):
    verts = [e for e in elements if e.name == "vertex"]
    if len(verts) != 1:
        raise PlyError("expected exactly one 'vertex' element, found %d" % len(verts))
    v = verts[0]
    types = dict(v.props)
    for axis in "xyz":
        if axis not in types:
            raise PlyError("vertex element has no property %r" % axis)
        if types[axis] not in ("float", "float32", "double", "float64"):
            raise PlyError("vertex property %r has type %r, expected float or double" % (axis, types[axis]))
    if v.has_lists():
        raise PlyError("list properties in the vertex element are not supported")
    if v.count < 1:
        raise PlyError("the vertex element is empty")
    return v


def _skip_binary(data, pos, elem):
    """Byte position after element `elem` of a binary_little_endian file starting at `pos`."""
    if not elem.has_lists():
        need = elem.count * elem.scalar_dtype("<").itemsize
        if need > len(data) - pos:
            raise PlyError("element %r needs %d bytes, only %d remain" % (elem.name, need, len(data) - pos))
        return pos + need
    for _ in range(elem.count):
        for _, t in elem.props:
            if isinstance(t, tuple):
                cdt = np.dtype("<" + _PLY_TYPES[t[1]])
                if cdt.itemsize > len(data) - pos:
                    raise PlyError("element %r is truncated" % elem.name)
                k = int(np.frombuffer(data, cdt, 1, pos)[0])
                pos += cdt.itemsize
                if k < 0:
                    raise PlyError("element %r has a negative list count" % elem.name)
                need = k * np.dtype(_PLY_TYPES[t[2]]).itemsize
            else:
                need = np.dtype(_PLY_TYPES[t]).itemsize
            if need > len(data) - pos:
                raise PlyError("element %r is truncated" % elem.name)
            pos += need
    return pos


def read_ply_vertices(path_or_bytes):
    """(V, 3) float64 vertex coordinates of a PLY file (path or bytes), in file order."""
    if isinstance(path_or_bytes, (bytes, bytearray, memoryview)):
        data = bytes(path_or_bytes)
    else:
        with open(path_or_bytes, "rb") as f:
            data = f.read()
    fmt, elements, pos = _parse_header(data)
    vert = _vertex_element(elements)
    if fmt == "binary_little_endian":
        for e in elements:
            if e is vert:
                break
            pos = _skip_binary(data, pos, e)
        dt = vert.scalar_dtype("<")
        need = vert.count * dt.itemsize
        if need > len(data) - pos:
            raise PlyError("vertex element declares %d vertices (%d bytes) but only %d bytes remain"
                           % (vert.count, need, len(data) - pos))
        rec = np.frombuffer(data, dtype=dt, count=vert.count, offset=pos)
        xyz = np.stack([rec[a].astype(np.float64) for a in "xyz"], axis=1)
    else:
        lines = data[pos:].split(b"\n")
        line_no = 0
        for e in elements:
            if e is vert:
                break
            line_no += e.count
        if vert.count > len(lines) - line_no:
            raise PlyError("vertex element declares %d vertices but the file has only %d more lines"
                           % (vert.count, max(0, len(lines) - line_no)))
        names = [n for n, _ in vert.props]
        cols = [names.index(a) for a in "xyz"]
        rows = lines[line_no:line_no + vert.count]
        try:
            tokens = [r.split() for r in rows]
            if any(len(t) != len(names) for t in tokens):
                bad = next(i for i, t in enumerate(tokens) if len(t) != len(names))
                raise PlyError("vertex %d has %d values, expected %d" % (bad, len(tokens[bad]), len(names)))
            xyz = np.array([[float(t[c]) for c in cols] for t in tokens], dtype=np.float64)
        except ValueError as e:
            if isinstance(e, PlyError):
                raise
            raise PlyError("bad number in the vertex data: %s" % e) from None
        # float properties are float32 in the file: round like a binary reader would
        types = dict(vert.props)
        for i, a in enumerate("xyz"):
            if types[a] in ("float", "float32"):
                xyz[:, i] = xyz[:, i].astype(np.float32)
    if not np.isfinite(xyz).all():
        raise PlyError("vertex coordinates contain NaN or Inf")
    return xyz


def farthest_point_sampling(xyz, n):
    """(ids, points): the first n farthest-point picks of (V, 3) points, official rule."""
    xyz = np.asarray(xyz, dtype=np.float64)
    if xyz.ndim != 2 or xyz.shape[1] != 3 or xyz.shape[0] < 1:
        raise ValueError("expected a non-empty (V, 3) array")
    hi = xyz.max(axis=0)
    lo = xyz.min(axis=0)
    centre = (hi + lo) / 2
    extent = np.sqrt(np.sum((hi - lo) ** 2))
    kept = np.full(xyz.shape[0], extent * 10)
    x, y, z = (np.ascontiguousarray(xyz[:, i]) for i in range(3))
    d = np.empty_like(kept)
    t = np.empty_like(kept)
    ids = np.empty(n, dtype=np.int64)
    p = centre
    for i in range(n):
        np.subtract(x, p[0], out=d)
        d *= d
        np.subtract(y, p[1], out=t)
        t *= t
        d += t
        np.subtract(z, p[2], out=t)
        t *= t
        d += t
        np.sqrt(d, out=d)
        np.minimum(kept, d, out=kept)
        j = int(np.argmax(kept))
        ids[i] = j
        p = xyz[j]
    return ids, xyz[ids]
