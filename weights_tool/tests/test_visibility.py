"""convert/visibility.py: the convex hull (qhull) against brute force and known shapes, the
icosphere viewpoints, Hidden Point Removal, V(P) / r_so, and the `visibility` subcommand."""
import itertools
import json

import numpy as np
import pytest

from checkerpose_weights import __main__ as cli
from checkerpose_weights.convert.visibility import (hpr_visible, hull_vertices, icosphere, overall_visibility,
                                                    self_occlusion, viewpoints)


# ---- the convex hull ---------------------------------------------------------------------------

def _in_hull_of(p, others, tol=1e-9):
    """Whether p lies in the convex hull of `others`, by Carathéodory: then it lies in a
    tetrahedron, triangle or segment of at most 4 of them, or equals one (no LP)."""
    o = np.asarray(others, dtype=np.float64)
    if len(o) == 0:
        return False
    if (np.abs(o - p).max(axis=1) <= tol).any():
        return True
    for a, b in itertools.combinations(range(len(o)), 2):
        u, w = o[b] - o[a], p - o[a]
        t = (u @ w) / (u @ u)
        if -tol <= t <= 1 + tol and np.linalg.norm(w - t * u) <= tol:
            return True
    for a, b, c in itertools.combinations(range(len(o)), 3):
        m = np.stack([o[b] - o[a], o[c] - o[a]], axis=1)
        x, *_ = np.linalg.lstsq(m, p - o[a], rcond=None)
        if np.linalg.norm(m @ x - (p - o[a])) <= tol and x.min() >= -tol and x.sum() <= 1 + tol:
            return True
    for idx in itertools.combinations(range(len(o)), 4):
        m = (o[list(idx[1:])] - o[idx[0]]).T
        if abs(np.linalg.det(m)) < 1e-12:
            continue  # flat: covered by its triangles
        x = np.linalg.solve(m, p - o[idx[0]])
        if x.min() >= -tol and x.sum() <= 1 + tol:
            return True
    return False


def brute_force_vertices(pts):
    """A point is a vertex iff it is not in the hull of the others (of duplicates: the first)."""
    pts = np.asarray(pts, dtype=np.float64)
    out = np.zeros(len(pts), dtype=bool)
    for i, p in enumerate(pts):
        if any(np.array_equal(p, q) for q in pts[:i]):
            continue
        others = np.unique(pts[(pts != p).any(axis=1)], axis=0)
        out[i] = not _in_hull_of(p, others)
    return out


@pytest.mark.parametrize("seed", range(40))
def test_hull_matches_brute_force_on_small_random_sets(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(4, 13))
    kind = seed % 4
    if kind == 0:
        pts = rng.uniform(-1, 1, (n, 3))
    elif kind == 1:  # a few far apart, some inside
        pts = rng.normal(0, 1, (n, 3)) * rng.choice([0.1, 3.0], (n, 1))
    elif kind == 2:  # integer grid: coplanar faces, points on edges and faces, duplicates
        pts = rng.integers(0, 3, (n, 3)).astype(np.float64)
    else:  # random points with duplicates of some
        pts = rng.uniform(-1, 1, (n, 3))
        pts[n // 2:] = pts[rng.integers(0, n // 2, n - n // 2)]
    np.testing.assert_array_equal(hull_vertices(pts), brute_force_vertices(pts), err_msg=str(pts.tolist()))


def test_hull_known_shapes():
    rng = np.random.default_rng(0)
    corners = np.array(list(itertools.product((0.0, 1.0), repeat=3)))
    inside = rng.uniform(0.05, 0.95, (200, 3))
    on_faces = np.array([[0.5, 0.5, 0.0], [0.5, 0.0, 0.5], [1.0, 0.3, 0.7], [0.2, 1.0, 0.9], [0.5, 0.0, 0.0],
                         [1.0, 1.0, 0.25]])  # face centres, face points, edge points
    cube = np.concatenate([inside[:100], corners, on_faces, corners, inside[100:]])
    m = hull_vertices(cube)
    assert m.sum() == 8 and m[100:108].all()  # the first copy of each corner, nothing else
    # rotated and shifted: the same answer (only corners)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    assert (hull_vertices(cube @ q.T + [100.0, -50.0, 3.0]) == m).all()
    # a lattice: only its 8 corners, also rotated
    lattice = np.array(list(itertools.product(range(5), repeat=3)), dtype=np.float64)
    for pts in (lattice, lattice @ q.T):
        m = hull_vertices(pts)
        assert m.sum() == 8 and set(map(tuple, lattice[m].astype(int))) == set(
            itertools.product((0, 4), repeat=3))
    # points on a sphere: all vertices; add interior points: still only the sphere's
    s = rng.normal(size=(2000, 3))
    s /= np.linalg.norm(s, axis=1)[:, None]
    assert hull_vertices(s).all()
    m = hull_vertices(np.concatenate([s, 0.9 * rng.uniform(-0.5, 0.5, (500, 3))]))
    assert m[:2000].all() and not m[2000:].any()
    # a cylinder of stacked rings: the middle rings lie on the side faces
    th = np.linspace(0, 2 * np.pi, 64, endpoint=False)
    cyl = np.concatenate([np.stack([np.cos(th), np.sin(th), np.full_like(th, z)], 1) for z in np.linspace(0, 1, 9)])
    m = hull_vertices(cyl)
    assert m.sum() == 128 and m[:64].all() and m[-64:].all()


def test_hull_corner_rule_for_nearly_flat_apexes():
    # an apex h above the centre of the cube's top face: a corner of the hull (qhull lists it) but,
    # for tiny h, its facets are too flat to tell from the face: not a vertex (the corner rule)
    cube = np.array(list(itertools.product((0.0, 1.0), repeat=3)))
    for h, is_corner in ((1e-3, True), (1e-5, True), (1e-8, False), (1e-10, False), (0.0, False)):
        m = hull_vertices(np.concatenate([cube, [[0.5, 0.5, 1.0 + h]]]))
        assert m[:8].all() and m[8] == is_corner, h


def test_hull_degenerate_inputs():
    # coplanar: a square with inner and edge points (2D hull in the plane); tilted
    sq = np.array([[0, 0, 0], [2, 0, 0], [2, 2, 0], [0, 2, 0], [1, 1, 0], [1, 0, 0], [0.5, 1.5, 0]], float)
    tilt = np.array([[1, 0, 0], [0, 0.6, 0.8], [0, -0.8, 0.6]])
    for pts in (sq, sq @ tilt.T + 5):
        assert hull_vertices(pts).tolist() == [True] * 4 + [False] * 3
    # collinear: the two ends; one point; duplicates only
    line = np.array([[0, 0, 0], [3, 3, 3], [1, 1, 1], [2, 2, 2]], float)
    assert hull_vertices(line).tolist() == [True, True, False, False]
    assert hull_vertices(np.ones((1, 3))).tolist() == [True]
    assert hull_vertices(np.ones((4, 3))).tolist() == [True, False, False, False]
    assert hull_vertices(np.zeros((0, 3))).tolist() == []
    with pytest.raises(ValueError):
        hull_vertices(np.array([[0, 0, np.nan]] * 4))
    with pytest.raises(ValueError):
        hull_vertices(np.zeros((4, 2)))


# ---- viewpoints and HPR -----------------------------------------------------------------------------

def test_icosphere():
    for level, n in enumerate((12, 42, 162, 642, 2562)):
        v = icosphere(level)
        assert v.shape == (n, 3)
        np.testing.assert_allclose(np.linalg.norm(v, axis=1), 1, atol=1e-12)
        assert len(np.unique(np.round(v, 9), axis=0)) == n
    v = viewpoints(2562)
    np.testing.assert_array_equal(v, icosphere(4))  # deterministic
    np.testing.assert_allclose(v.sum(axis=0), 0, atol=1e-9)  # symmetric: -d is there for every d
    d = v @ v.T
    np.fill_diagonal(d, -1)
    nearest = np.degrees(np.arccos(d.max(axis=1)))
    assert 2.5 < nearest.min() and nearest.max() < 5.0  # near-uniform spacing
    with pytest.raises(ValueError, match="icosphere vertex count"):
        viewpoints(100)


def test_hpr_on_a_sphere_sees_the_front_cap():
    s = icosphere(3) * 40.0
    cam = np.array([0.0, 0.0, -400.0])
    vis = hpr_visible(s, cam)
    cos = (s @ (cam / 400.0)) / 40.0  # cos(angle of the normal to the camera direction)
    assert vis[cos > 0.2].all()  # clearly facing the camera
    assert not vis[cos < 0.0].any()  # the back half
    assert 0.4 < vis.mean() < 0.55  # about the visible cap (1 - 40/400) / 2 = 0.45
    # invariant under rotations about the camera and the order of the points
    rng = np.random.default_rng(1)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    perm = rng.permutation(len(s))
    assert (hpr_visible((s @ q.T)[perm], cam @ q.T) == vis[perm]).all()
    with pytest.raises(ValueError, match="coincides with the camera"):
        hpr_visible(s, s[0])


def test_overall_visibility_and_r_so():
    shell = icosphere(3) * 40.0
    core = np.random.default_rng(2).uniform(-1, 1, (80, 3))
    core = core[np.linalg.norm(core, axis=1) < 1][:20] * 10.0
    pts = np.concatenate([shell, core, shell[:5]])  # duplicates of 5 shell points
    v = overall_visibility(pts, 42)
    assert (v[642:662] == 0).all()  # the core is never seen
    assert 0.3 < v[:642].min() and v[:642].max() < 0.6
    np.testing.assert_array_equal(v[662:], v[:5])  # duplicates share their visibility
    assert v.dtype == np.float64 and np.all((v * 42) == np.round(v * 42))
    r = self_occlusion(v)
    assert r[0] == r[1] == 20 / 667 and r[2] >= r[1]
    assert self_occlusion(v, (0.1, 0.9)) == [20 / 667, 1.0]
    # two worker processes give the same counts
    np.testing.assert_array_equal(overall_visibility(pts, 42, jobs=2), v)
    with pytest.raises(ValueError, match="inside the object"):
        overall_visibility(pts, 12, distance=30.0)


def _ascii_ply(path, pts):
    lines = ["ply", "format ascii 1.0", "element vertex %d" % len(pts), "property float x", "property float y",
             "property float z", "end_header"] + ["%r %r %r" % tuple(map(float, p)) for p in pts]
    path.write_text("\n".join(lines) + "\n")


def test_visibility_cli(tmp_path, capsys):
    shell = icosphere(2) * 30.0
    _ascii_ply(tmp_path / "m.ply", np.concatenate([shell, np.zeros((1, 3))]))
    assert cli.main(["visibility", "--ply", str(tmp_path / "m.ply"), "--viewpoints", "42"]) == 0
    out = capsys.readouterr().out
    assert "163 vertices (163 distinct), 42 viewpoints, radius_param 2" in out
    assert "V(P) < t   : 0.1: 0.0061" in out and "0.9: 1.0000" in out
    assert "r_so       : 0.2: 0.0061" in out and "not severe" in out
    assert cli.main(["visibility", "--ply", str(tmp_path / "m.ply"), "--viewpoints", "12", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["n_vertices"] == 163 and doc["viewpoints"] == 12 and doc["severe"] is False
    assert list(doc["fraction_below"]) == ["0.1", "0.2", "0.3", "0.4", "0.5", "0.6", "0.7", "0.8", "0.9"]
    assert doc["self_occlusion"]["0.2"] == 1 / 163 and doc["visibility"]["min"] == 0.0
    assert cli.main(["visibility", "--ply", str(tmp_path / "m.ply"), "--viewpoints", "7"]) == 1
    assert "icosphere vertex count" in capsys.readouterr().err
    assert cli.main(["visibility", "--ply", str(tmp_path / "missing.ply")]) == 1
