"""Object meshes for the synthetic BOP generator, loaded at run time from the installed pybullet and
robosuite wheels.

The OBJ/PNG files are read from `pybullet_data.getDataPath()` and from the robosuite package directory
(`robosuite/models/assets`, located with importlib.util.find_spec: robosuite itself is never imported, so
MuJoCo is not needed; install with `pip install --no-deps robosuite==1.5.2`). They are never copied into the
repository (the duck is the Khronos/COLLADA "Duck", (c) 2006 Sony CE, SCEA Shared Source License 1.0;
robosuite is MIT).

Object ids (fixed, whatever subset is generated):

    id  name       source (package: file)            scale to mm        up  size (mm)       diam   symmetry
     1  duck       pybullet: duck.obj + duckCM.png   x50 (URDF 0.05 m)  +y  83 x 77 x 58    96.5   none
     2  mug        pybullet: objects/mug.obj         x1000 (metres)     +z  82 x 122 x 100  137.7  none (handle)
     3  lego       pybullet: lego/lego.obj           x100 (URDF 0.1 m)  +y  32 x 23 x 32    48.8   4-fold about y
     4  can        robosuite: objects/meshes/can.obj x1000 (metres)     +z  50 x 50 x 80    92.6   none (texture)
                   + textures/soda.png
     5  can_plain  the can geometry, plain colour    x1000 (metres)     +z  50 x 50 x 80    92.6   continuous, z

The can's MTL names its texture `../../textures/soda.png` (a path outside the OBJ's directory, which e.g.
trimesh's resolver does not follow); MTL files are not read here: the texture is attached by hand, from the
fixed path assets/textures/soda.png.

The model frame is the OBJ frame (the URDF visual origin/rpy are not applied), scaled to mm and shifted so
that the origin is the 3D bounding-box centre (the BOP convention). Polygons are fan-triangulated. Vertices
are split where one position carries several UVs (texture seams), so every render vertex has one UV.
Normals are smooth (area-weighted over the faces sharing a position).

Also here: a minimal PNG reader/writer (zlib + struct + numpy; 8-bit gray/RGB/RGBA, 16-bit gray) and the
BOP model writers (binary little-endian PLY, models_info.json); the PLY files are read back by
`convert.ply`.
"""

import json
import os
import struct
import zlib

import numpy as np

OBJECT_IDS = {"duck": 1, "mug": 2, "lego": 3, "can": 4, "can_plain": 5}

ROBOSUITE_PIP = "pip install --no-deps robosuite==1.5.2"

# name -> (source package, OBJ path, texture PNG or None (both relative to the source's data directory),
#          scale to mm, up axis index, flat RGB colour in [0,1])
_SPECS = {
    "duck": ("pybullet", "duck.obj", "duckCM.png", 50.0, 1, (1.0, 1.0, 0.4)),
    "mug": ("pybullet", os.path.join("objects", "mug.obj"), None, 1000.0, 2, (1.0, 0.2, 0.2)),
    "lego": ("pybullet", os.path.join("lego", "lego.obj"), None, 100.0, 1, (1.0, 1.0, 0.4)),
    "can": ("robosuite", os.path.join("objects", "meshes", "can.obj"), os.path.join("textures", "soda.png"),
            1000.0, 2, (0.8, 0.8, 0.8)),
    "can_plain": ("robosuite", os.path.join("objects", "meshes", "can.obj"), None, 1000.0, 2, (0.8, 0.8, 0.8)),
}

# BOP symmetries_continuous per object (axis and offset in the model frame, offset in mm)
_CONTINUOUS = {"can_plain": [{"axis": [0, 0, 1], "offset": [0, 0, 0]}]}


class MeshError(ValueError):
    pass


# --------------------------------------------------------------------------------------------- PNG

def _png_chunk(tag, data):
    return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)


def png_encode(img, level=3):
    """PNG bytes of a uint8 HxW (gray8), HxWx3 (RGB8), HxWx4 (RGBA8) or uint16 HxW (gray16) array.
    Filter type 0 on every row; deterministic for a given array and level."""
    a = np.asarray(img)
    if a.ndim == 2:
        ch = 1
    elif a.ndim == 3 and a.shape[2] in (3, 4):
        ch = a.shape[2]
    else:
        raise ValueError("png_encode: unsupported shape %r" % (a.shape,))
    if a.dtype == np.uint8:
        depth = 8
    elif a.dtype == np.uint16 and ch == 1:
        depth = 16
        a = a.astype(">u2")
    else:
        raise ValueError("png_encode: unsupported dtype %s with %d channels" % (a.dtype, ch))
    h, w = a.shape[:2]
    colour_type = {1: 0, 3: 2, 4: 6}[ch]
    rows = np.ascontiguousarray(a).view(np.uint8).reshape(h, -1)
    raw = np.concatenate([np.zeros((h, 1), np.uint8), rows], axis=1).tobytes()
    return (b"\x89PNG\r\n\x1a\n"
            + _png_chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, depth, colour_type, 0, 0, 0))
            + _png_chunk(b"IDAT", zlib.compress(raw, level))
            + _png_chunk(b"IEND", b""))


def write_png(path, img, level=3):
    with open(path, "wb") as f:
        f.write(png_encode(img, level))


def _unfilter_row_slow(kind, cur, prev, bpp):
    """Average (3) and Paeth (4) filters: sequential along the row (pure Python on bytearrays)."""
    out = bytearray(cur)
    n = len(out)
    if kind == 3:
        for i in range(n):
            left = out[i - bpp] if i >= bpp else 0
            out[i] = (out[i] + ((left + prev[i]) >> 1)) & 0xFF
        return out
    for i in range(n):
        a = out[i - bpp] if i >= bpp else 0
        b = prev[i]
        c = prev[i - bpp] if i >= bpp else 0
        p = a + b - c
        pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
        if pa <= pb and pa <= pc:
            pr = a
        elif pb <= pc:
            pr = b
        else:
            pr = c
        out[i] = (out[i] + pr) & 0xFF
    return out


def png_decode(data):
    """Decode a non-interlaced PNG (8-bit gray/gray+alpha/RGB/RGBA, or 16-bit gray). Returns uint8
    HxWxC (C = channels) or uint16 HxW."""
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        raise MeshError("not a PNG file")
    pos, ihdr, idat = 8, None, []
    while pos + 8 <= len(data):
        n, tag = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + n]
        if tag == b"IHDR":
            ihdr = struct.unpack(">IIBBBBB", body)
        elif tag == b"IDAT":
            idat.append(body)
        elif tag == b"IEND":
            break
        pos += 12 + n
    if ihdr is None:
        raise MeshError("PNG without IHDR")
    w, h, depth, ctype, _comp, _filt, interlace = ihdr
    ch = {0: 1, 2: 3, 4: 2, 6: 4}.get(ctype)
    if ch is None or interlace != 0 or depth not in (8, 16) or (depth == 16 and ch != 1):
        raise MeshError("unsupported PNG (bit depth %d, colour type %d, interlace %d)" % (depth, ctype, interlace))
    bpp = ch * depth // 8
    stride = w * bpp
    raw = zlib.decompress(b"".join(idat))
    if len(raw) != h * (stride + 1):
        raise MeshError("PNG data size mismatch")
    buf = np.frombuffer(raw, np.uint8).reshape(h, stride + 1)
    kinds = buf[:, 0]
    out = np.zeros((h, stride), np.uint8)
    prev = np.zeros(stride, np.uint8)
    for y in range(h):
        cur = buf[y, 1:]
        k = int(kinds[y])
        if k == 0:
            row = cur.copy()
        elif k == 1:  # Sub: running sum per byte lane, mod 256
            lanes = cur.reshape(w, bpp).astype(np.int64)
            row = (np.cumsum(lanes, axis=0) & 0xFF).astype(np.uint8).reshape(-1)
        elif k == 2:
            row = cur + prev  # uint8 wraps mod 256
        elif k in (3, 4):
            row = np.frombuffer(bytes(_unfilter_row_slow(k, bytes(cur), bytes(prev), bpp)), np.uint8)
        else:
            raise MeshError("bad PNG filter type %d" % k)
        out[y] = row
        prev = out[y]
    if depth == 16:
        return out.view(">u2").reshape(h, w).astype(np.uint16)
    return out.reshape(h, w, ch)


def read_png(path):
    with open(path, "rb") as f:
        return png_decode(f.read())


# --------------------------------------------------------------------------------------------- OBJ

def pybullet_data_dir():
    try:
        import pybullet_data
    except ImportError as e:  # pragma: no cover
        raise MeshError("pybullet_data is not installed (pip install pybullet): %s" % e)
    return pybullet_data.getDataPath()


def robosuite_assets_dir():
    """robosuite/models/assets of the installed robosuite wheel, found without importing robosuite (which
    would need MuJoCo)."""
    import importlib.util
    try:
        spec = importlib.util.find_spec("robosuite")
    except (ImportError, ValueError):  # pragma: no cover
        spec = None
    locs = list(spec.submodule_search_locations or []) if spec is not None else []
    for loc in locs:
        d = os.path.join(loc, "models", "assets")
        if os.path.isdir(d):
            return d
    raise MeshError("the can meshes come from the robosuite wheel, which is not installed "
                    "(%s; MuJoCo is not needed)" % ROBOSUITE_PIP)


def data_dir_for(name):
    """The data directory the named object's files are read from."""
    src = _SPECS[name][0]
    return robosuite_assets_dir() if src == "robosuite" else pybullet_data_dir()


def parse_obj(text):
    """(positions Nx3, uvs Tx2 or None, faces Fx3 of (pos index, uv index or -1)) from OBJ text;
    polygons are fan-triangulated, negative (relative) indices resolved."""
    pos, uv, tris = [], [], []
    for line in text.splitlines():
        if not line or line[0] not in "vf":
            continue
        w = line.split()
        if w[0] == "v":
            pos.append((float(w[1]), float(w[2]), float(w[3])))
        elif w[0] == "vt":
            uv.append((float(w[1]), float(w[2])))
        elif w[0] == "f":
            corners = []
            for c in w[1:]:
                parts = c.split("/")
                vi = int(parts[0])
                vi = vi - 1 if vi > 0 else len(pos) + vi
                ti = -1
                if len(parts) > 1 and parts[1]:
                    ti = int(parts[1])
                    ti = ti - 1 if ti > 0 else len(uv) + ti
                corners.append((vi, ti))
            for k in range(1, len(corners) - 1):
                tris.append((corners[0], corners[k], corners[k + 1]))
    if not pos or not tris:
        raise MeshError("OBJ has no vertices or faces")
    faces = np.array(tris, np.int64)  # F x 3 x 2
    return (np.array(pos, np.float64), np.array(uv, np.float64) if uv else None, faces)


def smooth_normals(verts, faces):
    """Area-weighted vertex normals (unit; zero-area-only vertices get +z)."""
    v0, v1, v2 = verts[faces[:, 0]], verts[faces[:, 1]], verts[faces[:, 2]]
    fn = np.cross(v1 - v0, v2 - v0)  # length = 2 * area
    n = np.zeros_like(verts)
    for k in range(3):
        np.add.at(n, faces[:, k], fn)
    ln = np.linalg.norm(n, axis=1)
    bad = ln < 1e-12
    n[bad] = (0.0, 0.0, 1.0)
    ln[bad] = 1.0
    return n / ln[:, None]


class Mesh:
    """A render-ready mesh in mm, origin at the bounding-box centre.

    verts (N,3) float64 mm; faces (F,3) int64; normals (N,3); uv (N,2) or None; texture HxWx3 uint8 or
    None; colors (N,3) uint8 (texture at the UV, or the flat colour); flat_color (3,) floats in [0,1]."""

    def __init__(self, name, obj_id, verts, faces, normals, uv, texture, flat_color, up_axis):
        self.name, self.obj_id = name, obj_id
        self.verts, self.faces, self.normals = verts, faces, normals
        self.uv, self.texture = uv, texture
        self.flat_color = np.asarray(flat_color, np.float64)
        self.up_axis = up_axis
        if texture is not None:
            self.colors = sample_texture(texture, uv, bilinear=False).astype(np.uint8)
        else:
            self.colors = np.tile(np.round(self.flat_color * 255).astype(np.uint8), (len(verts), 1))

    @property
    def textured(self):
        return self.texture is not None

    def diameter(self):
        if getattr(self, "_diameter", None) is None:
            self._diameter = diameter(self.verts)
        return self._diameter


def sample_texture(tex, uv, bilinear=True):
    """Texture colours (float64, 0..255) at OBJ UVs (origin bottom-left, repeat wrap). Texel centres
    at (i + 0.5) / size."""
    th, tw = tex.shape[:2]
    x = np.mod(uv[:, 0], 1.0) * tw - 0.5
    y = (1.0 - np.mod(uv[:, 1], 1.0)) * th - 0.5
    if not bilinear:
        xi = np.mod(np.round(x).astype(np.int64), tw)
        yi = np.mod(np.round(y).astype(np.int64), th)
        return tex[yi, xi, :3].astype(np.float64)
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    x0 = x0.astype(np.int64)
    y0 = y0.astype(np.int64)
    xa, xb = np.mod(x0, tw), np.mod(x0 + 1, tw)
    ya, yb = np.mod(y0, th), np.mod(y0 + 1, th)
    t = tex[..., :3].astype(np.float64)
    return ((t[ya, xa] * (1 - fx) + t[ya, xb] * fx) * (1 - fy)
            + (t[yb, xa] * (1 - fx) + t[yb, xb] * fx) * fy)


_CACHE = {}


def load_mesh(name, data_dir=None):
    """The named object (duck, mug, lego, can, can_plain) as a Mesh in mm; cached per process. data_dir
    overrides the source package's data directory (pybullet_data, or robosuite/models/assets)."""
    if name not in _SPECS:
        raise MeshError("unknown object %r (choose from %s)" % (name, ", ".join(sorted(_SPECS))))
    key = (name, data_dir)
    if key in _CACHE:
        return _CACHE[key]
    _src, rel, tex_name, scale, up, color = _SPECS[name]
    root = data_dir or data_dir_for(name)
    path = os.path.join(root, rel)
    try:
        with open(path, "r", encoding="utf-8", errors="replace") as f:
            pos, uvs, corner = parse_obj(f.read())
    except OSError as e:
        raise MeshError("cannot read %s: %s" % (path, e))
    texture = None
    if tex_name is not None:
        texture = read_png(os.path.join(root, tex_name))[..., :3]
        if uvs is None or (corner[:, :, 1] < 0).any():
            raise MeshError("%s: textured object without UVs on every corner" % path)
    pos = pos * scale
    pos = pos - (pos.min(0) + pos.max(0)) / 2.0
    pos_faces = corner[:, :, 0]
    pos_normals = smooth_normals(pos, pos_faces)
    if texture is not None:
        # one render vertex per distinct (position, uv) pair, in first-use order (deterministic)
        pairs = corner.reshape(-1, 2)
        keys = pairs[:, 0] * (len(uvs) + 1) + pairs[:, 1]
        _, first, inv = np.unique(keys, return_index=True, return_inverse=True)
        order = np.argsort(first, kind="stable")
        rank = np.empty_like(order)
        rank[order] = np.arange(len(order))
        faces = rank[inv.reshape(-1)].reshape(-1, 3)
        sel = pairs[first[order]]
        verts, normals, uv = pos[sel[:, 0]], pos_normals[sel[:, 0]], uvs[sel[:, 1]]
    else:
        used = np.unique(pos_faces)
        remap = -np.ones(len(pos), np.int64)
        remap[used] = np.arange(len(used))
        faces = remap[pos_faces]
        verts, normals, uv = pos[used], pos_normals[used], None
    # drop zero-area triangles (they never cover a pixel centre and only slow the rasteriser down)
    e = np.cross(verts[faces[:, 1]] - verts[faces[:, 0]], verts[faces[:, 2]] - verts[faces[:, 0]])
    faces = faces[np.linalg.norm(e, axis=1) > 1e-12]
    m = Mesh(name, OBJECT_IDS[name], verts, np.ascontiguousarray(faces), normals, uv, texture, color, up)
    _CACHE[key] = m
    return m


# --------------------------------------------------------------------------------------------- BOP model files

def diameter(pts):
    """Max pairwise distance (exact; chunked O(N^2))."""
    p = np.asarray(pts, np.float64)
    best = 0.0
    sq = (p * p).sum(1)
    for i in range(0, len(p), 512):
        blk = p[i:i + 512]
        d2 = sq[i:i + 512, None] + sq[None, :] - 2.0 * blk @ p.T
        best = max(best, float(d2.max()))
    return float(np.sqrt(max(best, 0.0)))


def rot_about(axis, deg):
    a = np.deg2rad(deg)
    c, s = np.cos(a), np.sin(a)
    c, s = (round(c), round(s)) if abs(deg) % 90 == 0 else (c, s)
    if axis == 0:
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], np.float64)
    if axis == 1:
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]], np.float64)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], np.float64)


def continuous_symmetries(name):
    """BOP symmetries_continuous: list of {"axis", "offset"} (offset in mm), or []."""
    return [dict(axis=list(s["axis"]), offset=list(s["offset"])) for s in _CONTINUOUS.get(name, [])]


def symmetries(name):
    """BOP symmetries_discrete: list of 4x4 row-major flattened lists (t in mm), or []."""
    if name != "lego":
        return []
    out = []
    for deg in (90, 180, 270):
        T = np.eye(4)
        T[:3, :3] = rot_about(1, deg)
        out.append([float(x) for x in T.reshape(-1)])
    return out


def models_info_entry(mesh):
    lo, hi = mesh.verts.min(0), mesh.verts.max(0)
    d = {"diameter": mesh.diameter(),
         "min_x": float(lo[0]), "min_y": float(lo[1]), "min_z": float(lo[2]),
         "size_x": float(hi[0] - lo[0]), "size_y": float(hi[1] - lo[1]), "size_z": float(hi[2] - lo[2])}
    sym = symmetries(mesh.name)
    if sym:
        d["symmetries_discrete"] = sym
    cont = continuous_symmetries(mesh.name)
    if cont:
        d["symmetries_continuous"] = cont
    return d


def ply_bytes(mesh):
    """binary_little_endian PLY: x y z nx ny nz (float32, mm) [+ red green blue uchar if textured], faces."""
    n, f = len(mesh.verts), len(mesh.faces)
    hdr = ["ply", "format binary_little_endian 1.0",
           "comment checkerpose synth-bop: %s (obj_id %d), mm, origin at bbox centre" % (mesh.name, mesh.obj_id),
           "element vertex %d" % n,
           "property float x", "property float y", "property float z",
           "property float nx", "property float ny", "property float nz"]
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("nx", "<f4"), ("ny", "<f4"), ("nz", "<f4")]
    if mesh.textured:
        hdr += ["property uchar red", "property uchar green", "property uchar blue"]
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
    hdr += ["element face %d" % f, "property list uchar int vertex_indices", "end_header"]
    v = np.zeros(n, dtype=np.dtype(fields))
    for i, k in enumerate("xyz"):
        v[k] = mesh.verts[:, i]
        v["n" + k] = mesh.normals[:, i]
    if mesh.textured:
        v["red"], v["green"], v["blue"] = mesh.colors[:, 0], mesh.colors[:, 1], mesh.colors[:, 2]
    fa = np.zeros(f, dtype=np.dtype([("n", "u1"), ("i", "<i4", (3,))]))
    fa["n"] = 3
    fa["i"] = mesh.faces
    return ("\n".join(hdr) + "\n").encode("ascii") + v.tobytes() + fa.tobytes()


def write_models(out_dir, meshes):
    """DIR/models/obj_XXXXXX.ply and DIR/models/models_info.json (also copied to DIR/models_info.json)."""
    mdir = os.path.join(out_dir, "models")
    os.makedirs(mdir, exist_ok=True)
    info = {}
    for m in sorted(meshes, key=lambda m: m.obj_id):
        with open(os.path.join(mdir, "obj_%06d.ply" % m.obj_id), "wb") as f:
            f.write(ply_bytes(m))
        info[str(m.obj_id)] = models_info_entry(m)
    text = json.dumps(info, indent=2, sort_keys=True) + "\n"
    for p in (os.path.join(mdir, "models_info.json"), os.path.join(out_dir, "models_info.json")):
        with open(p, "w") as f:
            f.write(text)
    return info
