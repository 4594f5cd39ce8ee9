"""`python -m checkerpose_weights train`: train a CheckerPose network on a BOP-format dataset.

The recipe follows the official `pretrain.py` + `train.py` (Lian & Ling, ICCV 2023) in spirit,
sized for a CPU:

- Data: one object's train split (the project's `synth-bop` renders, or any BOP split with
  `mask`/`mask_visib`). Instances with visib_fract < --min-visib are skipped (official
  `train_obj_visible_theshold` 0.2). Keypoints: the first n farthest-point samples of the model
  PLY, the same rule `convert --model-ply` uses, so the converted model gets the same points.
- Input: the official RoI rule (`aug_Bbox`): the GT box (bbox_visib, official; or bbox_obj,
  chosen at random per sample here) is shifted by U(-0.25, 0.25)·(w, h), scaled by
  U(0.75, 1.25), padded ×1.5, squared (`crop_box`), zero-filled outside the image, bilinear
  resized to input_size² (no antialias, like cv2 INTER_LINEAR), BGR, ImageNet-normalised as the
  config says; colour augmentation (probability 0.8) of the kinds GDR-Net's pipeline uses:
  brightness, per-channel gain, contrast, blur, noise, coarse dropout.
- Targets: each keypoint's projection in the crop box gives its roi bit and its code_bits-bit
  x/y cell codes (`gt_codes.gt_ids`, the official top-left-cell encoding).
- Losses (official `losses/`): BCE on the roi bit over all keypoints; BCE on the x/y code bits
  masked to the keypoints inside the RoI; L1 between sigmoid(seg) and the nearest-resized visible
  and full masks (weights 1, 1).
- Schedule: the paper's pretraining of the initial bits first (--pretrain-steps: backbone + init
  head only, no decoder), then the full network with every refinement stage active (official
  LM-O `stage_start_steps 0_0_0`). AdamW (fused), linear warm-up then cosine decay.
- Checkpoints: RUN_DIR/checkpoints/<step> in the official file format (`model_state_dict`,
  `optimizer_state_dict`, `iteration_step`, `best_score`), every --ckpt-minutes and at the end,
  the last 3 kept. --resume continues from the newest one; every step's batch and augmentation
  come from a generator seeded by (seed, step), so a resumed run sees exactly the samples the
  uninterrupted run would have, and the loss curve in RUN_DIR/train_log.csv continues.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import time
from typing import Dict, List, Optional

import numpy as np
import torch
import torch.nn.functional as F

from ..convert.fps import farthest_point_sampling
from ..convert.ply import read_ply_vertices
from ..convert.safe_pickle import write_fps_pkl
from ..reference.network import NAMED_CONFIGS, PoseNetGNNskip, named_config
from .gt_codes import crop_box, gt_ids, iter_split_images, load_json
from .meshes import read_png

LOG_FIELDS = ("step", "phase", "lr", "loss", "loss_roi", "loss_x", "loss_y", "loss_seg_visib",
              "loss_seg_full", "roi_acc", "bit_acc", "sec_per_step", "wall_s")
KEEP_CHECKPOINTS = 3


# --------------------------------------------------------------------------------------------- data

class Instance:
    """One object instance, pre-cropped around its box with a margin that covers every jitter."""

    __slots__ = ("rgb", "masks", "ox", "oy", "uv", "bbox_obj", "bbox_visib", "key")

    def __init__(self, rgb, masks, ox, oy, uv, bbox_obj, bbox_visib, key):
        self.rgb, self.masks, self.ox, self.oy = rgb, masks, ox, oy
        self.uv, self.bbox_obj, self.bbox_visib, self.key = uv, bbox_obj, bbox_visib, key


def _precrop(img, cx, cy, half):
    """img[cy-half : cy+half, cx-half : cx+half] with zeros outside the image."""
    h, w = img.shape[:2]
    x0, y0 = cx - half, cy - half
    out = np.zeros((2 * half, 2 * half) + img.shape[2:], img.dtype)
    sx0, sy0 = max(0, x0), max(0, y0)
    sx1, sy1 = min(w, x0 + 2 * half), min(h, y0 + 2 * half)
    if sx1 > sx0 and sy1 > sy0:
        out[sy0 - y0:sy1 - y0, sx0 - x0:sx1 - x0] = img[sy0:sy1, sx0:sx1]
    return out, x0, y0


def _gray(img):
    return img[:, :, 0] if img.ndim == 3 else img


def object_keypoints(dataset: str, obj_id: int, n: int) -> np.ndarray:
    """First n FPS points of models/obj_<id>.ply (mm), the rule of `convert --model-ply`."""
    ply = os.path.join(dataset, "models", "obj_%06d.ply" % obj_id)
    verts = read_ply_vertices(ply)
    if len(verts) < n:
        raise ValueError("%s has %d vertices < %d keypoints" % (ply, len(verts), n))
    ids, _ = farthest_point_sampling(verts, n)
    return np.ascontiguousarray(verts[ids[:n]], np.float64)


def load_instances(dataset: str, split: str, obj_id: int, kps: np.ndarray, min_visib: float,
                   limit: Optional[int] = None, log=print) -> List[Instance]:
    out: List[Instance] = []
    t0 = time.time()
    for d, sc, im, K, entries in iter_split_images(dataset, split):
        rgb = None
        for gi, g, info in entries:
            if int(g["obj_id"]) != obj_id or float(info.get("visib_fract", 1.0)) < min_visib:
                continue
            if rgb is None:
                rgb = read_png(os.path.join(d, "rgb", "%06d.png" % im))
                if rgb.ndim == 2:
                    rgb = np.repeat(rgb[:, :, None], 3, axis=2)
                rgb = rgb[:, :, :3]
            stem = "%06d_%06d.png" % (im, gi)
            m_full = _gray(read_png(os.path.join(d, "mask", stem))) > 0
            m_vis = _gray(read_png(os.path.join(d, "mask_visib", stem))) > 0
            R = np.array(g["cam_R_m2c"], np.float64).reshape(3, 3)
            t = np.array(g["cam_t_m2c"], np.float64).reshape(3)
            uvw = (kps @ R.T + t) @ K.T
            uv = uvw[:, :2] / uvw[:, 2:3]
            bo = [int(v) for v in info["bbox_obj"]]
            bv = [int(v) for v in info["bbox_visib"]]
            if bv[2] <= 0 or bv[3] <= 0:
                bv = bo
            cx, cy = bo[0] + bo[2] // 2, bo[1] + bo[3] // 2
            half = int(math.ceil(1.25 * max(bo[2], bo[3]))) + 4
            crop, ox, oy = _precrop(rgb, cx, cy, half)
            masks, _, _ = _precrop(np.stack([m_vis, m_full], axis=2).astype(np.uint8), cx, cy, half)
            out.append(Instance(crop, masks, ox, oy, uv, bo, bv, (sc, im, gi)))
            if limit and len(out) >= limit:
                return out
    log("train: loaded %d instances of obj %d from %s/%s (%.0f s)" % (len(out), obj_id, dataset, split,
                                                                      time.time() - t0))
    return out


def jitter_box(rng, bbox):
    """The official aug_Bbox shift/scale (before the ×1.5 padding, which crop_box applies)."""
    x, y, w, h = (float(v) for v in bbox)
    s = 1.0 + 0.25 * (2.0 * rng.random() - 1.0)
    sh = 0.25 * (2.0 * rng.random(2) - 1.0)
    cx, cy = x + w / 2.0 + w * sh[0], y + h / 2.0 + h * sh[1]
    bw, bh = max(2.0, w * s), max(2.0, h * s)
    return [int(cx - bw / 2.0), int(cy - bh / 2.0), int(bw), int(bh)]


def crop_resize(inst: Instance, B, size: int):
    """RoI B (full-image px) of the pre-crop -> (rgb uint8 [size,size,3], masks uint8 [size,size,2])."""
    x1, y1, w, h = int(B[0]) - inst.ox, int(B[1]) - inst.oy, int(B[2]), int(B[3])
    H, W = inst.rgb.shape[:2]
    canvas = np.zeros((h, w, 3), np.uint8)
    mcanvas = np.zeros((h, w, 2), np.uint8)
    sx0, sy0, sx1, sy1 = max(0, x1), max(0, y1), min(W, x1 + w), min(H, y1 + h)
    if sx1 > sx0 and sy1 > sy0:
        canvas[sy0 - y1:sy1 - y1, sx0 - x1:sx1 - x1] = inst.rgb[sy0:sy1, sx0:sx1]
        mcanvas[sy0 - y1:sy1 - y1, sx0 - x1:sx1 - x1] = inst.masks[sy0:sy1, sx0:sx1]
    t = torch.from_numpy(canvas).permute(2, 0, 1)[None].float()
    r = F.interpolate(t, size=(size, size), mode="bilinear", align_corners=False, antialias=False)
    rgb = r[0].round().clamp(0, 255).to(torch.uint8).permute(1, 2, 0)
    m = torch.from_numpy(mcanvas).permute(2, 0, 1)[None].float()
    mr = F.interpolate(m, size=(size, size), mode="nearest")[0].to(torch.uint8).permute(1, 2, 0)
    return rgb, mr


def colour_augment(rng, x: torch.Tensor) -> torch.Tensor:
    """x float [B,3,H,W] in 0..255 (RGB) -> augmented, clamped to 0..255."""
    b = x.shape[0]
    out = []
    for i in range(b):
        v = x[i]
        if rng.random() < 0.8:
            if rng.random() < 0.5:  # brightness
                v = v + float(rng.uniform(-30, 30))
            if rng.random() < 0.5:  # per-channel gain
                v = v * torch.tensor(rng.uniform(0.75, 1.25, 3), dtype=v.dtype)[:, None, None]
            if rng.random() < 0.5:  # contrast
                m = v.mean()
                v = (v - m) * float(rng.uniform(0.6, 1.4)) + m
            if rng.random() < 0.3:  # blur
                k = torch.tensor([1.0, 2.0, 1.0]) / 4.0
                v = F.conv2d(F.pad(v[:, None], (1, 1, 1, 1), mode="replicate"),
                             (k[:, None] * k[None, :])[None, None])[:, 0]
            if rng.random() < 0.3:  # noise
                v = v + torch.from_numpy(rng.normal(0, rng.uniform(2, 10), v.shape).astype(np.float32))
            if rng.random() < 0.3:  # coarse dropout
                h, w = v.shape[1:]
                for _ in range(int(rng.integers(1, 4))):
                    dh, dw = int(rng.integers(h // 16, h // 5)), int(rng.integers(w // 16, w // 5))
                    y0, x0 = int(rng.integers(0, h - dh)), int(rng.integers(0, w - dw))
                    v = v.clone()
                    v[:, y0:y0 + dh, x0:x0 + dw] = 0.0
        out.append(v.clamp(0, 255))
    return torch.stack(out)


def normalise(x_rgb: torch.Tensor, cfg) -> torch.Tensor:
    """float RGB 0..255 [B,3,H,W] -> the network input (channel order and mean/std of the config)."""
    x = x_rgb.flip(1) if cfg.channel_order == "BGR" else x_rgb
    mean = torch.tensor(cfg.mean, dtype=torch.float32)[None, :, None, None]
    std = torch.tensor(cfg.std, dtype=torch.float32)[None, :, None, None]
    return (x / 255.0 - mean) / std


def make_batch(instances: List[Instance], rng, cfg, batch: int, augment: bool = True) -> Dict[str, torch.Tensor]:
    size, bits = cfg.input_size, cfg.code_bits
    idx = rng.integers(0, len(instances), batch)
    rgbs, masks, xs, ys, rois = [], [], [], [], []
    for i in idx:
        inst = instances[int(i)]
        box = inst.bbox_visib if rng.random() < 0.5 else inst.bbox_obj
        if augment:
            box = jitter_box(rng, box)
        B = crop_box(box, cfg.padding_ratio)
        rgb, m = crop_resize(inst, B, size)
        rgbs.append(rgb)
        masks.append(m)
        xid, yid, roi = gt_ids(inst.uv, B, bits)
        xs.append(xid)
        ys.append(yid)
        rois.append(roi)
    x = torch.stack(rgbs).permute(0, 3, 1, 2).float()
    if augment:
        x = colour_augment(rng, x)
    shifts = torch.arange(bits - 1, -1, -1)
    xid = torch.from_numpy(np.stack(xs)).long()
    yid = torch.from_numpy(np.stack(ys)).long()
    return {
        "input": normalise(x, cfg),
        "roi": torch.from_numpy(np.stack(rois)).float(),  # [B,N]
        "x_bits": ((xid[:, None, :] >> shifts[None, :, None]) & 1).float(),  # [B,bits,N] MSB first
        "y_bits": ((yid[:, None, :] >> shifts[None, :, None]) & 1).float(),
        "mask_visib": torch.stack(masks)[..., 0].float(),  # [B,H,W]
        "mask_full": torch.stack(masks)[..., 1].float(),
    }


# --------------------------------------------------------------------------------------------- losses

def masked_bce(logits, target, mask):
    """Official MaskedCodeLoss (BCE): mean over the bits of the keypoints with mask 1."""
    raw = F.binary_cross_entropy_with_logits(logits, target, reduction="none") * mask[:, None, :]
    return raw.sum() / (mask.sum().clamp(min=1.0) * logits.shape[1])


def mask_l1(seg_logit, gt):
    """Official MaskLoss_interpolate: L1(sigmoid(pred), nearest-resized GT)."""
    h, w = seg_logit.shape[-2:]
    g = F.interpolate(gt[:, None], size=(h, w), mode="nearest")[:, 0]
    return (torch.sigmoid(seg_logit) - g).abs().mean()


def losses(out, b):
    n_bits = out["x_logits"].shape[1]
    roi = b["roi"]
    L = {
        "loss_roi": F.binary_cross_entropy_with_logits(out["roi_logits"], roi),
        "loss_x": masked_bce(out["x_logits"], b["x_bits"][:, :n_bits], roi),
        "loss_y": masked_bce(out["y_logits"], b["y_bits"][:, :n_bits], roi),
    }
    if out.get("seg_logits") is not None:
        L["loss_seg_visib"] = mask_l1(out["seg_logits"][:, 0], b["mask_visib"])
        L["loss_seg_full"] = mask_l1(out["seg_logits"][:, 1], b["mask_full"])
    else:
        L["loss_seg_visib"] = L["loss_seg_full"] = torch.zeros(())
    L["loss"] = sum(L.values())
    return L


@torch.no_grad()
def bit_accuracy(out, b):
    """(roi accuracy, [accuracy of bit level t over x and y, in-RoI keypoints], MSB first)."""
    roi = b["roi"]
    roi_acc = float(((out["roi_logits"] > 0).float() == roi).float().mean())
    n_bits = out["x_logits"].shape[1]
    m = roi[:, None, :].expand(-1, n_bits, -1)
    accs = []
    for name in ("x", "y"):
        ok = ((out[name + "_logits"] > 0).float() == b[name + "_bits"][:, :n_bits]).float() * m
        accs.append(ok.sum(dim=(0, 2)) / m.sum(dim=(0, 2)).clamp(min=1.0))
    return roi_acc, ((accs[0] + accs[1]) / 2).tolist()


# --------------------------------------------------------------------------------------------- checkpoints

def _ckpt_dir(run_dir):
    return os.path.join(run_dir, "checkpoints")


def list_checkpoints(run_dir) -> List[int]:
    d = _ckpt_dir(run_dir)
    if not os.path.isdir(d):
        return []
    return sorted(int(f) for f in os.listdir(d) if f.isdigit() and os.path.isfile(os.path.join(d, f)))


def save_checkpoint(run_dir, model, optimizer, step, best_score=0.0):
    d = _ckpt_dir(run_dir)
    os.makedirs(d, exist_ok=True)
    tmp = os.path.join(d, ".%d.tmp" % step)
    torch.save({"model_state_dict": model.state_dict(), "optimizer_state_dict": optimizer.state_dict(),
                "iteration_step": int(step), "best_score": float(best_score)}, tmp)
    os.replace(tmp, os.path.join(d, str(step)))
    for old in list_checkpoints(run_dir)[:-KEEP_CHECKPOINTS]:
        os.remove(os.path.join(d, str(old)))


# --------------------------------------------------------------------------------------------- training

def lr_at(step, total, lr, warmup):
    if step < warmup:
        return lr * (step + 1) / warmup
    p = min(1.0, (step - warmup) / max(1, total - warmup))
    return lr * (0.02 + 0.98 * 0.5 * (1.0 + math.cos(math.pi * p)))


def train(args, log=print) -> int:
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    os.makedirs(args.out, exist_ok=True)
    run_json = os.path.join(args.out, "run.json")
    settings = {k: getattr(args, k) for k in ("dataset", "config", "obj_id", "steps", "pretrain_steps",
                                               "batch", "lr", "warmup", "seed", "min_visib")}
    if args.resume and os.path.exists(run_json):
        prev = load_json(run_json)
        for k in ("config", "obj_id", "seed", "pretrain_steps", "batch", "lr", "warmup"):
            if prev.get(k) != settings[k]:
                raise SystemExit("train --resume: %s was %r in this run, now %r" % (k, prev.get(k), settings[k]))
    cfg = named_config(args.config)
    kps = object_keypoints(args.dataset, args.obj_id, cfg.n_keypoints)
    model = PoseNetGNNskip(cfg, [kps])
    write_fps_pkl(os.path.join(args.out, "keypoints.pkl"),
                  {"npoint": len(kps), "id": np.arange(len(kps)), "xyz": kps})
    with open(run_json, "w") as fh:
        json.dump(dict(settings, network=cfg.to_dict()), fh, indent=1)
    opt = torch.optim.AdamW(model.parameters(), lr=args.lr, weight_decay=1e-4,
                            **({"fused": True} if _fused_ok() else {}))
    start = 0
    done = list_checkpoints(args.out)
    if args.resume and done:
        ck = torch.load(os.path.join(_ckpt_dir(args.out), str(done[-1])), map_location="cpu", weights_only=True)
        model.load_state_dict(ck["model_state_dict"])
        opt.load_state_dict(ck["optimizer_state_dict"])
        start = int(ck["iteration_step"])
        log("train: resumed from step %d" % start)
    elif done:
        raise SystemExit("train: %s already has checkpoints; pass --resume or use a new --out" % args.out)
    if start >= args.steps:
        log("train: already at step %d of %d" % (start, args.steps))
        return 0
    inst = load_instances(args.dataset, args.split, args.obj_id, kps, args.min_visib, args.limit, log=log)
    if not inst:
        raise SystemExit("train: no instances of obj %d in %s/%s" % (args.obj_id, args.dataset, args.split))

    log_path = os.path.join(args.out, "train_log.csv")
    if start == 0 or not os.path.exists(log_path):
        with open(log_path, "w", newline="") as fh:
            csv.writer(fh).writerow(LOG_FIELDS + tuple("acc_bit%d" % i for i in range(cfg.code_bits)))
    else:  # drop rows past the checkpoint we resumed from (they will be redone)
        with open(log_path, newline="") as fh:
            rows = list(csv.reader(fh))
        rows = [rows[0]] + [r for r in rows[1:] if int(r[0]) <= start]
        with open(log_path, "w", newline="") as fh:
            csv.writer(fh).writerows(rows)

    model.train()
    t_start, t_ckpt = time.time(), time.time()
    acc_sum: Dict[str, float] = {}
    n_acc = 0
    bit_sum = np.zeros(cfg.code_bits)
    bit_n = np.zeros(cfg.code_bits)
    t_block = time.time()
    for step in range(start, args.steps):
        phase = "pretrain" if step < args.pretrain_steps else "full"
        rng = np.random.default_rng([args.seed, step])
        b = make_batch(inst, rng, cfg, args.batch)
        lr = lr_at(step, args.steps, args.lr, args.warmup)
        for g in opt.param_groups:
            g["lr"] = lr
        out = model.forward_batch(b["input"], 0, stages=0 if phase == "pretrain" else None)
        L = losses(out, b)
        opt.zero_grad(set_to_none=True)
        L["loss"].backward()
        opt.step()
        roi_acc, bits = bit_accuracy(out, b)
        for k, v in L.items():
            acc_sum[k] = acc_sum.get(k, 0.0) + float(v.detach())
        acc_sum["roi_acc"] = acc_sum.get("roi_acc", 0.0) + roi_acc
        n_acc += 1
        bit_sum[:len(bits)] += bits
        bit_n[:len(bits)] += 1
        stop = (args.stop_after is not None and step + 1 >= args.stop_after) or (
            args.max_minutes is not None and time.time() - t_start >= 60.0 * args.max_minutes)
        last = step + 1 == args.steps or stop
        if (step + 1) % args.log_every == 0 or last:
            dt = (time.time() - t_block) / n_acc
            mean = {k: v / n_acc for k, v in acc_sum.items()}
            accs = [bit_sum[i] / bit_n[i] if bit_n[i] else float("nan") for i in range(cfg.code_bits)]
            log("step %6d/%d %-8s lr %.2e loss %.4f (roi %.3f x %.3f y %.3f seg %.3f/%.3f) roi acc %.3f "
                "bit acc %s  %.2f s/step" % (
                    step + 1, args.steps, phase, lr, mean["loss"], mean["loss_roi"], mean["loss_x"],
                    mean["loss_y"], mean["loss_seg_visib"], mean["loss_seg_full"], mean["roi_acc"],
                    " ".join("%.3f" % a for a in accs), dt))
            with open(log_path, "a", newline="") as fh:
                csv.writer(fh).writerow([step + 1, phase, "%.6g" % lr] + ["%.6f" % mean[k] for k in LOG_FIELDS[3:10]]
                                        + ["%.6f" % float(np.nanmean([a for a in accs])), "%.4f" % dt,
                                           "%.1f" % (time.time() - t_start)] + ["%.6f" % a for a in accs])
            acc_sum, n_acc = {}, 0
            bit_sum[:] = 0
            bit_n[:] = 0
            t_block = time.time()
        if last or time.time() - t_ckpt >= args.ckpt_minutes * 60:
            save_checkpoint(args.out, model, opt, step + 1)
            t_ckpt = time.time()
            log("train: checkpoint %s" % os.path.join(_ckpt_dir(args.out), str(step + 1)))
        if stop:
            log("train: stopped at step %d of %d (--resume continues)" % (step + 1, args.steps))
            break
    return 0


def _fused_ok():
    try:
        torch.optim.AdamW([torch.zeros(1, requires_grad=True)], fused=True)
        return True
    except (RuntimeError, TypeError, ValueError):
        return False


def add_train_args(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    p.add_argument("--dataset", required=True, help="BOP dataset root (e.g. from synth-bop)")
    p.add_argument("--split", default="train")
    p.add_argument("--obj-id", type=int, default=1)
    p.add_argument("--config", choices=sorted(NAMED_CONFIGS), default="small")
    p.add_argument("--out", required=True, help="run directory (checkpoints, log, keypoints)")
    p.add_argument("--resume", action="store_true", help="continue from the newest checkpoint in --out")
    p.add_argument("--steps", type=int, default=12000, help="total optimiser steps (incl. pretraining)")
    p.add_argument("--pretrain-steps", type=int, default=2000, help="steps of init-head-only pretraining")
    p.add_argument("--batch", type=int, default=16)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--warmup", type=int, default=200)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--min-visib", type=float, default=0.2)
    p.add_argument("--limit", type=int, default=None, help="use only the first N instances (smoke tests)")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--log-every", type=int, default=50)
    p.add_argument("--ckpt-minutes", type=float, default=5.0)
    p.add_argument("--stop-after", type=int, default=None,
                   help="stop (with a checkpoint) after this step; --resume continues the same schedule")
    p.add_argument("--max-minutes", type=float, default=None,
                   help="stop (with a checkpoint) after this much wall time; --resume continues")
    return p


def run_train(args: argparse.Namespace) -> int:
    if args.steps < 1 or not 0 <= args.pretrain_steps <= args.steps or args.batch < 1:
        raise SystemExit("train: need steps >= 1, 0 <= pretrain-steps <= steps, batch >= 1")
    return train(args, log=lambda s: print(s, flush=True))
