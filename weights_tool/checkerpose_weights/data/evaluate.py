"""`python -m checkerpose_weights evaluate`: the PyTorch reference + OpenCV on a BOP split.

The independent counterpart of `checkerpose bop-run --gt-boxes` (the C library): the same test
instances (visib_fract > 0.1, the GT bbox_obj int()-truncated as the official detection reader
does), the official pipeline written with OpenCV (cv2.imread, crop_square_resize with a zero
canvas and cv2.resize INTER_LINEAR, BGR ImageNet normalisation, the top-left-of-cell decoding
of the ids (or --cell-centre), the roi-bit filter and the mask filter policy of the C library,
cv2.solvePnPRansac with EPnP, 150 iterations, 2 px (--ransac-px), confidence 0.99, at least 6
points, and the C solver's acceptance rule: >= 6 inliers and >= 10 % of the usable points) and the pose metrics in numpy (ADD, or ADD-S for objects with
symmetries, on the PLY vertices; 5°5 cm against the closest symmetric GT). The figures have the
names of bop-run's metrics JSON, so the two can be compared key by key.

Needs `opencv-python-headless` in the environment (an evaluation tool, not a dependency of the
converter).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from typing import Dict, List

import numpy as np
import torch

from ..convert.checkpoint import load_checkpoint
from ..convert.ply import read_ply_vertices
from ..convert.safe_pickle import load_fps_pkl
from ..reference.ckpw_model import load_reference
from ..reference.network import PoseNetGNNskip, config_from_state_dict
from .gt_codes import crop_box, iter_split_images, read_models_info

FRACTIONS = (0.02, 0.05, 0.1)


def _cv2():
    try:
        import cv2  # noqa: PLC0415
    except ImportError as e:  # pragma: no cover - environment problem
        raise SystemExit("evaluate needs OpenCV: pip install opencv-python-headless (%s)" % e)
    return cv2


def crop_square_resize(cv2, img_bgr, B, size):
    """Official crop: zero canvas B[2] x B[3], the image inside it copied, cv2.resize."""
    x1, y1, w, h = (int(v) for v in B)
    H, W = img_bgr.shape[:2]
    canvas = np.zeros((h, w, 3), np.uint8)
    sx0, sy0, sx1, sy1 = max(0, x1), max(0, y1), min(W, x1 + w), min(H, y1 + h)
    if sx1 > sx0 and sy1 > sy0:
        canvas[sy0 - y1:sy1 - y1, sx0 - x1:sx1 - x1] = img_bgr[sy0:sy1, sx0:sx1]
    return cv2.resize(canvas, (size, size), interpolation=cv2.INTER_LINEAR)


def _inliers(cv2, P3, P2, K, rvec, tvec, px):
    proj, _ = cv2.projectPoints(P3, rvec, tvec, K, None)
    return np.flatnonzero(np.linalg.norm(proj.reshape(-1, 2) - P2, axis=1) < px)


def _refit(cv2, P3, P2, K, inl, px, flags):
    ok, r2, t2 = cv2.solvePnP(P3[inl], P2[inl], K, None, flags=flags)
    if not ok:
        return None
    return r2, t2, _inliers(cv2, P3, P2, K, r2, t2, px)


def final_fit(cv2, P3, P2, K, rvec, tvec, px, min_points=6):
    """The C solver's steps after sampling (lib/pnp.c ckp_solve_pnp_ransac), with OpenCV's parts,
    from the pose solvePnPRansac returns (its EPnP fit on its inliers):
    1. local optimisation, as the C sampler does for each new best hypothesis: EPnP re-fit on
       the inliers while that adds inliers (at most 2 rounds);
    2. EPnP on the inliers, kept unless it loses more than 10 % of them;
    3. up to 3 rounds of Levenberg-Marquardt (solvePnPRefineLM) on the inliers, re-selecting
       them after each, stopping once the set is unchanged or a round loses more than 10 %;
    4. the final inlier set of the result (reprojection error < px)."""
    inl = _inliers(cv2, P3, P2, K, rvec, tvec, px)
    for _ in range(2):  # 1.
        if len(inl) <= 5:
            break
        r = _refit(cv2, P3, P2, K, inl, px, cv2.SOLVEPNP_EPNP)
        if r is None or len(r[2]) <= len(inl):
            break
        rvec, tvec, inl = r
    if len(inl) >= min_points:  # 2.
        r = _refit(cv2, P3, P2, K, inl, px, cv2.SOLVEPNP_EPNP)
        if r is not None and len(r[2]) >= min_points and 10 * len(r[2]) >= 9 * len(inl):
            rvec, tvec, inl = r
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 100, 1e-12)
    for _ in range(3):  # 3.
        if len(inl) < min_points:
            break
        r2, t2 = cv2.solvePnPRefineLM(P3[inl], P2[inl], K, None, rvec.copy(), tvec.copy(), crit)
        inl2 = _inliers(cv2, P3, P2, K, r2, t2, px)
        if len(inl2) < min_points or 10 * len(inl2) < 9 * len(inl):
            break
        same = np.array_equal(inl2, inl)
        rvec, tvec, inl = r2, t2, inl2
        if same:
            break
    return rvec, tvec, _inliers(cv2, P3, P2, K, rvec, tvec, px)  # 4.


def rotation_error_deg(R, Rg):
    c = (np.trace(R.T @ Rg) - 1.0) / 2.0
    return math.degrees(math.acos(min(1.0, max(-1.0, c))))


def sym_transforms(info) -> List[np.ndarray]:
    """4x4 symmetry transforms of a models_info entry (identity first); continuous
    symmetries discretised in 36 steps like the C bop-run."""
    out = [np.eye(4)]
    for s in info.get("symmetries_discrete", []):
        out.append(np.array(s, np.float64).reshape(4, 4))
    for c in info.get("symmetries_continuous", []):
        a = np.array(c["axis"], np.float64)
        a /= np.linalg.norm(a)
        off = np.array(c.get("offset", [0, 0, 0]), np.float64)
        for k in range(1, 36):
            th = 2 * math.pi * k / 36
            Kx = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
            Rm = np.eye(3) + math.sin(th) * Kx + (1 - math.cos(th)) * Kx @ Kx
            T = np.eye(4)
            T[:3, :3] = Rm
            T[:3, 3] = off - Rm @ off
            out.append(T)
    return out


def add_error(R, t, Rg, tg, pts, symmetric):
    pe = pts @ R.T + t
    pg = pts @ Rg.T + tg
    if not symmetric:
        return float(np.linalg.norm(pe - pg, axis=1).mean())
    best = np.empty(len(pe))  # nearest GT point of each estimated point, in blocks of 2,000
    for i in range(0, len(pe), 2000):
        dd = ((pe[i:i + 2000, None, :] - pg[None, :, :]) ** 2).sum(-1)
        best[i:i + 2000] = np.sqrt(dd.min(axis=1))
    return float(best.mean())


# the official decoding (FORMAT §4.1 "official defaults"), as ckp_estimate_params_init
OFFICIAL_DECODING = {"cell_mode": "corner", "mask_filter": "auto", "ransac_px": 2.0,
                     "ransac_iterations": 150, "ransac_confidence": 0.99}
_DECODE_ARGS = {"cell_mode": "cell", "mask_filter": "mask_filter", "ransac_px": "ransac_px",
                "ransac_iterations": "ransac_iters", "ransac_confidence": "ransac_confidence"}


def subcell_offset(logits, ids, bits):
    """Where each keypoint lies inside its decoded cell (0 = its first edge, 1 = its last) under
    sub-cell decoding: every code bit j (weight 2^(bits-1-j) cells) replaced by sigmoid(logit_j),
    the sum clamped to the cell; logits [bits, N] (MSB first), ids [N]."""
    lg = np.asarray(logits, np.float64)
    o = np.full(lg.shape[1], 0.5)
    for j in range(bits):
        shift = bits - 1 - j
        o += (1.0 / (1.0 + np.exp(-lg[j])) - ((np.asarray(ids) >> shift) & 1)) * float(1 << shift)
    return np.clip(o, 0.0, 1.0)


def resolve_decoding(args, stored):
    """Each decoding setting: its option when given, else the model's recommendation `stored`
    (config["objects"][slot]["decode"]; ignored with --official-decoding), else the official
    default, as the C tool's cli_decoding_resolve. Returns ({setting: value}, {setting: source})."""
    if getattr(args, "cell_centre", False) and args.cell is None:
        args.cell = "centre"
    values, sources = {}, {}
    for k, attr in _DECODE_ARGS.items():
        v = getattr(args, attr)
        if v is not None:
            values[k], sources[k] = v, "flag"
        elif k in stored and not args.official_decoding:
            values[k], sources[k] = stored[k], "model"
        else:
            values[k], sources[k] = OFFICIAL_DECODING[k], "official default"
    return values, sources


def evaluate(args, log=print) -> Dict:
    cv2 = _cv2()
    torch.set_num_threads(args.threads)
    r_so = 0.0
    if args.weights:  # the very .ckpw file the C library runs, un-folded into the reference
        model, kps, ck = load_reference(args.weights)
        cfg = model.cfg
        occ = ck.config.get("self_occlusion")
        if occ:
            r_so = float(occ[0][2])
    else:
        if not (args.checkpoint and args.keypoints):
            raise SystemExit("evaluate: give --weights M.ckpw, or --checkpoint and --keypoints")
        sd = load_checkpoint(args.checkpoint)["model_state_dict"]
        cfg = config_from_state_dict(sd, graph_k=args.graph_k)
        kps = load_fps_pkl(args.keypoints)["xyz"][: cfg.n_keypoints]
        model = PoseNetGNNskip(cfg, [kps])
        model.load_state_dict(sd, strict=True)
        model.eval()
    stored = {}
    if args.weights and args.obj_id in ck.config["obj_ids"]:
        stored = ck.config["objects"][ck.config["obj_ids"].index(args.obj_id)]["decode"]
    dec, dec_from = resolve_decoding(args, stored)
    args.cell_centre = dec["cell_mode"] != "corner"
    args.subcell = dec["cell_mode"] == "subcell"
    args.mask_filter, args.ransac_px = dec["mask_filter"], dec["ransac_px"]
    args.ransac_iters, args.ransac_confidence = dec["ransac_iterations"], dec["ransac_confidence"]
    log("evaluate: decoding: " + ", ".join("%s %s (%s)" % (k, dec[k], dec_from[k]) for k in dec))
    G = 1 << cfg.code_bits
    mask_filter = args.mask_filter
    if mask_filter == "auto":  # the C library's default policy: visible mask iff r_so(0.4) >= 0.5
        mask_filter = "visible" if r_so >= 0.5 else "none"
    minfo = read_models_info(args.dataset)[str(args.obj_id)]
    diam = float(minfo["diameter"])
    symmetric = bool(minfo.get("symmetries_discrete") or minfo.get("symmetries_continuous"))
    syms = sym_transforms(minfo)
    verts = read_ply_vertices(os.path.join(args.dataset, "models", "obj_%06d.ply" % args.obj_id))
    mean = np.asarray(cfg.mean, np.float32)
    std = np.asarray(cfg.std, np.float32)

    n_inst = n_est = n_55 = 0
    passes = [0, 0, 0]
    sum_re = sum_te = 0.0
    kp_err, inl_ratio = [], []
    fails: Dict[str, int] = {}
    per_instance = []
    t0 = time.time()
    n_img = 0
    for d, sc, im, K, entries in iter_split_images(args.dataset, args.split):
        if args.max_images and n_img >= args.max_images:
            break
        todo = [(g, info) for _, g, info in entries
                if int(g["obj_id"]) == args.obj_id and float(info.get("visib_fract", 1.0)) > 0.1]
        if not todo:
            continue
        n_img += 1
        img = cv2.imread(os.path.join(d, "rgb", "%06d.png" % im), cv2.IMREAD_COLOR)
        for g, info in todo:
            n_inst += 1
            Rg = np.array(g["cam_R_m2c"], np.float64).reshape(3, 3)
            tg = np.array(g["cam_t_m2c"], np.float64)
            B = crop_box([int(v) for v in info["bbox_obj"]], cfg.padding_ratio)
            roi = crop_square_resize(cv2, img, B, cfg.input_size)
            if cfg.channel_order == "RGB":
                roi = roi[:, :, ::-1]
            x = ((roi.astype(np.float32) / np.float32(255.0) - mean) / std).transpose(2, 0, 1)
            with torch.no_grad():
                out = model(torch.from_numpy(np.ascontiguousarray(x))[None])
            xid = out["x_id"].numpy().astype(np.float64)
            yid = out["y_id"].numpy().astype(np.float64)
            valid = out["roi_logits"].numpy() > 0
            if mask_filter != "none":  # the mask logit at the keypoint's final cell must be > 0
                seg = out["seg_logits"].numpy()[0 if mask_filter == "visible" else 1]
                valid &= seg[out["y_id"].numpy(), out["x_id"].numpy()] > 0
            if args.subcell:  # the C library's CKP_CELL_SUBCELL
                offx = subcell_offset(out["x_logits"].numpy(), out["x_id"].numpy(), cfg.code_bits)
                offy = subcell_offset(out["y_logits"].numpy(), out["y_id"].numpy(), cfg.code_bits)
            else:
                offx = offy = 0.5 if args.cell_centre else 0.0
            uv = np.stack([B[0] + (xid + offx) * B[2] / G, B[1] + (yid + offy) * B[3] / G], axis=1)
            uvw = (kps @ Rg.T + tg) @ K.T
            uv_gt = uvw[:, :2] / uvw[:, 2:3]
            rec = {"scene_id": int(sc), "im_id": int(im), "n_valid": int(valid.sum())}
            if valid.sum() < 6:
                fails["CKP_E_PNP_TOO_FEW"] = fails.get("CKP_E_PNP_TOO_FEW", 0) + 1
                per_instance.append(rec)
                continue
            ok, rvec, tvec, inl = cv2.solvePnPRansac(
                kps[valid].astype(np.float64), uv[valid].astype(np.float64), K, None,
                iterationsCount=args.ransac_iters, reprojectionError=args.ransac_px, confidence=args.ransac_confidence, flags=cv2.SOLVEPNP_EPNP)
            # the C solver's acceptance rule (ckp_ransac_params: >= 6 final inliers, >= 10 % of the
            # usable points, finite, in front of the camera); OpenCV's own flag alone accepts less
            n_in = 0 if inl is None else len(inl)
            if (not ok or n_in < 6 or n_in < 0.10 * valid.sum() or not np.all(np.isfinite(tvec))
                    or float(tvec.reshape(3)[2]) <= 0):
                fails["CKP_E_PNP_NO_CONSENSUS"] = fails.get("CKP_E_PNP_NO_CONSENSUS", 0) + 1
                per_instance.append(rec)
                continue
            P3, P2 = kps[valid].astype(np.float64), uv[valid].astype(np.float64)
            if args.refine_lm:
                rvec, tvec, inl = final_fit(cv2, P3, P2, K, rvec, tvec, args.ransac_px)
                if len(inl) < 6 or len(inl) < 0.10 * len(P3) or float(tvec.reshape(3)[2]) <= 0:
                    fails["CKP_E_PNP_NO_CONSENSUS"] = fails.get("CKP_E_PNP_NO_CONSENSUS", 0) + 1
                    per_instance.append(rec)
                    continue
            R, _ = cv2.Rodrigues(rvec)
            t = tvec.reshape(3)
            n_est += 1
            e = add_error(R, t, Rg, tg, verts, symmetric)
            for i, f in enumerate(FRACTIONS):
                passes[i] += e < f * diam
            best = (math.inf, math.inf)
            for S in syms:
                Rs, ts = Rg @ S[:3, :3], Rg @ S[:3, 3] + tg
                re = rotation_error_deg(R, Rs)
                if re < best[0]:
                    best = (re, float(np.linalg.norm(t - ts)))
            n_55 += best[0] < 5.0 and best[1] < 50.0
            sum_re += best[0]
            sum_te += best[1]
            kp_err.append(float(np.linalg.norm(uv[valid] - uv_gt[valid], axis=1).mean()))
            inl_ratio.append(len(inl) / float(valid.sum()))
            rec.update(add_mm=e, re_deg=best[0], te_mm=best[1], kp_err_px=kp_err[-1],
                       inlier_ratio=inl_ratio[-1])
            per_instance.append(rec)
    n = max(1, n_inst)
    res = {
        "split": args.split, "boxes": "gt", "n_images": n_img, "pipeline": "pytorch+opencv",
        "mean_time_s_per_image": (time.time() - t0) / max(1, n_img),
        "all": {
            "n_instances": n_inst, "n_estimated": n_est,
            "add_pass": {"0.02": passes[0] / n, "0.05": passes[1] / n, "0.1": passes[2] / n},
            "pass_5deg_5cm": n_55 / n,
            "mean_rotation_error_deg": sum_re / n_est if n_est else None,
            "mean_translation_error_mm": sum_te / n_est if n_est else None,
            "mean_keypoint_error_px": float(np.mean(kp_err)) if kp_err else None,
            "mean_inlier_ratio": float(np.mean(inl_ratio)) if inl_ratio else None,
            "failures": fails, "n_failed": int(sum(fails.values())),
        },
        "metric": "ADD-S" if symmetric else "ADD", "diameter_mm": diam,
        "decode": {"cell": dec["cell_mode"], "cell_centre": bool(args.cell_centre), "mask_filter": mask_filter, "ransac_px": args.ransac_px,
                   "ransac_iters": args.ransac_iters, "ransac_confidence": args.ransac_confidence,
                   "refine_lm": bool(args.refine_lm), "sources": dec_from},
    }
    if args.per_instance:
        res["instances"] = per_instance
    with open(args.out, "w") as fh:
        json.dump(res, fh, indent=1)
    a = res["all"]
    log("evaluate (PyTorch + OpenCV): %d instances, %d estimated; %s < 0.02/0.05/0.1 d: %.1f / %.1f / %.1f %%; "
        "5deg5cm %.1f %%; keypoint error %.2f px; inlier ratio %.3f -> %s" % (
            n_inst, n_est, res["metric"], 100 * a["add_pass"]["0.02"], 100 * a["add_pass"]["0.05"],
            100 * a["add_pass"]["0.1"], 100 * a["pass_5deg_5cm"], a["mean_keypoint_error_px"] or float("nan"),
            a["mean_inlier_ratio"] or float("nan"), args.out))
    return res


def add_evaluate_args(p: argparse.ArgumentParser) -> argparse.ArgumentParser:
    p.add_argument("--dataset", required=True)
    p.add_argument("--split", default="test")
    p.add_argument("--obj-id", type=int, default=1)
    p.add_argument("--weights", help=".ckpw file (run by the PyTorch reference with its BN un-folded)")
    p.add_argument("--checkpoint", help="official-format checkpoint (instead of --weights)")
    p.add_argument("--keypoints", help="FPS .pkl of the object, with --checkpoint (e.g. RUN_DIR/keypoints.pkl)")
    p.add_argument("--graph-k", type=int, default=20)
    # decoding: each setting not given comes from the .ckpw (FORMAT §4.1), else the official default
    p.add_argument("--cell-centre", action="store_true",
                   help="decode a keypoint to its cell centre (= --cell centre)")
    p.add_argument("--cell", choices=("corner", "centre", "subcell"),
                   help="the cell point a keypoint decodes to (default: the model's, else the official corner)")
    p.add_argument("--ransac-px", type=float, help="RANSAC reprojection threshold (default: the model's, else 2 px)")
    p.add_argument("--ransac-iters", type=int, help="RANSAC iterations (default: the model's, else 150)")
    p.add_argument("--ransac-confidence", type=float, help="RANSAC confidence (default: the model's, else 0.99)")
    p.add_argument("--official-decoding", action="store_true",
                   help="ignore the decoding the model file recommends: official defaults for every setting not given")
    p.add_argument("--refine-lm", type=int, choices=(0, 1), default=1,
                   help="1 (default): the C solver's steps after sampling with OpenCV's parts (final_fit: "
                        "EPnP re-fit while inliers grow, EPnP on the inliers, up to 3 LM rounds re-selecting "
                        "inliers, final inlier set); 0: solvePnPRansac only")
    p.add_argument("--mask-filter", choices=("auto", "none", "visible", "full"),
                   help="as the C library: auto (the official default) = visible when the file's self-occlusion "
                        "r_so(0.4) >= 0.5; default: the model's, else auto")
    p.add_argument("--max-images", type=int, default=0)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--per-instance", action="store_true", help="also store every instance's errors")
    p.add_argument("--out", required=True, help="metrics JSON")
    return p


def run_evaluate(args: argparse.Namespace) -> int:
    evaluate(args, log=lambda s: print(s, flush=True))
    return 0
