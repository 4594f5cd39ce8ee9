"""synth-bop: PNG codec, meshes / BOP model files, rasteriser pixel convention, and the written dataset."""
import filecmp
import importlib.util
import json
import os

import numpy as np
import pytest

pytest.importorskip("pybullet_data")

from checkerpose_weights.data import meshes as M  # noqa: E402
from checkerpose_weights.data import synth as S  # noqa: E402
from checkerpose_weights.__main__ import main  # noqa: E402
from checkerpose_weights.convert.ply import read_ply, read_ply_vertices  # noqa: E402

W, H = 160, 120
DIAMETERS = {"duck": 96.5, "mug": 137.7, "lego": 48.8, "can": 92.6, "can_plain": 92.6}  # doc/data.md §1
NAMES = {v: k for k, v in M.OBJECT_IDS.items()}


def _need_robosuite():
    """The can meshes come from the robosuite wheel (found, never imported: importing it needs MuJoCo)."""
    if importlib.util.find_spec("robosuite") is None:
        pytest.skip("robosuite is not installed (%s)" % M.ROBOSUITE_PIP)


# ------------------------------------------------------------------------------------------- PNG

def _paeth(a, b, c):
    p = a + b - c
    pa, pb, pc = np.abs(p - a), np.abs(p - b), np.abs(p - c)
    return np.where((pa <= pb) & (pa <= pc), a, np.where(pb <= pc, b, c))


def _encode_filtered(img, kinds):
    """An independent PNG encoder that uses the given filter type per row (vectorised)."""
    import struct
    import zlib
    h, w, ch = img.shape
    x = img.reshape(h, w * ch).astype(np.int64)
    rows = []
    for y in range(h):
        cur = x[y]
        prev = x[y - 1] if y else np.zeros_like(cur)
        left = np.concatenate([np.zeros(ch, np.int64), cur[:-ch]])
        upleft = np.concatenate([np.zeros(ch, np.int64), prev[:-ch]])
        k = kinds[y % len(kinds)]
        pred = [0, left, prev, (left + prev) // 2, _paeth(left, prev, upleft)][k]
        rows.append(bytes([k]) + ((cur - pred) & 0xFF).astype(np.uint8).tobytes())
    chunk = lambda t, d: struct.pack(">I", len(d)) + t + d + struct.pack(">I", zlib.crc32(t + d))
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, {1: 0, 3: 2, 4: 6}[ch], 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(b"".join(rows))) + chunk(b"IEND", b""))


def test_png_decoder_all_filters_and_writer_roundtrip():
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (13, 17, 3)).astype(np.uint8)
    img[5:9] = 250  # some flat rows
    dec = M.png_decode(_encode_filtered(img, [0, 1, 2, 3, 4, 4, 3, 1]))
    np.testing.assert_array_equal(dec, img)
    np.testing.assert_array_equal(M.png_decode(M.png_encode(img)), img)
    g = rng.integers(0, 256, (7, 9)).astype(np.uint8)
    np.testing.assert_array_equal(M.png_decode(M.png_encode(g))[..., 0], g)
    d = rng.integers(0, 65536, (5, 11)).astype(np.uint16)
    np.testing.assert_array_equal(M.png_decode(M.png_encode(d)), d)


# ------------------------------------------------------------------------------------------- meshes / models

def test_meshes_load_from_wheel():
    duck = M.load_mesh("duck")
    assert duck.obj_id == 1 and duck.textured and duck.texture.shape == (512, 512, 3)
    assert len(duck.faces) == 4212 and len(duck.verts) == 2277  # trimesh-style seam split
    assert M.load_mesh("mug").obj_id == 2 and not M.load_mesh("mug").textured
    assert M.load_mesh("lego").obj_id == 3
    for m in (duck, M.load_mesh("mug"), M.load_mesh("lego")):
        np.testing.assert_allclose((m.verts.min(0) + m.verts.max(0)) / 2, 0, atol=1e-9)  # bbox centre
        np.testing.assert_allclose(np.linalg.norm(m.normals, axis=1), 1, atol=1e-9)
    # the duck body is yellow in its texture
    assert duck.colors[:, 0].mean() > 180 and duck.colors[:, 2].mean() < 100


def test_ply_and_models_info_roundtrip(tmp_path):
    names = ["duck", "mug", "lego"]
    info = M.write_models(str(tmp_path), [M.load_mesh(n) for n in names])
    on_disk = json.loads((tmp_path / "models_info.json").read_text())
    assert on_disk == json.loads((tmp_path / "models" / "models_info.json").read_text())
    assert set(on_disk) == {"1", "2", "3"}
    for n in names:
        m = M.load_mesh(n)
        e = on_disk[str(m.obj_id)]
        assert e == info[str(m.obj_id)]
        path = str(tmp_path / "models" / ("obj_%06d.ply" % m.obj_id))
        v, f = read_ply(path)
        xyz = np.stack([v["x"], v["y"], v["z"]], 1).astype(np.float64)
        np.testing.assert_array_equal(xyz, m.verts.astype(np.float32))
        np.testing.assert_array_equal(f, m.faces)
        np.testing.assert_array_equal(read_ply_vertices(path), m.verts.astype(np.float32))  # project reader
        assert ("red" in v) == m.textured
        d = M.diameter(xyz)
        assert abs(d - DIAMETERS[n]) < 0.5 and abs(e["diameter"] - d) < 1e-3
        for i, k in enumerate("xyz"):
            assert abs(e["min_" + k] - xyz[:, i].min()) < 1e-3
            assert abs(e["size_" + k] - np.ptp(xyz[:, i])) < 1e-3
    assert "symmetries_discrete" not in on_disk["1"] and "symmetries_discrete" not in on_disk["2"]
    syms = on_disk["3"]["symmetries_discrete"]
    assert len(syms) == 3
    lego = M.load_mesh("lego").verts
    for T, deg in zip(syms, (90, 180, 270)):
        T = np.array(T).reshape(4, 4)
        np.testing.assert_allclose(T[:3, :3], M.rot_about(1, deg), atol=1e-12)
        np.testing.assert_array_equal(T[3], [0, 0, 0, 1])
        moved = lego @ T[:3, :3].T + T[:3, 3]
        nn = np.sqrt(((moved[:, None] - lego[None]) ** 2).sum(-1)).min(1)
        assert np.median(nn) < 0.5  # the symmetry maps the brick onto itself


# ------------------------------------------------------------------------------------------- rasteriser

def test_pixel_centres_at_integers_exact_square():
    K = np.array([[500.0, 0, 40.0], [0, 480.0, 30.0], [0, 0, 1]])
    Z = 1000.0
    u0, u1, v0, v1 = 10.3, 20.3, 5.7, 15.2  # covers pixel centres x = 11..20, y = 6..15
    corners = [(u0, v0), (u1, v0), (u1, v1), (u0, v1)]
    V = np.array([[(u - 40.0) * Z / 500.0, (v - 30.0) * Z / 480.0, Z] for u, v in corners])
    pix, z, face, bary = S.rasterize(V, np.array([[0, 1, 2], [0, 2, 3]]), K, 64, 48)
    m = np.zeros(64 * 48, bool)
    m[pix] = True
    expect = np.zeros((48, 64), bool)
    expect[6:16, 11:21] = True
    np.testing.assert_array_equal(m.reshape(48, 64), expect)
    np.testing.assert_allclose(z, Z, rtol=1e-12)
    np.testing.assert_allclose(bary.sum(1), 1, atol=1e-12)
    # a shifted window sees the same pixels
    pix2, _, _, _ = S.rasterize(V, np.array([[0, 1, 2], [0, 2, 3]]), K, 30, 20, x0=5, y0=3)
    assert len(pix2) == 100
    assert set(zip(pix2 // 30 + 3, pix2 % 30 + 5)) == {(y, x) for y in range(6, 16) for x in range(11, 21)}


class _BoxModel:
    """A centrally symmetric model (a 50 mm box): its far-away silhouette is centred on the projected origin."""

    def __init__(self):
        self.verts, self.faces, _ = S._box(None, (50.0, 40.0, 30.0))


def test_far_object_mask_centroid_is_projected_centre():
    box = _BoxModel()
    rng = np.random.default_rng(3)
    errs = []
    for i in range(16):
        R = S.random_rotation(rng)
        K = S.K_LINEMOD.copy()
        K[0, 2], K[1, 2] = 80 + rng.uniform(-1, 1), 60 + rng.uniform(-1, 1)  # sub-pixel positions
        t = np.array([rng.uniform(-20, 20), rng.uniform(-20, 20), 3000.0])  # ~8 px across
        _d, mask = S.render_depth_mask(box, R, t, K, W, H)
        ys, xs = np.nonzero(mask)
        u, v = S.project(t[None], K)
        errs.append((xs.mean() - u[0], ys.mean() - v[0]))
    errs = np.array(errs)
    assert np.abs(errs).max() < 0.5, errs
    assert np.abs(errs.mean(0)).max() < 0.1, errs.mean(0)  # a half-pixel convention error would show here


def test_projected_vertices_on_full_size_mask():
    mesh = M.load_mesh("duck")
    K = S.camera_K(640, 480)
    R = S.look_at_rotation(mesh.up_axis, 0.7, 0.5, 0.2)
    t = np.array([10.0, -5.0, 400.0])
    depth, mask = S.render_depth_mask(mesh, R, t, K, 640, 480)
    u, v = S.project(S.transform(R, t, mesh.verts), K)
    on = mask[np.round(v).astype(int), np.round(u).astype(int)]
    assert on.mean() > 0.93, on.mean()
    ys, xs = np.nonzero(mask)
    assert abs(depth[ys, xs].min() - (S.transform(R, t, mesh.verts)[:, 2].min())) < 1.0


# ------------------------------------------------------------------------------------------- dataset

def _gen(out, seed=5, jobs=1, objects=("duck", "lego")):
    argv = ["synth-bop"]
    for o in objects:
        argv += ["--object", o]
    argv += ["--n-train", "2", "--n-test", "3", "--seed", str(seed), "--out", str(out), "--width", str(W),
             "--height", str(H), "--jobs", str(jobs)]
    assert main(argv) == 0


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth") / "ds"
    _gen(out)
    return out


def _load(path):
    with open(path) as f:
        return json.load(f)


def _instances(root, oids=(1, 3)):
    for split in ("train", "test"):
        for oid in oids:
            sdir = os.path.join(str(root), split, "%06d" % oid)
            cam, gt, gti = (_load(os.path.join(sdir, n)) for n in
                            ("scene_camera.json", "scene_gt.json", "scene_gt_info.json"))
            assert sorted(cam, key=int) == sorted(gt, key=int) == sorted(gti, key=int)
            for k in sorted(gt, key=int):
                i = int(k)
                yield dict(split=split, oid=oid, im=i, K=np.array(cam[k]["cam_K"]).reshape(3, 3),
                           depth_scale=cam[k]["depth_scale"], gt=gt[k][0], info=gti[k][0],
                           rgb=M.read_png(os.path.join(sdir, "rgb", "%06d.png" % i)),
                           depth=M.read_png(os.path.join(sdir, "depth", "%06d.png" % i)),
                           mask=M.read_png(os.path.join(sdir, "mask", "%06d_000000.png" % i))[..., 0] > 0,
                           visib=M.read_png(os.path.join(sdir, "mask_visib", "%06d_000000.png" % i))[..., 0] > 0)


def test_layout_and_targets(dataset):
    for rel in ("models/obj_000001.ply", "models/obj_000003.ply", "models_info.json", "camera.json",
                "README.md", "test_targets_bop19.json"):
        assert (dataset / rel).is_file(), rel
    assert not (dataset / "models" / "obj_000002.ply").exists()
    targets = _load(dataset / "test_targets_bop19.json")
    assert targets == [{"im_id": i, "inst_count": 1, "obj_id": o, "scene_id": o} for o in (1, 3) for i in range(3)]
    cam = _load(dataset / "camera.json")
    assert (cam["width"], cam["height"], cam["depth_scale"]) == (W, H, 1.0)
    insts = list(_instances(dataset))
    assert len(insts) == 2 * (2 + 3)
    for x in insts:
        np.testing.assert_allclose(x["K"], S.camera_K(W, H))
        assert x["depth_scale"] == 1.0 and x["gt"]["obj_id"] == x["oid"]
        assert x["rgb"].shape == (H, W, 3) and x["depth"].dtype == np.uint16 and x["depth"].shape == (H, W)


def _check_rotation_and_projection_on_mask(x):
    R = np.array(x["gt"]["cam_R_m2c"]).reshape(3, 3)
    t = np.array(x["gt"]["cam_t_m2c"])
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert abs(np.linalg.det(R) - 1) < 1e-12
    mesh = M.load_mesh(NAMES[x["oid"]])
    u, v = S.project(S.transform(R, t, mesh.verts), x["K"])
    ui, vi = np.round(u).astype(int), np.round(v).astype(int)
    inside = (ui >= 0) & (vi >= 0) & (ui < W) & (vi < H)
    assert inside.mean() > 0.95
    on = x["mask"][vi[inside], ui[inside]]
    assert on.mean() > 0.7, on.mean()  # tiny images: many vertices lie on the silhouette
    # every vertex is within 1 px of the mask
    m = x["mask"]
    dil = m.copy()
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            dil |= np.roll(np.roll(m, dy, 0), dx, 1)
    assert dil[vi[inside], ui[inside]].all()


def test_rotation_orthonormal_and_projection_on_mask(dataset):
    for x in _instances(dataset):
        _check_rotation_and_projection_on_mask(x)


def _ray_depth(mesh, R, t, K, u, v):
    """Camera Z of the nearest hit of the ray through pixel (u, v) (Moeller-Trumbore, all faces)."""
    Vc = S.transform(R, t, mesh.verts)
    d = np.linalg.solve(K, np.array([u, v, 1.0]))
    a, b, c = Vc[mesh.faces[:, 0]], Vc[mesh.faces[:, 1]], Vc[mesh.faces[:, 2]]
    e1, e2 = b - a, c - a
    p = np.cross(d[None], e2)
    det = (e1 * p).sum(1)
    ok = np.abs(det) > 1e-12
    inv = np.where(ok, 1 / np.where(ok, det, 1), 0)
    s = -a
    uu = (s * p).sum(1) * inv
    q = np.cross(s, e1)
    vv = (q * d[None]).sum(1) * inv
    tt = (e2 * q).sum(1) * inv
    hit = ok & (uu >= 0) & (vv >= 0) & (uu + vv <= 1) & (tt > 0)
    return float((tt[hit] * d[2]).min()) if hit.any() else None


def _check_depth(x, rng):
    mesh = M.load_mesh(NAMES[x["oid"]])
    R = np.array(x["gt"]["cam_R_m2c"]).reshape(3, 3)
    t = np.array(x["gt"]["cam_t_m2c"])
    depth = x["depth"].astype(np.float64) * x["depth_scale"]
    vis = x["visib"]
    assert (depth[vis] > 0).all() and (depth[~x["mask"] & (depth > 0)] > 0).all()
    half_diag = np.linalg.norm(np.ptp(mesh.verts, 0)) / 2
    assert (np.abs(depth[vis] - t[2]) <= half_diag + 1).all()
    ys, xs = np.nonzero(x["mask"])
    cy, cx = int(round(ys.mean())), int(round(xs.mean()))
    if vis[cy, cx]:
        assert abs(depth[cy, cx] - t[2]) <= mesh.diameter() / 2
    vy, vx = np.nonzero(vis)
    for j in rng.choice(len(vy), size=min(8, len(vy)), replace=False):
        z = _ray_depth(mesh, R, t, x["K"], vx[j], vy[j])
        assert z is not None and abs(depth[vy[j], vx[j]] - z) <= 0.5 + 1e-6


def test_depth_matches_ray_cast_and_object_distance(dataset):
    rng = np.random.default_rng(1)
    for x in _instances(dataset):
        _check_depth(x, rng)


def _check_gt_info(x):
    info, m, vis = x["info"], x["mask"], x["visib"]
    assert not (vis & ~m).any()
    assert info["px_count_all"] == m.sum() and info["px_count_visib"] == vis.sum()
    assert info["visib_fract"] == pytest.approx(vis.sum() / m.sum(), abs=1e-12)
    assert info["visib_fract"] >= 0.2
    assert info["bbox_visib"] == S.bbox_of_mask(vis)
    ys, xs = np.nonzero(m)
    truncated = xs.min() == 0 or ys.min() == 0 or xs.max() == W - 1 or ys.max() == H - 1
    if not truncated:
        assert info["bbox_obj"] == S.bbox_of_mask(m)
    # the rgb differs from the background where the object is visible, i.e. it was drawn
    assert x["rgb"][vis].std() > 0


def test_gt_info_consistent_with_masks(dataset):
    for x in _instances(dataset):
        _check_gt_info(x)


def test_train_and_test_backgrounds_differ(dataset):
    insts = {(x["split"], x["oid"], x["im"]): x for x in _instances(dataset)}
    a, b = insts[("train", 1, 0)], insts[("test", 1, 0)]
    bg = (a["depth"] == 0) & (b["depth"] == 0)
    assert bg.mean() > 0.3
    assert np.abs(a["rgb"][bg].astype(int) - b["rgb"][bg].astype(int)).mean() > 5
    # the generator families are disjoint, and so are the seed streams
    assert not set(S.BACKGROUNDS["train"]) & set(S.BACKGROUNDS["test"])
    r1 = S.image_rng(5, "train", 1, 0, 1).uniform(size=4)
    r2 = S.image_rng(5, "test", 1, 0, 1).uniform(size=4)
    assert not np.allclose(r1, r2)


def test_deterministic_and_jobs_independent(dataset, tmp_path):
    _gen(tmp_path / "again", jobs=2)
    cmp = filecmp.dircmp(str(dataset), str(tmp_path / "again"))

    def same(c):
        assert not c.left_only and not c.right_only and not c.diff_files and not c.funny_files, c.report()
        for name in c.common_files:
            assert filecmp.cmp(os.path.join(c.left, name), os.path.join(c.right, name), shallow=False)
        for sub in c.subdirs.values():
            same(sub)
    same(cmp)
    _gen(tmp_path / "other", seed=6, objects=("duck",))
    a = (dataset / "test" / "000001" / "scene_gt.json").read_bytes()
    b = (tmp_path / "other" / "test" / "000001" / "scene_gt.json").read_bytes()
    assert a != b


def test_cli_rejects_bad_arguments(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        main(["synth-bop", "--object", "teapot", "--out", str(tmp_path)])
    assert e.value.code == 2
    assert main(["synth-bop", "--object", "duck", "--n-test", "-1", "--out", str(tmp_path)]) == 1


def test_bbox_obj_of_truncated_object_uses_unclipped_canvas():
    mesh = M.load_mesh("duck")
    K = S.camera_K(W, H)
    R = S.look_at_rotation(mesh.up_axis, 1.0, 0.3, 0.0)
    t = np.array([-K[0, 2] * 600 / K[0, 0], 0.0, 600.0])  # centre on the left image edge
    Vc = S.transform(R, t, mesh.verts)
    box = S.coverage_bbox(Vc, mesh.faces, K, W, H)
    Kb = K.copy()
    Kb[0, 2] += 100
    Kb[1, 2] += 100
    _d, big = S.render_depth_mask(mesh, R, t, Kb, W + 200, H + 200)  # enlarged canvas
    bb = S.bbox_of_mask(big)
    assert box == [bb[0] - 100, bb[1] - 100, bb[2], bb[3]] and box[0] < 0
    _d, small = S.render_depth_mask(mesh, R, t, K, W, H)
    np.testing.assert_array_equal(small, big[100:100 + H, 100:100 + W])


# ------------------------------------------------------------------------------------------- can (robosuite)

def test_can_missing_robosuite_is_a_clear_error(monkeypatch, capsys, tmp_path):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda n, *a: None if n == "robosuite" else real(n, *a))
    monkeypatch.setattr(M, "_CACHE", {})
    with pytest.raises(M.MeshError, match="pip install --no-deps robosuite==1.5.2"):
        M.load_mesh("can")
    assert main(["synth-bop", "--object", "can_plain", "--n-test", "1", "--out", str(tmp_path / "x")]) == 1
    assert "pip install --no-deps robosuite==1.5.2" in capsys.readouterr().err


def test_can_ply_in_mm_and_models_info(tmp_path):
    _need_robosuite()
    can, plain = M.load_mesh("can"), M.load_mesh("can_plain")
    assert (can.obj_id, plain.obj_id) == (4, 5)
    assert can.textured and can.texture.shape == (542, 1200, 3) and not plain.textured
    assert len(can.faces) == len(plain.faces) == 956
    np.testing.assert_array_equal(np.unique(can.verts, axis=0), np.unique(plain.verts, axis=0))  # same geometry
    info = M.write_models(str(tmp_path), [plain, can])
    on_disk = json.loads((tmp_path / "models" / "models_info.json").read_text())
    assert on_disk == info and set(on_disk) == {"4", "5"}
    for m in (can, plain):
        path = str(tmp_path / "models" / ("obj_%06d.ply" % m.obj_id))
        v, f = read_ply(path)
        xyz = np.stack([v["x"], v["y"], v["z"]], 1).astype(np.float64)
        np.testing.assert_array_equal(xyz, m.verts.astype(np.float32))
        np.testing.assert_array_equal(f, m.faces)
        assert ("red" in v) == m.textured
        # metres -> mm, origin at the bbox centre: 50 x 50 x 80 mm, diameter 92.6 mm (doc/data.md §1)
        np.testing.assert_allclose(np.ptp(xyz, 0), [50.0, 50.0, 80.0], atol=0.05)
        np.testing.assert_allclose((xyz.min(0) + xyz.max(0)) / 2, 0, atol=1e-3)
        d = M.diameter(xyz)
        assert abs(d - DIAMETERS[m.name]) < 0.1 and abs(on_disk[str(m.obj_id)]["diameter"] - d) < 1e-3
        e = on_disk[str(m.obj_id)]
        for i, k in enumerate("xyz"):
            assert abs(e["min_" + k] - xyz[:, i].min()) < 1e-3 and abs(e["size_" + k] - np.ptp(xyz[:, i])) < 1e-3
        assert "symmetries_discrete" not in e
    assert "symmetries_continuous" not in on_disk["4"]  # the texture breaks the symmetry
    assert on_disk["5"]["symmetries_continuous"] == [{"axis": [0, 0, 1], "offset": [0, 0, 0]}]
    # the texture at the vertices' UVs is on the can's PLY (its vertices are on rings at the red rims)
    v, _ = read_ply(str(tmp_path / "models" / "obj_000004.ply"))
    rgb = np.stack([v["red"], v["green"], v["blue"]], 1).astype(int)
    np.testing.assert_array_equal(rgb, can.colors)
    assert (rgb[:, 0] - rgb[:, 1] > 100).all()


def _iou(a, b):
    return (a & b).sum() / (a | b).sum()


def test_can_plain_symmetry_about_z_and_texture_breaks_it():
    """Rotating the model about its z axis leaves the plain can's silhouette and depth unchanged (so the
    continuous symmetry in models_info is right, axis through the origin), not the textured can's colours."""
    _need_robosuite()
    can, plain = M.load_mesh("can"), M.load_mesh("can_plain")
    K = S.camera_K(640, 480)
    R = S.look_at_rotation(plain.up_axis, 0.4, 0.6, 0.3)
    t = np.array([15.0, -10.0, 450.0])
    light = {"dir": np.array([0.3, -0.2, -0.93]), "ambient": 0.35, "diffuse": 0.65, "color": np.ones(3)}
    d0, m0 = S.render_depth_mask(plain, R, t, K, 640, 480)
    vc0 = S.transform(R, t, can.verts)
    f0 = S.rasterize(vc0, can.faces, K, 640, 480)
    c0 = S.shade(can, R, f0, light)
    for deg in (37.0, 151.0, 263.0):
        Rs = R @ M.rot_about(2, deg)
        d1, m1 = S.render_depth_mask(plain, Rs, t, K, 640, 480)
        assert _iou(m0, m1) > 0.985  # symmetric: >= 0.99; the axis moved 1.5 mm off the origin: 0.967
        both = m0 & m1
        assert np.median(np.abs(d0[both] - d1[both])) < 0.5
        f1 = S.rasterize(S.transform(Rs, t, can.verts), can.faces, K, 640, 480)
        common, i0, i1 = np.intersect1d(f0[0], f1[0], return_indices=True)
        c1 = S.shade(can, Rs, f1, light)
        assert np.abs(c0[i0] - c1[i1]).mean() > 20  # the print moved: not a symmetry of the textured can
    # a tilt about x is not a symmetry even of the plain can
    _d, mt = S.render_depth_mask(plain, R @ M.rot_about(0, 30.0), t, K, 640, 480)
    assert _iou(m0, mt) < 0.9


def test_can_render_deterministic_and_texture_sampled():
    _need_robosuite()
    can, plain = M.load_mesh("can"), M.load_mesh("can_plain")
    K = S.camera_K(W, H)
    a = S.render_sample(can, "test", 7, 0, K, W, H)
    M._CACHE.clear()  # a fresh load gives the same mesh and image
    b = S.render_sample(M.load_mesh("can"), "test", 7, 0, K, W, H)
    for k in ("rgb", "depth", "mask", "mask_visib", "R", "t"):
        np.testing.assert_array_equal(a[k], b[k])
    assert a["info"] == b["info"]
    c = S.render_sample(can, "test", 8, 0, K, W, H)
    assert not np.array_equal(a["rgb"], c["rgb"])
    # the texture is sampled: close up, the can's colours vary in hue (red print, white text), while the
    # plain can at the same pose and light only varies in brightness (Lambert x a grey albedo)
    K = S.camera_K(640, 480)
    R = S.look_at_rotation(can.up_axis, 2.0, 0.3, 0.1)
    t = np.array([0.0, 0.0, 300.0])
    light = {"dir": np.array([0.0, 0.0, -1.0]), "ambient": 0.4, "diffuse": 0.6, "color": np.ones(3)}
    chroma = {}
    for m in (can, plain):
        frag = S.rasterize(S.transform(R, t, m.verts), m.faces, K, 640, 480)
        col = S.shade(m, R, frag, light)
        chroma[m.name] = col / col.sum(1, keepdims=True)
        assert len(frag[0]) > 5000
    assert chroma["can_plain"].std(0).max() < 1e-9
    assert chroma["can"].std(0).max() > 0.05
    assert (chroma["can"][:, 0] > 0.6).mean() > 0.2 and (np.abs(chroma["can"] - 1 / 3).max(1) < 0.05).mean() > 0.02


def test_can_projected_vertices_on_full_size_mask():
    _need_robosuite()
    mesh = M.load_mesh("can")
    K = S.camera_K(640, 480)
    R = S.look_at_rotation(mesh.up_axis, 0.7, 0.5, 0.2)
    t = np.array([10.0, -5.0, 400.0])
    depth, mask = S.render_depth_mask(mesh, R, t, K, 640, 480)
    vc = S.transform(R, t, mesh.verts)
    u, v = S.project(vc, K)
    on = mask[np.round(v).astype(int), np.round(u).astype(int)]
    assert on.mean() > 0.93, on.mean()
    ys, xs = np.nonzero(mask)
    assert abs(depth[ys, xs].min() - vc[:, 2].min()) < 1.0
    # the silhouette of the convex-ish can: every mask pixel lies within the projected vertices' hull box
    assert xs.min() >= np.floor(u.min()) and xs.max() <= np.ceil(u.max())
    assert ys.min() >= np.floor(v.min()) and ys.max() <= np.ceil(v.max())


@pytest.fixture(scope="module")
def can_dataset(tmp_path_factory):
    _need_robosuite()
    out = tmp_path_factory.mktemp("synth_can") / "ds"
    _gen(out, seed=3, objects=("can", "can_plain"))
    return out


def test_can_dataset_layout_masks_depth_and_info(can_dataset):
    for rel in ("models/obj_000004.ply", "models/obj_000005.ply", "README.md"):
        assert (can_dataset / rel).is_file(), rel
    targets = _load(can_dataset / "test_targets_bop19.json")
    assert targets == [{"im_id": i, "inst_count": 1, "obj_id": o, "scene_id": o} for o in (4, 5) for i in range(3)]
    info = _load(can_dataset / "models_info.json")
    assert "symmetries_continuous" not in info["4"] and "symmetries_continuous" in info["5"]
    rng = np.random.default_rng(2)
    insts = list(_instances(can_dataset, oids=(4, 5)))
    assert len(insts) == 2 * (2 + 3)
    for x in insts:
        np.testing.assert_allclose(x["K"], S.camera_K(W, H))
        assert x["gt"]["obj_id"] == x["oid"] and x["depth"].dtype == np.uint16
        _check_rotation_and_projection_on_mask(x)
        _check_depth(x, rng)
        _check_gt_info(x)
    # same seed, same bytes
    again = can_dataset.parent / "again"
    _gen(again, seed=3, objects=("can",))
    for sub in ("rgb", "depth", "mask", "mask_visib"):
        for name in sorted(os.listdir(str(can_dataset / "test" / "000004" / sub))):
            assert filecmp.cmp(str(can_dataset / "test" / "000004" / sub / name),
                               str(again / "test" / "000004" / sub / name), shallow=False)
    assert (can_dataset / "test" / "000004" / "scene_gt.json").read_bytes() == \
        (again / "test" / "000004" / "scene_gt.json").read_bytes()
