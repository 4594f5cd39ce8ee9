"""`convert`: an official CheckerPose checkpoint + keypoints -> a `.ckpw` file.

    python -m checkerpose_weights convert --checkpoint CKPT
        (--keypoints FPS.pkl [--keypoints FPS2.pkl ...] [--visibility-ply obj.ply ...]
         | --model-ply obj.ply [...])
        [--obj-id N ...] [--diameter-mm D ...] [--graph-k K] [--bn-eps E]
        [--no-self-occlusion] [--visibility-viewpoints 2562] [--jobs N] --out M.ckpw

Loading (R19, `checkpoint.py`): the checkpoint file is read once (its SHA-256 goes into the
provenance fields) and unpickled by `torch.load(map_location="cpu", weights_only=True)` inside
`torch.serialization.safe_globals(CHECKPOINT_SAFE_GLOBALS)`. The allow-list holds only what
the official `best_score` (a numpy.float64) needs with torch 2.15 / numpy 2: the
`numpy._core.multiarray.scalar` reconstructor (also under its numpy-1 name
`numpy.core.multiarray.scalar`, which 2023 checkpoints reference), `numpy.dtype` and
`numpy.dtypes.Float64DType`. Anything else in the pickle is refused; there is no fallback to
unsafe loading. Both the official dict (`model_state_dict`, ...) and a bare state_dict work.

Architecture: the backbone comes from the key names; n_keypoints from conv1x1's output
channels; the init embedding size (so input_size and init_bits), GNN layer counts, stages
(code_bits), num_filters and query_dims from the keys and shapes. graph_k is not in a
checkpoint (`--graph-k`, official 20); BN eps neither (`--bn-eps`, official 1e-5).

Keypoints: one set per `--keypoints` (official FPS pickle, read by the restricted unpickler
`safe_pickle.load_fps_pkl`) or per `--model-ply` (the mesh read by `ply.py`, FPS computed here as
the official preprocessing does, `fps.py`). Several sets make an LM multi-object file
(n_objects > 1).
Stored: `keypoints.mm` (first N points, f32), `keypoints.normalized` (pc_normalize in
float64, stored f32) and `keypoints.knn` (torch topk of -squared distance over the float32
normalised points, as the official `knn()` computes it, self included).

Object ids are never guessed (`object_slots`): each set's id is its `--obj-id` (one per set,
in order; explicit ids win) or else comes from the file's base name when that is the official
`obj_NNNNNN.pkl` / `obj_NNNNNN.ply` (leading zeros allowed, id >= 1). A single set with
neither is the per-object model and gets id 1. With several sets, a set without an id or an id
given twice is refused, naming the files. The slots are stored in ascending id order whatever
the order of the arguments (the official LM model indexes its per-object graphs with
obj_id - 1: a full LM conversion puts id k at slot k - 1), each set's diameter and mesh kept
with it; so permuted arguments give the same file, byte for byte.

Self-occlusion: with a mesh per object (`--model-ply`, or `--visibility-ply` beside
`--keypoints`, one per keypoint set), the paper's self-occlusion measure r_so at τ = 0.2, 0.3,
0.4 is computed from the mesh vertices (`visibility.py`: Hidden Point Removal over the 2,562
icosphere viewpoints; a few minutes per object) and stored in the config (`self_occlusion`).
The C library's default mask policy filters the keypoints of an object with r_so(0.4) >= 0.5
by the visible mask. Without a mesh, or with `--no-self-occlusion`, it stays 0 ("not
computed": the official, unfiltered decoding).
"""

import hashlib
import math
import os
import re

import numpy as np

from .. import __version__
from ..format import BACKBONE_HRNET_W18, BACKBONE_NAMES, MAX_OBJECTS, RESNET_BLOCKS, RESNET_DEFAULT_WIDTH
from ..format import schema
from . import ConvertError
from .checkpoint import CHECKPOINT_SAFE_GLOBALS, load_checkpoint_bytes, one_line_error
from .dtype import DTYPES, DtypeError, cast_weights

__all__ = ["ConvertError", "CHECKPOINT_SAFE_GLOBALS", "load_checkpoint_bytes", "infer_config",
           "keypoint_arrays", "pc_normalize", "knn_graph", "obj_id_from_name", "object_slots", "convert",
           "add_convert_args", "run_convert"]


def _count(keys, pattern):
    rx = re.compile(pattern)
    found = set()
    for k in keys:
        m = rx.match(k)
        if m:
            found.add(int(m.group(1)))
    n = len(found)
    if found != set(range(n)):
        raise ConvertError("non-contiguous layer indices for %s: %s" % (pattern, sorted(found)))
    return n


def _shape(shapes, key):
    if key not in shapes:
        raise ConvertError("checkpoint has no '%s' (not a CheckerPose PoseNet_GNNskip state_dict?)" % key)
    return shapes[key]


def infer_config(shapes, graph_k=20):
    """The config dict of a state_dict given as {key: shape} (FORMAT §4 field names)."""
    keys = list(shapes)
    bb_keys = [k for k in keys if k.startswith(schema.OFFICIAL_PREFIX)]
    backbone_width = 0
    if any(".stage4." in k or ".incre_modules." in k for k in bb_keys):
        backbone = BACKBONE_HRNET_W18
    elif any(k.startswith(schema.OFFICIAL_PREFIX + "layer4.") for k in bb_keys):
        # timm resnet18 / resnet34: told apart by the number of BasicBlocks in layer3 (2 / 6);
        # the base width from conv1 (0 in the config = the official 64)
        n3 = _count(bb_keys, r"^" + re.escape(schema.OFFICIAL_PREFIX) + r"layer3\.(\d+)\.conv1\.weight$")
        by_depth = {blocks[2]: bb for bb, blocks in RESNET_BLOCKS.items()}
        if n3 not in by_depth:
            raise ConvertError("a ResNet backbone with %d blocks in layer3 is neither resnet18 (2) "
                               "nor resnet34 (6)" % n3)
        backbone = by_depth[n3]
        stem = _shape(shapes, schema.OFFICIAL_PREFIX + "conv1.weight")
        width = int(stem[0]) if len(stem) == 4 else 0
        backbone_width = 0 if width == RESNET_DEFAULT_WIDTH else width
    else:
        raise ConvertError("cannot tell the backbone from the keys (no 'init_net.img_backbone.' "
                           "hrnet_w18 stage4 or resnet layer4 entries)")
    conv1x1 = _shape(shapes, "init_net.conv1x1.weight")
    if len(conv1x1) != 4:
        raise ConvertError("init_net.conv1x1.weight has shape %s, expected 4 dims" % (list(conv1x1),))
    n_kp = conv1x1[0]
    mlp = _shape(shapes, "init_net.mlp.weight")
    if len(mlp) != 2:
        raise ConvertError("init_net.mlp.weight has shape %s, expected 2 dims" % (list(mlp),))
    d0 = mlp[1]
    side = math.isqrt(d0)
    if side * side != d0:
        raise ConvertError("init embedding size %d (init_net.mlp in-features) is not a square" % d0)
    init_bits = (mlp[0] - 1) // 2
    if mlp[0] != 1 + 2 * init_bits:
        raise ConvertError("init_net.mlp has %d outputs, expected 1 + 2 * bits" % mlp[0])
    init_layers = _count(keys, r"^init_net\.pre_query_block\.(\d+)\.conv\.0\.weight$")
    stages = _count(keys, r"^refine_net\.(\d+)\.local_feat_ext_block\.patch_generator\.weight$")
    up_stages = _count(keys, r"^up_net\.(\d+)\.\d+\.weight$")
    if stages == 0 or up_stages != stages:
        raise ConvertError("found %d refine_net and %d up_net stages" % (stages, up_stages))
    per_stage = [_count([k for k in keys if k.startswith("refine_net.%d." % s)],
                        r"^refine_net\.%d\.pre_query_block\.(\d+)\.conv\.0\.weight$" % s)
                 for s in range(stages)]
    if len(set(per_stage)) != 1:
        raise ConvertError("refinement stages have different GNN layer counts %s (unsupported in v1)"
                           % per_stage)
    seg = _shape(shapes, "seg_block.weight")
    num_filters = seg[1]
    q0 = _shape(shapes, "refine_net.0.query_block.mlps.0.weight")
    q2 = _shape(shapes, "refine_net.0.query_block.mlps.2.weight")
    patch = _shape(shapes, "refine_net.0.local_feat_ext_block.patch_generator.weight")
    local_k = patch[2] if len(patch) == 4 else 0
    cfg = schema.default_config(
        backbone=backbone, backbone_width=backbone_width, n_keypoints=int(n_kp), graph_k=int(graph_k), init_bits=int(init_bits),
        code_bits=int(init_bits + stages), local_k=int(local_k), num_filters=int(num_filters),
        init_gnn_layers=init_layers, refine_gnn_layers=per_stage[0],
        query_dims=[int(q0[1]), int(q0[0]), int(q2[0])], input_size=int(32 * side))
    return cfg


def _check_against_spec(shapes, dtypes, cfg):
    """The state_dict must be exactly the official one for cfg; returns its keys in spec order."""
    try:
        spec = schema.official_state_dict_spec(cfg)
    except ValueError as e:
        raise ConvertError("inferred architecture is not supported: %s" % e) from None
    names = {k for k, _, _ in spec}
    for k, shape, dt in spec:
        if k not in shapes:
            raise ConvertError("checkpoint lacks '%s' (%s %s) for the inferred %s architecture"
                               % (k, dt, list(shape), BACKBONE_NAMES[cfg["backbone"]]))
        if tuple(shapes[k]) != tuple(shape):
            raise ConvertError("'%s' has shape %s, the inferred architecture needs %s"
                               % (k, list(shapes[k]), list(shape)))
        want_float = dt == "float32"
        if want_float != dtypes[k].is_floating_point:
            raise ConvertError("'%s' has dtype %s, expected %s" % (k, dtypes[k], dt))
    for k in shapes:
        if k not in names:
            raise ConvertError("unexpected state_dict entry '%s' for the inferred %s architecture"
                               % (k, BACKBONE_NAMES[cfg["backbone"]]))
    return [k for k, _, _ in spec]


# ---- keypoints ----------------------------------------------------------------------------

def pc_normalize(p):
    """(p - mean) / max ||p - mean||, in float64 (the official pc_normalize)."""
    p = np.asarray(p, dtype=np.float64)
    centred = p - p.mean(axis=0)
    radius = np.max(np.sqrt(np.sum(centred ** 2, axis=1)))
    if not radius > 0:
        raise ConvertError("keypoints are all identical: cannot normalise")
    return centred / radius


def knn_graph(normalized, k):
    """[N, k] int32: torch.topk of -||p_i - p_j||^2 over the float32 points, as the official knn()."""
    import torch
    x = torch.as_tensor(np.asarray(normalized), dtype=torch.float32).t().unsqueeze(0)  # (1, 3, N)
    inner = -2 * torch.matmul(x.transpose(2, 1), x)
    sq = torch.sum(x ** 2, dim=1, keepdim=True)
    neg_dist = -sq - inner - sq.transpose(2, 1)
    idx = neg_dist.topk(k=k, dim=-1)[1]
    return idx[0].numpy().astype(np.int32)


def keypoint_arrays(xyz_sets, n, k, names=None):
    """(mm, normalized, knn) arrays [n_objects, n, .] from full FPS point sets (float64, mm).

    `names` (one per set, e.g. the source files) label the sets in errors; default the index."""
    mm, nrm, knn = [], [], []
    for i, xyz in enumerate(xyz_sets):
        what = "keypoint set %s" % (names[i] if names else i)
        xyz = np.asarray(xyz, dtype=np.float64)
        if xyz.ndim != 2 or xyz.shape[1] != 3:
            raise ConvertError("%s has shape %s, expected [M, 3]" % (what, list(xyz.shape)))
        if xyz.shape[0] < n:
            raise ConvertError("%s has %d points, the model needs %d" % (what, xyz.shape[0], n))
        p = xyz[:n]
        if not np.isfinite(p).all():
            raise ConvertError("%s has non-finite coordinates" % what)
        if np.abs(p).max() > 10000.0:
            raise ConvertError("%s has coordinates beyond 10 000 mm (wrong unit?)" % what)
        q = pc_normalize(p)
        mm.append(p.astype(np.float32))
        nrm.append(q.astype(np.float32))
        knn.append(knn_graph(q, k))
    return np.stack(mm), np.stack(nrm), np.stack(knn)


def _read_visibility_meshes(kp_inputs, visibility_ply):
    """Vertex arrays (mm) to score for self-occlusion, one per object, or None for none."""
    if visibility_ply:
        if any(kind == "ply" for kind, _, _ in kp_inputs):
            raise ConvertError("--visibility-ply goes with --keypoints (a --model-ply mesh is scored itself)")
        if len(visibility_ply) != len(kp_inputs):
            raise ConvertError("%d --visibility-ply meshes for %d keypoint sets"
                               % (len(visibility_ply), len(kp_inputs)))
        from .ply import PlyError, read_ply_vertices
        out = []
        for p in visibility_ply:
            try:
                out.append(read_ply_vertices(p))
            except (OSError, PlyError) as e:
                raise ConvertError("%s: %s" % (p, e)) from None
        return out
    if all(kind == "ply" for kind, _, _ in kp_inputs):
        return [pts for _, _, pts in kp_inputs]
    return None


def _self_occlusion(meshes, n_viewpoints, jobs, ids):
    from .visibility import overall_visibility, self_occlusion
    out = []
    for oid, pts in zip(ids, meshes):
        try:
            out.append(self_occlusion(overall_visibility(pts, n_viewpoints, jobs=jobs)))
        except ValueError as e:
            raise ConvertError("self-occlusion of object %d: %s" % (oid, e)) from None
    return out


def _read_keypoint_inputs(pkls, plys):
    """[(kind, path, array)]: FPS point sets from pickles, or PLY vertices (sampled later)."""
    if bool(pkls) == bool(plys):
        raise ConvertError("give keypoints either as --keypoints FPS.pkl or as --model-ply obj.ply")
    items = []
    if pkls:
        from .safe_pickle import load_fps_pkl
        for p in pkls:
            try:
                d = load_fps_pkl(p)
            except Exception as e:  # I/O, a refused global (UnsafePickleError), a bad structure
                raise ConvertError("%s: %s" % (p, one_line_error(e))) from None
            items.append(("fps", p, d["xyz"] if isinstance(d, dict) else d))
    else:
        from .ply import PlyError, read_ply_vertices
        for p in plys:
            try:
                items.append(("ply", p, read_ply_vertices(p)))
            except (OSError, PlyError) as e:
                raise ConvertError("%s: %s" % (p, e)) from None
    return items


def _keypoint_sets(items, n):
    from .fps import farthest_point_sampling
    sets = []
    for kind, path, pts in items:
        if kind == "ply":
            if pts.shape[0] < n:
                raise ConvertError("%s: %d vertices, fewer than the %d keypoints" % (path, pts.shape[0], n))
            pts = farthest_point_sampling(pts, n)[1]
        sets.append(pts)
    return sets


# ---- object ids ---------------------------------------------------------------------------

OBJ_ID_MAX = 2 ** 31 - 1  # obj_ids are i32 (FORMAT §4)
_OBJ_NAME = re.compile(r"obj_([0-9]+)\.(pkl|ply)")


def obj_id_from_name(path):
    """The object id in an official file name (`obj_000005.pkl`, `obj_5.ply`: 5), else None.

    The whole base name must be `obj_<digits>.pkl` or `.ply`; the id may be out of range (0)."""
    m = _OBJ_NAME.fullmatch(os.path.basename(str(path)))
    return int(m.group(1)) if m else None


def object_slots(paths, obj_ids=None):
    """[(obj_id, index, path, how)] of the keypoint sets in stored slot order (ascending id);
    `index` is the set's position in `paths`.

    `paths`: the keypoint files as given; `obj_ids`: the explicit ids, one per path in order
    (they win), or none. Else the id is the file name's (`obj_id_from_name`); a single set
    with neither gets 1. `how` says where the id came from, for the printed table. Raises
    ConvertError for a missing, out-of-range or repeated id, naming the files.
    """
    paths = [str(p) for p in paths]
    named = [obj_id_from_name(p) for p in paths]
    if obj_ids:
        if len(obj_ids) != len(paths):
            raise ConvertError("%d --obj-id values for %d keypoint sets" % (len(obj_ids), len(paths)))
        ids = [int(i) for i in obj_ids]
        for i, p in zip(ids, paths):
            if not 1 <= i <= OBJ_ID_MAX:
                raise ConvertError("--obj-id %d for %s: object ids are 1 .. %d" % (i, p, OBJ_ID_MAX))
        hows = ["--obj-id" if n in (None, i) else "--obj-id; the file name says %d" % n
                for i, n in zip(ids, named)]
        origin = "from --obj-id"
    else:
        for n, p in zip(named, paths):
            if n is not None and not 1 <= n <= OBJ_ID_MAX:
                raise ConvertError("%s: the file name gives object id %d, not in 1 .. %d: give --obj-id"
                                   % (p, n, OBJ_ID_MAX))
        if len(paths) == 1 and named[0] is None:
            return [(1, 0, paths[0], "default: a single object")]
        missing = [p for n, p in zip(named, paths) if n is None]
        if missing:
            raise ConvertError("no object id for %s: name each file obj_NNNNNN.pkl (or .ply) or give "
                               "--obj-id, one per keypoint set, in order" % ", ".join(missing))
        ids, hows = named, ["file name"] * len(paths)
        origin = "from the file names"
    for i in sorted(set(ids)):
        same = [p for j, p in zip(ids, paths) if j == i]
        if len(same) > 1:
            raise ConvertError("object id %d given to %d keypoint sets (%s): %s; each object needs its "
                               "own id" % (i, len(same), origin, ", ".join(same)))
    return sorted(zip(ids, range(len(paths)), paths, hows))


# ---- the conversion -----------------------------------------------------------------------

def convert(checkpoint, out, keypoints=None, model_ply=None, obj_ids=None, diameters=None,
            graph_k=20, bn_eps=1e-5, visibility_ply=None, self_occlusion=True,
            visibility_viewpoints=2562, jobs=1, objects=None, dtype="f32"):
    """Convert; returns (config, n_tensors). Raises ConvertError or format.reader.CkpwError.

    `obj_ids`: one per keypoint set in the order given, or None for the ids of the file names
    (`object_slots`); the sets are stored in ascending id order, `diameters` and
    `visibility_ply` (given in the order of the sets) going with them.
    `self_occlusion=False` skips the r_so computation (stored as 0, "not computed");
    `visibility_viewpoints` (an icosphere vertex count, the paper's 2562) and `jobs` (worker
    processes) tune it. `objects`: config["objects"] (FORMAT §4.1) in slot order, or a
    function of the slot ids that returns it (None: empty slots, official decoding).
    `dtype`: "f32", or "f16" to store the float weights in half precision (round to nearest
    even; a weight beyond the F16 range is refused; the keypoints stay F32; convert/dtype.py).
    """
    import torch
    from ..format.writer import write_ckpw
    from .fold_bn import FoldError, fold_state_dict
    if dtype not in DTYPES:
        raise ConvertError("--dtype %r is not one of %s" % (dtype, ", ".join(DTYPES)))
    kp_inputs = _read_keypoint_inputs(keypoints or [], model_ply or [])  # cheap checks first
    n_obj = len(kp_inputs)
    if n_obj > MAX_OBJECTS:
        raise ConvertError("%d keypoint sets: at most %d objects" % (n_obj, MAX_OBJECTS))
    slots = object_slots([p for _, p, _ in kp_inputs], obj_ids)  # before the costly steps
    diam = list(diameters) if diameters else [0.0] * n_obj
    if len(diam) != n_obj:
        raise ConvertError("%d --diameter-mm values for %d keypoint sets" % (len(diam), n_obj))
    if not all(math.isfinite(d) and d >= 0 for d in diam):
        raise ConvertError("diameters %s must be finite and >= 0" % diam)
    meshes = _read_visibility_meshes(kp_inputs, visibility_ply or [])
    if not self_occlusion:
        meshes = None
    if meshes is not None:
        from .visibility import viewpoints
        try:
            viewpoints(visibility_viewpoints)
        except ValueError as e:
            raise ConvertError(str(e)) from None
    # slot order = ascending object id (the official obj_id - 1 rule); the per-set inputs follow
    perm = [i for _, i, _, _ in slots]
    ids = [oid for oid, _, _, _ in slots]
    kp_inputs = [kp_inputs[i] for i in perm]
    diam = [diam[i] for i in perm]
    if meshes is not None:
        meshes = [meshes[i] for i in perm]
    try:
        with open(checkpoint, "rb") as f:
            raw = f.read()
    except OSError as e:
        raise ConvertError("cannot read checkpoint '%s': %s" % (checkpoint, e.strerror or e)) from None
    sha = hashlib.sha256(raw).hexdigest()
    sd = load_checkpoint_bytes(raw, checkpoint)
    del raw
    for k, v in sd.items():
        if v.is_floating_point() and not bool(torch.isfinite(v).all()):
            raise ConvertError("checkpoint tensor '%s' contains NaN or Inf: refusing to convert" % k)
    shapes = {k: tuple(v.shape) for k, v in sd.items()}
    dtypes = {k: v.dtype for k, v in sd.items()}
    cfg = infer_config(shapes, graph_k=graph_k)
    if not 1 <= graph_k <= min(64, cfg["n_keypoints"]):
        raise ConvertError("--graph-k %d is not in 1..min(64, n_keypoints = %d)" % (graph_k, cfg["n_keypoints"]))
    order = _check_against_spec(shapes, dtypes, cfg)
    state = {}
    for k in order:
        v = sd[k].detach()
        if v.is_floating_point() and v.dtype != torch.float32:
            v = v.to(torch.float32)
        state[k] = v.contiguous().numpy()
    try:
        weights = fold_state_dict(state, eps=bn_eps)
    except FoldError as e:
        raise ConvertError(str(e)) from None
    try:
        weights = cast_weights(weights, dtype)
    except DtypeError as e:
        raise ConvertError("--dtype %s: %s" % (dtype, e)) from None

    sets = _keypoint_sets(kp_inputs, cfg["n_keypoints"])
    mm, nrm, knn = keypoint_arrays(sets, cfg["n_keypoints"], graph_k, names=[p for _, p, _ in kp_inputs])
    occl = _self_occlusion(meshes, visibility_viewpoints, jobs, ids) if meshes is not None else None
    if callable(objects):
        objects = objects(ids)

    cfg.update(n_objects=n_obj, obj_ids=ids, diameter_mm=diam, self_occlusion=occl,
               converter_version=("checkerpose-weights " + __version__)[:32],
               torch_version=torch.__version__[:32], source_sha256=sha, objects=objects)
    tensors = weights + [("keypoints.mm", mm), ("keypoints.normalized", nrm), ("keypoints.knn", knn)]
    write_ckpw(out, cfg, tensors)
    return cfg, len(tensors)


def add_convert_args(p):
    p.add_argument("--checkpoint", required=True, help="official checkpoint (torch zip) or bare state_dict")
    p.add_argument("--keypoints", action="extend", nargs="+", default=[], metavar="FPS.pkl",
                   help="official FPS pickle (obj_NNNNNN.pkl: object id NNNNNN); several for an LM "
                        "multi-object model, stored in ascending id order")
    p.add_argument("--model-ply", action="extend", nargs="+", default=[], metavar="OBJ.ply",
                   help="model mesh (mm) to sample keypoints from instead of --keypoints")
    p.add_argument("--obj-id", action="extend", nargs="+", type=int, default=[], metavar="N",
                   help="object id of each keypoint set, in order (wins over the file names); default: "
                        "the id in each file name obj_NNNNNN.pkl / .ply, or 1 for a single set "
                        "without one; several sets must each have an id, all different")
    p.add_argument("--diameter-mm", action="extend", nargs="+", type=float, default=[], metavar="D",
                   help="object diameter of each keypoint set (default 0 = unknown)")
    p.add_argument("--visibility-ply", action="extend", nargs="+", default=[], metavar="OBJ.ply",
                   help="the mesh (mm) of each --keypoints set, scored for self-occlusion r_so")
    p.add_argument("--no-self-occlusion", action="store_true",
                   help="do not compute r_so from the meshes (stored as 0: not computed)")
    p.add_argument("--visibility-viewpoints", type=int, default=2562, metavar="N",
                   help="icosphere viewpoints of the r_so computation (10*4^k+2; the paper's 2562)")
    p.add_argument("--jobs", type=int, default=1, help="worker processes for the r_so computation")
    p.add_argument("--graph-k", type=int, default=20, help="k of the static kNN graph, self included (official 20)")
    p.add_argument("--bn-eps", type=float, default=1e-5,
                   help="BatchNorm eps (not stored in checkpoints; official 1e-5)")
    p.add_argument("--dtype", choices=DTYPES, default="f32",
                   help="storage of the float weights: f32, or f16 (half the size; the keypoints stay "
                        "f32; a weight beyond +-65504 is refused)")
    p.add_argument("--out", required=True, help="output .ckpw path")
    from .metadata import add_metadata_args
    return add_metadata_args(p)


def run_convert(args):
    from .metadata import describe, objects_from_args
    cfg, n = convert(args.checkpoint, args.out, keypoints=args.keypoints, model_ply=args.model_ply,
                     obj_ids=args.obj_id, diameters=args.diameter_mm, graph_k=args.graph_k,
                     bn_eps=args.bn_eps, visibility_ply=args.visibility_ply,
                     self_occlusion=not args.no_self_occlusion,
                     visibility_viewpoints=args.visibility_viewpoints, jobs=args.jobs,
                     objects=lambda ids: objects_from_args(args, ids), dtype=args.dtype)
    print("%s: %s, %d keypoints x %d object(s), %d tensors" % (
        args.out, BACKBONE_NAMES[cfg["backbone"]], cfg["n_keypoints"], cfg["n_objects"], n))
    for slot, (oid, _, path, how) in enumerate(object_slots(args.keypoints or args.model_ply, args.obj_id)):
        print("  slot %d: obj_id %d <- %s (%s)" % (slot, oid, path, how))
    for line in describe(cfg["objects"], cfg["obj_ids"]):
        print(line)
    if cfg["self_occlusion"]:
        from .visibility import SEVERE_FRACTION
        for oid, r in zip(cfg["obj_ids"], cfg["self_occlusion"]):
            print("  obj %d: self-occlusion r_so(0.2/0.3/0.4) = %.4f/%.4f/%.4f%s" % (
                oid, r[0], r[1], r[2], " (severe: visible-mask filter by default)" if r[2] >= SEVERE_FRACTION else ""))
    return 0
