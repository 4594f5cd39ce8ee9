"""A `.ckpw` file as a PyTorch reference network (the inverse of BN folding, exactly).

Each BN-folded layer X (stored as `X.weight` = s·W and `X.bias` = β + s·(b − μ), FORMAT §6)
goes back into the official module layout with its BatchNorm set to the identity affine map
γ = 1, μ = 0, σ² = 1 − eps (so √(σ² + eps) = 1 exactly) and β = the folded bias. The network
then computes W'·x + b' where the official one computed BN(W·x + b): the same function, up to
the float32 rounding of the folded weights. Layers without a BN load as they are; the
keypoints and the kNN graph come from the file (the graph is checked against the one the
reference recomputes). Used by `evaluate --weights` to run the very file the C library runs.
F16 weights are widened exactly to float32, as the C loader does.
"""

from __future__ import annotations

from typing import Tuple

import numpy as np
import torch

from ..format import BACKBONE_NAMES, KEYPOINTS_KNN, KEYPOINTS_MM
from ..format import schema
from ..format.reader import CkpwFile, read_file
from .network import BN_EPS, CheckerPoseConfig, PoseNetGNNskip, default_config


def config_of(f: CkpwFile) -> CheckerPoseConfig:
    c = f.config
    return default_config(
        BACKBONE_NAMES[c["backbone"]], backbone_width=int(c.get("backbone_width", 0)),
        n_keypoints=c["n_keypoints"], graph_k=c["graph_k"], init_gnn_layers=c["init_gnn_layers"],
        refine_gnn_layers=c["refine_gnn_layers"], code_bits=c["code_bits"], local_k=c["local_k"],
        num_filters=c["num_filters"], query_dims=tuple(c["query_dims"]), input_size=c["input_size"],
        edge_slope=float(c["edge_slope"]), mlp_slope=float(c["mlp_slope"]),
        padding_ratio=float(c["padding_ratio"]), mean=tuple(c["mean"]), std=tuple(c["std"]),
        channel_order="BGR" if c["channel_order"] else "RGB")


def official_state_dict(f: CkpwFile, eps: float = BN_EPS) -> dict:
    """The official-layout state_dict whose folding gives back the file's tensors."""
    spec = schema.official_state_dict_spec(f.config)
    keys = [k for k, _, _ in spec]
    bn_source = {bn: schema.bn_source_layer(bn) for bn in schema.bn_prefixes(keys)}
    sd = {}
    for key, shape, dtype in spec:
        layer, _, leaf = key.rpartition(".")
        if dtype != "float32":  # num_batches_tracked
            sd[key] = torch.zeros((), dtype=torch.int64)
            continue
        if layer in bn_source:  # a BatchNorm: identity affine map with the folded bias as beta
            src = bn_source[layer]
            c = shape[0]
            sd[key] = {
                "weight": torch.ones(c),
                "bias": torch.from_numpy(np.array(f.array(schema.rename(src) + ".bias"), np.float32)),
                "running_mean": torch.zeros(c),
                "running_var": torch.full((c,), 1.0 - eps, dtype=torch.float32),
            }[leaf]
            continue
        arr = np.array(f.array(schema.rename(key)), np.float32)
        if tuple(arr.shape) != tuple(shape):
            raise ValueError("%s: file shape %s, official %s" % (key, arr.shape, shape))
        sd[key] = torch.from_numpy(arr)
    return sd


def load_reference(path, obj_index: int = 0) -> Tuple[PoseNetGNNskip, np.ndarray, CkpwFile]:
    """(reference network in eval mode, keypoints mm [N,3] of obj_index, the file)."""
    f = read_file(path)
    cfg = config_of(f)
    kps = np.array(f.array(KEYPOINTS_MM), np.float64)
    model = PoseNetGNNskip(cfg, list(kps))
    model.load_state_dict(official_state_dict(f), strict=True)
    knn = np.array(f.array(KEYPOINTS_KNN))
    for o in range(knn.shape[0]):  # the same *sets* of neighbours (order within a row may differ)
        if not np.array_equal(np.sort(knn[o], axis=1), np.sort(model.knn_idx[o].numpy(), axis=1)):
            raise ValueError("%s: the stored kNN graph of object slot %d differs from the recomputed one" % (path, o))
    return model.eval(), kps[obj_index], f
