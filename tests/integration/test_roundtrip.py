"""Python <-> C round trip of the .ckpw file.

make-checkpoint (official file format, every backbone, and the small config) -> convert -> the C loader accepts the
file and uploads it; the Python and C inspectors agree on every header and config field and on
every tensor's name, dtype, shape, offset, size and CRC. Also the LM multi-object variant, the
self-occlusion r_so computed from meshes, and a converted file corrupted by one bit (both
readers refuse it with the same code).

Run by ctest with CKP_CLI (the C `checkerpose` tool) and CKP_WORK (a scratch dir) set.
"""
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
from cli_run import run


def py(*args):
    return run([sys.executable, "-m", "checkerpose_weights", *args], check=False)

CLI = os.environ.get("CKP_CLI")
WORK = Path(os.environ.get("CKP_WORK") or Path(tempfile.gettempdir()) / "ckp_integration")


def c(*args):
    assert CLI and Path(CLI).exists(), "CKP_CLI must point at the built checkerpose tool"
    return subprocess.run([CLI, *map(str, args)], capture_output=True, text=True)


def ok(r):
    assert r.returncode == 0, f"exit {r.returncode}\nstdout: {r.stdout[-2000:]}\nstderr: {r.stderr[-2000:]}"
    return r


@pytest.fixture(scope="module")
def work():
    shutil.rmtree(WORK, ignore_errors=True)
    WORK.mkdir(parents=True)
    ok(py("make-keypoints", "--seed", 11, "--out", WORK / "obj1.pkl"))
    ok(py("make-keypoints", "--seed", 12, "--out", WORK / "obj2.pkl"))
    return WORK


def convert(work, backbone, seed, pkls, extra=(), config="official"):
    tag = backbone if config == "official" else f"{backbone}_{config}"
    ckpt = work / f"{tag}_{seed}.pth"
    out = work / f"{tag}_{seed}_{len(pkls)}.ckpw"
    if not ckpt.exists():
        ok(py("make-checkpoint", "--backbone", backbone, "--config", config, "--seed", seed, "--out", ckpt))
    args = ["convert", "--checkpoint", ckpt]
    for p in pkls:
        args += ["--keypoints", work / p]
    ok(py(*args, *extra, "--out", out))
    return out


def norm(v):
    """Normalises values that the two inspectors may spell differently."""
    if isinstance(v, float):
        return float(f"{v:.7g}")
    if isinstance(v, list):
        return [norm(x) for x in v]
    if isinstance(v, str):
        return v.lower()
    return v


def compare_inspectors(path):
    pj = json.loads(ok(py("inspect", "--json", path)).stdout)
    cj = json.loads(ok(c("inspect", "--json", path)).stdout)
    for section in ("header", "config"):
        common = set(pj[section]) & set(cj[section])
        # Every C field must exist in the Python output (same names, FORMAT.md spelling).
        assert set(cj[section]) <= set(pj[section]), (section, sorted(set(cj[section]) - set(pj[section])))
        for k in sorted(common):
            pv, cv = norm(pj[section][k]), norm(cj[section][k])
            if section == "config" and k in ("obj_ids", "diameter_mm") and isinstance(pv, list):
                pv = pv[: len(cv)]
            if k == "backbone" and isinstance(pv, int):
                pv = {1: "hrnet_w18", 2: "resnet34", 3: "resnet18"}[pv]
            if k == "channel_order" and isinstance(pv, int):
                pv = {0: "rgb", 1: "bgr"}[pv]
            assert pv == cv, f"{section}.{k}: python {pj[section][k]!r} vs C {cj[section][k]!r}"
    assert len(pj["tensors"]) == len(cj["tensors"]) == cj["header"]["n_tensors"]
    for a, b in zip(pj["tensors"], cj["tensors"]):
        for k in ("name", "dtype", "shape", "offset", "nbytes", "crc32c"):
            assert norm(a[k]) == norm(b[k]), f"tensor {b['name']}: {k}: python {a[k]!r} vs C {b[k]!r}"
    return pj, cj


@pytest.mark.parametrize("backbone,n_tensors", [("hrnet_w18", 723), ("resnet34", 153), ("resnet18", 121)])
def test_roundtrip(work, backbone, n_tensors):
    m = convert(work, backbone, 3, ["obj1.pkl"])
    pj, cj = compare_inspectors(m)
    assert cj["header"]["n_tensors"] == n_tensors
    assert cj["config"]["backbone"] == backbone
    assert cj["config"]["backbone_width"] == 0  # official width (64)
    assert cj["config"]["n_keypoints"] == 512 and cj["config"]["graph_k"] == 20
    assert cj["config"]["n_objects"] == 1
    r = ok(c("load", m))
    assert backbone in r.stdout and "MiB of weights on the device" in r.stdout


def test_small_config(work):
    m = convert(work, "resnet18", 3, ["obj1.pkl"], config="small")
    pj, cj = compare_inspectors(m)
    assert "backbone_width" in cj["config"] and "backbone_width" in pj["config"]
    assert cj["config"]["backbone"] == "resnet18" and cj["config"]["backbone_width"] == 32
    conv1 = next(t for t in cj["tensors"] if t["name"] == "backbone.conv1.weight")
    assert conv1["shape"] == [32, 3, 7, 7]
    ok(c("load", m))


def test_lm_multi_object(work):
    m = convert(work, "hrnet_w18", 3, ["obj1.pkl", "obj2.pkl"], ["--obj-id", 1, "--obj-id", 5])
    pj, cj = compare_inspectors(m)
    assert cj["config"]["n_objects"] == 2
    assert cj["config"]["obj_ids"] == [1, 5]
    knn = next(t for t in cj["tensors"] if t["name"] == "keypoints.knn")
    assert knn["shape"] == [2, 512, 20]
    ok(c("load", m))


def _shell_ply(path, n_core):
    """ASCII PLY: a dense sphere shell (642 points, r 40 mm) around n_core points within 8 mm of
    its centre, which no viewpoint sees."""
    from checkerpose_weights.convert.visibility import icosphere
    pts = [tuple(p) for p in (icosphere(3) * 40.0).tolist()] + [(0.01 * i, -0.005 * i, 0.002 * i) for i in range(n_core)]
    path.write_text("ply\nformat ascii 1.0\nelement vertex %d\nproperty float x\nproperty float y\n"
                    "property float z\nend_header\n" % len(pts) + "".join("%r %r %r\n" % p for p in pts))


def test_self_occlusion(work):
    """r_so from --visibility-ply meshes: both inspectors agree; the C one names the policy."""
    _shell_ply(work / "severe.ply", 716)
    _shell_ply(work / "mild.ply", 4)
    m = convert(work, "resnet18", 3, ["obj1.pkl", "obj2.pkl"],
                ["--visibility-ply", work / "severe.ply", work / "mild.ply", "--visibility-viewpoints", 12,
                 "--obj-id", 1, 5], config="small")
    pj, cj = compare_inspectors(m)
    occl = cj["config"]["self_occlusion"]
    assert len(occl) == 2 and occl[0][2] >= 0.5 > occl[1][2] > 0
    assert occl[0][0] == pytest.approx(716 / 1358, abs=1e-6) and occl[1][0] == pytest.approx(4 / 646, abs=1e-6)
    text = ok(c("inspect", m)).stdout
    assert "id 1 r_so(0.2/0.3/0.4) 0.5272/0.5272/" in text and "(auto mask filter: visible);" in text
    assert "id 5 r_so(0.2/0.3/0.4) 0.006192/0.006192/" in text and text.count("(auto mask filter: none)") == 1
    ok(c("load", m))
    # without meshes: zeros, "not computed", no filter
    z = convert(work, "resnet18", 3, ["obj1.pkl"], config="small")
    _, zj = compare_inspectors(z)
    assert zj["config"]["self_occlusion"] == [[0, 0, 0]]
    assert "id 1 not computed (auto mask filter: none)" in ok(c("inspect", z)).stdout


def test_both_readers_refuse_a_flipped_bit(work):
    m = convert(work, "resnet34", 3, ["obj1.pkl"])
    data = bytearray(m.read_bytes())
    cj = json.loads(ok(c("inspect", "--json", m)).stdout)
    t = cj["tensors"][10]
    pos = cj["header"]["data_offset"] + t["offset"] + t["nbytes"] // 2
    data[pos] ^= 0x10
    bad = work / "flipped.ckpw"
    bad.write_bytes(bytes(data))
    rc, rp = c("inspect", bad), py("inspect", bad)
    assert rc.returncode == 1 and rp.returncode == 1
    assert "CKP_E_CHECKSUM" in rc.stderr and t["name"] in rc.stderr, rc.stderr
    assert "CHECKSUM" in rp.stderr and t["name"] in rp.stderr, rp.stderr


def test_c_inspector_on_bad_inputs(work):
    pth = work / "hrnet_w18_3.pth"
    r = c("inspect", pth)
    assert r.returncode == 1 and "zip" in r.stderr and "CKP_E_FORMAT" in r.stderr
    r = c("inspect", work / "does_not_exist.ckpw")
    assert r.returncode == 1 and "CKP_E_IO" in r.stderr
    r = c("inspect")
    assert r.returncode == 2
