"""Self-occlusion of an object mesh: Hidden Point Removal over sphere viewpoints (paper §3.5).

    python -m checkerpose_weights visibility --ply OBJ.ply [--viewpoints 2562]
        [--radius-param 2.0] [--distance-mm 400] [--jobs N] [--json]

CheckerPose measures how much an object hides itself (its self-occlusion measure r_so) with
the overall visibility of each mesh vertex:

* viewpoints: the 2,562 vertices of a level-4 icosphere (10·4⁴ + 2), one viewing direction d
  each. The object is placed at t = (0, 0, distance) in front of the camera under a rotation R
  with Rᵀ·e_z = d (the roll does not matter: Hidden Point Removal is invariant under rotations
  about the camera). Here the camera is put at -distance·d in the model frame instead, which
  gives the same camera-centred points up to that rotation.
* per viewpoint, the Hidden Point Removal operator (Katz, Tal, Basri 2007): with q the vertex
  relative to the camera and R = max‖q‖ · 10^radius_param, the spherical flip
  q̂ = q + 2 (R − ‖q‖) q / ‖q‖; a vertex is visible iff q̂ is a vertex (an extreme point) of
  the convex hull of all flipped points plus the camera (the origin);
* V(P) = the fraction of viewpoints that see P, in [0, 1];
* r_so(τ) = the fraction of mesh vertices with V(P) < τ. The converter stores τ = 0.2, 0.3,
  0.4 (`.ckpw` config `self_occlusion`); an object with r_so(0.4) >= 0.5 counts as severely
  self-occluded and the C library then filters keypoints by the visible mask by default.

Exact duplicate vertices (split at UV or normal seams) are merged first and share their
visibility, so a seam does not count as hidden.

The convex hull (`hull_vertices`) is qhull's, through `scipy.spatial.ConvexHull` (the library
Open3D's HPR uses too), with scipy's default options (facets coplanar within round-off are
merged). A vertex of qhull's triangulated hull then counts only if it is a corner: the unit
normals of its facets span 3D, the smallest eigenvalue of their Σ n·nᵀ exceeding 1e-12 of the
sum. So a point on a hull face or edge, or the apex of a pyramid too flat to tell from one
(normals within about 1e-6 rad of a plane), is not a hull vertex and counts as hidden in that
view; this is the rule the earlier hand-written quickhull applied, so V(P) and r_so did not
change with the move to qhull. Degenerate inputs (all points coplanar or collinear) fall back
to the hull in their plane or on their line.
"""

import math
import sys
import time

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from .ply import read_ply_vertices

__all__ = ["hull_vertices", "icosphere", "viewpoints", "hpr_visible", "overall_visibility", "self_occlusion",
           "mesh_self_occlusion", "THRESHOLDS", "REPORT_THRESHOLDS", "SEVERE_THRESHOLD",
           "SEVERE_FRACTION", "add_visibility_args", "run_visibility"]

THRESHOLDS = (0.2, 0.3, 0.4)          # the τ stored per object in the .ckpw config
REPORT_THRESHOLDS = tuple(k / 10 for k in range(1, 10))
SEVERE_THRESHOLD = 0.4                # default policy: r_so(0.4) >= 0.5 -> severe
SEVERE_FRACTION = 0.5
DEFAULT_VIEWPOINTS = 2562
DEFAULT_RADIUS_PARAM = 2.0
DEFAULT_DISTANCE_MM = 400.0
_CORNER_TOL = 1e-12  # smallest eigenvalue of Σ n·nᵀ over a vertex's facets, relative


# ---- convex hull -----------------------------------------------------------------------------

def _corners(simplices, normals, n):
    """Indices of the facet corners (of n points) at which the unit facet normals span 3D: a
    vertex of the triangulated hull whose facets are (nearly) coplanar lies inside a face or on
    an edge of the hull and is no corner. Corner iff the smallest eigenvalue of the sum of n·nᵀ
    over its facets exceeds _CORNER_TOL of their sum; the eigenvalues are computed only where
    the bound λ_min >= 4·det/trace² does not already settle it."""
    x, y, z = normals.T
    at = simplices.T.ravel()
    S = np.stack([np.bincount(at, np.tile(c, 3), minlength=n)
                  for c in (x * x, y * y, z * z, x * y, x * z, y * z)], axis=1)
    cand = np.flatnonzero(np.bincount(at, minlength=n))
    xx, yy, zz, xy, xz, yz = S[cand].T
    tr = xx + yy + zz
    det = xx * (yy * zz - yz * yz) - xy * (xy * zz - yz * xz) + xz * (xy * yz - yy * xz)
    sure = 4 * det > 2 * _CORNER_TOL * tr ** 3
    unsure = np.flatnonzero(~sure)
    if len(unsure):
        M = S[cand[unsure]][:, [0, 3, 4, 3, 1, 5, 4, 5, 2]].reshape(-1, 3, 3)
        lam = np.linalg.eigvalsh(M)
        sure[unsure] = lam[:, 0] > _CORNER_TOL * lam.sum(axis=1)
    return cand[sure]


def _hull(U):
    """Indices of the hull vertices of distinct points U (n >= 3, 3)."""
    try:
        h = ConvexHull(U)
        return _corners(h.simplices, h.equations[:, :3], len(U))
    except QhullError:  # flat: the hull in the points' plane, else the two ends of their line
        pass
    c = U - U.mean(axis=0)
    vt = np.linalg.svd(c, full_matrices=False)[2]
    try:
        return np.unique(ConvexHull(c @ vt[:2].T).simplices)
    except QhullError:
        t = c @ vt[0]
        return np.array([int(np.argmin(t)), int(np.argmax(t))])


def _distinct(P):
    """(the distinct rows of P in lexicographic order, the index of each one's first copy in P):
    np.unique(P, axis=0, return_index=True), in a third of its time."""
    order = np.lexsort((P[:, 2], P[:, 1], P[:, 0]))  # stable: copies keep their index order
    s = P[order]
    new = np.empty(len(P), dtype=bool)
    new[0] = True
    np.any(s[1:] != s[:-1], axis=1, out=new[1:])
    return s[new], order[new]


def hull_vertices(points):
    """Boolean mask of the points that are vertices (corners) of their convex hull.

    Points on a face or an edge but not at a corner are not vertices (see the module
    docstring for the corner rule); of exact duplicates only the first is marked.
    """
    P = np.asarray(points, dtype=np.float64)
    if P.ndim != 2 or P.shape[1] != 3:
        raise ValueError("points must be (n, 3), not %s" % (P.shape,))
    if not np.isfinite(P).all():
        raise ValueError("points must be finite")
    mask = np.zeros(len(P), dtype=bool)
    if len(P) == 0:
        return mask
    U, first = _distinct(P)
    if len(U) <= 2:
        mask[first] = True
        return mask
    mask[first[_hull(U - (U.min(axis=0) + U.max(axis=0)) / 2)]] = True
    return mask


# ---- viewpoints and Hidden Point Removal -----------------------------------------------------

def icosphere(level=4):
    """Unit vertices of the icosphere of `level` subdivisions: 10·4^level + 2 of them.

    Deterministic: the 12 icosahedron vertices (±1, ±φ, 0) cyclically, then each level's edge
    midpoints (normalised) in the order the faces are visited.
    """
    phi = (1 + 5 ** 0.5) / 2
    v = [(-1, phi, 0), (1, phi, 0), (-1, -phi, 0), (1, -phi, 0),
         (0, -1, phi), (0, 1, phi), (0, -1, -phi), (0, 1, -phi),
         (phi, 0, -1), (phi, 0, 1), (-phi, 0, -1), (-phi, 0, 1)]
    verts = [np.array(p, dtype=np.float64) / math.sqrt(1 + phi * phi) for p in v]
    faces = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11),
             (1, 5, 9), (5, 11, 4), (11, 10, 2), (10, 7, 6), (7, 1, 8),
             (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8), (3, 8, 9),
             (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    for _ in range(level):
        mid = {}

        def m(i, j):
            key = (min(i, j), max(i, j))
            if key not in mid:
                w = verts[i] + verts[j]
                verts.append(w / np.linalg.norm(w))
                mid[key] = len(verts) - 1
            return mid[key]

        nf = []
        for a, b, c in faces:
            ab, bc, ca = m(a, b), m(b, c), m(c, a)
            nf += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        faces = nf
    return np.array(verts)


def viewpoints(count=DEFAULT_VIEWPOINTS):
    """`count` viewing directions: the icosphere whose vertex count is `count` (12, 42, 162,
    642, 2562, 10242, ...)."""
    for level in range(8):
        if 10 * 4 ** level + 2 == count:
            return icosphere(level)
    raise ValueError("--viewpoints %d is not an icosphere vertex count (10·4^k + 2: 12, 42, 162, "
                     "642, 2562, 10242, ...)" % count)


def _flip(points, camera, radius_param):
    """The spherically flipped points (camera at the origin), the camera appended last."""
    q = np.asarray(points, dtype=np.float64) - np.asarray(camera, dtype=np.float64)
    r = np.linalg.norm(q, axis=1)
    if not (r > 0).all():
        raise ValueError("a point coincides with the camera")
    R = r.max() * 10.0 ** radius_param
    flipped = q + (2 * (R - r) / r)[:, None] * q
    return np.concatenate([flipped, np.zeros((1, 3))])


def hpr_visible(points, camera, radius_param=DEFAULT_RADIUS_PARAM):
    """Boolean mask of the points visible from `camera` (Hidden Point Removal, Katz et al.)."""
    return hull_vertices(_flip(points, camera, radius_param))[:-1]


def _visibility_counts(args):
    P, dirs, distance, radius_param = args  # P: distinct points, so their flips are distinct too
    counts = np.zeros(len(P), dtype=np.int64)
    for d in dirs:
        F = _flip(P, -distance * d, radius_param)
        v = _hull(F - (F.min(axis=0) + F.max(axis=0)) / 2)  # hull_vertices less the merging
        counts[v[v < len(P)]] += 1
    return counts


def overall_visibility(points, n_viewpoints=DEFAULT_VIEWPOINTS, radius_param=DEFAULT_RADIUS_PARAM,
                       distance=DEFAULT_DISTANCE_MM, jobs=1):
    """V(P) in [0, 1] per point: the fraction of the icosphere viewpoints that see it.

    Duplicate points are merged first and share one value. `jobs` > 1 splits the viewpoints
    over that many processes.
    """
    P = np.asarray(points, dtype=np.float64)
    if P.ndim != 2 or P.shape[1] != 3 or len(P) == 0:
        raise ValueError("points must be a non-empty (n, 3) array")
    if not np.isfinite(P).all():
        raise ValueError("points must be finite")
    if not distance > np.linalg.norm(P, axis=1).max():
        raise ValueError("the camera distance %g mm is inside the object (max |p| = %g mm)"
                         % (distance, np.linalg.norm(P, axis=1).max()))
    U, inv = np.unique(P, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    dirs = viewpoints(n_viewpoints)
    jobs = max(1, min(int(jobs), len(dirs)))
    parts = [(U, chunk, float(distance), float(radius_param)) for chunk in np.array_split(dirs, jobs)]
    if jobs == 1:
        counts = _visibility_counts(parts[0])
    else:
        import multiprocessing
        with multiprocessing.get_context("fork").Pool(jobs) as pool:
            counts = sum(pool.map(_visibility_counts, parts))
    return (counts / len(dirs))[inv]


def self_occlusion(vis, thresholds=THRESHOLDS):
    """r_so(τ) for each τ: the fraction of points with V(P) < τ."""
    v = np.asarray(vis, dtype=np.float64)
    return [float(np.mean(v < t)) for t in thresholds]


def mesh_self_occlusion(ply, n_viewpoints=DEFAULT_VIEWPOINTS, radius_param=DEFAULT_RADIUS_PARAM,
                        distance=DEFAULT_DISTANCE_MM, jobs=1):
    """r_so at THRESHOLDS (0.2, 0.3, 0.4) of the vertices of a PLY mesh (mm)."""
    return self_occlusion(overall_visibility(read_ply_vertices(ply), n_viewpoints, radius_param,
                                             distance, jobs))


# ---- CLI ---------------------------------------------------------------------------------------

def add_visibility_args(p):
    p.add_argument("--ply", required=True, help="object mesh (mm); its vertices are scored")
    p.add_argument("--viewpoints", type=int, default=DEFAULT_VIEWPOINTS,
                   help="icosphere viewpoints, 10·4^k + 2 (default 2562, the paper's)")
    p.add_argument("--radius-param", type=float, default=DEFAULT_RADIUS_PARAM,
                   help="HPR flip radius R = max|q| · 10^radius_param (default 2.0)")
    p.add_argument("--distance-mm", type=float, default=DEFAULT_DISTANCE_MM,
                   help="object distance from the camera (default 400 mm)")
    p.add_argument("--jobs", type=int, default=1, help="worker processes (default 1)")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    return p


def run_visibility(args):
    import json
    pts = read_ply_vertices(args.ply)
    t0 = time.perf_counter()
    vis = overall_visibility(pts, args.viewpoints, args.radius_param, args.distance_mm, args.jobs)
    secs = time.perf_counter() - t0
    below = self_occlusion(vis, REPORT_THRESHOLDS)
    r_so = self_occlusion(vis, THRESHOLDS)
    severe = r_so[THRESHOLDS.index(SEVERE_THRESHOLD)] >= SEVERE_FRACTION
    if args.json:
        doc = {"ply": args.ply, "n_vertices": int(len(pts)), "n_unique": int(len(np.unique(pts, axis=0))),
               "viewpoints": args.viewpoints, "radius_param": args.radius_param,
               "distance_mm": args.distance_mm, "seconds": round(secs, 3),
               "visibility": {"min": float(vis.min()), "mean": float(vis.mean()),
                              "median": float(np.median(vis)), "max": float(vis.max())},
               "fraction_below": {"%.1f" % t: f for t, f in zip(REPORT_THRESHOLDS, below)},
               "self_occlusion": dict(zip(("%.1f" % t for t in THRESHOLDS), r_so)),
               "severe": bool(severe)}
        sys.stdout.write(json.dumps(doc, indent=1) + "\n")
        return 0
    print("%s: %d vertices (%d distinct), %d viewpoints, radius_param %g, distance %g mm, %.1f s"
          % (args.ply, len(pts), len(np.unique(pts, axis=0)), args.viewpoints, args.radius_param,
             args.distance_mm, secs))
    print("V(P)       : min %.4f  mean %.4f  median %.4f  max %.4f"
          % (vis.min(), vis.mean(), np.median(vis), vis.max()))
    print("V(P) < t   : " + "  ".join("%.1f: %.4f" % (t, f) for t, f in zip(REPORT_THRESHOLDS, below)))
    print("r_so       : " + "  ".join("%.1f: %.4f" % (t, f) for t, f in zip(THRESHOLDS, r_so))
          + "  -> %s (r_so(%.1f) %s %.1f)" % ("severely self-occluded" if severe else "not severe",
                                                SEVERE_THRESHOLD, ">=" if severe else "<", SEVERE_FRACTION))
    return 0
