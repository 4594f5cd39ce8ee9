"""Farthest point sampling of model vertices, as the official CheckerPose preprocessing does it.

Official behaviour (doc/network.md §5, `preprocess_data/get_fps_points.py`):

* the vertices of `models/obj_XXXXXX.ply` as float64 (x, y, z), in file order (`ply.py`);
* the seed is the bounding-box centre (min + max) / 2, which is usually not a vertex and is
  never output;
* every vertex keeps its distance to the selected set, initialised to 10 x the bbox diagonal
  and lowered with the Euclidean distance to each newly selected point, the seed included:
  so the seed stays in the set and the first pick is the vertex farthest from the centre;
* each step picks the first vertex (lowest index) with the largest kept distance;
* the output is the picks in order; inference uses the first n_keypoints of them.

This is the project's only FPS: `convert --model-ply`, `gt-codes`, `train` and the synthetic
`make-keypoints` all sample with it. The picks are stored in the official pickle format by
`safe_pickle.write_fps_pkl` (read back by `safe_pickle.load_fps_pkl`).
"""

import numpy as np

__all__ = ["farthest_point_sampling"]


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
