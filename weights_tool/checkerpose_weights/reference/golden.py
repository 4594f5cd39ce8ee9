"""Golden reference outputs of the PyTorch reference network, and their comparison.

``golden`` writes raw little-endian files plus ``DIR/index.json``::

    {"outputs": {NAME: {"file": F, "dtype": "float32" | "int32", "shape": [...]}, ...},
     "meta": {...informational...}}

with NAME in ``input`` [3,S,S], ``roi_logits`` [N], ``x_logits`` [B,N], ``y_logits`` [B,N]
(B = code bits, MSB first), ``seg_logits`` [2,G,G], ``x_id`` [N], ``y_id`` [N]. The forward
runs in float64 by default (``--dtype``), the files hold float32.

``compare A B`` treats A as the reference and fails (exit 1) if any logit's rel-L2 error
exceeds ``--rel-tol`` (1e-4), if an id output agrees on fewer than ``--min-id-agreement``
(99.5 %) of the keypoints, or if an id mismatch's first differing bit has a reference
|logit| >= ``--logit-eps`` (1e-3), i.e. is not a near-tie.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
from pathlib import Path
from typing import Dict, List, Sequence, Tuple

import numpy as np
import torch

from ..convert.checkpoint import load_checkpoint
from ..convert.safe_pickle import load_fps_pkl
from .network import OUTPUT_NAMES, PoseNetGNNskip, config_from_state_dict

__all__ = [
    "GOLDEN_NAMES",
    "random_roi_image",
    "preprocess_roi",
    "random_roi_tensor",
    "run_reference",
    "write_golden",
    "read_golden",
    "compare_golden",
    "add_golden_args",
    "run_golden",
    "add_compare_args",
    "run_compare",
]

GOLDEN_NAMES = ("input",) + OUTPUT_NAMES
_FLOAT_NAMES = ("input", "roi_logits", "x_logits", "y_logits", "seg_logits")
_ID_LOGITS = {"x_id": "x_logits", "y_id": "y_logits"}


# --------------------------------------------------------------------------------------
# input
# --------------------------------------------------------------------------------------


def random_roi_image(seed: int, size: int = 256) -> np.ndarray:
    """A seeded random uint8 HxWx3 image (channel order as stored: BGR for the official
    model): smooth random colour field plus pixel noise, so it looks a little like a crop."""
    rng = np.random.default_rng(seed)
    g = 9
    coarse = rng.uniform(0, 255, size=(g, g, 3))
    t = np.linspace(0, g - 1, size)
    i0 = np.clip(np.floor(t).astype(int), 0, g - 2)
    f = (t - i0)[:, None]
    rows = coarse[i0] * (1 - f)[:, :, None] + coarse[i0 + 1] * f[:, :, None]  # [size, g, 3]
    f2 = (t - i0)[None, :, None]
    img = rows[:, i0] * (1 - f2) + rows[:, i0 + 1] * f2  # [size, size, 3]
    img = img + rng.normal(scale=24.0, size=img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def preprocess_roi(img: np.ndarray, mean: Sequence[float], std: Sequence[float]) -> np.ndarray:
    """uint8 HxWx3 -> float32 3xHxW, channel c = (v/255 - mean[c]) / std[c] (no channel swap)."""
    x = img.astype(np.float32) / np.float32(255.0)
    x = (x - np.asarray(mean, dtype=np.float32)) / np.asarray(std, dtype=np.float32)
    return np.ascontiguousarray(x.transpose(2, 0, 1), dtype=np.float32)


def random_roi_tensor(seed: int, size: int, mean: Sequence[float], std: Sequence[float]) -> torch.Tensor:
    return torch.from_numpy(preprocess_roi(random_roi_image(seed, size), mean, std))


# --------------------------------------------------------------------------------------
# golden files
# --------------------------------------------------------------------------------------


@torch.no_grad()
def run_reference(model: PoseNetGNNskip, x: torch.Tensor, obj_index: int = 0,
                  dtype: torch.dtype = torch.float64) -> Dict[str, np.ndarray]:
    """Forward in eval mode on the float32 input; returns numpy arrays (logits rounded to float32,
    ids as int32) incl. ``input``.

    dtype float64 (default) runs a float64 copy of the model (the caller's model is not changed):
    the exact oracle. Two float32 implementations of hrnet_w18 (PyTorch's and the C library's)
    are each ~7e-5 rel-L2 from it on the deepest logits, so a float32 golden would put the
    comparison's own noise (~1e-4, their difference) at the tolerance."""
    model.eval()
    if dtype != torch.float32:
        model = copy.deepcopy(model).to(dtype)
    out = model(x.unsqueeze(0).to(torch.float32).to(dtype), obj_index)
    res = {"input": x.cpu().numpy().astype(np.float32)}
    for name in OUTPUT_NAMES:
        v = out[name].cpu().numpy()
        res[name] = v.astype(np.int32) if name in _ID_LOGITS else v.astype(np.float32)
    return res


def write_golden(out_dir: "os.PathLike[str] | str", arrays: Dict[str, np.ndarray], meta: dict | None = None) -> Path:
    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    index = {"outputs": {}}
    for name in GOLDEN_NAMES:
        a = arrays[name]
        dt = "int32" if name in _ID_LOGITS else "float32"
        fname = f"{name}.bin"
        (d / fname).write_bytes(np.ascontiguousarray(a, dtype="<i4" if dt == "int32" else "<f4").tobytes())
        index["outputs"][name] = {"file": fname, "dtype": dt, "shape": [int(s) for s in a.shape]}
    if meta:
        index["meta"] = meta
    (d / "index.json").write_text(json.dumps(index, indent=2) + "\n")
    return d / "index.json"


def read_golden(d: "os.PathLike[str] | str") -> Dict[str, np.ndarray]:
    d = Path(d)
    index = json.loads((d / "index.json").read_text())
    out = {}
    for name, ent in index["outputs"].items():
        if ent["dtype"] not in ("float32", "int32"):
            raise ValueError(f"{d}: {name}: unsupported dtype {ent['dtype']!r}")
        fname = ent["file"]
        if os.path.basename(fname) != fname:
            raise ValueError(f"{d}: {name}: file name must be plain, got {fname!r}")
        shape = tuple(int(s) for s in ent["shape"])
        dt = "<i4" if ent["dtype"] == "int32" else "<f4"
        raw = (d / fname).read_bytes()
        expect = int(np.prod(shape, dtype=np.int64)) * 4
        if len(raw) != expect:
            raise ValueError(f"{d}: {name}: {len(raw)} bytes, expected {expect}")
        out[name] = np.frombuffer(raw, dtype=dt).reshape(shape)
    return out


def compare_golden(a_dir, b_dir, rel_tol: float = 1e-4, min_id_agreement: float = 0.995,
                   logit_eps: float = 1e-3) -> Tuple[bool, List[str]]:
    """Compare golden dirs (A = reference).  Returns (ok, report lines)."""
    a, b = read_golden(a_dir), read_golden(b_dir)
    ok = True
    lines = []
    for name in GOLDEN_NAMES:
        if name not in a:
            lines.append(f"{name:11s} missing in A  FAIL")
            ok = False
            continue
        if name not in b:
            lines.append(f"{name:11s} missing in B  FAIL")
            ok = False
            continue
        ra, rb = a[name], b[name]
        if ra.shape != rb.shape:
            lines.append(f"{name:11s} shape {list(ra.shape)} vs {list(rb.shape)}  FAIL")
            ok = False
            continue
        if name in _ID_LOGITS:
            ia, ib = ra.astype(np.int64), rb.astype(np.int64)
            same = ia == ib
            frac = float(same.mean()) if same.size else 1.0
            logits = a.get(_ID_LOGITS[name])
            decisive = 0
            worst = 0.0
            for n in np.nonzero(~same)[0]:
                diff = int(ia[n] ^ ib[n])
                if logits is None or diff <= 0:
                    decisive += 1
                    continue
                nbits = logits.shape[0]
                t = nbits - diff.bit_length()  # row of the first (most significant) differing bit
                if t < 0:
                    decisive += 1
                    continue
                mag = abs(float(logits[t, n]))
                worst = max(worst, mag)
                if mag >= logit_eps:
                    decisive += 1
            good = frac >= min_id_agreement and decisive == 0
            ok &= good
            lines.append(f"{name:11s} identical={frac * 100:.3f}% mismatched={int((~same).sum())} "
                         f"decisive={decisive} max_ref_|logit|_at_flip={worst:.3g}  "
                         f"{'OK' if good else 'FAIL'}")
        else:
            fa, fb = ra.astype(np.float64), rb.astype(np.float64)
            finite = bool(np.all(np.isfinite(fb)))
            denom = float(np.linalg.norm(fa))
            err = float(np.linalg.norm(fa - fb))
            rel = err / denom if denom > 0 else (0.0 if err == 0 else float("inf"))
            mx = float(np.max(np.abs(fa - fb))) if fa.size else 0.0
            good = finite and rel <= rel_tol
            ok &= good
            lines.append(f"{name:11s} rel_l2={rel:.3e} max_abs={mx:.3e}"
                         f"{'' if finite else ' non-finite'}  {'OK' if good else 'FAIL'}")
    return ok, lines


# --------------------------------------------------------------------------------------
# CLI glue
# --------------------------------------------------------------------------------------


def add_golden_args(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    p.add_argument("--checkpoint", required=True, help="official-format checkpoint")
    p.add_argument("--keypoints", action="append", required=True,
                   help="FPS .pkl (repeat for the LM multi-object variant, in object order)")
    p.add_argument("--obj-index", type=int, default=0, help="index into the --keypoints list")
    p.add_argument("--seed", type=int, required=True, help="seed of the random input RoI")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--graph-k", type=int, default=20, help="kNN k incl. self (official 20)")
    p.add_argument("--factorised", action="store_true",
                   help="use the exact factorised EdgeConv (faster; default: literal official form)")
    p.add_argument("--dtype", choices=("float64", "float32"), default="float64",
                   help="precision of the reference forward (default float64, the exact oracle; the files "
                        "hold float32 either way)")
    return p


def run_golden(args: argparse.Namespace) -> int:
    torch.set_num_threads(min(2, torch.get_num_threads()))
    ck = load_checkpoint(args.checkpoint)
    sd = ck["model_state_dict"]
    cfg = config_from_state_dict(sd, graph_k=args.graph_k)
    kps = [load_fps_pkl(p)["xyz"] for p in args.keypoints]
    model = PoseNetGNNskip(cfg, kps)
    model.load_state_dict(sd, strict=True)
    model.set_factorised_edgeconv(bool(getattr(args, "factorised", False)))
    model.eval()
    x = random_roi_tensor(args.seed, cfg.input_size, cfg.mean, cfg.std)
    dtype = torch.float32 if getattr(args, "dtype", "float64") == "float32" else torch.float64
    arrays = run_reference(model, x, args.obj_index, dtype)
    meta = {
        "reference_dtype": str(dtype).replace("torch.", ""),
        "backbone": cfg.backbone,
        "config": cfg.to_dict(),
        "seed": int(args.seed),
        "obj_index": int(args.obj_index),
        "checkpoint": os.path.basename(str(args.checkpoint)),
        "keypoints": [os.path.basename(str(p)) for p in args.keypoints],
        "torch_version": torch.__version__,
    }
    path = write_golden(args.out, arrays, meta)
    print(f"wrote {path}")
    return 0


def add_compare_args(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    p.add_argument("a", help="reference golden dir")
    p.add_argument("b", help="golden dir to check")
    p.add_argument("--rel-tol", type=float, default=1e-4)
    p.add_argument("--min-id-agreement", type=float, default=0.995)
    p.add_argument("--logit-eps", type=float, default=1e-3)
    return p


def run_compare(args: argparse.Namespace) -> int:
    ok, lines = compare_golden(args.a, args.b, args.rel_tol, args.min_id_agreement, args.logit_eps)
    for line in lines:
        print(line)
    print("PASS" if ok else "FAIL")
    return 0 if ok else 1

