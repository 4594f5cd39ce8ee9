#!/usr/bin/env python3
"""Decoding x solver grid on a BOP split (issue 16's pose-accuracy measurement). Not a test.

For one model and one synthetic split, `checkerpose bop-run --gt-boxes` runs once per
combination of
  - decoding: corner (the official top-left rule), centre, subcell (--cell ...);
  - solver:   official (--official-decoding: uniform sampling, 2 px, 150 iterations),
              official+prosac (the same, --ransac-sampler prosac: the keypoints' confidences
              order the samples), model (the settings stored in the model file, uniform) and
              model+prosac,
and the script writes report.md / report.json with ADD(-S) < 0.02 / 0.05 / 0.1 d, 5 deg 5 cm,
mean rotation / translation errors, failures and time per image.

The split is made with the repository's generator when it is not there yet (default: the
demo model's 200-image test split, `synth-bop --object duck --n-train 0 --n-test 200 --seed 7`,
the split test_demo_model uses). Another object needs a model trained for it:

  .venv/bin/python tests/bench/decode_bench.py --build build --out out/decode_bench
  .venv/bin/python tests/bench/decode_bench.py --build build --weights lego.ckpw --object lego \
      --out out/decode_bench_lego
"""
import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
CELLS = ("corner", "centre", "subcell")
SOLVERS = (
    ("official", ["--official-decoding"]),
    ("official+prosac", ["--official-decoding", "--ransac-sampler", "prosac"]),
    ("model", []),
    ("model+prosac", ["--ransac-sampler", "prosac"]),
)


def make_split(ds, obj, n_test, seed):
    if (ds / "test" / "000001" / "scene_gt.json").exists():
        return
    env = dict(os.environ, PYTHONPATH=str(ROOT / "weights_tool"))
    subprocess.run([sys.executable, "-m", "checkerpose_weights", "synth-bop", "--object", obj,
                    "--n-train", "0", "--n-test", str(n_test), "--seed", str(seed), "--jobs", "2",
                    "--out", str(ds)], check=True, env=env)


def run_one(cli, ds, weights, out, cell, extra):
    metrics = out / ("m_%s.json" % cell)
    cmd = [str(cli), "bop-run", "--dataset", str(ds), "--split", "test", "--gt-boxes",
           "--weights", str(weights), "--csv", str(out / "run.csv"), "--metrics", str(metrics),
           "--cell", cell] + extra
    t0 = time.monotonic()
    r = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.monotonic() - t0
    if r.returncode != 0:
        raise SystemExit("bop-run failed (%d): %s\n%s" % (r.returncode, " ".join(cmd), r.stderr))
    m = json.loads(metrics.read_text())
    a = m["all"]
    line = [x for x in r.stderr.splitlines() if "decoding:" in x]
    return {"cell": cell, "metric": m["objects"][0]["metric"],
            "add": [100 * a["add_pass"][k] for k in ("0.02", "0.05", "0.1")],
            "pass_5deg_5cm": 100 * a["pass_5deg_5cm"],
            "rot_deg": a["mean_rotation_error_deg"], "trans_mm": a["mean_translation_error_mm"],
            "failed": a.get("n_failed", 0), "n": a["n_instances"],
            "s_per_image": m["mean_time_s_per_image"], "wall_s": wall,
            "decoding": line[0].split("decoding: ", 1)[1] if line else ""}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--build", default="build", help="the CMake build folder (programs/checkerpose)")
    ap.add_argument("--weights", default=str(ROOT / "examples" / "models" / "duck_small.ckpw"))
    ap.add_argument("--object", default="duck", help="synth-bop object of the split")
    ap.add_argument("--dataset", help="an existing BOP split folder (default: made under --out)")
    ap.add_argument("--n-test", type=int, default=200)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--out", default="out/decode_bench")
    a = ap.parse_args()
    cli = Path(a.build) / "programs" / "checkerpose"
    if not cli.exists():
        raise SystemExit("%s not found: build the tool first (cmake --build %s)" % (cli, a.build))
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    ds = Path(a.dataset) if a.dataset else out / ("%s_test_seed%d" % (a.object, a.seed))
    if not a.dataset:
        make_split(ds, a.object, a.n_test, a.seed)
    os.environ.setdefault("POCL_CACHE_DIR", str(Path(a.build).resolve() / "pocl-cache"))
    rows = []
    for solver, extra in SOLVERS:
        for cell in CELLS:
            r = run_one(cli, ds, a.weights, out, cell, extra)
            r["solver"] = solver
            rows.append(r)
            print("%-16s %-8s ADD %5.1f %5.1f %5.1f  5/5 %5.1f  R %.2f t %.2f  fail %d" % (
                solver, cell, *r["add"], r["pass_5deg_5cm"], r["rot_deg"], r["trans_mm"],
                r["failed"]), flush=True)
    metric = rows[0]["metric"]
    md = ["# Decoding x solver on %s (synthetic, %d instances, GT boxes)" % (ds.name, rows[0]["n"]),
          "", "Model `%s`; metric %s. Percentages of instances; failures count as misses." % (
              Path(a.weights).name, metric), "",
          "| solver | cell | %s <0.02d | <0.05d | <0.1d | 5°5cm | rot ° | trans mm | failed | s/image |"
          % metric, "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        md.append("| %s | %s | %.1f | %.1f | %.1f | %.1f | %.2f | %.2f | %d | %.3f |" % (
            r["solver"], r["cell"], *r["add"], r["pass_5deg_5cm"], r["rot_deg"], r["trans_mm"],
            r["failed"], r["s_per_image"]))
    md += ["", "Settings each row ran with (bop-run's `decoding:` line):", ""]
    md += ["- %s / %s: %s" % (r["solver"], r["cell"], r["decoding"]) for r in rows]
    (out / "report.md").write_text("\n".join(md) + "\n")
    (out / "report.json").write_text(json.dumps({"dataset": str(ds), "weights": a.weights,
                                                 "rows": rows}, indent=1) + "\n")
    print("wrote %s" % (out / "report.md"))


if __name__ == "__main__":
    main()
