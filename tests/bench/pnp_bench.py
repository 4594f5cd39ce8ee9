#!/usr/bin/env python3
"""pnp_bench.py — PnP solvers on CheckerPose-like quantised correspondences (issue 16, item 4).

Not a test. One command generates the cases, runs every solver on the same cases and writes
report.md and report.json (see tests/bench/README.md, "PnP on quantised correspondences"):

    .venv/bin/python tests/bench/pnp_bench.py --build build --cases 200 --out out/pnp_bench \
        [--progressive-x DIR]

The cases (seeded, numpy only):
  * a CheckerPose-like object: 512 surface points chosen by farthest-point sampling on a lumpy
    ellipsoid, scaled to a diameter of 90-110 mm (d = the largest distance between two of the
    512 points), centred on their centroid;
  * a uniform random rotation, depth 400-1000 mm, projected centre inside the image; the LM
    camera (fx 572.4114, fy 573.57043, cx 325.2611, cy 242.04899, 640x480);
  * the RoI box: the square of side 1.5 x the longer side of the keypoints' tight 2D box,
    centred on it (CheckerPose's padding);
  * each keypoint's cell on a 64x64 grid of the box, x_id = floor((u - Bx) / (Bw / 64)), as 6
    bits per axis (bit l has weight 2^(5-l)); every bit goes through a calibrated noisy channel:
    a margin m = |N(mu, sigma)| is drawn, the bit is flipped with probability sigmoid(-m), and
    its logit is +m or -m, agreeing with the bit as observed. P(flip | |logit|) is then
    sigmoid(-|logit|) (the logits are calibrated) and mu is solved per level so that the mean
    flip probability is p (sigma fixed); p = 0 flips nothing and draws m = |N(12, sigma)|;
  * decoded 2D points: the official top-left of the cell, u = Bx + x_id * Bw / 64, and the cell
    centre (+ Bw / 128); confidence = product over the 12 bits of sigmoid(|logit|), the
    probability that every bit of the keypoint is right.

The solvers, each timed per case around the solve alone (single thread each: OMP_NUM_THREADS=1
unless set, cv2.setNumThreads(1)):
  * ckp-N: the library's ckp_solve_pnp_ransac with ckp_ransac_params_init() (2 px, confidence
    0.99, adaptive) and max_iterations N, through checkerpose_pnp_bench_driver (C timing);
    ckp-conf-N too when the driver is built with the confidence-guided solver;
  * cv2-N: cv2.solvePnPRansac(SOLVEPNP_EPNP, reprojectionError 2, confidence 0.99,
    iterationsCount N) on float32 points, as the official code passes them;
  * progx: pyprogressivex.find6DPoses with the parameters of the official CheckerPose code
    (threshold 2, neighborhood_ball_radius 20, spatial_coherence_weight 0.1,
    maximum_tanimoto_similarity 0.9, max_iters 400, minimum_point_number 6,
    maximum_model_number 1, conf left at the binding's default), when --progressive-x is given.

Scores: ADD over the 512 points (mean distance under the estimated and the true pose); pass
rates ADD < 0.02 / 0.05 / 0.1 d over all cases (a failure is a miss); rotation (BOP `re`) and
translation errors averaged over the solver's successes; failures (no pose returned);
"success with ADD > 0.1 d"; mean and p95 time per case.
"""
import argparse
import json
import os
import subprocess
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

CAMERA = (572.4114, 573.57043, 325.2611, 242.04899)
IMAGE_W, IMAGE_H = 640, 480
N_POINTS = 512
GRID_BITS = 6
GRID = 1 << GRID_BITS
PAD = 1.5
SIGMA = 2.0      # spread of the margin distribution |N(mu, SIGMA)|
MU_P0 = 12.0     # margin centre for p = 0 (no flips)
LEVELS = (0.0, 0.02, 0.05, 0.1)
THRESHOLDS = (0.02, 0.05, 0.1)
DECODES = ("topleft", "centre")


# ---------------------------------------------------------------------------------------------
# Generator
# ---------------------------------------------------------------------------------------------

def sigmoid(x):
    return 1.0 / (1.0 + np.exp(-x))


def mean_flip(mu, sigma):
    """E[sigmoid(-|X|)], X ~ N(mu, sigma), by quadrature."""
    x = np.linspace(mu - 12.0 * sigma, mu + 12.0 * sigma, 40001)
    w = np.exp(-0.5 * ((x - mu) / sigma) ** 2)
    return float(np.sum(w * sigmoid(-np.abs(x))) / np.sum(w))


def solve_mu(p, sigma=SIGMA):
    """mu with mean_flip(mu, sigma) = p (bisection; the mean falls as mu grows)."""
    lo, hi = 0.0, 40.0
    if mean_flip(lo, sigma) < p:
        raise ValueError(f"p = {p} is out of reach with sigma = {sigma}")
    for _ in range(100):
        mid = 0.5 * (lo + hi)
        if mean_flip(mid, sigma) > p:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def farthest_points(pts, k):
    chosen = np.empty(k, dtype=np.int64)
    chosen[0] = int(np.argmax(np.linalg.norm(pts - pts.mean(0), axis=1)))
    dist = np.sum((pts - pts[chosen[0]]) ** 2, axis=1)
    for i in range(1, k):
        chosen[i] = int(np.argmax(dist))
        np.minimum(dist, np.sum((pts - pts[chosen[i]]) ** 2, axis=1), out=dist)
    return pts[chosen]


def make_object(rng):
    """512 FPS points on a lumpy ellipsoid, diameter 90-110 mm; returns (points, diameter)."""
    dirs = rng.normal(size=(4000, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    radius = np.ones(len(dirs))
    for _ in range(6):
        c = rng.normal(size=3)
        c /= np.linalg.norm(c)
        radius += rng.uniform(-0.15, 0.25) * np.exp((dirs @ c - 1.0) / rng.uniform(0.05, 0.3))
    axes = np.array([1.0, rng.uniform(0.5, 0.9), rng.uniform(0.3, 0.7)])
    pts = farthest_points(dirs * radius[:, None] * axes, N_POINTS)
    pts -= pts.mean(0)
    diam = np.sqrt(np.max(np.sum((pts[:, None, :] - pts[None, :, :]) ** 2, axis=2)))
    target = rng.uniform(90.0, 110.0)
    return pts * (target / diam), float(target)


def random_rotation(rng):
    q = rng.normal(size=4)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def project(pts, R, t):
    fx, fy, cx, cy = CAMERA
    cam = pts @ R.T + t
    return np.stack([fx * cam[:, 0] / cam[:, 2] + cx, fy * cam[:, 1] / cam[:, 2] + cy], axis=1)


def make_scene(seed, case):
    """Object, true pose, box and exact projections of one case (shared by every level)."""
    rng = np.random.default_rng([seed, case])
    pts, diam = make_object(rng)
    R = random_rotation(rng)
    fx, fy, cx, cy = CAMERA
    z = rng.uniform(400.0, 1000.0)
    u0, v0 = rng.uniform(120.0, IMAGE_W - 120.0), rng.uniform(120.0, IMAGE_H - 120.0)
    t = np.array([(u0 - cx) / fx * z, (v0 - cy) / fy * z, z])
    uv = project(pts, R, t)
    lo, hi = uv.min(0), uv.max(0)
    side = PAD * float(np.max(hi - lo))
    centre = 0.5 * (lo + hi)
    box = np.array([centre[0] - 0.5 * side, centre[1] - 0.5 * side, side])
    return pts, diam, R, t, uv, box


def quantise(uv, box, p, rng, mu):
    """Codes through the calibrated channel: (uv_topleft, uv_centre, conf, logits, flips)."""
    bx, by, bw = box
    cell = bw / GRID
    ids = np.stack([np.floor((uv[:, 0] - bx) / cell), np.floor((uv[:, 1] - by) / cell)], axis=1)
    ids = np.clip(ids, 0, GRID - 1).astype(np.int64)
    shifts = GRID_BITS - 1 - np.arange(GRID_BITS)                     # bit l: weight 2^(5-l)
    bits = (ids[:, :, None] >> shifts[None, None, :]) & 1             # (n, 2, 6)
    margin = np.abs(rng.normal(mu, SIGMA, size=bits.shape))
    flips = rng.random(bits.shape) < sigmoid(-margin)
    if p == 0.0:
        flips[:] = False
    seen = bits ^ flips.astype(np.int64)
    logits = np.where(seen == 1, margin, -margin)
    ids_seen = np.sum(seen << shifts[None, None, :], axis=2).astype(np.float64)
    topleft = np.stack([bx + ids_seen[:, 0] * cell, by + ids_seen[:, 1] * cell], axis=1)
    centre = topleft + 0.5 * cell
    conf = np.exp(np.sum(np.log(sigmoid(margin)), axis=(1, 2)))
    return topleft, centre, conf, logits.reshape(len(uv), 2 * GRID_BITS), flips


def generate(seed, n_cases, out_dir):
    scenes = [make_scene(seed, c) for c in range(n_cases)]
    levels = []
    for li, p in enumerate(LEVELS):
        mu = MU_P0 if p == 0.0 else solve_mu(p)
        arr = {k: [] for k in ("topleft", "centre", "conf", "logits")}
        n_flip = n_bits = n_wrong = 0
        pred_flip = 0.0
        far = {d: 0 for d in DECODES}
        for c, (pts, diam, R, t, uv, box) in enumerate(scenes):
            rng = np.random.default_rng([seed, c, 1000 + li])
            tl, ce, conf, logits, flips = quantise(uv, box, p, rng, mu)
            arr["topleft"].append(tl)
            arr["centre"].append(ce)
            arr["conf"].append(conf)
            arr["logits"].append(logits.astype(np.float32))
            n_flip += int(flips.sum())
            n_bits += flips.size
            n_wrong += int(flips.any(axis=(1, 2)).sum())
            pred_flip += float(np.sum(sigmoid(-np.abs(logits)))) if p > 0 else 0.0
            for d, q in (("topleft", tl), ("centre", ce)):
                far[d] += int(np.sum(np.linalg.norm(q - uv, axis=1) >= 2.0))
        data = {k: np.stack(v) for k, v in arr.items()}
        n_kp = n_cases * N_POINTS
        levels.append({
            "p": p, "mu": mu, "sigma": SIGMA, "data": data,
            "flip_rate": n_flip / n_bits,
            "predicted_flip_rate": pred_flip / n_bits,
            "keypoint_wrong_rate": n_wrong / n_kp,
            "beyond_2px_rate": {d: far[d] / n_kp for d in DECODES},
        })
    os.makedirs(out_dir, exist_ok=True)
    common = {
        "pts3d": np.stack([s[0] for s in scenes]), "diameter": np.array([s[1] for s in scenes]),
        "R_gt": np.stack([s[2] for s in scenes]), "t_gt": np.stack([s[3] for s in scenes]),
        "uv_true": np.stack([s[4] for s in scenes]), "box": np.stack([s[5] for s in scenes]),
    }
    for lv in levels:
        np.savez_compressed(os.path.join(out_dir, f"cases_p{lv['p']:g}.npz"),
                            camera=np.array(CAMERA), **common,
                            **{f"uv_{d}": lv["data"][d] for d in DECODES},
                            confidence=lv["data"]["conf"], logits=lv["data"]["logits"])
    return common, levels


def write_case_file(path, pts3d, uv, conf):
    n_cases, n = pts3d.shape[:2]
    with open(path, "wb") as f:
        f.write(b"CKPPNPB1")
        f.write(np.array([n_cases, n], dtype="<i4").tobytes())
        f.write(np.array(CAMERA, dtype="<f8").tobytes())
        ones = np.ones(n, dtype=np.uint8).tobytes()
        for c in range(n_cases):
            f.write(np.ascontiguousarray(pts3d[c], dtype="<f8").tobytes())
            f.write(np.ascontiguousarray(uv[c], dtype="<f8").tobytes())
            f.write(np.ascontiguousarray(conf[c], dtype="<f8").tobytes())
            f.write(ones)


# ---------------------------------------------------------------------------------------------
# Solvers: each returns per case (ok, R, t, n_inliers, seconds)
# ---------------------------------------------------------------------------------------------

def run_driver(driver, case_path, res_path, extra):
    subprocess.run([driver, case_path, res_path] + extra, check=True)
    rows = np.loadtxt(res_path, ndmin=2)
    out = []
    for r in rows:
        out.append((int(r[1]) == 0, r[5:14].reshape(3, 3), r[14:17], int(r[2]), r[4] * 1e-9))
    return out


def camera_matrix():
    fx, fy, cx, cy = CAMERA
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


def timed(call, repeat):
    """(first result, median wall time in s) of `repeat` calls."""
    times, first = [], None
    for r in range(repeat):
        t0 = time.perf_counter_ns()
        res = call()
        times.append(time.perf_counter_ns() - t0)
        if r == 0:
            first = res
    return first, float(np.median(times)) * 1e-9


def run_cv2(cv2, pts3d, uv, iters, repeat):
    K = camera_matrix()
    out = []
    for c in range(len(pts3d)):
        obj = pts3d[c].astype(np.float32)
        img = uv[c].astype(np.float32)
        (ok, rvec, tvec, inl), secs = timed(lambda: cv2.solvePnPRansac(
            obj, img, K, None, iterationsCount=iters, reprojectionError=2.0, confidence=0.99,
            flags=cv2.SOLVEPNP_EPNP), repeat)
        ok = bool(ok) and rvec is not None and np.all(np.isfinite(rvec)) and \
            np.all(np.isfinite(tvec))
        R = cv2.Rodrigues(rvec)[0] if ok else np.eye(3)
        t = tvec.reshape(3) if ok else np.zeros(3)
        out.append((ok, R, t, 0 if inl is None else len(inl), secs))
    return out


class quiet_stdout:
    """Sends file descriptor 1 to /dev/null (find6DPoses prints a line per call)."""

    def __enter__(self):
        sys.stdout.flush()
        self.saved = os.dup(1)
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, 1)
        os.close(null)

    def __exit__(self, *exc):
        os.dup2(self.saved, 1)
        os.close(self.saved)


def run_progx(px, pts3d, uv, repeat):
    with quiet_stdout():
        return progx_cases(px, pts3d, uv, repeat)


def progx_cases(px, pts3d, uv, repeat):
    K = camera_matrix()
    out = []
    for c in range(len(pts3d)):
        x1y1 = np.ascontiguousarray(uv[c].astype(np.float32).astype(np.float64))
        x2y2z2 = np.ascontiguousarray(pts3d[c].astype(np.float32).astype(np.float64))
        (poses, labels), secs = timed(lambda: px.find6DPoses(
            x1y1=x1y1, x2y2z2=x2y2z2, K=K, threshold=2, neighborhood_ball_radius=20,
            spatial_coherence_weight=0.1, maximum_tanimoto_similarity=0.9, max_iters=400,
            minimum_point_number=6, maximum_model_number=1), repeat)
        ok = poses.shape[0] != 0 and np.all(np.isfinite(poses[0:3]))
        R = poses[0:3, :3] if ok else np.eye(3)
        t = poses[0:3, 3].reshape(3) if ok else np.zeros(3)
        out.append((bool(ok), R, t, int(np.sum(np.asarray(labels) == 0)), secs))
    return out


# ---------------------------------------------------------------------------------------------
# Scores and report
# ---------------------------------------------------------------------------------------------

def score(results, common):
    n = len(results)
    add = np.full(n, np.inf)
    re = np.full(n, np.nan)
    te = np.full(n, np.nan)
    secs = np.array([r[4] for r in results])
    ok = np.array([r[0] for r in results])
    for c, (good, R, t, _, _) in enumerate(results):
        if not good:
            continue
        pts, Rg, tg = common["pts3d"][c], common["R_gt"][c], common["t_gt"][c]
        add[c] = float(np.mean(np.linalg.norm(pts @ R.T + t - (pts @ Rg.T + tg), axis=1)))
        cosang = np.clip((np.trace(R @ Rg.T) - 1.0) / 2.0, -1.0, 1.0)
        re[c] = float(np.degrees(np.arccos(cosang)))
        te[c] = float(np.linalg.norm(t - tg))
    d = common["diameter"]
    s = {f"add_{k:g}d": float(np.mean(add < k * d)) for k in THRESHOLDS}
    s.update({
        "cases": n,
        "failures": int(np.sum(~ok)),
        "success_add_gt_0.1d": int(np.sum(ok & (add >= 0.1 * d))),
        "rot_err_deg_mean": float(np.nanmean(re)) if ok.any() else None,
        "trans_err_mm_mean": float(np.nanmean(te)) if ok.any() else None,
        "rot_err_deg_median": float(np.nanmedian(re)) if ok.any() else None,
        "trans_err_mm_median": float(np.nanmedian(te)) if ok.any() else None,
        "inliers_mean": float(np.mean([r[3] for r in results])),
        "time_ms_mean": float(np.mean(secs) * 1e3),
        "time_ms_p95": float(np.percentile(secs, 95) * 1e3),
    })
    return s, add


def fmt(v, spec):
    return "—" if v is None else format(v, spec)


def markdown(report):
    lines = ["# PnP on quantised correspondences", ""]
    m = report["meta"]
    lines += [f"{m['cases']} cases per level, seed {m['seed']}, {N_POINTS} keypoints, "
              f"{GRID}x{GRID} grid, box padding {PAD}; camera {CAMERA}. "
              f"Generated {m['date']} on `{m['host']}`; "
              f"threads: OMP_NUM_THREADS={m['omp_num_threads']}, cv2 {m['cv2']} with 1 thread; "
              f"load average {m['load_average_1min']:.2f} at the end; times: median of "
              f"{m['repeat']} solve(s) per case.",
              ""]
    lines += ["| p | mu | sigma | flip rate | predicted | keypoints wrong | "
              "beyond 2 px (top-left / centre) |", "|---|---|---|---|---|---|---|"]
    for lv in report["levels"]:
        b = lv["beyond_2px_rate"]
        lines.append(f"| {lv['p']:g} | {lv['mu']:.3f} | {lv['sigma']:g} | "
                     f"{lv['flip_rate']:.4f} | {lv['predicted_flip_rate']:.4f} | "
                     f"{lv['keypoint_wrong_rate']:.3f} | {b['topleft']:.3f} / {b['centre']:.3f} |")
    lines.append("")
    for dec in report["decodes"]:
        lines += [f"## Decoding: {dec}", "",
                  "| p | solver | ADD<0.02d | ADD<0.05d | ADD<0.1d | rot err ° | trans err mm | "
                  "fail | ok & ADD>0.1d | inliers | ms mean | ms p95 |",
                  "|---|---|---|---|---|---|---|---|---|---|---|---|"]
        for lv in report["levels"]:
            for name, s in lv["results"][dec].items():
                lines.append(
                    f"| {lv['p']:g} | {name} | {100 * s['add_0.02d']:.1f} | "
                    f"{100 * s['add_0.05d']:.1f} | {100 * s['add_0.1d']:.1f} | "
                    f"{fmt(s['rot_err_deg_mean'], '.3f')} | {fmt(s['trans_err_mm_mean'], '.2f')} | "
                    f"{s['failures']} | {s['success_add_gt_0.1d']} | {s['inliers_mean']:.0f} | "
                    f"{s['time_ms_mean']:.3f} | {s['time_ms_p95']:.3f} |")
        lines.append("")
    for note in report["notes"]:
        lines.append(f"- {note}")
    return "\n".join(lines) + "\n"


def load_progx(path, notes):
    if not path:
        notes.append("Progressive-X skipped: no --progressive-x given "
                     "(tests/bench/build_progressive_x.sh builds it).")
        print("pnp_bench: Progressive-X skipped (no --progressive-x)")
        return None
    d = path if os.path.isdir(path) else os.path.dirname(os.path.abspath(path))
    sys.path.insert(0, d)
    try:
        import pyprogressivex
    except ImportError as e:
        notes.append(f"Progressive-X skipped: cannot import pyprogressivex from the given "
                     f"directory ({e}).")
        print(f"pnp_bench: Progressive-X skipped: {e}")
        return None
    return pyprogressivex


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--build", required=True, help="CMake build directory of checkerpose")
    ap.add_argument("--cases", type=int, default=200, help="cases per flip level")
    ap.add_argument("--out", required=True, help="output directory")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--progressive-x", default=None,
                    help="directory holding the built pyprogressivex module (or the module)")
    ap.add_argument("--decodes", default=",".join(DECODES))
    ap.add_argument("--no-opencv", action="store_true")
    ap.add_argument("--repeat", type=int, default=1,
                    help="solve each case R times and keep the median time (poses: first solve)")
    args = ap.parse_args()

    driver = os.path.join(args.build, "tests", "bench", "checkerpose_pnp_bench_driver")
    if not os.path.isfile(driver):
        sys.exit(f"pnp_bench: {driver} not found (cmake --build BUILD --target pnp_bench_driver)")
    notes = []
    features = subprocess.run([driver, "--features"], capture_output=True, text=True,
                              check=True).stdout.split()
    cv2 = None
    if args.no_opencv:
        notes.append("OpenCV skipped (--no-opencv).")
    else:
        try:
            import cv2
            cv2.setNumThreads(1)
        except ImportError as e:
            notes.append(f"OpenCV skipped: {e}.")
            print(f"pnp_bench: OpenCV skipped: {e}")
    px = load_progx(args.progressive_x, notes)
    decodes = [d for d in args.decodes.split(",") if d]

    t_gen = time.time()
    common, levels = generate(args.seed, args.cases, args.out)
    print(f"pnp_bench: generated {args.cases} cases x {len(LEVELS)} levels "
          f"in {time.time() - t_gen:.1f} s")

    solvers = [("ckp-150", ["--iters", "150"]), ("ckp-300", ["--iters", "300"]),
               ("ckp-1000", ["--iters", "1000"])]
    if "conf" in features:
        solvers += [("ckp-conf-150", ["--iters", "150", "--confidence"]),
                    ("ckp-conf-1000", ["--iters", "1000", "--confidence"])]
    else:
        notes.append("The driver was built without ckp_solve_pnp_ransac_conf: no "
                     "confidence-guided rows.")

    per_case = []
    for lv in levels:
        lv["results"] = {}
        for dec in decodes:
            uv = lv["data"][dec]
            case_path = os.path.join(args.out, f"cases_p{lv['p']:g}_{dec}.bin")
            write_case_file(case_path, common["pts3d"], uv, lv["data"]["conf"])
            runs = {}
            for name, extra in solvers:
                res_path = os.path.join(args.out, f"res_p{lv['p']:g}_{dec}_{name}.txt")
                runs[name] = run_driver(driver, case_path, res_path,
                                        extra + ["--repeat", str(args.repeat)])
            if cv2 is not None:
                for it in (150, 1000):
                    runs[f"cv2-{it}"] = run_cv2(cv2, common["pts3d"], uv, it, args.repeat)
            if px is not None:
                runs["progx"] = run_progx(px, common["pts3d"], uv, args.repeat)
            lv["results"][dec] = {}
            for name, res in runs.items():
                s, add = score(res, common)
                lv["results"][dec][name] = s
                for c, r in enumerate(res):
                    per_case.append((lv["p"], dec, name, c, int(r[0]), r[3], add[c], r[4]))
                print(f"p={lv['p']:g} {dec:8s} {name:14s} ADD<0.1d {100 * s['add_0.1d']:5.1f} % "
                      f"<0.05d {100 * s['add_0.05d']:5.1f} % <0.02d {100 * s['add_0.02d']:5.1f} % "
                      f"fail {s['failures']:3d} bad {s['success_add_gt_0.1d']:3d} "
                      f"{s['time_ms_mean']:.3f} ms", flush=True)
            os.remove(case_path)

    notes.append("Times: wall time of the solve call alone; the C driver measures inside C, "
                 "the OpenCV and Progressive-X rows include the Python binding's call overhead.")
    report = {
        "meta": {"cases": args.cases, "seed": args.seed, "repeat": args.repeat,
            "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
            "host": os.uname().nodename,
            "omp_num_threads": os.environ.get("OMP_NUM_THREADS"),
            "load_average_1min": os.getloadavg()[0],
            "cv2": None if cv2 is None else cv2.__version__,
            "progressive_x": px is not None, "driver_features": features},
        "decodes": decodes,
        "levels": [{k: v for k, v in lv.items() if k != "data"} for lv in levels],
        "notes": notes,
    }
    with open(os.path.join(args.out, "report.json"), "w") as f:
        json.dump(report, f, indent=1)
    with open(os.path.join(args.out, "report.md"), "w") as f:
        f.write(markdown(report))
    with open(os.path.join(args.out, "per_case.csv"), "w") as f:
        f.write("p,decode,solver,case,ok,inliers,add_mm,seconds\n")
        for row in per_case:
            f.write(",".join(str(x) for x in row) + "\n")
    print(f"pnp_bench: wrote {os.path.join(args.out, 'report.md')}")


if __name__ == "__main__":
    main()
