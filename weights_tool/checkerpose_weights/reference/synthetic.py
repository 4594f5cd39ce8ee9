"""Synthetic official-format checkpoints and FPS keypoint files for tests.

``make-checkpoint`` builds the reference network with a deterministic (seeded) random
init and non-trivial BatchNorm statistics, and saves it exactly like the official
training script does::

    torch.save({'model_state_dict': sd, 'optimizer_state_dict': {},
                'iteration_step': int, 'best_score': numpy.float64(x)}, path)

BatchNorm statistics are chosen by a one-pass calibration on a seeded random RoI: every
BN's input is measured, the producing conv is rescaled per output channel so the
channel's variance becomes a random target in [0.5, 2], and ``running_var`` /
``running_mean`` are set near (not exactly at) the measured statistics.  γ has random
sign (~25 % negative, so the EdgeConv max/min sign matters), β ≠ 0.  This keeps every
activation O(1) through the whole network, so logits are O(1) and the ids are diverse.

``make-keypoints`` writes the official FPS pickle format
``{"npoint": 4096, "id": int64 array, "xyz": float64 [4096, 3] mm}`` from a seeded random
closed surface about the size of a LINEMOD object (~100 mm), sampled with the official FPS rule
(`convert.fps`) and written by `convert.safe_pickle.write_fps_pkl`. Official checkpoints are
loaded by `convert.checkpoint.load_checkpoint`.
"""

from __future__ import annotations

import argparse
import math
import os
import re
from typing import Dict, Optional, Sequence

import numpy as np
import torch
import torch.nn as nn

from ..convert.fps import farthest_point_sampling
from ..convert.safe_pickle import load_fps_pkl, write_fps_pkl
from .golden import random_roi_tensor
from .network import (
    BACKBONES,
    NAMED_CONFIGS,
    BasicBlock,
    Bottleneck,
    PoseNetGNNskip,
    default_config,
)

__all__ = [
    "bn_producers",
    "init_random_weights",
    "make_random_model",
    "make_checkpoint",
    "save_official_checkpoint",
    "random_object_points",
    "make_keypoints",
    "add_make_checkpoint_args",
    "run_make_checkpoint",
    "add_make_keypoints_args",
    "run_make_keypoints",
]


# --------------------------------------------------------------------------------------
# random init with calibrated BatchNorm statistics
# --------------------------------------------------------------------------------------


def bn_producers(model: nn.Module) -> Dict[str, str]:
    """Map each BatchNorm's name to the name of the layer that feeds it.

    ``P.bnN`` follows ``P.convN``; ``P.K`` (K an integer) follows ``P.(K-1)``.
    """
    mods = dict(model.named_modules())
    out = {}
    for name, m in mods.items():
        if not isinstance(m, nn.BatchNorm2d):
            continue
        head, _, last = name.rpartition(".")
        mm = re.fullmatch(r"bn(\d+)", last)
        if mm:
            src = f"{head}.conv{mm.group(1)}" if head else f"conv{mm.group(1)}"
        elif last.isdigit():
            src = f"{head}.{int(last) - 1}"
        else:
            raise ValueError(f"cannot find the producer of BN {name}")
        prod = mods.get(src)
        if not isinstance(prod, (nn.Conv2d, nn.ConvTranspose2d)) or prod.bias is not None:
            raise ValueError(f"BN {name}: producer {src} is not a bias-free conv")
        out[name] = src
    return out


_FINAL_LAYERS = re.compile(r"^(init_net\.mlp|refine_net\.\d+\.query_block\.mlps\.4|seg_block)$")


def _gen_normal(gen, shape, std):
    return torch.randn(*shape, generator=gen) * std


def _gen_uniform(gen, shape, lo, hi):
    return torch.rand(*shape, generator=gen) * (hi - lo) + lo


def _random_gamma(gen, c, neg_p=0.25, lo=0.5, hi=1.5):
    mag = _gen_uniform(gen, (c,), lo, hi)
    sign = torch.where(torch.rand(c, generator=gen) < neg_p, -1.0, 1.0)
    return mag * sign


def _calibration_roi(seed: int, size: int, cfg) -> torch.Tensor:
    return random_roi_tensor(seed, size, cfg.mean, cfg.std).unsqueeze(0)


@torch.no_grad()
def init_random_weights(model: PoseNetGNNskip, seed: int, iteration_step: int = 1000) -> None:
    """Deterministic random init (He-style) + calibrated, non-trivial BN statistics."""
    gen = torch.Generator().manual_seed(int(seed))
    # the last BN of each residual branch gets a smaller |gamma| so the identity paths of
    # the deep backbones do not grow the activations block after block
    residual_last = set()
    for name, m in model.named_modules():
        if isinstance(m, BasicBlock):
            residual_last.add(f"{name}.bn2")
        elif isinstance(m, Bottleneck):
            residual_last.add(f"{name}.bn3")
    for name, m in model.named_modules():
        if isinstance(m, (nn.Conv2d, nn.Linear)):
            w = m.weight
            fan_in = w.shape[1] * (w[0, 0].numel() if w.dim() > 2 else 1)
            std = 1.0 / math.sqrt(fan_in) if _FINAL_LAYERS.match(name) else math.sqrt(2.0 / fan_in)
            w.copy_(_gen_normal(gen, w.shape, std))
            if m.bias is not None:
                m.bias.copy_(_gen_uniform(gen, m.bias.shape, -0.1, 0.1))
        elif isinstance(m, nn.ConvTranspose2d):
            w = m.weight  # [in, out, k, k]
            fan_in = w.shape[0] * w.shape[2] * w.shape[3] / 4.0
            w.copy_(_gen_normal(gen, w.shape, math.sqrt(2.0 / fan_in)))
        elif isinstance(m, nn.BatchNorm2d):
            c = m.num_features
            lo, hi = (0.25, 0.6) if name in residual_last else (0.5, 1.5)
            m.weight.copy_(_random_gamma(gen, c, 0.25, lo, hi))
            m.bias.copy_(_gen_normal(gen, (c,), 0.2))
            m.running_mean.zero_()
            m.running_var.fill_(1.0)
            m.num_batches_tracked.fill_(int(iteration_step))

    # one-pass calibration: a forward pre-hook on every BN measures its input, rescales the
    # producing conv (and the tensor in flight, which is the same thing) per channel to a
    # random target variance and sets the running statistics near the measured ones
    mods = dict(model.named_modules())
    producers = bn_producers(model)
    handles = []

    def make_hook(bn: nn.BatchNorm2d, prod: nn.Module):
        def hook(_mod, inputs):
            x = inputs[0]
            dims = [d for d in range(x.dim()) if d != 1]
            mean = x.mean(dim=dims)
            var = x.var(dim=dims, unbiased=False)
            c = bn.num_features
            target = _gen_uniform(gen, (c,), 0.5, 2.0)
            scale = torch.where(var > 1e-12, torch.sqrt(target / var.clamp_min(1e-12)),
                                torch.ones_like(var))
            if isinstance(prod, nn.ConvTranspose2d):
                prod.weight.mul_(scale.view(1, -1, 1, 1))
            else:
                prod.weight.mul_(scale.view(-1, *([1] * (prod.weight.dim() - 1))))
            shape = [1] * x.dim()
            shape[1] = -1
            x = x * scale.view(shape)
            new_var = var * scale * scale
            bn.running_mean.copy_(mean * scale + 0.1 * torch.sqrt(new_var.clamp_min(1e-6))
                                  * _gen_normal(gen, (c,), 1.0))
            bn.running_var.copy_(torch.where(var > 1e-12, new_var, target)
                                 * _gen_uniform(gen, (c,), 0.8, 1.25))
            return (x,)

        return hook

    def centre_hook(mod, _inputs, out):
        # final logit layers: shift the bias so each output channel is centred over the
        # keypoints / pixels (plus a small random offset): every bit is set for roughly
        # half of the keypoints, so the ids spread over the grid
        dims = [d for d in range(out.dim()) if d != (1 if isinstance(mod, nn.Conv2d) else out.dim() - 1)]
        mean = out.mean(dim=dims)
        shift = -mean + _gen_uniform(gen, mean.shape, -0.2, 0.2)
        mod.bias.add_(shift)
        shape = [1] * out.dim()
        shape[1 if isinstance(mod, nn.Conv2d) else out.dim() - 1] = -1
        return out + shift.view(shape)

    for bn_name, src in producers.items():
        handles.append(mods[bn_name].register_forward_pre_hook(make_hook(mods[bn_name], mods[src])))
    for name, m in mods.items():
        if _FINAL_LAYERS.match(name):
            handles.append(m.register_forward_hook(centre_hook))
    was_training = model.training
    model.eval()
    try:
        model.forward_batch(_calibration_roi(seed + 7919, model.cfg.input_size, model.cfg), 0)
    finally:
        for h in handles:
            h.remove()
    model.train(was_training)


def make_random_model(backbone: str, seed: int, keypoints_list: Optional[Sequence] = None,
                      keypoints_seed: Optional[int] = None, iteration_step: int = 1000,
                      **config) -> PoseNetGNNskip:
    """Reference model with the deterministic random init of :func:`init_random_weights`.

    Without ``keypoints_list`` the calibration graph comes from :func:`make_keypoints`
    with ``keypoints_seed`` (default: ``seed``).
    """
    cfg = default_config(backbone, **config)
    if keypoints_list is None:
        kseed = seed if keypoints_seed is None else keypoints_seed
        keypoints_list = [make_keypoints(kseed, max(cfg.n_keypoints, 64))["xyz"]]
    model = PoseNetGNNskip(cfg, keypoints_list)
    init_random_weights(model, seed, iteration_step)
    return model.eval()


def save_official_checkpoint(sd: Dict[str, torch.Tensor], path: "os.PathLike[str] | str",
                             iteration_step: int, best_score: float) -> None:
    """Save like the official ``utils.py`` (zip format, no ``module.`` prefix)."""
    sd = {k: v.detach().cpu().contiguous().clone() for k, v in sd.items()}
    torch.save(
        {
            "model_state_dict": sd,
            "optimizer_state_dict": {},
            "iteration_step": int(iteration_step),
            "best_score": np.float64(best_score),
        },
        path,
    )


def make_checkpoint(backbone: str, seed: int, out: "os.PathLike[str] | str",
                    keypoints_list: Optional[Sequence] = None,
                    keypoints_seed: Optional[int] = None, **config) -> PoseNetGNNskip:
    """Build, init and save a synthetic official checkpoint; returns the model."""
    rng = np.random.default_rng(seed)
    step = int(rng.integers(1000, 400000))
    model = make_random_model(backbone, seed, keypoints_list, keypoints_seed, iteration_step=step,
                              **config)
    save_official_checkpoint(model.state_dict(), out, step, float(rng.uniform(0.3, 0.9)))
    return model


# --------------------------------------------------------------------------------------
# keypoints
# --------------------------------------------------------------------------------------


def random_object_points(seed: int, n_vertices: int = 12000) -> np.ndarray:
    """A seeded random closed, lumpy surface of roughly LINEMOD-object size (mm, float64).

    Origin at the centre of its bounding box, like the BOP models.
    """
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n_vertices, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    axes = rng.uniform(30.0, 60.0, size=3)
    r = np.ones(n_vertices)
    for _ in range(6):  # random smooth bumps
        c = rng.normal(size=3)
        c /= np.linalg.norm(c)
        r += rng.uniform(-0.25, 0.35) * np.exp(-(1.0 - d @ c) / rng.uniform(0.05, 0.4))
    pts = d * r[:, None] * axes[None, :]
    pts += rng.normal(scale=0.3, size=pts.shape)
    pts -= (pts.min(axis=0) + pts.max(axis=0)) / 2.0
    return pts


def make_keypoints(seed: int, n: int = 4096, n_vertices: Optional[int] = None) -> dict:
    """Official FPS dict ``{"npoint": n, "id": int64 [n], "xyz": float64 [n, 3]}``."""
    nv = n_vertices if n_vertices is not None else max(3 * n, 2048)
    if n > nv:
        raise ValueError(f"cannot pick {n} of {nv} points")
    ids, xyz = farthest_point_sampling(random_object_points(seed, nv), n)
    return {"npoint": int(n), "id": ids, "xyz": xyz}


# --------------------------------------------------------------------------------------
# CLI glue (called by __main__.py)
# --------------------------------------------------------------------------------------


def _add_config_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", choices=sorted(NAMED_CONFIGS), default="official",
                   help="named base configuration (small: resnet18 w32, 128², 64 keypoints, "
                        "32x32 grid); the options below override it")
    p.add_argument("--backbone-width", type=int, default=None,
                   help="ResNet base width (0 = official 64)")
    p.add_argument("--n-keypoints", type=int, default=None, help="keypoints N (official 512)")
    p.add_argument("--graph-k", type=int, default=None, help="kNN k incl. self (official 20)")
    p.add_argument("--input-size", type=int, default=None, help="RoI size (official 256)")
    p.add_argument("--code-bits", type=int, default=None, help="res_log2 (official 6)")
    p.add_argument("--init-gnn-layers", type=int, default=None, help="official 2")
    p.add_argument("--refine-gnn-layers", type=int, default=None, help="official 3")
    p.add_argument("--num-filters", type=int, default=None, help="official 256")
    p.add_argument("--query-dims", type=str, default=None, help="e.g. 256,256,64 (official)")


def _config_overrides(args: argparse.Namespace) -> dict:
    kw = {k: v for k, v in NAMED_CONFIGS[getattr(args, "config", "official")].items() if k != "backbone"}
    if getattr(args, "backbone_width", None) is not None:
        kw["backbone_width"] = args.backbone_width
    for key in ("n_keypoints", "graph_k", "input_size", "code_bits", "init_gnn_layers",
                "refine_gnn_layers", "num_filters"):
        v = getattr(args, key, None)
        if v is not None:
            kw[key] = v
    if getattr(args, "query_dims", None):
        kw["query_dims"] = tuple(int(t) for t in str(args.query_dims).split(","))
    return kw


def add_make_checkpoint_args(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    p.add_argument("--backbone", choices=BACKBONES, default=None,
                   help="default: the --config's backbone (official: required)")
    p.add_argument("--seed", type=int, required=True)
    p.add_argument("--out", required=True, help="output checkpoint path")
    p.add_argument("--keypoints", action="append", default=None,
                   help="FPS .pkl used for the BN calibration graph (repeatable); default: "
                        "synthetic keypoints from --keypoints-seed")
    p.add_argument("--keypoints-seed", type=int, default=None,
                   help="seed of the synthetic calibration keypoints (default: --seed)")
    _add_config_args(p)
    return p


def run_make_checkpoint(args: argparse.Namespace) -> int:
    torch.set_num_threads(min(2, torch.get_num_threads()))
    kps = None
    if args.keypoints:
        kps = [load_fps_pkl(p)["xyz"] for p in args.keypoints]
    backbone = args.backbone or NAMED_CONFIGS[args.config].get("backbone")
    if backbone is None:
        raise SystemExit("make-checkpoint: --backbone is required with --config official")
    make_checkpoint(backbone, args.seed, args.out, kps, args.keypoints_seed,
                    **_config_overrides(args))
    print(f"wrote {args.out}")
    return 0


def add_make_keypoints_args(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    p.add_argument("--seed", type=int, required=True)
    p.add_argument("--n", type=int, default=4096, help="points to store (official 4096)")
    p.add_argument("--out", required=True, help="output FPS .pkl")
    return p


def run_make_keypoints(args: argparse.Namespace) -> int:
    if args.n < 1:
        raise SystemExit("--n must be >= 1")
    write_fps_pkl(args.out, make_keypoints(args.seed, args.n))
    print(f"wrote {args.out}")
    return 0
