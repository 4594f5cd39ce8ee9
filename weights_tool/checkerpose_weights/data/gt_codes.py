"""Ground-truth CheckerPose codes of a BOP split (`gt-codes`): oracle inputs for decoding + PnP tests.

For every GT instance with visib_fract > 0.1 (the official test-instance rule) of a BOP split:

* the object's 3D keypoints: the first ``--n-keypoints`` FPS points of ``models/obj_XXXXXX.ply``
  (convert/fps.py, the official sampling, seeded from the bbox centre);
* their exact projections uv = K·(R·X + t) (pixels, centres at integers);
* the crop box B from the GT ``bbox_obj`` through the official padding (1.5) / square / truncation
  rule, replicating ``ckp_crop_from_bbox`` (lib/crop.c) operation by operation, with Python's
  ``int()`` (truncation toward zero) where the reference uses it: B = [x1, y1, x2 − x1, y2 − y1];
* the GT cell ids, as the official training encoding: x_id = int((u − B_x) / (B_w / G)),
  y_id = int((v − B_y) / (B_h / G)) with G = 2**code_bits (64);
* the roi bit: 1 iff the projection lies inside the crop, 0 <= (u − B_x)/(B_w/G) < G and the
  same for y (the test is on the real value, so that int()'s truncation toward zero cannot put a
  point just left/above of the crop into cell 0). Occlusion is NOT used (no mask_visib look-up):
  the CheckerPose roi bit says "inside the RoI", and an occluded keypoint still has a well
  defined projection. Ids of roi-0 keypoints are clamped to [0, G) so that every id is valid.

Output: one little-endian binary file (all offsets implicit, sizes explicit):

    magic      8 bytes  b"CKPGTC1\\0"
    u32        version (1)
    u32        n_keypoints N
    u32        code_bits (6)
    u32        n_objects
    u32        n_instances
    per object:
      i32      obj_id
      f64      diameter_mm (models_info.json)
      u32      n_sym_discrete;  f64[16 · n]   (4×4 row-major, mm)
      u32      n_sym_continuous; f64[6 · n]   (axis xyz, offset xyz)
      u32      path length L; L bytes         absolute path of models/obj_XXXXXX.ply (UTF-8, no NUL)
      f64[N·3] keypoints, mm, model frame, FPS order
    per instance:
      i32      scene_id, im_id, gt_index (index in scene_gt.json's list), obj_id
      f64[9]   K (row-major)     f64[9] R (row-major, model -> camera)     f64[3] t (mm)
      f64      visib_fract
      i32[4]   B = x, y, w, h (the final crop box, pixels)
      f64[N·2] exact projections uv (px)
      i32[N]   x_id      i32[N] y_id      u8[N] roi

tests/geometry/test_gt_codes.cpp reads it.
"""

import json
import os
import struct

import numpy as np

from ..convert.fps import farthest_point_sampling
from ..convert.ply import read_ply_vertices

__all__ = ["crop_box", "gt_ids", "write_gt_codes", "add_gt_codes_args", "run_gt_codes"]

MAGIC = b"CKPGTC1\0"
VERSION = 1


def crop_box(bbox, padding_ratio=1.5):
    """B = [x1, y1, w, h] of ckp_crop_from_bbox(bbox) (bbox already int()-truncated, as the
    official detection reader and BOP's integer bbox_obj are)."""
    x, y, w, h = (float(int(v)) for v in bbox)
    if w <= 0 or h <= 0:
        raise ValueError("bbox %r has no area" % (bbox,))
    x1, x2 = x, x + w
    y1, y2 = y, y + h
    cx, cy = (x1 + x2) / 2.0, (y1 + y2) / 2.0
    pw = int(padding_ratio * w)
    ph = int(padding_ratio * h)
    px = int(cx - pw / 2.0)
    py = int(cy - ph / 2.0)
    bx1, bx2, by1, by2 = float(px), float(px) + pw, float(py), float(py) + ph
    ccx, ccy = (bx1 + bx2) / 2.0, (by1 + by2) / 2.0
    if ph > pw:
        bx1, bx2 = ccx - ph / 2.0, ccx + ph / 2.0
    else:
        by1, by2 = ccy - pw / 2.0, ccy + pw / 2.0
    c = [int(bx1), int(by1), int(bx2), int(by2)]
    return [c[0], c[1], c[2] - c[0], c[3] - c[1]]


def gt_ids(uv, B, code_bits=6):
    """(x_id, y_id, roi) of projections uv (N×2) in crop box B (official training encoding)."""
    G = 1 << code_bits
    fx = (uv[:, 0] - B[0]) / (B[2] / G)
    fy = (uv[:, 1] - B[1]) / (B[3] / G)
    roi = (fx >= 0) & (fx < G) & (fy >= 0) & (fy < G) & np.isfinite(fx) & np.isfinite(fy)
    fx = np.where(np.isfinite(fx), fx, 0.0)
    fy = np.where(np.isfinite(fy), fy, 0.0)
    xid = np.clip(np.trunc(fx), 0, G - 1).astype(np.int32)  # int(): truncation toward zero
    yid = np.clip(np.trunc(fy), 0, G - 1).astype(np.int32)
    return xid, yid, roi.astype(np.uint8)


def load_json(path):
    with open(path, "r", encoding="utf-8") as fh:
        return json.load(fh)


def iter_split_images(dataset, split):
    """Yield (scene_dir, scene_id, im_id, K 3x3, [(gt_index, scene_gt entry, scene_gt_info entry)])
    for every image of a BOP split, scenes and images in numeric order."""
    sdir = os.path.join(dataset, split)
    if not os.path.isdir(sdir):
        raise ValueError("no split directory %s" % sdir)
    for sc in sorted((d for d in os.listdir(sdir) if d.isdigit()), key=int):
        d = os.path.join(sdir, sc)
        cam = load_json(os.path.join(d, "scene_camera.json"))
        gt = load_json(os.path.join(d, "scene_gt.json"))
        gti = load_json(os.path.join(d, "scene_gt_info.json"))
        for im in sorted(gt, key=int):
            K = np.array(cam[im]["cam_K"], np.float64).reshape(3, 3)
            yield d, int(sc), int(im), K, list(zip(range(len(gt[im])), gt[im], gti[im]))


def read_models_info(dataset):
    for p in (os.path.join(dataset, "models", "models_info.json"), os.path.join(dataset, "models_info.json")):
        if os.path.isfile(p):
            return load_json(p)
    raise ValueError("no models_info.json in %s or %s/models" % (dataset, dataset))


def write_gt_codes(dataset, split, out, n_keypoints=512, code_bits=6, min_visib=0.1, log=None):
    info = read_models_info(dataset)
    instances = []  # (scene, im, gi, obj, K, R, t, visib)
    for _, sc, im, K, entries in iter_split_images(dataset, split):
        for gi, g, gin in entries:
            if float(gin.get("visib_fract", 1.0)) <= min_visib:
                continue
            R = np.array(g["cam_R_m2c"], np.float64).reshape(3, 3)
            t = np.array(g["cam_t_m2c"], np.float64).reshape(3)
            instances.append((sc, im, gi, int(g["obj_id"]), K, R, t,
                              float(gin.get("visib_fract", 1.0)), gin["bbox_obj"]))
    obj_ids = sorted({i[3] for i in instances})
    kps, objs = {}, []
    for oid in obj_ids:
        ply = os.path.abspath(os.path.join(dataset, "models", "obj_%06d.ply" % oid))
        verts = read_ply_vertices(ply)
        if len(verts) < n_keypoints:
            raise ValueError("%s has %d vertices < %d keypoints" % (ply, len(verts), n_keypoints))
        ids, _ = farthest_point_sampling(verts, n_keypoints)
        kps[oid] = np.ascontiguousarray(verts[ids[:n_keypoints]], np.float64)
        mi = info.get(str(oid), {})
        disc = np.array(mi.get("symmetries_discrete", []), np.float64).reshape(-1, 16)
        cont = mi.get("symmetries_continuous", [])
        cont = np.array([list(c["axis"]) + list(c.get("offset", [0, 0, 0])) for c in cont], np.float64).reshape(-1, 6)
        objs.append((oid, float(mi.get("diameter", 0.0)), disc, cont, ply))
    n_roi = 0
    with open(out, "wb") as fh:
        fh.write(MAGIC + struct.pack("<5I", VERSION, n_keypoints, code_bits, len(objs), len(instances)))
        for oid, diam, disc, cont, ply in objs:
            p = ply.encode("utf-8")
            fh.write(struct.pack("<id", oid, diam))
            fh.write(struct.pack("<I", len(disc)) + disc.astype("<f8").tobytes())
            fh.write(struct.pack("<I", len(cont)) + cont.astype("<f8").tobytes())
            fh.write(struct.pack("<I", len(p)) + p)
            fh.write(kps[oid].astype("<f8").tobytes())
        for sc, im, gi, oid, K, R, t, vis, bbox in instances:
            X = kps[oid]
            Xc = X @ R.T + t
            uvw = Xc @ K.T
            with np.errstate(divide="ignore", invalid="ignore"):
                uv = uvw[:, :2] / uvw[:, 2:3]
            B = crop_box(bbox)
            xid, yid, roi = gt_ids(uv, B, code_bits)
            n_roi += int(roi.sum())
            fh.write(struct.pack("<4i", sc, im, gi, oid))
            fh.write(K.astype("<f8").tobytes() + R.astype("<f8").tobytes() + t.astype("<f8").tobytes())
            fh.write(struct.pack("<d4i", vis, *B))
            fh.write(uv.astype("<f8").tobytes() + xid.astype("<i4").tobytes() + yid.astype("<i4").tobytes()
                     + roi.astype("u1").tobytes())
    if log:
        log("gt-codes: %d instances of %d object(s), %d keypoints, %.1f %% in the RoI -> %s" % (
            len(instances), len(objs), n_keypoints, 100.0 * n_roi / max(1, len(instances) * n_keypoints), out))
    return len(instances)


def add_gt_codes_args(p):
    p.add_argument("--dataset", required=True, help="BOP dataset root (models/, SPLIT/SCENE/...)")
    p.add_argument("--split", default="test")
    p.add_argument("--keypoints-from-ply", action="store_true", default=True,
                   help="FPS keypoints of models/obj_XXXXXX.ply (the only source; the default)")
    p.add_argument("--n-keypoints", type=int, default=512)
    p.add_argument("--code-bits", type=int, default=6)
    p.add_argument("--min-visib", type=float, default=0.1, help="keep instances with visib_fract > this")
    p.add_argument("--out", required=True, help="output .bin")
    return p


def run_gt_codes(args):
    import sys
    if not (1 <= args.n_keypoints <= 1 << 20) or not (1 <= args.code_bits <= 16):
        raise ValueError("--n-keypoints must be in [1, 2^20] and --code-bits in [1, 16]")
    write_gt_codes(args.dataset, args.split, args.out, args.n_keypoints, args.code_bits, args.min_visib,
                   log=lambda s: print(s, file=sys.stderr))
    return 0
