#!/usr/bin/env python3
"""F16 weight files against float32 (issue 13, deliverable 3). A measurement, not a test.

For official-format checkpoints of both backbones (`make-checkpoint --seed 7`, BN statistics
calibrated, `make-keypoints --seed 21`, converted twice: `convert` and `convert --dtype f16`) and
for the shipped demo model (its F16 twin made by `recast --dtype f16`), this reports:

- file sizes and their ratio;
- load time: `model_ms` of `checkerpose_bench_serve` (open, validate, widen F16, pack and upload;
  the median over every start), F32 and F16 started in turn;
- for each random input RoI (`random_roi_tensor(seed)`, seeds 1..N), the network outputs of the
  F16 file against the F32 file's: rel-L2 of every logit output, and the identical-id rate of
  x_id and y_id (all seeds pooled, and the worst seed);
- a check that the F16 file and the same file widened back to F32 (`recast --dtype f32`) give
  bit-identical outputs: the loader's widening is exact, so F16 changes the weights only;
- demo model only: `checkerpose estimate` on the shipped sample (the pose difference between the
  two files), and `checkerpose bop-run --gt-boxes` on the demo split (`synth-bop --object duck
  --n-train 0 --n-test 200 --seed 7`, made here unless --demo-split is given): ADD pass rates.

Usage (from the repository root, after building with tests):
    python tests/bench/f16_bench.py --build build --work build/f16bench
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "weights_tool"))

from checkerpose_weights.format.reader import read_file  # noqa: E402
from checkerpose_weights.reference.golden import random_roi_tensor  # noqa: E402

FLOAT_OUTPUTS = ("roi_logits", "x_logits", "y_logits", "seg_logits")
ID_OUTPUTS = ("x_id", "y_id")
DEMO = ROOT / "examples" / "models" / "duck_small.ckpw"
SAMPLE = ROOT / "examples" / "data" / "duck_sample"


def sh(argv, **kw):
    r = subprocess.run([str(a) for a in argv], capture_output=True, text=True, **kw)
    if r.returncode != 0:
        raise SystemExit("%s failed (%d):\n%s%s" % (" ".join(map(str, argv)), r.returncode, r.stdout, r.stderr))
    return r


def py(*args):
    env = dict(os.environ, PYTHONPATH=str(ROOT / "weights_tool"))
    return sh([sys.executable, "-m", "checkerpose_weights", *args], env=env)


def models(work, names):
    """{name: (f32 path, f16 path)}, converting what is missing."""
    out = {}
    kp = work / "kp21.pkl"
    for name in names:
        if name == "demo":
            f32, f16 = DEMO, work / "demo_f16.ckpw"
            if not f16.exists():
                py("recast", f32, "--dtype", "f16", "--out", f16)
        else:
            if not kp.exists():
                py("make-keypoints", "--seed", 21, "--out", kp)
            ckpt = work / f"{name}.pth"
            if not ckpt.exists():
                py("make-checkpoint", "--backbone", name, "--seed", 7, "--out", ckpt)
            f32, f16 = work / f"{name}_f32.ckpw", work / f"{name}_f16.ckpw"
            for path, extra in ((f32, []), (f16, ["--dtype", "f16"])):
                if not path.exists():
                    py("convert", "--checkpoint", ckpt, "--keypoints", kp, *extra, "--out", path)
        widened = work / f"{name}_f16_widened.ckpw"
        if not widened.exists():
            py("recast", f16, "--dtype", "f32", "--out", widened)
        out[name] = (Path(f32), f16, widened)
    return out


def serve(exe, weights, inp, out_dir=None):
    """Starts checkerpose_bench_serve; with out_dir dumps one forward pass there. Returns the
    ready line's fields."""
    p = subprocess.Popen([str(exe), "--weights", str(weights), "--input", str(inp)], stdin=subprocess.PIPE,
                         stdout=subprocess.PIPE, text=True, bufsize=1)
    line = p.stdout.readline().strip()
    if not line.startswith("ready"):
        p.kill()
        raise SystemExit(f"{exe} --weights {weights}: {line!r}")
    info = {k: v for k, v in (kv.split("=", 1) for kv in line.split()[1:])}
    reply = "ok"
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        p.stdin.write(f"dump {out_dir}\n")
        p.stdin.flush()
        reply = p.stdout.readline().strip()
    p.stdin.write("quit\n")
    p.stdin.flush()
    p.wait(timeout=60)
    if not reply.startswith("ok"):
        raise SystemExit(f"dump: {reply!r}")
    return info


def serve_dump(exe, weights, inp, out_dir):
    """One forward pass through checkerpose_bench_serve; returns (ready info, outputs)."""
    info = serve(exe, weights, inp, out_dir)
    outs = {n: np.fromfile(out_dir / f"{n}.f32", "<f4") for n in FLOAT_OUTPUTS}
    outs.update({n: np.fromfile(out_dir / f"{n}.i32", "<i4") for n in ID_OUTPUTS})
    return info, outs


def rel_l2(a, b):
    a, b = a.astype(np.float64), b.astype(np.float64)
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(a), 1e-30))


def network_figures(exe, work, name, files, seeds, loads):
    f32, f16, widened = files
    cfg = read_file(str(f32)).config
    load = {"f32": [], "f16": []}
    rel = {n: [] for n in FLOAT_OUTPUTS}
    same = {n: [] for n in ID_OUTPUTS}
    exact = True
    for seed in seeds:
        inp = work / f"{name}_input_{seed}.f32"
        x = random_roi_tensor(seed, cfg["input_size"], cfg["mean"], cfg["std"]).numpy()
        x.astype("<f4").tofile(inp)
        info32, o32 = serve_dump(exe, f32, inp, work / f"out_{name}_{seed}_f32")
        info16, o16 = serve_dump(exe, f16, inp, work / f"out_{name}_{seed}_f16")
        _, ow = serve_dump(exe, widened, inp, work / f"out_{name}_{seed}_widened")
        load["f32"].append(float(info32["model_ms"]))
        load["f16"].append(float(info16["model_ms"]))
        for n in FLOAT_OUTPUTS:
            rel[n].append(rel_l2(o32[n], o16[n]))
        for n in ID_OUTPUTS:
            same[n].append((int((o32[n] == o16[n]).sum()), int(o32[n].size)))
        exact &= all(np.array_equal(o16[n], ow[n]) for n in FLOAT_OUTPUTS + ID_OUTPUTS)
    for _ in range(loads):  # more starts, in turn, for the load-time medians
        for tag, m in (("f32", f32), ("f16", f16)):
            load[tag].append(float(serve(exe, m, inp)["model_ms"]))
    return {
        "bytes": {"f32": f32.stat().st_size, "f16": f16.stat().st_size},
        "model_ms_median": {k: statistics.median(v) for k, v in load.items()},
        "model_ms_range": {k: [min(v), max(v)] for k, v in load.items()},
        "rel_l2_max": {n: max(v) for n, v in rel.items()},
        "ids_identical": {n: sum(s for s, _ in v) / sum(t for _, t in v) for n, v in same.items()},
        "ids_identical_worst_seed": {n: min(s / t for s, t in v) for n, v in same.items()},
        "f16_equals_widened_f32": exact,
    }


def rot_angle_deg(ra, rb):
    ra, rb = np.reshape(ra, (3, 3)), np.reshape(rb, (3, 3))
    c = (np.trace(ra.T @ rb) - 1) / 2
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def demo_figures(cli, work, f32, f16, split):
    env = {}
    for line in (SAMPLE / "sample.env").read_text().splitlines():
        if "=" in line and not line.lstrip().startswith("#"):
            k, v = line.split("=", 1)
            env[k.strip()] = v.strip().strip('"').strip("'")
    poses = {}
    for tag, m in (("f32", f32), ("f16", f16)):
        js = work / f"demo_pose_{tag}.json"
        sh([cli, "estimate", "--weights", m, "--image", SAMPLE / "rgb.png", "--bbox", env["BBOX"], "--K", env["K"],
            "--json", js])
        poses[tag] = json.loads(js.read_text())
    gt_r = [float(v) for v in env["GT_R"].split(",")]
    gt_t = np.array([float(v) for v in env["GT_T"].split(",")])
    out = {"pose": {
        "rotation_diff_deg": rot_angle_deg(poses["f32"]["R"], poses["f16"]["R"]),
        "translation_diff_mm": float(np.linalg.norm(np.subtract(poses["f32"]["t_mm"], poses["f16"]["t_mm"]))),
        "rotation_err_deg": {k: rot_angle_deg(gt_r, p["R"]) for k, p in poses.items()},
        "translation_err_mm": {k: float(np.linalg.norm(gt_t - p["t_mm"])) for k, p in poses.items()},
    }}
    if split is None:
        split = work / "duck_test"
        if not (split / "test" / "000001" / "scene_gt.json").exists():
            py("synth-bop", "--object", "duck", "--n-train", 0, "--n-test", 200, "--seed", 7, "--jobs", 2,
               "--out", split)
    metrics = {}
    for tag, m in (("f32", f32), ("f16", f16)):
        js = work / f"demo_bop_{tag}.json"
        t0 = time.perf_counter()
        sh([cli, "bop-run", "--dataset", split, "--split", "test", "--gt-boxes", "--weights", m,
            "--csv", work / f"demo_bop_{tag}.csv", "--metrics", js])
        metrics[tag] = dict(json.loads(js.read_text())["all"], wall_s=time.perf_counter() - t0)
    keys = ("add_pass", "pass_5deg_5cm", "n_estimated", "n_instances", "mean_rotation_error_deg",
            "mean_translation_error_mm", "mean_keypoint_error_px", "wall_s")
    out["bop"] = {tag: {k: m[k] for k in keys} for tag, m in metrics.items()}
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--build", default="build", help="CMake build directory (with tests)")
    ap.add_argument("--work", default="build/f16bench", help="work directory (files are reused)")
    ap.add_argument("--models", default="hrnet_w18,resnet34,demo", help="comma-separated: hrnet_w18, resnet34, demo")
    ap.add_argument("--seeds", type=int, default=3, help="random input RoIs per model (seeds 1..N)")
    ap.add_argument("--loads", type=int, default=4, help="extra starts of each file for the load time")
    ap.add_argument("--demo-split", type=Path, default=None, help="an existing demo split (synth-bop seed 7)")
    args = ap.parse_args()
    build, work = Path(args.build).resolve(), Path(args.work).resolve()
    work.mkdir(parents=True, exist_ok=True)
    cli, server = build / "programs" / "checkerpose", build / "tests" / "bench" / "checkerpose_bench_serve"
    for exe in (cli, server):
        if not exe.exists():
            raise SystemExit(f"{exe} is missing: build with -DCKP_BUILD_TESTS=ON")
    report = {}
    for name, files in models(work, args.models.split(",")).items():
        r = network_figures(server, work, name, files, range(1, args.seeds + 1), args.loads)
        if name == "demo":
            r.update(demo_figures(cli, work, files[0], files[1], args.demo_split))
        report[name] = r
        print(name, json.dumps(r, indent=1), flush=True)
    (work / "f16_bench.json").write_text(json.dumps(report, indent=1) + "\n")
    print("\n| model | bytes f32 | bytes f16 | ratio | load f32 ms | load f16 ms | max rel-L2 (roi/x/y/seg) "
          "| x_id same | y_id same | f16 == widened |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name, r in report.items():
        b, ld, rl = r["bytes"], r["model_ms_median"], r["rel_l2_max"]
        print(f"| {name} | {b['f32']} | {b['f16']} | {b['f16'] / b['f32']:.3f} | {ld['f32']:.0f} | {ld['f16']:.0f} | "
              + " / ".join(f"{rl[n]:.2e}" for n in FLOAT_OUTPUTS)
              + f" | {r['ids_identical']['x_id'] * 100:.2f} % | {r['ids_identical']['y_id'] * 100:.2f} % "
              f"| {r['f16_equals_widened_f32']} |")
    ok = all(r["f16_equals_widened_f32"] and min(r["ids_identical_worst_seed"].values()) >= 0.99
             and r["bytes"]["f16"] <= 0.51 * r["bytes"]["f32"] for r in report.values())
    if "demo" in report:
        bop = report["demo"]["bop"]
        for f in ("0.02", "0.05", "0.1"):
            ok &= abs(bop["f32"]["add_pass"][f] - bop["f16"]["add_pass"][f]) <= 0.01 + 1e-9
    print("acceptance (ids >= 99 % per seed, demo ADD within 1 point, half the size):", "PASS" if ok else "FAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
