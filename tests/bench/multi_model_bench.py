#!/usr/bin/env python3
"""Many object models in one process: memory and time per image (issue 13's LM-O-like run). Not a test.

The official LM-O checkpoints are one hrnet_w18 network per object (8 objects). This script makes
8 official-format hrnet_w18 checkpoints (seeded random weights, make_checkpoint; each with its own
FPS keypoints) and converts each to a .ckpw of its own object id (1..8), then runs
checkerpose_multi_model_bench, each in a fresh process, on:

    1 model              the single-model baseline (its peak RSS and arena)
    8 models, workspace  every session in one ckp_workspace (one activation arena)
    8 models, separate   every session with its own activation memory (the peer: what N
                         independent sessions cost)
    1 model / 8 models, workspace, direct conv
                         the same with CKP_CTX_DIRECT_CONV (3x3 convolutions without Winograd:
                         device weights the size of the files')

Before the rows, one unmeasured run of each configuration fills the PoCL kernel cache, so that
no row pays (and counts in its peak RSS) LLVM's code generation.

Each "image" runs one forward pass of every model. It reports the peak RSS (VmHWM) of each
process, device bytes of weights and activations, time per image, the ratios workspace/separate,
and the issue's bound: peak RSS <= 8 x file size + the single-model arena + 150 MiB.

    .venv/bin/python tests/bench/multi_model_bench.py --build build --work out/multi_model \
        [--n-models 8] [--images 5] [--dtype f32|f16] [--build-options -DCKP_WINO=0] [--json out/multi_model.json]

--build-options is passed to the library (extra_build_options): -DCKP_WINO=0 runs the 3x3
convolutions directly, whose packed weights are the size of the file's, where Winograd
F(2x2,3x3) keeps 16 transformed values per 9 weights.
"""
import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "weights_tool"))

from checkerpose_weights.convert.safe_pickle import write_fps_pkl  # noqa: E402
from checkerpose_weights.reference.synthetic import make_checkpoint, make_keypoints  # noqa: E402

MIB = 1.0 / 1048576.0


def make_models(work: Path, n: int, dtype: str):
    work.mkdir(parents=True, exist_ok=True)
    out = []
    for i in range(1, n + 1):
        ckpw = work / f"hrnet_w18_obj{i}_{dtype}.ckpw"
        if not ckpw.exists():
            pkl, ckpt = work / f"kp_{i}.pkl", work / f"hrnet_w18_obj{i}.pth"
            if not pkl.exists():
                write_fps_pkl(pkl, make_keypoints(100 + i))
            if not ckpt.exists():
                print(f"make_checkpoint hrnet_w18 seed {i}", flush=True)
                from checkerpose_weights.convert.safe_pickle import load_fps_pkl
                make_checkpoint("hrnet_w18", i, ckpt, [load_fps_pkl(pkl)["xyz"]])
            print(f"convert -> {ckpw.name}", flush=True)
            subprocess.run([sys.executable, "-m", "checkerpose_weights", "convert", "--checkpoint", str(ckpt),
                            "--keypoints", str(pkl), "--obj-id", str(i), "--dtype", dtype, "--out", str(ckpw)],
                           check=True, cwd=ROOT / "weights_tool", capture_output=True)
            ckpt.unlink()  # ~100 MB each; the .ckpw is what the run needs
        out.append(ckpw)
    return out


def run(exe: Path, files, images: int, separate: bool, env, build_options=None, direct=False):
    cmd = [str(exe), "--images", str(images)] + (["--separate"] if separate else [])
    cmd += ["--direct-conv"] if direct else []
    cmd += (["--build-options", build_options] if build_options else []) + [str(f) for f in files]
    r = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({r.returncode}):\n{r.stderr}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--build", default="build")
    ap.add_argument("--work", default="out/multi_model")
    ap.add_argument("--n-models", type=int, default=8)
    ap.add_argument("--images", type=int, default=5)
    ap.add_argument("--dtype", choices=("f32", "f16"), default="f32")
    ap.add_argument("--build-options")
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    exe = Path(args.build) / "tests" / "bench" / "checkerpose_multi_model_bench"
    if not exe.exists():
        raise SystemExit(f"{exe} not found: cmake --build {args.build} --target checkerpose_multi_model_bench")
    files = make_models(Path(args.work).resolve(), args.n_models, args.dtype)
    env = dict(os.environ, POCL_AFFINITY="1")
    env.setdefault("POCL_CACHE_DIR", str(Path(args.build).resolve() / "pocl-cache"))
    bo = args.build_options
    for direct in (False, True):  # fill the kernel cache
        run(exe, files[:1], 1, False, env, bo, direct)
    res = {"single": run(exe, files[:1], args.images, False, env, bo),
           "workspace": run(exe, files, args.images, False, env, bo),
           "separate": run(exe, files, args.images, True, env, bo),
           "single_direct": run(exe, files[:1], args.images, False, env, bo, True),
           "workspace_direct": run(exe, files, args.images, False, env, bo, True), "build_options": bo}
    s, w, p = res["single"], res["workspace"], res["separate"]
    sd, wd = res["single_direct"], res["workspace_direct"]
    bound = w["file_bytes"] + s["activation_bytes"] + 150 * 1048576
    bound_d = wd["file_bytes"] + sd["activation_bytes"] + 150 * 1048576
    res["bound_bytes"], res["bound_direct_bytes"] = bound, bound_d
    res["within_bound"] = w["peak_rss_bytes"] <= bound
    res["within_bound_direct"] = wd["peak_rss_bytes"] <= bound_d
    dev = subprocess.run([str(Path(args.build) / "programs" / "checkerpose"), "devices"], capture_output=True,
                         text=True, env=env).stdout.splitlines()[:1]
    print("\n".join(dev))
    print(f"{args.n_models} official-format hrnet_w18 models ({args.dtype} files, "
          f"{w['file_bytes'] * MIB / args.n_models:.1f} MiB each); {args.images} images, one forward pass "
          f"of every model per image; one process per row; build options: {bo or 'none'}")
    print(f"{'run':22} {'peak RSS':>9} {'RSS loaded':>10} {'weights':>8} {'activ.':>8} {'ms/image':>9} "
          f"{'ms/forward':>10}   (MiB, device bytes as the library counts them)")
    for k, name in (("single", "1 model"), ("workspace", f"{args.n_models} models, workspace"),
                    ("separate", f"{args.n_models} models, separate"),
                    ("single_direct", "1 model, direct"),
                    ("workspace_direct", f"{args.n_models} models, ws, direct")):
        r = res[k]
        print(f"{name:22} {r['peak_rss_bytes'] * MIB:9.1f} {r['rss_after_load_bytes'] * MIB:10.1f} "
              f"{r['weights_device_bytes'] * MIB:8.1f} {r['activation_bytes'] * MIB:8.1f} "
              f"{r['ms_per_image']:9.1f} {r['ms_per_forward']:10.1f}")
    print(f"workspace / separate: peak RSS {w['peak_rss_bytes'] / p['peak_rss_bytes']:.3f}, activations "
          f"{w['activation_bytes'] / p['activation_bytes']:.3f}, time per image "
          f"{w['ms_per_image'] / p['ms_per_image']:.3f}")
    print(f"workspace direct / workspace: peak RSS {wd['peak_rss_bytes'] / w['peak_rss_bytes']:.3f}, "
          f"time per image {wd['ms_per_image'] / w['ms_per_image']:.3f}")
    print(f"bound (8 x file + single-model arena + 150 MiB): {bound * MIB:.1f} MiB; workspace peak RSS "
          f"{w['peak_rss_bytes'] * MIB:.1f} MiB: {'within' if res['within_bound'] else 'OVER'}")
    print(f"bound with direct conv (its arena): {bound_d * MIB:.1f} MiB; workspace peak RSS "
          f"{wd['peak_rss_bytes'] * MIB:.1f} MiB: {'within' if res['within_bound_direct'] else 'OVER'}")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(res, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
