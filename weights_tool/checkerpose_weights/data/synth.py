"""`synth-bop`: a synthetic BOP-format dataset rendered with a numpy z-buffer rasteriser.

    python -m checkerpose_weights synth-bop --object duck [--object mug --object lego --object can ...] \
        --n-train 1000 --n-test 200 --seed 0 --out DIR [--width 640 --height 480]

Label every result on this data "synthetic (checkerpose numpy rasteriser; pybullet duck/mug/lego, robosuite
can), not comparable to LM / LM-O / YCB-V". Objects: duck 1, mug 2, lego 3 (pybullet wheel), can 4 and
can_plain 5 (robosuite wheel: pip install --no-deps robosuite==1.5.2); see meshes.py.

Conventions (also written to DIR/README.md):
- Camera: LINEMOD K (fx 572.4114, fy 573.57043, cx 325.2611, cy 242.04899) at 640x480; other sizes use the
  same camera resampled (see camera_K), written per image to scene_camera.json and to camera.json.
- Pinhole, OpenCV/BOP: a camera point (X, Y, Z) projects to u = fx X/Z + cx, v = fy Y/Z + cy; pixel
  centres are at integer coordinates and pixel (i, j) is covered by a triangle iff its centre (i, j) lies
  inside the projected triangle (edges inclusive). No half-pixel shift: masks, depth and K[R|t] agree.
- Depth = camera Z (not ray length) of the nearest surface, rounded to mm, uint16, depth_scale 1.0; 0 = none.
- One object instance per image; scene id = object id (duck 1, mug 2, lego 3, can 4, can_plain 5, as in
  LINEMOD where scene k holds object k); image ids 0..N-1; gt id 0. `mask` is the object rendered alone
  (amodal), `mask_visib` the part not hidden by the occluder. bbox = [xmin, ymin, xmax - xmin,
  ymax - ymin] of mask pixels (BOP's calc_2d_bbox, no +1); bbox_obj is taken over the unclipped
  (enlarged-canvas) silhouette.
  px_count_all / px_count_visib count in-image pixels; visib_fract = px_count_visib / px_count_all;
  instances with visib_fract < --min-visib (0.2) are re-drawn.
- Poses: LINEMOD-like upper hemisphere: viewpoint azimuth uniform, elevation 0-75 deg above the model's
  ground plane (up axis: duck +y, mug +z, lego +y, can / can_plain +z), in-plane rotation +-30 deg,
  distance Z 350-800 mm (the range in doc/data.md §2), object bbox centre projected within +-15 % of the
  image size of (cx, cy).
- Shading: duck / can = texture (bilinear, perspective-correct UV) x Lambert; mug / lego / can_plain = flat
  colour (URDF colour; can_plain 0.8 grey, the MTL's Kd) x Lambert; one random directional light,
  two-sided. Occluder (probability 0.5): a random-coloured box or blob of 0.3-0.6 object diameters between
  camera and object.
- Backgrounds are procedural and disjoint between splits: train = value noise / checkerboard, test =
  gradient / stripes, each modulated by noise, drawn from separate seed streams.
- Deterministic: every image has its own generator seeded by (seed, split, obj_id, im_id), so reruns are
  byte-identical, and --jobs only changes the speed.
"""

import json
import os

import numpy as np

from . import meshes as M

K_LINEMOD = np.array([[572.4114, 0.0, 325.2611],
                      [0.0, 573.57043, 242.04899],
                      [0.0, 0.0, 1.0]])

SPLITS = {"train": 1, "test": 2}


def camera_K(width=640, height=480):
    """LINEMOD K for 640x480; for other sizes the same camera resampled to width x height
    (fx' = fx sx, cx' = (cx + 0.5) sx - 0.5 with sx = width/640, likewise y), so the view is the same."""
    sx, sy = width / 640.0, height / 480.0
    K = K_LINEMOD.copy()
    if (width, height) != (640, 480):
        K[0, 0], K[0, 2] = K_LINEMOD[0, 0] * sx, (K_LINEMOD[0, 2] + 0.5) * sx - 0.5
        K[1, 1], K[1, 2] = K_LINEMOD[1, 1] * sy, (K_LINEMOD[1, 2] + 0.5) * sy - 0.5
    return K


# --------------------------------------------------------------------------------------------- rasteriser

def project(pts_cam, K):
    """(u, v) of camera-frame points: u = fx X/Z + cx, v = fy Y/Z + cy (integer = pixel centre)."""
    p = np.asarray(pts_cam, np.float64)
    z = p[:, 2]
    u = K[0, 0] * p[:, 0] / z + K[0, 1] * p[:, 1] / z + K[0, 2]
    v = K[1, 1] * p[:, 1] / z + K[1, 2]
    return u, v


def transform(R, t, pts):
    """R @ p + t for each row p (explicit sums: exact, no BLAS threads)."""
    p = np.asarray(pts, np.float64)
    R = np.asarray(R, np.float64)
    t = np.asarray(t, np.float64).reshape(3)
    return np.stack([p[:, 0] * R[i, 0] + p[:, 1] * R[i, 1] + p[:, 2] * R[i, 2] + t[i] for i in range(3)], 1)


def rasterize(verts_cam, faces, K, width, height, x0=0, y0=0):
    """Z-buffer a triangle mesh given in camera coordinates (all Z > 0).

    The window is pixels x0..x0+width-1, y0..y0+height-1 (x0, y0 != 0 give an enlarged/shifted canvas).
    Returns (pix, z, face, bary): for every covered pixel, its flat index (y-y0)*width + (x-x0) in
    increasing order, the depth Z of the nearest surface, the face index and the perspective-correct
    barycentric weights (n, 3) of that face's vertices. Ties in depth go to the lower face index."""
    V = np.asarray(verts_cam, np.float64)
    F = np.asarray(faces, np.int64)
    if (V[:, 2] <= 0).any():
        raise ValueError("rasterize: vertices behind the camera")
    u, v = project(V, K)
    fu, fv, fz = u[F], v[F], V[:, 2][F]
    area = (fu[:, 1] - fu[:, 0]) * (fv[:, 2] - fv[:, 0]) - (fu[:, 2] - fu[:, 0]) * (fv[:, 1] - fv[:, 0])
    xmin = np.maximum(np.ceil(fu.min(1)), x0)
    xmax = np.minimum(np.floor(fu.max(1)), x0 + width - 1)
    ymin = np.maximum(np.ceil(fv.min(1)), y0)
    ymax = np.minimum(np.floor(fv.max(1)), y0 + height - 1)
    nx = (xmax - xmin + 1).astype(np.int64)
    ny = (ymax - ymin + 1).astype(np.int64)
    ok = (nx > 0) & (ny > 0) & (np.abs(area) > 1e-12)
    ids = np.nonzero(ok)[0]
    empty = (np.zeros(0, np.int64), np.zeros(0), np.zeros(0, np.int64), np.zeros((0, 3)))
    if len(ids) == 0:
        return empty
    nx, ny = nx[ids], ny[ids]
    cnt = nx * ny
    total = int(cnt.sum())
    tri = np.repeat(np.arange(len(ids)), cnt)
    start = np.cumsum(cnt) - cnt
    k = np.arange(total, dtype=np.int64) - start[tri]
    nxt = nx[tri]
    px = xmin[ids][tri] + (k % nxt)
    py = ymin[ids][tri] + (k // nxt)
    a = fu[ids][tri], fv[ids][tri]  # (n,3) each
    U, Vv = a
    inv_area = 1.0 / area[ids][tri]
    # screen-space barycentrics (edge functions), exact sign convention independent of winding
    w0 = ((U[:, 1] - px) * (Vv[:, 2] - py) - (U[:, 2] - px) * (Vv[:, 1] - py)) * inv_area
    w1 = ((U[:, 2] - px) * (Vv[:, 0] - py) - (U[:, 0] - px) * (Vv[:, 2] - py)) * inv_area
    w2 = 1.0 - w0 - w1
    inside = (w0 >= 0) & (w1 >= 0) & (w2 >= 0)
    if not inside.any():
        return empty
    sel = np.nonzero(inside)[0]
    fidx = ids[tri[sel]]
    zz = fz[fidx]
    q = np.stack([w0[sel] / zz[:, 0], w1[sel] / zz[:, 1], w2[sel] / zz[:, 2]], axis=1)
    s = q.sum(1)
    depth = 1.0 / s
    pix = (py[sel] - y0).astype(np.int64) * width + (px[sel] - x0).astype(np.int64)
    order = np.lexsort((depth, pix))  # stable: equal depth keeps the lower candidate (= face) index
    ps = pix[order]
    first = np.ones(len(ps), bool)
    first[1:] = ps[1:] != ps[:-1]
    win = order[first]
    return pix[win], depth[win], fidx[win], q[win] / s[win, None]


def coverage_bbox(verts_cam, faces, K, width, height):
    """BOP bbox [x, y, w, h] of the silhouette on an unclipped canvas, or None if nothing is covered."""
    u, v = project(verts_cam, K)
    x0, x1 = int(np.floor(u.min())) - 1, int(np.ceil(u.max())) + 1
    y0, y1 = int(np.floor(v.min())) - 1, int(np.ceil(v.max())) + 1
    pix, _, _, _ = rasterize(verts_cam, faces, K, x1 - x0 + 1, y1 - y0 + 1, x0, y0)
    if len(pix) == 0:
        return None
    w = x1 - x0 + 1
    xs, ys = pix % w + x0, pix // w + y0
    return [int(xs.min()), int(ys.min()), int(xs.max() - xs.min()), int(ys.max() - ys.min())]


def bbox_of_mask(mask):
    ys, xs = np.nonzero(mask)
    if len(xs) == 0:
        return [-1, -1, -1, -1]
    return [int(xs.min()), int(ys.min()), int(xs.max() - xs.min()), int(ys.max() - ys.min())]


def render_depth_mask(mesh, R, t, K, width, height):
    """Object alone: (depth HxW float64 with inf where empty, mask HxW bool)."""
    pix, z, _, _ = rasterize(transform(R, t, mesh.verts), mesh.faces, K, width, height)
    d = np.full(width * height, np.inf)
    d[pix] = z
    d = d.reshape(height, width)
    return d, np.isfinite(d)


# --------------------------------------------------------------------------------------------- shading

def _lambert(normals_cam, light_dir, ambient, diffuse):
    return ambient + diffuse * np.abs((normals_cam * np.asarray(light_dir)[None, :]).sum(1))


def shade(mesh_like, R, frag, light):
    """RGB float (n,3) in 0..255 for fragments (pix, z, face, bary) of a mesh-like object with
    verts/faces/normals and either texture+uv or per-vertex colours (vcolor) / flat_color."""
    _pix, _z, face, bary = frag
    F = mesh_like.faces[face]  # (n,3)
    ncam = transform(R, np.zeros(3), mesh_like.normals)
    iv = _lambert(ncam, light["dir"], light["ambient"], light["diffuse"])
    inten = (iv[F] * bary).sum(1)[:, None]
    tex = getattr(mesh_like, "texture", None)
    if tex is not None:
        uv = (mesh_like.uv[F] * bary[:, :, None]).sum(1)
        albedo = M.sample_texture(tex, uv, bilinear=True)
    else:
        albedo = np.broadcast_to(np.asarray(mesh_like.flat_color, np.float64) * 255.0, (len(face), 3))
    return albedo * inten * light["color"][None, :]


class _Prim:
    """A small mesh (occluder) with flat colour."""

    def __init__(self, verts, faces, normals, color):
        self.verts, self.faces, self.normals, self.flat_color = verts, faces, normals, color
        self.texture = None


def _box(rng, size):
    h = np.asarray(size) / 2.0
    verts, faces, normals = [], [], []
    for axis in range(3):
        for sgn in (-1.0, 1.0):
            n = np.zeros(3)
            n[axis] = sgn
            a, b = [i for i in range(3) if i != axis]
            base = len(verts)
            for da, db in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                p = np.zeros(3)
                p[axis], p[a], p[b] = sgn * h[axis], da * h[a], db * h[b]
                verts.append(p)
                normals.append(n)
            faces += [(base, base + 1, base + 2), (base, base + 2, base + 3)]
    return np.array(verts), np.array(faces, np.int64), np.array(normals)


def _blob(rng, size, n_lat=10, n_lon=16):
    lat = np.linspace(0, np.pi, n_lat + 1)[1:-1]
    lon = np.linspace(0, 2 * np.pi, n_lon, endpoint=False)
    la, lo = np.meshgrid(lat, lon, indexing="ij")
    dirs = np.stack([np.sin(la) * np.cos(lo), np.cos(la), np.sin(la) * np.sin(lo)], -1).reshape(-1, 3)
    dirs = np.concatenate([[[0, 1, 0]], dirs, [[0, -1, 0]]])
    # smooth random radius: a few random low-order harmonics
    r = np.ones(len(dirs))
    for _ in range(3):
        k = rng.normal(size=3)
        r += 0.15 * np.sin(dirs @ k * 2.0 + rng.uniform(0, 2 * np.pi))
    verts = dirs * r[:, None] * (np.asarray(size) / 2.0)
    faces = []
    top, bot = 0, len(dirs) - 1
    ring = lambda i, j: 1 + i * n_lon + (j % n_lon)
    for j in range(n_lon):
        faces.append((top, ring(0, j + 1), ring(0, j)))
        faces.append((bot, ring(n_lat - 2, j), ring(n_lat - 2, j + 1)))
    for i in range(n_lat - 2):
        for j in range(n_lon):
            faces.append((ring(i, j), ring(i, j + 1), ring(i + 1, j + 1)))
            faces.append((ring(i, j), ring(i + 1, j + 1), ring(i + 1, j)))
    faces = np.array(faces, np.int64)
    return verts, faces, M.smooth_normals(verts, faces)


# --------------------------------------------------------------------------------------------- sampling

def random_rotation(rng):
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def look_at_rotation(up_axis, azimuth, elevation, inplane):
    """R_m2c for a camera on the upper hemisphere of the model (angles in radians), looking at the
    model origin, image 'up' ~ model up, then rotated in plane by `inplane` about the optical axis."""
    up = np.zeros(3)
    up[up_axis] = 1.0
    h1 = np.zeros(3)
    h1[(up_axis + 1) % 3] = 1.0
    h2 = np.cross(up, h1)
    d = np.cos(elevation) * (np.cos(azimuth) * h1 + np.sin(azimuth) * h2) + np.sin(elevation) * up
    zc = -d / np.linalg.norm(d)
    yc = -up - np.dot(-up, zc) * zc
    yc /= np.linalg.norm(yc)
    xc = np.cross(yc, zc)
    R0 = np.stack([xc, yc, zc])
    c, s = np.cos(inplane), np.sin(inplane)
    Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    R = Rz @ R0
    # re-orthonormalise (SVD) so that R is orthonormal to rounding
    U, _, Vt = np.linalg.svd(R)
    return U @ Vt


def sample_pose(rng, mesh, K, width, height, z_range):
    az = rng.uniform(0, 2 * np.pi)
    el = np.deg2rad(rng.uniform(0.0, 75.0))
    ip = np.deg2rad(rng.uniform(-30.0, 30.0))
    R = look_at_rotation(mesh.up_axis, az, el, ip)
    z = rng.uniform(*z_range)
    u = K[0, 2] + rng.uniform(-0.15, 0.15) * width
    v = K[1, 2] + rng.uniform(-0.15, 0.15) * height
    t = z * np.linalg.solve(K, np.array([u, v, 1.0]))
    return R, t


def sample_light(rng):
    d = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1), -rng.uniform(0.5, 1.5)])
    return {"dir": d / np.linalg.norm(d), "ambient": rng.uniform(0.25, 0.45),
            "diffuse": rng.uniform(0.55, 0.8), "color": rng.uniform(0.85, 1.1, 3)}


def sample_occluder(rng, mesh_diam, t_obj):
    s = rng.uniform(0.55, 0.8)  # fraction of the object distance
    size = rng.uniform(0.3, 0.6, 3) * mesh_diam * s
    ang = rng.uniform(0, 2 * np.pi)
    lateral = rng.uniform(0.2, 0.8) * 0.5 * mesh_diam * s
    c = t_obj * s + lateral * np.array([np.cos(ang), np.sin(ang), 0.0])
    if rng.uniform() < 0.5:
        v, f, n = _box(rng, size)
    else:
        v, f, n = _blob(rng, size)
    Ro = random_rotation(rng)
    color = rng.uniform(0.05, 1.0, 3)
    return _Prim(transform(Ro, c, v), f, transform(Ro, np.zeros(3), n), color)


# --------------------------------------------------------------------------------------------- backgrounds

def _lerp_index(n_out, n_in):
    x = np.linspace(0, n_in - 1, n_out)
    i0 = np.clip(np.floor(x).astype(np.int64), 0, n_in - 2)
    return i0, x - i0


def _upsample(G, h, w):
    """Bilinear upsampling of a (gh, gw, c) grid to (h, w, c), corners aligned (no BLAS: a threaded
    OpenBLAS is ~10x slower than this on a busy 2-core machine)."""
    j0, fx = _lerp_index(w, G.shape[1])
    tmp = G[:, j0] * (1 - fx)[None, :, None] + G[:, j0 + 1] * fx[None, :, None]
    i0, fy = _lerp_index(h, G.shape[0])
    return tmp[i0] * (1 - fy)[:, None, None] + tmp[i0 + 1] * fy[:, None, None]


def _value_noise(rng, h, w, octaves=4, base=4, ch=3):
    out = np.zeros((h, w, ch))
    amp, tot = 1.0, 0.0
    for o in range(octaves):
        gh, gw = base * 2 ** o + 1, int(base * 2 ** o * w / h) + 1
        out += amp * _upsample(rng.uniform(-1, 1, (gh, gw, ch)), h, w)
        tot += amp
        amp *= 0.5
    return out / tot  # ~[-1, 1]


def _coords(rng, h, w):
    ang = rng.uniform(0, np.pi)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    return xx * np.cos(ang) + yy * np.sin(ang), -xx * np.sin(ang) + yy * np.cos(ang)


def _bg_noise(rng, h, w):
    c = rng.uniform(30, 225, 3)
    return c + rng.uniform(40, 110) * _value_noise(rng, h, w, base=int(rng.integers(2, 8)))


def _bg_checker(rng, h, w):
    a, b = _coords(rng, h, w)
    cell = rng.uniform(12, 60)
    sq = ((np.floor(a / cell) + np.floor(b / cell)) % 2)[..., None]
    c1, c2 = rng.uniform(0, 255, 3), rng.uniform(0, 255, 3)
    return c1 * sq + c2 * (1 - sq) + 25 * _value_noise(rng, h, w, octaves=3, base=8)


def _bg_gradient(rng, h, w):
    a, _ = _coords(rng, h, w)
    f = ((a - a.min()) / max(np.ptp(a), 1e-9))[..., None]
    c1, c2 = rng.uniform(0, 255, 3), rng.uniform(0, 255, 3)
    return c1 * f + c2 * (1 - f) + 35 * _value_noise(rng, h, w, octaves=3, base=3)


def _bg_stripes(rng, h, w):
    a, _ = _coords(rng, h, w)
    period = rng.uniform(10, 80)
    f = (0.5 + 0.5 * np.sin(2 * np.pi * a / period + rng.uniform(0, 2 * np.pi)))[..., None]
    c1, c2 = rng.uniform(0, 255, 3), rng.uniform(0, 255, 3)
    return c1 * f + c2 * (1 - f) + 30 * _value_noise(rng, h, w, octaves=2, base=5)


BACKGROUNDS = {"train": (_bg_noise, _bg_checker), "test": (_bg_gradient, _bg_stripes)}


def background(rng, split, h, w):
    gens = BACKGROUNDS[split]
    return gens[int(rng.integers(len(gens)))](rng, h, w)


# --------------------------------------------------------------------------------------------- one image

def image_rng(seed, split, obj_id, im_id, stream):
    return np.random.default_rng(np.random.SeedSequence([int(seed), SPLITS[split], int(obj_id), int(im_id),
                                                         stream]))


def render_sample(mesh, split, seed, im_id, K, width, height, z_range=(350.0, 800.0), occluder_prob=0.5,
                  min_visib=0.2, max_tries=200):
    """Render one image. Returns a dict with rgb (HxWx3 uint8), depth (HxW uint16 mm), mask, mask_visib
    (HxW bool), R, t (mm) and the scene_gt_info fields."""
    rng = image_rng(seed, split, mesh.obj_id, im_id, 0)
    bg_rng = image_rng(seed, split, mesh.obj_id, im_id, 1)
    diam = mesh.diameter()
    n = width * height
    for _ in range(max_tries):
        R, t = sample_pose(rng, mesh, K, width, height, z_range)
        vc = transform(R, t, mesh.verts)
        frag = rasterize(vc, mesh.faces, K, width, height)
        if len(frag[0]) == 0:
            continue
        obj_z = np.full(n, np.inf)
        obj_z[frag[0]] = frag[1]
        occ, occ_frag = None, None
        occ_z = np.full(n, np.inf)
        if rng.uniform() < occluder_prob:
            occ = sample_occluder(rng, diam, t)
            occ_frag = rasterize(occ.verts, occ.faces, K, width, height)
            occ_z[occ_frag[0]] = occ_frag[1]
        mask = np.isfinite(obj_z)
        visib = mask & (obj_z < occ_z)
        px_all, px_vis = int(mask.sum()), int(visib.sum())
        vf = px_vis / px_all
        if vf >= min_visib:
            break
    else:
        raise RuntimeError("could not draw a pose with visib_fract >= %g in %d tries" % (min_visib, max_tries))
    light = sample_light(rng)
    rgb = background(bg_rng, split, height, width).reshape(n, 3)
    col = shade(mesh, R, frag, light)
    keep = visib[frag[0]]
    rgb[frag[0][keep]] = col[keep]
    if occ is not None and len(occ_frag[0]):
        ocol = shade(occ, np.eye(3), occ_frag, light)
        keep = occ_z[occ_frag[0]] <= obj_z[occ_frag[0]]
        rgb[occ_frag[0][keep]] = ocol[keep]
    rgb = np.clip(np.round(rgb), 0, 255).astype(np.uint8).reshape(height, width, 3)
    zmin = np.minimum(obj_z, occ_z)
    depth = np.clip(np.round(np.where(np.isfinite(zmin), zmin, 0.0)), 0, 65535).astype(np.uint16)
    depth = depth.reshape(height, width)
    mask = mask.reshape(height, width)
    visib = visib.reshape(height, width)
    u, v = project(vc, K)
    if u.min() >= 0 and v.min() >= 0 and u.max() <= width - 1 and v.max() <= height - 1:
        bbox_obj = bbox_of_mask(mask)
    else:
        bbox_obj = coverage_bbox(vc, mesh.faces, K, width, height)
    info = {"bbox_obj": bbox_obj, "bbox_visib": bbox_of_mask(visib), "px_count_all": px_all,
            "px_count_valid": px_all, "px_count_visib": px_vis, "visib_fract": float(vf)}
    return {"rgb": rgb, "depth": depth, "mask": mask, "mask_visib": visib, "R": R, "t": t, "info": info}


# --------------------------------------------------------------------------------------------- dataset

def _fmt_json_dict(d):
    """BOP-style JSON: one key per line, keys in numeric order; deterministic."""
    keys = sorted(d, key=int)
    body = ",\n".join('  "%s": %s' % (k, json.dumps(d[k], sort_keys=True)) for k in keys)
    return "{\n" + body + "\n}\n"


def _write(path, text):
    with open(path, "w") as f:
        f.write(text)


def _flist(a):
    return [float(x) for x in np.asarray(a).reshape(-1)]


_WORK = {}


def _render_job(job):
    name, split, seed, im_id = job
    c = _WORK
    mesh = M.load_mesh(name)
    s = render_sample(mesh, split, seed, im_id, c["K"], c["width"], c["height"], c["z_range"],
                      c["occluder_prob"], c["min_visib"])
    sdir = os.path.join(c["out"], split, "%06d" % mesh.obj_id)
    M.write_png(os.path.join(sdir, "rgb", "%06d.png" % im_id), s["rgb"])
    M.write_png(os.path.join(sdir, "depth", "%06d.png" % im_id), s["depth"])
    M.write_png(os.path.join(sdir, "mask", "%06d_000000.png" % im_id), s["mask"].astype(np.uint8) * 255)
    M.write_png(os.path.join(sdir, "mask_visib", "%06d_000000.png" % im_id),
                s["mask_visib"].astype(np.uint8) * 255)
    return (name, split, im_id, _flist(s["R"]), _flist(s["t"]), s["info"])


def generate(out, objects, n_train, n_test, seed, width=640, height=480, K=None, z_range=(350.0, 800.0),
             occluder_prob=0.5, min_visib=0.2, jobs=1, log=None):
    """Write the dataset; returns a summary dict."""
    import time
    K = np.array(camera_K(width, height) if K is None else K, np.float64)
    objects = list(dict.fromkeys(objects))
    mesh_list = [M.load_mesh(o) for o in objects]
    os.makedirs(out, exist_ok=True)
    M.write_models(out, mesh_list)
    _write(os.path.join(out, "camera.json"), json.dumps(
        {"cx": float(K[0, 2]), "cy": float(K[1, 2]), "depth_scale": 1.0, "fx": float(K[0, 0]),
         "fy": float(K[1, 1]), "height": int(height), "width": int(width)}, indent=2, sort_keys=True) + "\n")
    _write(os.path.join(out, "README.md"), "# Synthetic BOP dataset (checkerpose synth-bop)\n\n"
           "synthetic (checkerpose numpy rasteriser; pybullet duck/mug/lego, robosuite can), not comparable to "
           "LM / LM-O / YCB-V.\n"
           "seed %d, objects %s, %dx%d.\n\n```\n%s\n```\n" % (seed, ", ".join(
               "%s=%d" % (o, M.OBJECT_IDS[o]) for o in objects), width, height, __doc__.strip()))
    _WORK.clear()
    _WORK.update(K=K, width=int(width), height=int(height), z_range=tuple(z_range),
                 occluder_prob=float(occluder_prob), min_visib=float(min_visib), out=out)
    jobs_list = []
    for split, n in (("train", n_train), ("test", n_test)):
        for m in mesh_list:
            if n <= 0:
                continue
            sdir = os.path.join(out, split, "%06d" % m.obj_id)
            for sub in ("rgb", "depth", "mask", "mask_visib"):
                os.makedirs(os.path.join(sdir, sub), exist_ok=True)
            jobs_list += [(m.name, split, seed, i) for i in range(n)]
    t0 = time.time()
    if jobs > 1 and len(jobs_list) > 1:
        import multiprocessing as mp
        ctx = mp.get_context("fork")
        with ctx.Pool(jobs) as pool:
            results = pool.map(_render_job, jobs_list, chunksize=max(1, len(jobs_list) // (8 * jobs)))
    else:
        results = [_render_job(j) for j in jobs_list]
    elapsed = time.time() - t0
    by_scene = {}
    for name, split, im_id, R, t, info in results:
        by_scene.setdefault((split, M.OBJECT_IDS[name]), []).append((im_id, R, t, info))
    targets = []
    for (split, oid), rows in sorted(by_scene.items()):
        sdir = os.path.join(out, split, "%06d" % oid)
        cam, gt, gti = {}, {}, {}
        for im_id, R, t, info in sorted(rows, key=lambda r: r[0]):
            cam[str(im_id)] = {"cam_K": _flist(K), "depth_scale": 1.0}
            gt[str(im_id)] = [{"cam_R_m2c": R, "cam_t_m2c": t, "obj_id": oid}]
            gti[str(im_id)] = [info]
            if split == "test":
                targets.append({"im_id": im_id, "inst_count": 1, "obj_id": oid, "scene_id": oid})
        _write(os.path.join(sdir, "scene_camera.json"), _fmt_json_dict(cam))
        _write(os.path.join(sdir, "scene_gt.json"), _fmt_json_dict(gt))
        _write(os.path.join(sdir, "scene_gt_info.json"), _fmt_json_dict(gti))
    _write(os.path.join(out, "test_targets_bop19.json"),
           "[\n" + ",\n".join("  " + json.dumps(x, sort_keys=True) for x in targets) + "\n]\n")
    summary = {"images": len(results), "seconds": elapsed, "objects": {o: M.OBJECT_IDS[o] for o in objects}}
    if log is not None:
        log("synth-bop: %d images (%s) in %.1f s -> %s" % (
            len(results), ", ".join("%s=obj %d" % kv for kv in summary["objects"].items()), elapsed, out))
    return summary


# --------------------------------------------------------------------------------------------- CLI

def add_synth_bop_args(p):
    p.add_argument("--object", action="append", required=True, choices=sorted(M.OBJECT_IDS),
                   help="object to render (repeatable); ids: duck 1, mug 2, lego 3 (pybullet), can 4, can_plain 5 "
                        "(robosuite: %s)" % M.ROBOSUITE_PIP)
    p.add_argument("--n-train", type=int, default=0, help="train images per object")
    p.add_argument("--n-test", type=int, default=0, help="test images per object")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True, help="output dataset directory")
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=480)
    p.add_argument("--z-min", type=float, default=350.0, help="min camera distance Z (mm)")
    p.add_argument("--z-max", type=float, default=800.0, help="max camera distance Z (mm)")
    p.add_argument("--occluder-prob", type=float, default=0.5)
    p.add_argument("--min-visib", type=float, default=0.2, help="re-draw instances below this visib_fract")
    p.add_argument("--jobs", type=int, default=1, help="worker processes (output is identical)")
    return p


def run_synth_bop(args):
    import sys
    if args.n_train < 0 or args.n_test < 0 or args.width < 8 or args.height < 8 or args.jobs < 1:
        raise ValueError("bad sizes: n-train/n-test >= 0, width/height >= 8, jobs >= 1")
    if not (0 < args.z_min <= args.z_max):
        raise ValueError("need 0 < z-min <= z-max")
    generate(args.out, args.object, args.n_train, args.n_test, args.seed, args.width, args.height,
             z_range=(args.z_min, args.z_max), occluder_prob=args.occluder_prob, min_visib=args.min_visib,
             jobs=args.jobs, log=lambda s: print(s, file=sys.stderr))
    return 0
