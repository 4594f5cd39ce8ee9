"""The PLY reader of the project: object meshes (`models/obj_XXXXXX.ply`) as numpy arrays.

    read_ply_vertices(path_or_bytes)    (V, 3) float64 x, y, z in file order (`convert
                                        --model-ply`, `--visibility-ply`, FPS, gt-codes, training)
    read_ply(path_or_bytes)             ({name: array} of every vertex property, faces (F, 3))

`ascii` and `binary_little_endian` files; vertex properties x, y, z of type float or double
(float ones read as float32, also from ascii, so both formats give the same numbers); other
scalar properties and other elements are skipped by their type sizes. Faces: a `face` element
with one list property (`vertex_indices` or `vertex_index`) of triangles. Counts are checked
against the bytes (or lines) the file holds before anything is allocated from them; every
problem is a `PlyError` saying what is wrong.
"""


import numpy as np

__all__ = ["PlyError", "read_ply", "read_ply_vertices"]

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


def _file_bytes(path_or_bytes):
    if isinstance(path_or_bytes, (bytes, bytearray, memoryview)):
        return bytes(path_or_bytes)
    with open(path_or_bytes, "rb") as f:
        return f.read()


def _face_list(elem):
    """(count type, index type) of a face element made of one vertex index list."""
    if len(elem.props) != 1 or not isinstance(elem.props[0][1], tuple) or \
            elem.props[0][0] not in ("vertex_indices", "vertex_index"):
        raise PlyError("element 'face' must hold just a vertex_indices list")
    _, ct, it = elem.props[0][1]
    if _PLY_TYPES[it][0] not in "iu" or _PLY_TYPES[ct][0] not in "iu":
        raise PlyError("element 'face' has a non-integer vertex_indices list")
    return ct, it


def _check_faces(faces, n_vertices):
    if faces.size and (faces.min() < 0 or faces.max() >= n_vertices):
        raise PlyError("a face index is outside the %d vertices" % n_vertices)
    return faces


def _vertex_columns(data, want=None, with_faces=False):
    """(vertex element, {name: array} of the `want`ed vertex properties (default all), faces or None)."""
    fmt, elements, pos = _parse_header(data)
    vert = _vertex_element(elements)
    names = [n for n, _ in vert.props]
    want = names if want is None else want
    faces = None
    k = elements.index(vert)
    if fmt == "binary_little_endian":
        for e in elements[:k]:
            pos = _skip_binary(data, pos, e)
        dt = vert.scalar_dtype("<")
        need = vert.count * dt.itemsize
        if need > len(data) - pos:
            raise PlyError("vertex element declares %d vertices (%d bytes) but only %d bytes remain"
                           % (vert.count, need, len(data) - pos))
        rec = np.frombuffer(data, dtype=dt, count=vert.count, offset=pos)
        cols = {a: rec[a] for a in want}
        pos += need
        for e in elements[k + 1:] if with_faces else ():
            if e.name != "face":
                pos = _skip_binary(data, pos, e)
                continue
            ct, it = _face_list(e)
            fdt = np.dtype([("n", "<" + _PLY_TYPES[ct]), ("i", "<" + _PLY_TYPES[it], (3,))])
            if e.count * fdt.itemsize > len(data) - pos:
                raise PlyError("face element declares %d triangles (%d bytes) but only %d bytes remain"
                               % (e.count, e.count * fdt.itemsize, len(data) - pos))
            fa = np.frombuffer(data, dtype=fdt, count=e.count, offset=pos)
            if not (fa["n"] == 3).all():
                raise PlyError("faces that are not triangles are not supported")
            faces = fa["i"].astype(np.int64)
            break
    else:
        lines = data[pos:].split(b"\n")
        line_no = sum(e.count for e in elements[:k])
        if vert.count > len(lines) - line_no:
            raise PlyError("vertex element declares %d vertices but the file has only %d more lines"
                           % (vert.count, max(0, len(lines) - line_no)))
        types = dict(vert.props)
        idx = [names.index(a) for a in want]
        rows = lines[line_no:line_no + vert.count]
        try:
            tokens = [r.split() for r in rows]
            if any(len(t) != len(names) for t in tokens):
                bad = next(i for i, t in enumerate(tokens) if len(t) != len(names))
                raise PlyError("vertex %d has %d values, expected %d" % (bad, len(tokens[bad]), len(names)))
            vals = np.array([[float(t[c]) for c in idx] for t in tokens], dtype=np.float64)
        except ValueError as e:
            if isinstance(e, PlyError):
                raise
            raise PlyError("bad number in the vertex data: %s" % e) from None
        # float properties are float32 in the file: round like a binary reader would
        cols = {a: vals[:, i].astype(_PLY_TYPES[types[a]]) for i, a in enumerate(want)}
        line_no += vert.count
        for e in elements[k + 1:] if with_faces else ():
            if e.name != "face":
                line_no += e.count
                continue
            _face_list(e)
            if e.count > len(lines) - line_no:
                raise PlyError("face element declares %d faces but the file has only %d more lines"
                               % (e.count, max(0, len(lines) - line_no)))
            try:
                fa = [[int(v) for v in r.split()] for r in lines[line_no:line_no + e.count]]
            except ValueError as err:
                raise PlyError("bad number in the face data: %s" % err) from None
            if any(len(f) != 4 or f[0] != 3 for f in fa):
                raise PlyError("faces that are not triangles are not supported")
            faces = np.array(fa, dtype=np.int64).reshape(-1, 4)[:, 1:]
            break
    if with_faces:
        faces = _check_faces(np.zeros((0, 3), np.int64) if faces is None else faces, vert.count)
    return vert, cols, faces


def read_ply_vertices(path_or_bytes):
    """(V, 3) float64 vertex coordinates of a PLY file (path or bytes), in file order."""
    _, cols, _ = _vertex_columns(_file_bytes(path_or_bytes), "xyz")
    xyz = np.stack([cols[a].astype(np.float64) for a in "xyz"], axis=1)
    if not np.isfinite(xyz).all():
        raise PlyError("vertex coordinates contain NaN or Inf")
    return xyz


def read_ply(path_or_bytes):
    """({name: array} of every vertex property in the file's types, faces (F, 3) int64) of a PLY
    file (path or bytes); F = 0 without a face element."""
    _, cols, faces = _vertex_columns(_file_bytes(path_or_bytes), with_faces=True)
    xyz = np.stack([cols[a] for a in "xyz"], axis=1)
    if not np.isfinite(xyz).all():
        raise PlyError("vertex coordinates contain NaN or Inf")
    return {k: np.array(v) for k, v in cols.items()}, faces
