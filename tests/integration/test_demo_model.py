"""The shipped demo model (examples/models/duck_small.ckpw) on its synthetic test split.

The split is regenerated from its seed by the project's renderer (examples/models/MODEL_CARD.md:
`synth-bop --object duck --n-train 0 --n-test 200 --seed 7`; the test split's backgrounds and
lights are disjoint from the training split's). Then:

- the C library (`checkerpose bop-run --gt-boxes`) and the PyTorch reference running the very same
  file with OpenCV's solvePnPRansac (`checkerpose_weights evaluate --weights`) give the same pass
  rates within 1 point (ADD at 0.02/0.05/0.1 d, 5°5 cm);
- the C figures reach the model card's: ADD < 0.1 d >= MIN_ADD_01 (the issue's goal is 50 %);
- the CSV has one row per estimated instance and its poses, re-read here, give back bop-run's
  ADD pass rate (the metrics re-read the CSV);
- `checkerpose estimate` on the shipped sample image gives a correct pose (rotation error <= 10°,
  translation error <= 10 % of the diameter), which is what the README's first command shows;
- none of them is given decoding flags: the settings stored in the model file are used, and each
  tool says so.

Run by ctest (demo_model) with CKP_CLI and CKP_WORK set.
"""
import csv
import json
import os
import re
import shutil
import tempfile
from pathlib import Path

import numpy as np
from cli_run import py, run

ROOT = Path(__file__).resolve().parents[2]
CLI = os.environ.get("CKP_CLI")
WORK = Path(os.environ.get("CKP_WORK") or Path(tempfile.gettempdir()) / "ckp_demo_model")
MODEL = ROOT / "examples" / "models" / "duck_small.ckpw"
SAMPLE = ROOT / "examples" / "data" / "duck_sample"
CARD = json.loads((ROOT / "examples" / "models" / "duck_small.metrics.json").read_text())
MIN_ADD_01 = 0.50
N_TEST, SEED = 200, 7
# The model's decoding settings (MODEL_CARD.md) are stored in the file (format v1.1): no tool gets
# decoding flags here, and each must report that it used the model's.
MODEL_DECODING = ("cell subcell (model), mask filter none (model), RANSAC 5 px (model), "
                  "1000 iterations (model), confidence 0.99 (official default)")


def _split():
    ds = WORK / "duck_test"
    if not (ds / "test" / "000001" / "scene_gt.json").exists():
        py("synth-bop", "--object", "duck", "--n-train", 0,
             "--n-test", N_TEST, "--seed", SEED, "--jobs", 2, "--out", ds)
    return ds


def test_c_and_pytorch_opencv_agree_and_reach_the_card():
    assert CLI and Path(CLI).exists(), "CKP_CLI must point at the built checkerpose tool"
    WORK.mkdir(parents=True, exist_ok=True)
    ds = _split()
    c_json, c_csv, p_json = WORK / "c.json", WORK / "c.csv", WORK / "py.json"
    r = run([CLI, "bop-run", "--dataset", ds, "--split", "test", "--gt-boxes", "--weights", MODEL, "--csv", c_csv,
             "--metrics", c_json])
    assert "bop-run: obj 1: decoding: " + MODEL_DECODING in r.stderr, r.stderr
    r = py("evaluate", "--dataset", ds, "--split", "test", "--weights", MODEL, "--out", p_json)
    assert ("decoding: cell_mode subcell (model), mask_filter none (model), ransac_px 5.0 (model), "
            "ransac_iterations 1000 (model), ransac_confidence 0.99 (official default)") in r.stderr + r.stdout
    c = json.loads(c_json.read_text())["all"]
    p = json.loads(p_json.read_text())["all"]
    assert c["n_instances"] == p["n_instances"] >= N_TEST
    # the network and the decoding agree exactly: the same 2D keypoints on every instance
    assert abs(c["mean_keypoint_error_px"] - p["mean_keypoint_error_px"]) <= 1e-4 * p["mean_keypoint_error_px"]
    # Pass rates within 1 point (the bar): ADD at 0.02 / 0.05 / 0.1 d and 5°5 cm. The two
    # RANSAC samplers (C: seeded LO-RANSAC; OpenCV's, pinned in .ci/setup) end on slightly
    # different inlier sets on some instances; on this split the gaps are 0.5 / 0.5 / 0.0 / 0.5.
    for f in ("0.02", "0.05", "0.1"):
        assert abs(c["add_pass"][f] - p["add_pass"][f]) <= 0.01 + 1e-9, (f, c["add_pass"], p["add_pass"])
    assert abs(c["pass_5deg_5cm"] - p["pass_5deg_5cm"]) <= 0.01 + 1e-9, (c["pass_5deg_5cm"], p["pass_5deg_5cm"])
    assert abs(c["mean_inlier_ratio"] - p["mean_inlier_ratio"]) <= 0.01, (c["mean_inlier_ratio"], p["mean_inlier_ratio"])
    assert c["add_pass"]["0.1"] >= MIN_ADD_01, c
    # the shipped model card states the figures of this very run (regenerated split, same file)
    for f in ("0.02", "0.05", "0.1"):
        assert abs(c["add_pass"][f] - CARD["c"]["add_pass"][f]) <= 0.01, (f, c, CARD["c"])
    # the CSV: one row per estimated instance, rotations orthonormal, re-read poses give the same ADD
    with open(c_csv, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == c["n_estimated"]
    gt = json.loads((ds / "test" / "000001" / "scene_gt.json").read_text())
    info = json.loads((ds / "models_info.json").read_text())["1"]
    from checkerpose_weights.convert.ply import read_ply_vertices
    verts = read_ply_vertices(str(ds / "models" / "obj_000001.ply"))
    n_pass = 0
    for r in rows:
        R = np.array([float(v) for v in r["R"].split()]).reshape(3, 3)
        t = np.array([float(v) for v in r["t"].split()])
        assert np.allclose(R @ R.T, np.eye(3), atol=1e-6) and np.linalg.det(R) > 0
        g = gt[str(int(r["im_id"]))][0]
        Rg, tg = np.array(g["cam_R_m2c"]).reshape(3, 3), np.array(g["cam_t_m2c"])
        add = np.linalg.norm(verts @ R.T + t - (verts @ Rg.T + tg), axis=1).mean()
        n_pass += add < 0.1 * info["diameter"]
    assert abs(n_pass / c["n_instances"] - c["add_pass"]["0.1"]) <= 1e-9


def test_readme_sample_pose_is_correct():
    assert CLI and Path(CLI).exists()
    env = dict(re.findall(r'^(\w+)="?([^"\n]*)"?$', (SAMPLE / "sample.env").read_text(), re.M))
    r = run([CLI, "estimate", "--weights", MODEL, "--image", SAMPLE / "rgb.png", "--bbox", env["BBOX"], "--K", env["K"],
             "--gt-R", env["GT_R"], "--gt-t", env["GT_T"]])
    assert "decoding: " + MODEL_DECODING in r.stdout, r.stdout
    m = re.search(r"errors: rotation ([0-9.]+) deg, translation ([0-9.]+) mm \(([0-9.]+) % of", r.stdout)
    assert m, r.stdout
    assert float(m.group(1)) <= 10.0 and float(m.group(3)) <= 10.0, r.stdout


def test_keypoint_confidence_ranks_the_keypoints():
    """bop-run --keypoints on the demo split: one record per estimated instance with every keypoint's
    decoded point, inlier flag and confidence (ckp_keypoint_confidence), and the confidence says
    something: the keypoints the network is surer of lie closer to their true projections."""
    from checkerpose_weights.format.reader import read_file
    assert CLI and Path(CLI).exists()
    WORK.mkdir(parents=True, exist_ok=True)
    ds = _split()
    kp_json, c_json = WORK / "kp.json", WORK / "kp_metrics.json"
    run([CLI, "bop-run", "--dataset", ds, "--split", "test", "--gt-boxes", "--weights", MODEL, "--csv",
         WORK / "kp.csv", "--metrics", c_json, "--keypoints", kp_json])
    inst = json.loads(kp_json.read_text())["instances"]
    met = json.loads(c_json.read_text())["all"]
    assert len(inst) == met["n_estimated"] == N_TEST
    kps = np.asarray(read_file(str(MODEL)).array("keypoints.mm"), np.float64).reshape(-1, 3)
    n = len(kps)
    gt = json.loads((ds / "test" / "000001" / "scene_gt.json").read_text())
    K = np.array(json.loads((ds / "test" / "000001" / "scene_camera.json").read_text())["0"]["cam_K"]).reshape(3, 3)
    errs, confs, inst_err, inst_inl = [], [], [], []
    for r in inst:
        k = r["keypoints"]
        assert len(k["uv_px"]) == len(k["inlier"]) == len(k["confidence"]) == n
        g = gt[str(r["im_id"])][0]
        uvw = (kps @ np.array(g["cam_R_m2c"]).reshape(3, 3).T + np.array(g["cam_t_m2c"])) @ K.T
        proj = uvw[:, :2] / uvw[:, 2:3]
        e_here, n_inl = [], 0
        for i in range(n):
            assert 0.0 <= k["confidence"][i] <= 1.0
            if k["inlier"][i]:
                assert k["uv_px"][i] is not None  # an inlier was decoded
                n_inl += 1
            if k["uv_px"][i] is not None:
                e_here.append(float(np.linalg.norm(np.array(k["uv_px"][i]) - proj[i])))
                confs.append(k["confidence"][i])
        errs += e_here
        inst_err.append(np.mean(e_here))
        inst_inl.append(n_inl / len(e_here))
    errs, confs = np.array(errs), np.array(confs)
    # the metrics' mean keypoint error and inlier ratio are over these same points
    assert abs(np.mean(inst_err) - met["mean_keypoint_error_px"]) <= 1e-4 * met["mean_keypoint_error_px"]
    assert abs(np.mean(inst_inl) - met["mean_inlier_ratio"]) <= 1e-4
    sure = confs >= np.median(confs)
    print("keypoint error: confident half %.3f px, other half %.3f px" % (errs[sure].mean(), errs[~sure].mean()))
    assert errs[sure].mean() < 0.5 * errs[~sure].mean()  # measured 2.0 against 8.1 px


def test_estimate_with_a_program_cache():
    """estimate --program-cache DIR: the first run writes the entry (one private file, nothing
    else in DIR), later processes load it (warmup says so, also with an empty PoCL cache), and the
    pose is the same byte for byte with and without the cache; a missing DIR is an error."""
    assert CLI and Path(CLI).exists()
    env = dict(re.findall(r'^(\w+)="?([^"\n]*)"?$', (SAMPLE / "sample.env").read_text(), re.M))
    cache = WORK / "program_cache"
    shutil.rmtree(cache, ignore_errors=True)
    cache.mkdir(mode=0o700, parents=True)
    (cache / "keep.txt").write_text("mine\n")
    args = ["--weights", MODEL, "--image", SAMPLE / "rgb.png", "--bbox", env["BBOX"], "--K", env["K"]]
    plain = run([CLI, "estimate", *args, "--json", WORK / "pc_plain.json"])
    first = run([CLI, "estimate", *args, "--program-cache", cache, "--json", WORK / "pc_first.json"])
    entries = sorted(p.name for p in cache.iterdir())
    assert len(entries) == 2 and "keep.txt" in entries and entries[0].startswith("ckp-program-"), entries
    assert (cache / entries[0]).stat().st_mode & 0o777 == 0o600
    assert (cache / "keep.txt").read_text() == "mine\n"
    fresh = dict(os.environ, POCL_CACHE_DIR=str(WORK / "pocl_empty"))
    shutil.rmtree(WORK / "pocl_empty", ignore_errors=True)
    w = run([CLI, "warmup", "--weights", MODEL, "--program-cache", cache], env=fresh)
    assert "program     : loaded from the program cache" in w.stdout, w.stdout
    again = run([CLI, "estimate", *args, "--program-cache", cache, "--json", WORK / "pc_again.json"], env=fresh)
    pose = [json.loads((WORK / f).read_text()) for f in ("pc_plain.json", "pc_first.json", "pc_again.json")]
    assert pose[0]["R"] == pose[1]["R"] == pose[2]["R"] and pose[0]["t_mm"] == pose[1]["t_mm"] == pose[2]["t_mm"]
    assert plain.stdout.splitlines()[:3] == first.stdout.splitlines()[:3] == again.stdout.splitlines()[:3]
    bad = run([CLI, "estimate", *args, "--program-cache", WORK / "no_such_dir"], check=False)
    assert bad.returncode == 1 and "program_cache_dir" in bad.stderr, bad.stderr
