"""`checkerpose bop-run` on a small synthetic BOP split (synth-bop duck + lego, 5 test images each).

A random-weight checkpoint (make-checkpoint, converted with keypoints sampled from the dataset's
PLYs) gives mostly failed poses: the CSV must still be well formed (BOP19 header, 7 columns, R
orthonormal and t finite in every row written) and the metrics must count every instance, the
failures by status code included. Both detection formats and --gt-boxes are run; bad inputs
(malformed / wrong detections, missing files, invalid K, broken PLY) must exit non-zero with a
message and write nothing misleading.

Run by ctest (bop_integration) with CKP_CLI (the C `checkerpose` tool) and CKP_WORK set.
"""
import csv
import json
import math
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest
from cli_run import py, run

CLI = os.environ.get("CKP_CLI")
WORK = Path(os.environ.get("CKP_WORK") or Path(tempfile.gettempdir()) / "ckp_integration") / "bop"
N_PER_OBJ = 5


@pytest.fixture(scope="module")
def work():
    assert CLI and Path(CLI).exists(), "CKP_CLI must point at the built checkerpose tool"
    shutil.rmtree(WORK, ignore_errors=True)
    WORK.mkdir(parents=True)
    ds = WORK / "ds"
    py("synth-bop", "--object", "duck", "--object", "lego", "--n-train", 0, "--n-test", N_PER_OBJ, "--seed", 11,
       "--out", ds)
    py("make-checkpoint", "--backbone", "resnet34", "--seed", 5, "--out", WORK / "r34.pth")
    # the meshes' self-occlusion r_so with 42 viewpoints (seconds; the default 2562 takes minutes):
    # both objects come out severe, so bop-run's default policy decodes with the visible mask
    py("convert", "--checkpoint", WORK / "r34.pth", "--model-ply", ds / "models/obj_000001.ply",
       ds / "models/obj_000003.ply", "--obj-id", 1, 3, "--visibility-viewpoints", 42, "--out", WORK / "m.ckpw")
    return WORK


def gt_instances(ds):
    out = []
    for sc in sorted((ds / "test").iterdir()):
        gt = json.loads((sc / "scene_gt.json").read_text())
        info = json.loads((sc / "scene_gt_info.json").read_text())
        for im in sorted(gt, key=int):
            for g, i in zip(gt[im], info[im]):
                if i["visib_fract"] > 0.1:
                    out.append((int(sc.name), int(im), g["obj_id"], i["bbox_obj"]))
    return out


def bop_run(work, name, *box_args, check=True, extra=()):
    c, m = work / f"{name}.csv", work / f"{name}.json"
    for p in (c, m):
        if p.exists():
            p.unlink()
    r = run([CLI, "bop-run", "--dataset", work / "ds", "--split", "test", *box_args, "--weights", work / "m.ckpw",
             "--csv", c, "--metrics", m, *extra], check=check)
    return r, c, m


def read_csv(path):
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows and rows[0] == ["scene_id", "im_id", "obj_id", "score", "R", "t", "time"], rows[:1]
    out = []
    for row in rows[1:]:
        assert len(row) == 7, row
        sc, im, obj = int(row[0]), int(row[1]), int(row[2])
        score, time_s = float(row[3]), float(row[6])
        R = np.array([float(v) for v in row[4].split(" ")]).reshape(3, 3)
        t = np.array([float(v) for v in row[5].split(" ")])
        assert t.shape == (3,) and np.all(np.isfinite(t)) and np.all(np.isfinite(R))
        assert np.allclose(R @ R.T, np.eye(3), atol=1e-6) and abs(np.linalg.det(R) - 1) < 1e-6
        assert math.isfinite(score) and time_s >= 0
        out.append((sc, im, obj, score, R, t, time_s))
    return out


def check_metrics(path, n_expected, csv_rows):
    m = json.loads(Path(path).read_text())
    assert m["all"]["n_instances"] == n_expected
    assert {o["obj_id"] for o in m["objects"]} == {1, 3}
    metric = {o["obj_id"]: o["metric"] for o in m["objects"]}
    assert metric == {1: "ADD", 3: "ADD-S"}  # lego has symmetries_discrete
    total_fail = 0
    for o in m["objects"]:
        assert o["n_instances"] == o["n_estimated"] + o["n_failed"]
        assert sum(o["failures"].values()) == o["n_failed"]
        for k in ("0.02", "0.05", "0.1"):
            assert 0.0 <= o["add_pass"][k] <= 1.0
        assert o["add_pass"]["0.02"] <= o["add_pass"]["0.05"] <= o["add_pass"]["0.1"]
        assert o["add_pass"]["0.1"] * o["n_instances"] <= o["n_estimated"] + 1e-9
        total_fail += o["n_failed"]
    assert m["all"]["n_failed"] == total_fail
    assert m["all"]["n_estimated"] == len(csv_rows)
    return m


def test_gt_boxes(work):
    r, c, m = bop_run(work, "gt", "--gt-boxes")
    n = len(gt_instances(work / "ds"))
    assert n == 2 * N_PER_OBJ
    rows = read_csv(c)
    met = check_metrics(m, n, rows)
    assert met["boxes"] == "gt" and met["n_images"] == 2 * N_PER_OBJ
    assert "obj_id" in r.stdout and "all" in r.stdout and "failures:" in r.stdout
    assert "images" in r.stderr  # progress
    # the default policy from the stored r_so: both objects are severe, decoded with the visible mask
    for oid in (1, 3):
        assert "bop-run: obj %d: mask filter visible (auto; stored self-occlusion r_so(0.4) 0." % oid in r.stderr


def _dets(work):
    inst = gt_instances(work / "ds")
    dict_fmt, list_fmt = {}, []
    for sc, im, obj, (x, y, w, h) in inst:
        best = [x + 0.7, y - 0.2, w + 0.9, h + 0.4]  # floats: the tool int()-truncates them
        decoy = [0.0, 0.0, 20.0, 20.0]
        dict_fmt.setdefault(f"{sc}/{im}", []).extend([
            {"obj_id": obj, "bbox_est": decoy, "score": 0.3, "time": 0.01},
            {"obj_id": obj, "bbox_est": best, "score": 0.9, "time": 0.01},
        ])
        list_fmt += [{"scene_id": sc, "image_id": im, "category_id": obj, "bbox": decoy, "score": 0.3, "time": 0.01},
                     {"scene_id": sc, "image_id": im, "category_id": obj, "bbox": best, "score": 0.9, "time": 0.01}]
    # the last instance gets no detection of its object (another object's box instead)
    sc, im, obj, _ = inst[-1]
    key = f"{sc}/{im}"
    dict_fmt[key] = [dict(d, obj_id=99) for d in dict_fmt[key]]
    list_fmt = [dict(d, category_id=99) if (d["scene_id"], d["image_id"]) == (sc, im) else d for d in list_fmt]
    return inst, dict_fmt, list_fmt


def test_both_detection_formats(work):
    inst, dict_fmt, list_fmt = _dets(work)
    (work / "in_dict.json").write_text(json.dumps(dict_fmt))
    (work / "in_list.json").write_text(json.dumps(list_fmt))
    results = []
    for name in ("det_dict", "det_list"):
        _r, c, m = bop_run(work, name, "--detections", work / ("in_" + name[4:] + ".json"))
        rows = read_csv(c)
        met = check_metrics(m, len(inst), rows)
        assert met["all"]["failures"].get("NO_DETECTION") == 1
        for row in rows:
            assert row[3] == pytest.approx(0.9)  # the highest-scoring box was used
        results.append((met, [(r[0], r[1], r[2]) for r in rows]))
    # same boxes in two formats: the same outcome
    assert results[0][0]["objects"] == results[1][0]["objects"]
    assert results[0][1] == results[1][1]


def test_max_images_and_obj_id(work):
    r, c, m = bop_run(work, "lim", "--gt-boxes", extra=("--max-images", 3, "--obj-id", 3, "--mask-filter", "none"))
    assert "bop-run: obj 3: mask filter none (as requested;" in r.stderr and "obj 1:" not in r.stderr
    met = json.loads(m.read_text())
    assert met["n_images"] == 3 and [o["obj_id"] for o in met["objects"]] == [3]
    assert met["all"]["n_instances"] == 3
    read_csv(c)


def _per_object_models(work):
    """The same random checkpoint converted once per object (as the official LM-O models)."""
    for oid in (1, 3):
        out = work / ("m%d.ckpw" % oid)
        if not out.exists():
            py("convert", "--checkpoint", work / "r34.pth", "--model-ply", work / "ds" / ("models/obj_%06d.ply" % oid),
               "--obj-id", oid, "--visibility-viewpoints", 42, "--out", out)
    return work / "m1.ckpw", work / "m3.ckpw"


def _run_models(work, name, *weights, check=True):
    c, m = work / f"{name}.csv", work / f"{name}.json"
    args = [a for w in weights for a in ("--weights", w)]
    r = run([CLI, "bop-run", "--dataset", work / "ds", "--split", "test", "--gt-boxes", *args, "--csv", c,
             "--metrics", m], check=check)
    return r, c, m


def test_several_weight_files_in_one_pass(work):
    """Two per-object files in one run: every row and every per-object figure equals the run of
    each file alone (only the time column may differ), the sessions share one workspace, and an
    object id in two files is refused."""
    m1, m3 = _per_object_models(work)
    runs = {}
    for name, ws in (("only1", (m1,)), ("only3", (m3,)), ("both", (m1, m3))):
        r, c, m = _run_models(work, name, *ws)
        rows = [row[:6] for row in csv.reader(open(c, newline=""))][1:]
        runs[name] = (r, rows, json.loads(m.read_text()))
    r, rows, met = runs["both"]
    assert "bop-run: 2 models in one workspace:" in r.stderr, r.stderr
    assert met["weights"] == [str(m1), str(m3)]
    single_act = runs["only1"][2]["device_bytes"]["activations"] + runs["only3"][2]["device_bytes"]["activations"]
    assert 0 < met["device_bytes"]["activations"] < single_act  # one arena, not two
    assert met["device_bytes"]["weights"] == (runs["only1"][2]["device_bytes"]["weights"]
                                             + runs["only3"][2]["device_bytes"]["weights"])
    assert sorted(rows) == sorted(runs["only1"][1] + runs["only3"][1])
    assert len(rows) == met["all"]["n_estimated"] and met["all"]["n_instances"] == 2 * N_PER_OBJ
    alone = {o["obj_id"]: o for name in ("only1", "only3") for o in runs[name][2]["objects"]}
    for o in met["objects"]:
        assert o == alone[o["obj_id"]], (o, alone[o["obj_id"]])
    # the same object in two files
    r, c, m = _run_models(work, "dup", m1, work / "m.ckpw", check=False)
    assert r.returncode == 1 and "object 1 is in two weight files" in r.stderr, r.stderr
    assert not c.exists() and not m.exists()
    # a weight file may not be an output either, whichever --weights names it
    r = run([CLI, "bop-run", "--dataset", work / "ds", "--gt-boxes", "--weights", m1, "--weights", m3,
             "--csv", work / "x.csv", "--metrics", m3], check=False)
    assert r.returncode == 2 and "--weights" in r.stderr, r.stderr


def test_direct_conv(work):
    """--direct-conv (CKP_CTX_DIRECT_CONV): the weights on the device are the weight files' size
    within 0.5 % (the k-NN tables and the packing's slack; resnet34's Winograd layers make the
    default 32 % larger), and every instance is still counted."""
    m1, m3 = _per_object_models(work)
    met = {}
    for name, extra in (("wino", ()), ("direct", ("--direct-conv",))):
        c, m = work / f"{name}.csv", work / f"{name}.json"
        run([CLI, "bop-run", "--dataset", work / "ds", "--gt-boxes", "--weights", m1, "--weights", m3,
             "--csv", c, "--metrics", m, *extra])
        met[name] = json.loads(m.read_text())
    files = m1.stat().st_size + m3.stat().st_size
    direct, wino = met["direct"]["device_bytes"]["weights"], met["wino"]["device_bytes"]["weights"]
    assert direct <= 1.005 * files and 1.005 * files < wino, (direct, files, wino)
    assert met["direct"]["all"]["n_instances"] == met["wino"]["all"]["n_instances"] == 2 * N_PER_OBJ


def _fails(r, *words):
    assert r.returncode != 0, r.stdout + r.stderr
    assert "bop-run" in r.stderr
    for w in words:
        assert w in r.stderr, r.stderr


@pytest.mark.parametrize("content,word", [
    ("{\"1/0\": [{\"obj_id\": 1, \"bbox_est\": [1, 2, 3], \"score\": 1}]}", "bbox_est"),
    ("{\"1/0\": [{\"obj_id\": 1, \"bbox_est\": [1, 2, 3, 4], \"score\": 1}", "det_bad.json"),
    ("[{\"scene_id\": 1, \"image_id\": 0, \"bbox\": [1, 2, 3, 4], \"score\": 1}]", "category_id"),
    ("{\"1-0\": []}", "1-0"),
    ("42", "top level"),
    ("", "det_bad.json"),
])
def test_malformed_detections(work, content, word):
    (work / "det_bad.json").write_text(content)
    r, _c, _m = bop_run(work, "bad", "--detections", work / "det_bad.json", check=False)
    _fails(r, word)


def test_bad_inputs(work):
    r, _c, _m = bop_run(work, "bad", "--detections", work / "missing.json", check=False)
    _fails(r, "missing.json")
    r = run([CLI, "bop-run", "--dataset", work / "nope", "--gt-boxes", "--weights", work / "m.ckpw",
             "--csv", work / "x.csv", "--metrics", work / "x.json"], check=False)
    _fails(r, "models_info.json")
    r = run([CLI, "bop-run", "--dataset", work / "ds", "--gt-boxes", "--detections", "x", "--weights",
             work / "m.ckpw", "--csv", work / "x.csv", "--metrics", work / "x.json"], check=False)
    assert r.returncode == 2  # usage: exactly one box source
    r = run([CLI, "bop-run", "--dataset", work / "ds", "--gt-boxes", "--weights", work / "m.ckpw",
             "--csv", work / "same.json", "--metrics", work / "same.json"], check=False)
    assert r.returncode == 2  # usage: the CSV would overwrite the metrics
    r = run([CLI, "bop-run", "--dataset", work / "ds", "--gt-boxes", "--weights", work / "m.ckpw",
             "--csv", work / "x.csv", "--metrics", work / "x.json", "--keypoints", work / "x.csv"], check=False)
    assert r.returncode == 2 and "--keypoints" in r.stderr  # nor would the keypoints
    dets = work / "dets_keep.json"
    dets.write_text("{}")
    r = run([CLI, "bop-run", "--dataset", work / "ds", "--detections", dets, "--weights", work / "m.ckpw",
             "--csv", work / "x.csv", "--metrics", dets], check=False)
    assert r.returncode == 2 and dets.read_text() == "{}"  # never overwrites the detections
    r = run([CLI, "bop-run", "--dataset", work / "ds", "--gt-boxes", "--weights", work / "m.ckpw",
             "--csv", work / "x.csv", "--metrics", work / "x.json", "--mask-filter", "sometimes"], check=False)
    assert r.returncode == 2  # usage: not a mask filter

    # invalid K, malformed scene JSON, broken and ASCII PLY: on a copy of the dataset
    bad = work / "ds_bad"
    for case in ("K", "json", "ply", "ascii"):
        shutil.rmtree(bad, ignore_errors=True)
        shutil.copytree(work / "ds", bad)
        scene = bad / "test" / "000001"
        if case == "K":
            cam = json.loads((scene / "scene_camera.json").read_text())
            cam["0"]["cam_K"][0] = 0.0
            (scene / "scene_camera.json").write_text(json.dumps(cam))
        elif case == "json":
            (scene / "scene_gt.json").write_text("{\"0\": [")
        elif case == "ply":
            p = bad / "models" / "obj_000001.ply"
            p.write_bytes(p.read_bytes()[:2000])
        else:
            from checkerpose_weights.convert.ply import read_ply_vertices
            for oid in (1, 3):
                p = bad / "models" / ("obj_%06d.ply" % oid)
                v = read_ply_vertices(str(p))
                p.write_text("ply\nformat ascii 1.0\nelement vertex %d\nproperty float x\nproperty float y\n"
                             "property float z\nend_header\n" % len(v) + "".join("%.6f %.6f %.6f\n" % tuple(x) for x in v))
        r = run([CLI, "bop-run", "--dataset", bad, "--gt-boxes", "--weights", work / "m.ckpw",
                 "--csv", work / "b.csv", "--metrics", work / "b.json"], check=False)
        if case == "ascii":
            assert r.returncode == 0, r.stderr
            check_metrics(work / "b.json", 2 * N_PER_OBJ, read_csv(work / "b.csv"))
        else:
            _fails(r, {"K": "cam_K", "json": "scene_gt.json", "ply": "obj_000001.ply"}[case])
