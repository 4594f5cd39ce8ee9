#!/usr/bin/env python3
"""Peer benchmark: the C/OpenCL library against ONNX Runtime and PyTorch eager (not a test).

For each backbone it builds a synthetic official-format checkpoint and keypoints, converts
them to .ckpw, exports the PyTorch reference to ONNX (verified against PyTorch first), and then
times, round by round and in turn on the same input tensor:

    C    checkerpose_bench_serve (a separate process: ckp_session_run_tensor, network only)
    ORT  ONNX Runtime CPU EP, intra-op threads = --threads, ORT_ENABLE_ALL, sequential
    PT   PyTorch eager, torch.set_num_threads(--threads), inference mode

and then, in the same rounds and the same alternation, the whole pipeline from a decoded image,
a detection box and K to a pose (end to end):

    e2e C           checkerpose_bench_serve `estimate`: one ckp_session_estimate_pose (the
                    library's crop + resize + normalise + network + decode + RANSAC-EPnP)
    e2e ORT+OpenCV  the official host pipeline in Python: crop_box + crop_square_resize
    e2e PT+OpenCV   (cv2.resize INTER_LINEAR), ImageNet normalisation, the network, top-left-of-
                    cell decoding with the roi-bit filter, cv2.solvePnPRansac (EPnP, 150
                    iterations, 2 px, confidence 0.99)

on a deterministic 640x480 synthetic image (the duck of checkerpose_weights.data.synth) with a box
around the object and the LINEMOD K. With the benchmark's random-weight models the
correspondences are garbage, so RANSAC runs all its iterations in every pipeline: the same work
on both sides (the script checks this from the inlier counts and says so).

It reports medians and min-max of each, the per-round ratios C/ORT and C/PT (median of ratios),
the C model load time with a cold (empty) and a warm PoCL kernel cache, the peak RSS of the C
process against weight file + device buffers, and a conv micro-benchmark (the library's conv
kernel vs torch conv2d and torch SGEMM of the im2col shape) on the model's largest conv layers,
and the RANSAC-EPnP timing of tests/geometry/bench_pnp (ckp_solve_pnp_ransac vs
cv::solvePnPRansac EPnP, 512 correspondences, 150 iterations, 2 px).

    .venv/bin/python tests/bench/peer_bench.py --build build --rounds 10 --json out/bench.json \
        [--backbone hrnet_w18|resnet34|resnet18|both] [--config official|small]

--config small benchmarks the project's small configuration (reference.NAMED_CONFIGS["small"]:
resnet18 of base width 32, 128² input, 64 keypoints, k 20, 5 code bits), the architecture of
the shipped demo model.

Needs onnxruntime and onnx in the Python environment. See tests/bench/README.md.
"""
import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "weights_tool"))

from checkerpose_weights.convert.checkpoint import load_checkpoint  # noqa: E402
from checkerpose_weights.convert.safe_pickle import write_fps_pkl  # noqa: E402
from checkerpose_weights.reference.golden import random_roi_tensor  # noqa: E402
from checkerpose_weights.reference.network import NAMED_CONFIGS, PoseNetGNNskip, config_from_state_dict  # noqa: E402
from checkerpose_weights.reference.synthetic import make_checkpoint, make_keypoints  # noqa: E402

FLOAT_OUTPUTS = ("roi_logits", "x_logits", "y_logits", "seg_logits")
ID_OUTPUTS = ("x_id", "y_id")


_LOG = sys.stdout


def log(*a):
    print(*a, file=_LOG, flush=True)


def rel_l2(a, b):
    a = np.asarray(a, dtype=np.float64).ravel()
    b = np.asarray(b, dtype=np.float64).ravel()
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-30))


def model_label(backbone: str, config: str) -> str:
    """File and table name of a model: the backbone, plus the config name unless official."""
    return backbone if config == "official" else f"{backbone}_{config}"


def stats(v):
    v = [float(x) for x in v]
    return {"median": statistics.median(v), "min": min(v), "max": max(v), "n": len(v), "samples": v}


# ---------------------------------------------------------------------------------------------
# model preparation
# ---------------------------------------------------------------------------------------------

def keypoints_pkl(work: Path, kp_seed: int) -> Path:
    pkl = work / f"keypoints_{kp_seed}.pkl"
    if not pkl.exists():
        write_fps_pkl(pkl, make_keypoints(kp_seed))
    return pkl


def prepare_model(work: Path, backbone: str, seed: int, kp_seed: int, graph_k: int, config: str = "official"):
    """Checkpoint + keypoints (make_checkpoint / make_keypoints), converted .ckpw, loaded reference.
    `config` names a reference.NAMED_CONFIGS entry (official: the backbone's official config)."""
    work.mkdir(parents=True, exist_ok=True)
    label = model_label(backbone, config)
    pkl = keypoints_pkl(work, kp_seed)
    ckpt = work / f"{label}_{seed}.pth"
    ckpw = work / f"{label}_{seed}.ckpw"
    from checkerpose_weights.convert.safe_pickle import load_fps_pkl
    kps = [load_fps_pkl(pkl)["xyz"]]
    if not ckpt.exists():
        overrides = {k: v for k, v in NAMED_CONFIGS[config].items() if k != "backbone"}
        if overrides:
            overrides["graph_k"] = graph_k
        log(f"[{label}] make_checkpoint seed {seed}" + (f" (config {config})" if overrides else ""))
        make_checkpoint(backbone, seed, ckpt, kps, **overrides)
    if not ckpw.exists():
        log(f"[{label}] convert -> {ckpw.name}")
        r = subprocess.run([sys.executable, "-m", "checkerpose_weights", "convert", "--checkpoint", str(ckpt),
                            "--keypoints", str(pkl), "--graph-k", str(graph_k), "--out", str(ckpw)],
                           capture_output=True, text=True, cwd=ROOT / "weights_tool")
        if r.returncode != 0:
            raise SystemExit(f"convert failed:\n{r.stdout}\n{r.stderr}")
    sd = load_checkpoint(ckpt)["model_state_dict"]
    cfg = config_from_state_dict(sd, graph_k=graph_k)
    model = PoseNetGNNskip(cfg, kps)
    model.load_state_dict(sd, strict=True)
    return model.eval(), ckpt, ckpw


class _TupleOut(nn.Module):
    """forward(x) -> the six outputs as a tuple (object slot 0), for torch.onnx.export."""

    def __init__(self, m):
        super().__init__()
        self.m = m

    def forward(self, x):
        o = self.m(x, 0)
        return tuple(o[k] for k in FLOAT_OUTPUTS + ID_OUTPUTS)


def export_onnx(model, x, path: Path, opset: int):
    import warnings
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(_TupleOut(model), (x,), str(path), dynamo=False, opset_version=opset,
                          input_names=["input"], output_names=list(FLOAT_OUTPUTS + ID_OUTPUTS),
                          do_constant_folding=True)


def conv_layers(model, x):
    """Every nn.Conv2d the forward pass runs: name, ci, co, k, stride, input h, w, GFLOP."""
    rows, hooks = [], []
    for name, mod in model.named_modules():
        if isinstance(mod, nn.Conv2d) and mod.groups == 1 and mod.kernel_size[0] == mod.kernel_size[1]:
            def hook(m, inp, out, name=name):
                _, ci, h, w = inp[0].shape
                gflop = 2.0 * out.shape[1] * out.shape[2] * out.shape[3] * ci * m.kernel_size[0] ** 2 * 1e-9
                rows.append({"name": name, "ci": int(ci), "co": int(m.out_channels), "k": int(m.kernel_size[0]),
                             "stride": int(m.stride[0]), "pad": int(m.padding[0]), "h": int(h), "w": int(w),
                             "gflop": gflop})
            hooks.append(mod.register_forward_hook(hook))
    with torch.inference_mode():
        model(x, 0)
    for h in hooks:
        h.remove()
    return rows


# ---------------------------------------------------------------------------------------------
# end to end: the input image and the official host pipeline (OpenCV) of the peers
# ---------------------------------------------------------------------------------------------

SCENE_W, SCENE_H = 640, 480
# sub-pixel part added to the integer object box, so that both pipelines' int() truncation of a
# detector's float box is exercised (and checked: the crops must agree)
BBOX_FRACTION = (0.4, 0.7, 0.5, 0.2)
RANSAC = {"iterations": 150, "reprojection_px": 2.0, "confidence": 0.99, "sample_size": 5}


def prepare_scene(work: Path, seed: int):
    """A deterministic 640x480 RGB PNG with one object, its box (x, y, w, h; float px) and K.

    The duck of checkerpose_weights.data.synth (numpy rasteriser, no occluder); without pybullet_data
    (the duck mesh) a seeded random image with a centred box instead. Cached in `work`."""
    import cv2
    png = work / f"scene_{seed}.png"
    meta_path = work / f"scene_{seed}.json"
    if png.exists() and meta_path.exists():
        return json.loads(meta_path.read_text())
    from checkerpose_weights.data import synth
    K = synth.camera_K(SCENE_W, SCENE_H)
    try:
        from checkerpose_weights.data import meshes
        s = synth.render_sample(meshes.load_mesh("duck"), "test", seed, 0, K, SCENE_W, SCENE_H, occluder_prob=0.0)
        rgb, box = s["rgb"], [float(v) for v in s["info"]["bbox_obj"]]
        kind = f"synthetic duck (checkerpose_weights.data.synth.render_sample, test split, seed {seed}, no occluder)"
    except Exception as e:  # no pybullet_data: a random image is the same work for the timing
        log(f"scene: duck not rendered ({e}); using a seeded random image")
        rgb = np.random.default_rng(seed).integers(0, 256, (SCENE_H, SCENE_W, 3), dtype=np.uint8)
        box = [240.0, 160.0, 160.0, 150.0]
        kind = f"seeded random image (numpy default_rng({seed}))"
    bbox = [b + f for b, f in zip(box, BBOX_FRACTION)]
    if not cv2.imwrite(str(png), np.ascontiguousarray(rgb[:, :, ::-1])):
        raise SystemExit(f"cannot write {png}")
    meta = {"image": str(png), "kind": kind, "width": SCENE_W, "height": SCENE_H, "bbox_xywh": bbox,
            "K": [float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2])]}
    meta_path.write_text(json.dumps(meta, indent=1))
    return meta


def write_e2e_spec(work: Path, label: str, scene: dict, cfg, kp_seed: int) -> Path:
    """Everything a peer worker needs for `estimate`: the scene, the model's pre/post-processing
    config and its 3D keypoints (mm, the first n_keypoints of the FPS file, as data/evaluate.py)."""
    from checkerpose_weights.convert.safe_pickle import load_fps_pkl
    kps = np.asarray(load_fps_pkl(keypoints_pkl(work, kp_seed))["xyz"][: cfg.n_keypoints], np.float64)
    kp_path = work / f"e2e_{label}_keypoints.npy"
    np.save(kp_path, kps)
    spec = {**scene, "keypoints_npy": str(kp_path), "input_size": cfg.input_size, "code_bits": cfg.code_bits,
            "padding_ratio": cfg.padding_ratio, "mean": list(cfg.mean), "std": list(cfg.std),
            "channel_order": cfg.channel_order}
    path = work / f"e2e_{label}.json"
    path.write_text(json.dumps(spec, indent=1))
    return path


def make_estimator(spec: dict, net, threads: int):
    """estimate() -> reply tail, for the peer workers: the official host pipeline (data/evaluate.py)
    around `net(x [1,3,S,S] float32) -> (roi_logits [N], x_id [N], y_id [N])`. The image is
    decoded once here (cv2.imread, BGR), like the C server's ckp_image_load_png at start-up."""
    import cv2
    from checkerpose_weights.data.evaluate import crop_square_resize
    from checkerpose_weights.data.gt_codes import crop_box
    cv2.setNumThreads(threads)
    img = cv2.imread(spec["image"], cv2.IMREAD_COLOR)
    if img is None:
        raise SystemExit(f"cannot read {spec['image']}")
    fx, fy, cx, cy = spec["K"]
    K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    kps = np.load(spec["keypoints_npy"])
    bbox = spec["bbox_xywh"]
    S, G = int(spec["input_size"]), 1 << int(spec["code_bits"])
    mean = np.asarray(spec["mean"], np.float32)
    std = np.asarray(spec["std"], np.float32)
    rgb = spec["channel_order"] == "RGB"

    def estimate():
        B = crop_box(bbox, spec["padding_ratio"])  # int()-truncated box, x1.5, square
        roi = crop_square_resize(cv2, img, B, S)  # zero canvas, cv2.resize INTER_LINEAR
        if rgb:
            roi = roi[:, :, ::-1]
        x = ((roi.astype(np.float32) / np.float32(255.0) - mean) / std).transpose(2, 0, 1)
        roi_logits, xid, yid = net(np.ascontiguousarray(x)[None])
        valid = np.asarray(roi_logits).ravel() > 0
        xid = np.asarray(xid).ravel().astype(np.float64)
        yid = np.asarray(yid).ravel().astype(np.float64)
        uv = np.stack([B[0] + xid * B[2] / G, B[1] + yid * B[3] / G], axis=1)  # top-left of the cell
        n_valid, n_inl, status = int(valid.sum()), 0, "CKP_E_PNP_TOO_FEW"
        if n_valid >= 6:
            ok, rvec, tvec, inl = cv2.solvePnPRansac(
                kps[valid], uv[valid], K, None, iterationsCount=RANSAC["iterations"],
                reprojectionError=RANSAC["reprojection_px"], confidence=RANSAC["confidence"],
                flags=cv2.SOLVEPNP_EPNP)
            n_inl = 0 if inl is None else int(len(inl))
            status = "CKP_OK" if ok and inl is not None and np.all(np.isfinite(tvec)) else "CKP_E_PNP_NO_CONSENSUS"
        return f"status={status} crop={B[0]},{B[1]},{B[0] + B[2]},{B[1] + B[3]} n_valid={n_valid} n_inliers={n_inl}"

    return estimate


def ransac_iterations_bound(inlier_ratio: float) -> float:
    """Adaptive RANSAC stop (OpenCV's RANSACUpdateNumIters; the C solver uses the same rule and
    the same 5-point samples) for a best inlier ratio: >= 150 means all 150 iterations ran."""
    w5 = inlier_ratio ** RANSAC["sample_size"]
    if w5 <= 0.0:
        return float("inf")
    if w5 >= 1.0:
        return 0.0
    return float(np.log(1.0 - RANSAC["confidence"]) / np.log(1.0 - w5))


def ran_all_iterations(reply: dict) -> bool:
    """From one `estimate` reply: did RANSAC run all its iterations? C reports `iterations` when it
    returns a pose; a C CKP_E_PNP_NO_CONSENSUS means its best hypothesis had < 6 inliers, or the
    final pose < 10 % of them; OpenCV reports its inlier count."""
    n = int(reply["n_valid"])
    if n < 6:
        return False
    if "iterations" in reply and reply["status"] == "CKP_OK":
        return int(reply["iterations"]) >= RANSAC["iterations"]
    if reply["status"] == "CKP_E_PNP_NO_CONSENSUS" and "iterations" in reply:
        # best ratio < 6/n, or final < 10 % after <= 4 refits that each keep >= 90 % (lib/ransac.c)
        return ransac_iterations_bound(max(6.0 / n, 0.1 / 0.9 ** 4)) >= RANSAC["iterations"]
    return ransac_iterations_bound(int(reply["n_inliers"]) / n) >= RANSAC["iterations"]


# ---------------------------------------------------------------------------------------------
# the C server
# ---------------------------------------------------------------------------------------------

def c_env(cache_dir: Path, threads: int):
    env = dict(os.environ)
    env["POCL_CACHE_DIR"] = str(cache_dir)
    env["POCL_AFFINITY"] = "1"
    env["POCL_MAX_PTHREAD_COUNT"] = str(threads)
    return env


class LineServer:
    """A process answering "run" with "ok <ms>" (checkerpose_bench_serve or a --worker of this script)."""

    def __init__(self, argv, env=None):
        t0 = time.perf_counter()
        self.p = subprocess.Popen([str(a) for a in argv], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                                  bufsize=1, env=env)
        line = self.p.stdout.readline().strip()
        self.start_wall_ms = (time.perf_counter() - t0) * 1e3
        if not line.startswith("ready"):
            self.p.kill()
            raise SystemExit(f"{argv[0]} did not start: {line!r}")
        self.info = {}
        for kv in line.split()[1:]:
            k, v = kv.split("=", 1)
            self.info[k] = v if k == "backbone" else float(v)

    def cmd(self, c: str):
        """Sends one command; returns (ms timed in C, wall ms seen here)."""
        t0 = time.perf_counter()
        self.p.stdin.write(c + "\n")
        self.p.stdin.flush()
        line = self.p.stdout.readline().strip()
        wall = (time.perf_counter() - t0) * 1e3
        if not line.startswith("ok "):
            raise SystemExit(f"{self.p.args[0]}: {c!r} -> {line!r}")
        self.last_reply = dict(kv.split("=", 1) for kv in line.split()[2:] if "=" in kv)
        return float(line.split()[1]), wall

    def mem(self):
        out = {}
        with open(f"/proc/{self.p.pid}/status") as fh:
            for ln in fh:
                if ln.startswith(("VmHWM:", "VmRSS:")):
                    out[ln.split(":")[0]] = int(ln.split()[1]) * 1024
        return out

    def close(self):
        try:
            self.p.stdin.write("quit\n")
            self.p.stdin.flush()
            self.p.wait(timeout=30)
        except Exception:
            self.p.kill()
            self.p.wait()


def c_server(exe, ckpw, inp, cache_dir: Path, threads: int, scene=None):
    argv = [exe, "--weights", ckpw, "--input", inp]
    if scene:
        argv += ["--image", scene["image"], "--bbox", ",".join(repr(v) for v in scene["bbox_xywh"]),
                 "--K", ",".join(repr(v) for v in scene["K"])]
    return LineServer(argv, c_env(cache_dir, threads))


def load_times(exe, ckpw, inp, cache_dir: Path, threads: int, state: str):
    s = c_server(exe, ckpw, inp, cache_dir, threads)
    first_c, first_wall = s.cmd("run")
    second_c, _ = s.cmd("run")
    r = {"cache": state, "process_start_to_ready_ms": s.start_wall_ms, **{k: v for k, v in s.info.items()
                                                                           if k.endswith("_ms")},
         "first_forward_ms": first_c, "second_forward_ms": second_c}
    s.close()
    return r


def read_c_outputs(d: Path, n, b, g):
    return {"roi_logits": np.fromfile(d / "roi_logits.f32", np.float32),
            "x_logits": np.fromfile(d / "x_logits.f32", np.float32).reshape(b, n),
            "y_logits": np.fromfile(d / "y_logits.f32", np.float32).reshape(b, n),
            "seg_logits": np.fromfile(d / "seg_logits.f32", np.float32).reshape(2, g, g),
            "x_id": np.fromfile(d / "x_id.i32", np.int32), "y_id": np.fromfile(d / "y_id.i32", np.int32)}


# ---------------------------------------------------------------------------------------------
# one backbone
# ---------------------------------------------------------------------------------------------

def bench_backbone(args, backbone: str, exe: Path, work: Path, scene: dict):
    import onnxruntime as ort

    label = model_label(backbone, args.config)
    model, ckpt, ckpw = prepare_model(work, backbone, args.seed, args.keypoints_seed, args.graph_k, args.config)
    model.set_factorised_edgeconv(args.edgeconv == "factorised")
    cfg = model.cfg
    x = random_roi_tensor(args.input_seed, cfg.input_size, cfg.mean, cfg.std).contiguous()
    inp = work / f"input_{args.input_seed}_{cfg.input_size}.f32"
    x.numpy().astype("<f4").tofile(inp)
    xb = x.unsqueeze(0)
    xn = xb.numpy()

    with torch.inference_mode():
        ref = {k: v.numpy() for k, v in model(xb, 0).items()}

    # ONNX export, verified against PyTorch before anything is timed
    onnx_path = work / f"{label}_{args.seed}_{args.edgeconv}_op{args.opset}.onnx"
    t0 = time.perf_counter()
    export_onnx(model, xb, onnx_path, args.opset)
    export_s = time.perf_counter() - t0
    so = ort.SessionOptions()
    so.intra_op_num_threads = args.threads
    so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    t0 = time.perf_counter()
    sess = ort.InferenceSession(str(onnx_path), so, providers=["CPUExecutionProvider"])
    ort_load_s = time.perf_counter() - t0
    names = [o.name for o in sess.get_outputs()]
    ort_out = dict(zip(names, sess.run(None, {"input": xn})))
    verify = {k: rel_l2(ort_out[k], ref[k]) for k in FLOAT_OUTPUTS}
    verify.update({k + "_agree": float(np.mean(ort_out[k] == ref[k])) for k in ID_OUTPUTS})
    log(f"[{label}] ONNX export ({args.edgeconv} EdgeConv, opset {args.opset}, {export_s:.1f} s) vs PyTorch: "
        + ", ".join(f"{k} {v:.2e}" for k, v in verify.items()))
    bad = [k for k in FLOAT_OUTPUTS if not verify[k] < 1e-4]
    if bad:
        raise SystemExit(f"[{label}] ORT output differs from PyTorch (rel-L2 >= 1e-4): {bad}")

    # C load time: cold (empty cache dir) then warm (same dir, second process)
    cache = Path(tempfile.mkdtemp(prefix=f"ckp_pocl_{label}_", dir=work))
    cold = load_times(exe, ckpw, inp, cache, args.threads, "cold")
    warm = load_times(exe, ckpw, inp, cache, args.threads, "warm")
    for r in (cold, warm):
        log(f"[{label}] C load, {r['cache']} PoCL cache: context {r['ctx_ms']:.0f} ms, model {r['model_ms']:.0f} ms,"
            f" session {r['session_ms']:.0f} ms, total {r['load_ms']:.0f} ms; process start->ready "
            f"{r['process_start_to_ready_ms']:.0f} ms; first forward {r['first_forward_ms']:.0f} ms, "
            f"second {r['second_forward_ms']:.0f} ms")

    # the benchmark server (warm cache)
    srv = c_server(exe, ckpw, inp, cache, args.threads, scene)
    dump = work / f"c_out_{label}"
    dump.mkdir(exist_ok=True)
    srv.cmd(f"dump {dump}")
    c_out = read_c_outputs(dump, cfg.n_keypoints, cfg.code_bits, 1 << cfg.code_bits)
    c_check = {k: rel_l2(c_out[k], ref[k]) for k in FLOAT_OUTPUTS}
    c_check.update({k + "_agree": float(np.mean(c_out[k] == ref[k])) for k in ID_OUTPUTS})
    log(f"[{label}] C vs PyTorch: " + ", ".join(f"{k} {v:.2e}" for k, v in c_check.items()))

    # the peers, each in its own process like the C server (ORT's spinning pool threads in the
    # same process slow PyTorch's OpenMP regions down several times)
    del sess
    spec = write_e2e_spec(work, label, scene, cfg, args.keypoints_seed)
    ort_srv = LineServer([sys.executable, __file__, "--worker", "ort", "--onnx", onnx_path, "--input", inp,
                          "--threads", args.threads, "--e2e", spec])
    pt_srv = LineServer([sys.executable, __file__, "--worker", "torch", "--work", work, "--backbone", backbone,
                         "--config", args.config, "--seed", args.seed, "--keypoints-seed", args.keypoints_seed,
                         "--graph-k", args.graph_k, "--edgeconv", args.edgeconv, "--input", inp,
                         "--threads", args.threads, "--e2e", spec])
    engines = (("c", srv), ("ort", ort_srv), ("torch", pt_srv))

    # end to end, checked before timing: the same crop everywhere, and RANSAC running all of
    # its iterations in every pipeline (garbage correspondences of random weights)
    e2e_check = {}
    for name, e in engines:
        e.cmd("estimate")
        e2e_check[name] = dict(e.last_reply, ransac_all_iterations=ran_all_iterations(e.last_reply))
    log(f"[{label}] e2e check: " + "; ".join(
        f"{n} {r['status']} crop {r['crop']} valid {r['n_valid']} inliers {r['n_inliers']}"
        + (f" iterations {r['iterations']}" if "iterations" in r else "") for n, r in e2e_check.items()))
    crops = {r["crop"] for r in e2e_check.values()}
    if len(crops) != 1:
        raise SystemExit(f"[{label}] the pipelines crop differently: " + str({n: r["crop"] for n, r in e2e_check.items()}))
    all_iters = all(r["ransac_all_iterations"] for r in e2e_check.values())
    log(f"[{label}] e2e: random weights -> garbage correspondences; RANSAC runs all {RANSAC['iterations']} "
        f"iterations in every pipeline: {'yes' if all_iters else 'NO (the work differs between pipelines)'}")

    for _ in range(args.warmup):
        for c in ("run", "estimate"):
            for _, e in engines:
                e.cmd(c)
                time.sleep(args.gap)
    rounds = []
    for r in range(args.rounds):
        row = {}
        for name, e in engines:
            ms, wall = e.cmd("run")
            row[f"{name}_ms"], row[f"{name}_wall_ms"] = ms, wall
            time.sleep(args.gap)
        for name, e in engines:
            ms, wall = e.cmd("estimate")
            row[f"{name}_e2e_ms"], row[f"{name}_e2e_wall_ms"] = ms, wall
            row[f"{name}_e2e_status"] = e.last_reply.get("status")
            time.sleep(args.gap)
        row["c_over_ort"] = row["c_ms"] / row["ort_ms"]
        row["c_over_torch"] = row["c_ms"] / row["torch_ms"]
        row["c_over_ort_e2e"] = row["c_e2e_ms"] / row["ort_e2e_ms"]
        row["c_over_torch_e2e"] = row["c_e2e_ms"] / row["torch_e2e_ms"]
        rounds.append(row)
        log(f"[{label}] round {r + 1}/{args.rounds}: C {row['c_ms']:.1f} (wall {row['c_wall_ms']:.1f}) ms, "
            f"ORT {row['ort_ms']:.1f} ms, PyTorch {row['torch_ms']:.1f} ms; e2e C {row['c_e2e_ms']:.1f} ms, "
            f"ORT+OpenCV {row['ort_e2e_ms']:.1f} ms, PT+OpenCV {row['torch_e2e_ms']:.1f} ms")
    peer_mem = {"ort_peak_rss_bytes": ort_srv.mem().get("VmHWM"), "torch_peak_rss_bytes": pt_srv.mem().get("VmHWM")}
    ort_srv.close()
    pt_srv.close()
    mem = srv.mem()
    info = dict(srv.info)
    srv.close()

    res = {
        "backbone": backbone, "config": args.config, "label": label,
        "input_size": cfg.input_size, "n_keypoints": cfg.n_keypoints,
        "files": {"checkpoint": str(ckpt), "ckpw": str(ckpw), "onnx": str(onnx_path), "input": str(inp)},
        "edgeconv": args.edgeconv,
        "verify_ort_vs_torch_rel_l2": verify,
        "check_c_vs_torch_rel_l2": c_check,
        "onnx_export_s": export_s, "ort_session_create_s": ort_load_s,
        "load": {"cold": cold, "warm": warm},
        "timing_ms": {k: stats([r[k] for r in rounds]) for k in ("c_ms", "c_wall_ms", "ort_ms", "ort_wall_ms",
                                                                 "torch_ms", "torch_wall_ms",
                                                                 "c_e2e_ms", "c_e2e_wall_ms", "ort_e2e_ms",
                                                                 "ort_e2e_wall_ms", "torch_e2e_ms",
                                                                 "torch_e2e_wall_ms")},
        "ratios": {k: stats([r[k] for r in rounds]) for k in ("c_over_ort", "c_over_torch",
                                                              "c_over_ort_e2e", "c_over_torch_e2e")},
        "e2e": {
            "what": "decoded image + bbox + K -> pose: crop, resize, normalise, network, decode, RANSAC-EPnP",
            "c": "ckp_session_estimate_pose, default ckp_estimate_params",
            "peers": "crop_box + crop_square_resize (cv2.resize INTER_LINEAR), normalisation, network, "
                     "top-left-of-cell decoding, roi bit > 0, cv2.solvePnPRansac SOLVEPNP_EPNP",
            "ransac": RANSAC, "scene": scene, "spec": str(spec),
            "note": "random-weight model: garbage correspondences, so RANSAC runs all its iterations in "
                    "every pipeline (the same work on both sides)",
            "check": e2e_check, "ransac_all_iterations_everywhere": all_iters,
        },
        "rounds": rounds,
        "memory": {
            "c_peak_rss_bytes": mem.get("VmHWM"), "c_rss_end_bytes": mem.get("VmRSS"),
            "weight_file_bytes": ckpw.stat().st_size,
            "model_device_bytes": int(info["model_bytes"]), "session_device_bytes": int(info["session_bytes"]),
            "peer_processes": peer_mem,
        },
    }
    m = res["memory"]
    m["weights_plus_buffers_bytes"] = m["weight_file_bytes"] + m["model_device_bytes"] + m["session_device_bytes"]
    m["device_buffers_bytes"] = m["model_device_bytes"] + m["session_device_bytes"]
    return res, model, x


# ---------------------------------------------------------------------------------------------
# conv micro-benchmark
# ---------------------------------------------------------------------------------------------

def _time_torch(fn, reps):
    for _ in range(3):
        fn()
    t = []
    for _ in range(reps):
        a = time.perf_counter()
        fn()
        t.append((time.perf_counter() - a) * 1e3)
    return t


def conv_micro(args, micro_exe: Path, layers, work: Path):
    """The largest distinct 3x3 (or any) conv shapes of the network: C kernel vs torch."""
    seen, shapes = set(), []
    for L in sorted(layers, key=lambda r: -r["gflop"]):
        key = (L["ci"], L["co"], L["h"], L["w"], L["k"], L["stride"])
        if key in seen:
            continue
        seen.add(key)
        shapes.append(L)
        if len(shapes) == args.micro_shapes:
            break
    cache = work / "pocl_cache_micro"
    cache.mkdir(exist_ok=True)
    specs = [f"{s['ci']}:{s['co']}:{s['h']}:{s['w']}:{s['k']}:{s['stride']}" for s in shapes]
    torch.set_num_threads(args.threads)
    c_t = {i: [] for i in range(len(shapes))}
    c_err = {}
    tt = {i: {"conv2d_nchw": [], "conv2d_channels_last": [], "sgemm_im2col": []} for i in range(len(shapes))}
    # warm the kernel cache (program build) once, untimed
    subprocess.run([str(micro_exe), "1", specs[0]], capture_output=True, env=c_env(cache, args.threads))
    for rnd in range(args.micro_rounds):
        r = subprocess.run([str(micro_exe), str(args.micro_reps), *specs], capture_output=True, text=True,
                           env=c_env(cache, args.threads))
        if r.returncode != 0:
            raise SystemExit(f"conv_micro failed:\n{r.stdout}\n{r.stderr}")
        lines = [ln for ln in r.stdout.splitlines() if ln.startswith("conv ")]
        for i, ln in enumerate(lines):
            kv = dict(t.split("=", 1) for t in ln.split()[1:])
            c_t[i].append(float(kv["median_ms"]))
            c_err[i] = float(kv["max_rel_err"])
        for i, s in enumerate(shapes):
            g = torch.Generator().manual_seed(i)
            xin = torch.randn(1, s["ci"], s["h"], s["w"], generator=g)
            w = torch.randn(s["co"], s["ci"], s["k"], s["k"], generator=g) * 0.05
            b = torch.randn(s["co"], generator=g)
            pad, st = s["k"] // 2, s["stride"]
            xcl = xin.contiguous(memory_format=torch.channels_last)
            wcl = w.contiguous(memory_format=torch.channels_last)
            oh = (s["h"] + 2 * pad - s["k"]) // st + 1
            ow = (s["w"] + 2 * pad - s["k"]) // st + 1
            A = torch.randn(s["co"], s["ci"] * s["k"] ** 2, generator=g)
            B = torch.randn(s["ci"] * s["k"] ** 2, oh * ow, generator=g)
            C = torch.empty(s["co"], oh * ow)
            with torch.inference_mode():
                tt[i]["conv2d_nchw"] += _time_torch(
                    lambda: torch.relu_(torch.nn.functional.conv2d(xin, w, b, st, pad)), args.micro_reps)
                tt[i]["conv2d_channels_last"] += _time_torch(
                    lambda: torch.relu_(torch.nn.functional.conv2d(xcl, wcl, b, st, pad)), args.micro_reps)
                tt[i]["sgemm_im2col"] += _time_torch(lambda: torch.mm(A, B, out=C), args.micro_reps)
    out = []
    for i, s in enumerate(shapes):
        gf = s["gflop"]
        row = {"layer": s["name"], "ci": s["ci"], "co": s["co"], "k": s["k"], "stride": s["stride"], "h": s["h"],
               "w": s["w"], "gflop": gf, "gemm_mnk": [s["co"], (s["h"] // s["stride"]) * (s["w"] // s["stride"]),
                                                      s["ci"] * s["k"] ** 2],
               "c_max_rel_err": c_err.get(i),
               "c_ms": stats(c_t[i]), "c_gflops": gf / statistics.median(c_t[i]) * 1e3}
        for k, v in tt[i].items():
            row[f"torch_{k}_ms"] = stats(v)
            row[f"torch_{k}_gflops"] = gf / statistics.median(v) * 1e3
        out.append(row)
    return out


# ---------------------------------------------------------------------------------------------
# report
# ---------------------------------------------------------------------------------------------

def fmt_s(s):
    return f"{s['median']:8.1f} ({s['min']:.1f}-{s['max']:.1f})"


def print_report(results, micro):
    lw = max([10] + [len(r["label"]) for r in results])  # width of the model column
    log("\n== forward pass, ms: median (min-max); ratios are medians of per-round ratios ==")
    log(f"{'backbone':{lw}} {'C (in C)':>22} {'C (wall)':>22} {'ORT':>22} {'PyTorch':>22} {'C/ORT':>18} {'C/PT':>18}")
    for r in results:
        t, q = r["timing_ms"], r["ratios"]
        log(f"{r['label']:{lw}} {fmt_s(t['c_ms']):>22} {fmt_s(t['c_wall_ms']):>22} {fmt_s(t['ort_ms']):>22} "
            f"{fmt_s(t['torch_ms']):>22} "
            f"{q['c_over_ort']['median']:6.2f} ({q['c_over_ort']['min']:.2f}-{q['c_over_ort']['max']:.2f})"
            f" {q['c_over_torch']['median']:6.2f} ({q['c_over_torch']['min']:.2f}-{q['c_over_torch']['max']:.2f})")
    log("\n== end to end: decoded image + bbox + K -> pose (crop, resize, normalise, network, decode, "
        "RANSAC-EPnP), ms: median (min-max); ratios are medians of per-round ratios ==")
    log(f"{'backbone':{lw}} {'e2e C':>22} {'e2e ORT+OpenCV':>22} {'e2e PT+OpenCV':>22} {'C/ORT e2e':>18} "
        f"{'C/PT e2e':>18}  RANSAC")
    for r in results:
        t, q = r["timing_ms"], r["ratios"]
        a, b = q["c_over_ort_e2e"], q["c_over_torch_e2e"]
        full = r["e2e"]["ransac_all_iterations_everywhere"]
        log(f"{r['label']:{lw}} {fmt_s(t['c_e2e_ms']):>22} {fmt_s(t['ort_e2e_ms']):>22} {fmt_s(t['torch_e2e_ms']):>22} "
            f"{a['median']:6.2f} ({a['min']:.2f}-{a['max']:.2f}) {b['median']:6.2f} ({b['min']:.2f}-{b['max']:.2f})  "
            + (f"all {RANSAC['iterations']} iterations in every pipeline (random weights: garbage correspondences;"
               " same work on both sides)" if full else "NOT all iterations everywhere: work differs"))
    log("\n== C model load (ckp_context_create + ckp_model_load_file + ckp_session_create), ms ==")
    log(f"{'backbone':{lw}} {'cache':6} {'context':>9} {'model':>9} {'session':>9} {'load':>9} {'start->ready':>13}"
        f" {'1st fwd':>9} {'2nd fwd':>9}")
    for r in results:
        for k in ("cold", "warm"):
            L = r["load"][k]
            log(f"{r['label']:{lw}} {k:6} {L['ctx_ms']:9.0f} {L['model_ms']:9.0f} {L['session_ms']:9.0f} "
                f"{L['load_ms']:9.0f} {L['process_start_to_ready_ms']:13.0f} {L['first_forward_ms']:9.0f} "
                f"{L['second_forward_ms']:9.0f}")
    log("\n== peak RSS (VmHWM) of each engine's process vs the C library's own accounting, MiB ==")
    log(f"{'backbone':{lw}} {'peak RSS':>9} {'weights file':>13} {'model bufs':>11} {'session bufs':>13} "
        f"{'file+bufs':>10} {'ORT peak':>9} {'PT peak':>9}")
    mib = 1 / 1048576
    for r in results:
        m = r["memory"]
        log(f"{r['label']:{lw}} {m['c_peak_rss_bytes'] * mib:9.1f} {m['weight_file_bytes'] * mib:13.1f} "
            f"{m['model_device_bytes'] * mib:11.1f} {m['session_device_bytes'] * mib:13.1f} "
            f"{m['weights_plus_buffers_bytes'] * mib:10.1f} {m['peer_processes']['ort_peak_rss_bytes'] * mib:9.1f}"
            f" {m['peer_processes']['torch_peak_rss_bytes'] * mib:9.1f}")
    if micro:
        log("\n== conv micro-benchmark: GFLOP/s at the median (2*MAC; ms median in brackets) ==")
        log(f"{'layer':16} {'shape':24} {'GFLOP':>6} {'C conv':>16} {'torch NCHW':>16} {'torch NHWC':>16} "
            f"{'torch SGEMM':>16}  M x N x K")
        for m in micro:
            shape = f"{m['ci']}->{m['co']} {m['k']}x{m['k']} s{m['stride']} @{m['h']}x{m['w']}"
            cells = [f"{m['c_gflops']:6.1f} ({m['c_ms']['median']:6.2f})"]
            for k in ("conv2d_nchw", "conv2d_channels_last", "sgemm_im2col"):
                cells.append(f"{m[f'torch_{k}_gflops']:6.1f} ({m[f'torch_{k}_ms']['median']:6.2f})")
            log(f"{m['layer']:16} {shape:24} {m['gflop']:6.2f} " + " ".join(f"{c:>16}" for c in cells)
                + "  " + "x".join(str(v) for v in m["gemm_mnk"]))



# ---------------------------------------------------------------------------------------------
# peer worker processes (--worker ort|torch): same line protocol as checkerpose_bench_serve
# ---------------------------------------------------------------------------------------------

def worker(args):
    global _LOG
    _LOG = sys.stderr  # stdout carries the protocol
    n = Path(args.input).stat().st_size // 4
    size = int(round((n // 3) ** 0.5))
    x = np.fromfile(args.input, dtype="<f4").reshape(1, 3, size, size)
    t0 = time.perf_counter()
    spec = json.loads(Path(args.e2e).read_text()) if args.e2e else None
    if args.worker == "ort":
        import onnxruntime as ort
        so = ort.SessionOptions()
        so.intra_op_num_threads = args.threads
        so.inter_op_num_threads = 1
        so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        sess = ort.InferenceSession(str(args.onnx), so, providers=["CPUExecutionProvider"])
        feed = {"input": x}
        names = [o.name for o in sess.get_outputs()]

        def fwd():
            sess.run(None, feed)

        def net(xin):  # every output computed, as the C library does
            o = dict(zip(names, sess.run(None, {"input": xin})))
            return o["roi_logits"], o["x_id"], o["y_id"]
    else:
        torch.set_num_threads(args.threads)
        model, _, _ = prepare_model(Path(args.work), args.backbone, args.seed, args.keypoints_seed, args.graph_k,
                                    args.config)
        model.set_factorised_edgeconv(args.edgeconv == "factorised")
        xt = torch.from_numpy(x)

        def fwd():
            with torch.inference_mode():
                model(xt, 0)

        def net(xin):
            with torch.inference_mode():
                o = model(torch.from_numpy(xin), 0)
            return o["roi_logits"].numpy(), o["x_id"].numpy(), o["y_id"].numpy()
    estimate = make_estimator(spec, net, args.threads) if spec else None
    print(f"ready load_ms={(time.perf_counter() - t0) * 1e3:.3f}", flush=True)
    for line in sys.stdin:
        c = line.strip()
        if c == "quit":
            break
        if c == "estimate" and estimate:
            a = time.perf_counter()
            tail = estimate()
            print(f"ok {(time.perf_counter() - a) * 1e3:.3f} {tail}", flush=True)
            continue
        if c != "run":
            print(f"err unknown command {c!r}", flush=True)
            continue
        a = time.perf_counter()
        fwd()
        print(f"ok {(time.perf_counter() - a) * 1e3:.3f}", flush=True)
    return 0


def ransac_bench(pnp_exe: Path):
    """tests/geometry/bench_pnp (C++: ckp_solve_pnp_ransac vs cv::solvePnPRansac EPnP in one process,
    same correspondences, 2 px, 150 iterations at most); its medians per scenario."""
    r = subprocess.run([str(pnp_exe)], capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"bench_pnp failed:\n{r.stdout}\n{r.stderr}")
    out, cur = {"header": r.stdout.splitlines()[0] if r.stdout else ""}, None
    for line in r.stdout.splitlines():
        line = line.strip()
        if line.startswith("[") and "]" in line:
            cur = out.setdefault(line[1:line.index("]")], {"what": line[line.index("]") + 1:].strip()})
        elif cur is not None and ": median" in line:
            name = line.split(" : ")[0].strip()
            cur[name + " us"] = float(line.split("median")[1].split()[0])
    return out


def print_ransac(rs):
    print(f"\n== RANSAC-EPnP: {rs['header'].removeprefix('bench_pnp: ')}; median us ==")
    print(f"{'scenario':<10} {'ours refine=1':>14} {'ours refine=0':>14} {'OpenCV EPNP':>12} {'ours/OpenCV':>12}  what")
    for k, v in rs.items():
        if k == "header":
            continue
        ours1 = v.get("ckp_solve_pnp_ransac refine=1 us")
        ours0 = v.get("ckp_solve_pnp_ransac refine=0 us")
        ocv = v.get("cv::solvePnPRansac EPNP us")
        ratio = f"{ours1 / ocv:.3f}" if ours1 and ocv else "-"
        print(f"{k:<10} {ours1 or float('nan'):>14.1f} {ours0 or float('nan'):>14.1f} {ocv or float('nan'):>12.1f} "
              f"{ratio:>12}  {v.get('what', '')}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--build", default="build", help="CMake build directory (has tests/bench/checkerpose_bench_serve)")
    ap.add_argument("--rounds", type=int, default=10, help="timed rounds per backbone (>= 10 for a report)")
    ap.add_argument("--warmup", type=int, default=2, help="untimed forward passes of each engine first")
    ap.add_argument("--backbone", choices=("hrnet_w18", "resnet34", "resnet18", "both"), default=None,
                    help="default: both (hrnet_w18 and resnet34) with --config official, the config's own "
                         "backbone otherwise")
    ap.add_argument("--config", choices=sorted(NAMED_CONFIGS), default="official",
                    help="model configuration (reference.NAMED_CONFIGS); small: resnet18 w32, 128², 64 keypoints")
    ap.add_argument("--scene-seed", type=int, default=0, help="seed of the end-to-end input image")
    ap.add_argument("--json", default=None, help="write the results here")
    ap.add_argument("--work", default=None, help="work directory (default BUILD/bench_work)")
    ap.add_argument("--threads", type=int, default=2, help="threads of every engine (PoCL, ORT intra-op, torch)")
    ap.add_argument("--seed", type=int, default=7, help="make_checkpoint seed")
    ap.add_argument("--keypoints-seed", type=int, default=21, help="make_keypoints seed")
    ap.add_argument("--input-seed", type=int, default=1, help="random_roi_tensor seed")
    ap.add_argument("--graph-k", type=int, default=20)
    ap.add_argument("--edgeconv", choices=("factorised", "literal"), default="factorised",
                    help="EdgeConv form of the PyTorch reference and its ONNX export (both exact)")
    ap.add_argument("--opset", type=int, default=17)
    ap.add_argument("--gap", type=float, default=0.02, help="seconds of idle between engine runs")
    ap.add_argument("--no-micro", action="store_true", help="skip the conv micro-benchmark")
    ap.add_argument("--micro-shapes", type=int, default=3, help="how many of the largest conv shapes")
    ap.add_argument("--micro-reps", type=int, default=10)
    ap.add_argument("--micro-rounds", type=int, default=3, help="alternations C / torch")
    ap.add_argument("--no-ransac", action="store_true",
                    help="skip the RANSAC-EPnP timing (BUILD/tests/geometry/bench_pnp vs OpenCV)")
    ap.add_argument("--worker", choices=("ort", "torch"), help=argparse.SUPPRESS)
    ap.add_argument("--onnx", help=argparse.SUPPRESS)
    ap.add_argument("--input", help=argparse.SUPPRESS)
    ap.add_argument("--e2e", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        return worker(args)
    if args.rounds < 1:
        ap.error("--rounds must be >= 1")
    own = NAMED_CONFIGS[args.config].get("backbone")
    if args.backbone is None:
        args.backbone = own or "both"
    if own and args.backbone != own:
        ap.error(f"--config {args.config} is a {own} model (got --backbone {args.backbone})")

    build = Path(args.build).resolve()
    exe = build / "tests" / "bench" / "checkerpose_bench_serve"
    micro_exe = build / "tests" / "bench" / "checkerpose_conv_micro"
    if not exe.exists():
        ap.error(f"{exe} not found: cmake --build {args.build} --target checkerpose_bench_serve")
    if not args.no_micro and not micro_exe.exists():
        ap.error(f"{micro_exe} not found (static build only): build it or pass --no-micro")
    work = Path(args.work).resolve() if args.work else build / "bench_work"
    work.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(args.threads)

    import onnxruntime as ort
    backbones = ("hrnet_w18", "resnet34") if args.backbone == "both" else (args.backbone,)
    scene = prepare_scene(work, args.scene_seed)
    log(f"e2e scene: {scene['kind']}, {scene['width']}x{scene['height']}, bbox {scene['bbox_xywh']}, "
        f"K fx,fy,cx,cy {scene['K']} -> {scene['image']}")
    results, micro = [], None
    for bb in backbones:
        res, model, x = bench_backbone(args, bb, exe, work, scene)
        results.append(res)
        if bb == "hrnet_w18" and not args.no_micro:
            layers = conv_layers(model, x.unsqueeze(0))
            micro = conv_micro(args, micro_exe, layers, work)
        del model
    if micro is None and not args.no_micro:  # resnet34 only: its own largest convs
        model, _, _ = prepare_model(work, backbones[0], args.seed, args.keypoints_seed, args.graph_k, args.config)
        cfg = model.cfg
        x = random_roi_tensor(args.input_seed, cfg.input_size, cfg.mean, cfg.std)
        micro = conv_micro(args, micro_exe, conv_layers(model, x.unsqueeze(0)), work)

    print_report(results, micro)
    ransac = None
    pnp_exe = build / "tests" / "geometry" / "bench_pnp"
    if not args.no_ransac:
        if pnp_exe.exists():
            ransac = ransac_bench(pnp_exe)
            print_ransac(ransac)
        else:
            log(f"(no RANSAC timing: {pnp_exe} not built; it needs OpenCV's C++ development files)")
    doc = {
        "note": "peer benchmark; A B A B interleaved rounds; ratios are per round",
        "rounds": args.rounds, "warmup": args.warmup, "threads": args.threads, "config": args.config,
        "env": {"POCL_AFFINITY": "1", "POCL_MAX_PTHREAD_COUNT": str(args.threads)},
        "versions": {"python": platform.python_version(), "torch": torch.__version__, "onnxruntime": ort.__version__,
                     "numpy": np.__version__, "opencv": __import__("cv2").__version__},
        "host": {"machine": platform.machine(), "cpus": os.cpu_count(), "node": platform.node()},
        "results": results,
        "conv_micro": micro,
        "ransac_epnp": ransac,
    }
    if args.json:
        p = Path(args.json)
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps(doc, indent=1))
        log(f"\nwrote {p}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
