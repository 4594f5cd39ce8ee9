"""The OpenCL network against the PyTorch reference (issue 3 acceptance).

For random-init official-format checkpoints of both backbones, and of the small config
(make-checkpoint --config small: resnet18 of backbone_width 32, 128x128 input, 64 keypoints,
code_bits 5; converted with graph_k 12), with realistic BatchNorm statistics and three random
inputs each, `checkerpose predict` must match
`python -m checkerpose_weights golden`: every logit output rel-L2 <= 1e-4, >= 99.5 % of the
ids identical, and every mismatch explained by a reference logit |l| < 1e-3 in the differing
bit (`compare` checks all of it and exits non-zero otherwise). The LM multi-object variant is
checked on two object ids. Golden data is generated here from seeds; nothing is committed.
"""
import json
import os
import shutil
import tempfile
from pathlib import Path

import pytest
from cli_run import py, run

CLI = os.environ.get("CKP_CLI")
WORK = Path(os.environ.get("CKP_WORK") or Path(tempfile.gettempdir()) / "ckp_integration") / "network"


@pytest.fixture(scope="module")
def work():
    assert CLI and Path(CLI).exists(), "CKP_CLI must point at the built checkerpose tool"
    shutil.rmtree(WORK, ignore_errors=True)
    WORK.mkdir(parents=True)
    py("make-keypoints", "--seed", 21, "--out", WORK / "a.pkl")
    py("make-keypoints", "--seed", 22, "--out", WORK / "b.pkl")
    return WORK


def model(work, backbone, pkls, obj_ids=(), config="official", graph_k=20):
    tag = backbone if config == "official" else f"{backbone}_{config}"
    ckpt = work / f"{tag}.pth"
    if not ckpt.exists():
        py("make-checkpoint", "--backbone", backbone, "--config", config, "--seed", 7, "--out", ckpt)
    out = work / f"{tag}_{len(pkls)}.ckpw"
    if not out.exists():
        args = ["convert", "--checkpoint", ckpt, "--graph-k", graph_k]
        for p in pkls:
            args += ["--keypoints", work / p]
        for i in obj_ids:
            args += ["--obj-id", i]
        py(*args, "--out", out)
    return tag, ckpt, out


def golden_vs_c(work, backbone, seed, pkls, obj_index=0, obj_ids=(), config="official", graph_k=20):
    tag, ckpt, ckpw = model(work, backbone, pkls, obj_ids, config, graph_k)
    g = work / f"golden_{tag}_{len(pkls)}_{seed}_{obj_index}"
    c = work / f"c_{tag}_{len(pkls)}_{seed}_{obj_index}"
    c.mkdir(exist_ok=True)
    args = ["golden", "--checkpoint", ckpt, "--graph-k", graph_k]
    for p in pkls:
        args += ["--keypoints", work / p]
    py(*args, "--obj-index", obj_index, "--seed", seed, "--out", g)
    index = json.loads((g / "index.json").read_text())
    inp = g / index["outputs"]["input"]["file"]
    cmd = [CLI, "predict", "--weights", ckpw, "--input-tensor", inp, "--out", c]
    if obj_ids:
        cmd += ["--obj-id", obj_ids[obj_index]]
    run(cmd)
    r = py("compare", g, c)
    print(r.stdout)


@pytest.mark.parametrize("seed", [1, 2, 3])
@pytest.mark.parametrize("backbone", ["hrnet_w18", "resnet34"])
def test_network_matches_reference(work, backbone, seed):
    golden_vs_c(work, backbone, seed, ["a.pkl"])


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_small_config_matches_reference(work, seed):
    """The small config: backbone_width 32 (32/64/128/256 channels), 4x4 F4, 3 stages, k = 12."""
    golden_vs_c(work, "resnet18", seed, ["a.pkl"], config="small", graph_k=12)
    info = json.loads(run([CLI, "inspect", "--json", work / "resnet18_small_1.ckpw"]).stdout)["config"]
    assert (info["backbone"], info["backbone_width"], info["input_size"], info["code_bits"]) == ("resnet18", 32, 128, 5)
    assert (info["n_keypoints"], info["graph_k"], info["num_filters"], info["query_dims"]) == (64, 12, 64, [64, 64, 32])


def test_f16_file_runs_its_widened_weights(work):
    """An F16 file (`convert --dtype f16`, the small config): `checkerpose predict` gives the very
    outputs of the same file widened back to float32 (`recast --dtype f32`): the loader's
    widening is exact and the kernels see float32. Against the float32 conversion the ids only
    get a sanity bound (>= 90 % identical; garbage weights agree on a few %): how far F16 rounding
    moves a network depends on the network, and random-init ones like this amplify it
    (tests/bench/f16_bench.py measures the full models and the trained demo model)."""
    import numpy as np
    tag, ckpt, f32 = model(work, "resnet18", ["a.pkl"], config="small", graph_k=12)
    f16, wide = work / f"{tag}_f16.ckpw", work / f"{tag}_f16_widened.ckpw"
    py("convert", "--checkpoint", ckpt, "--graph-k", 12, "--keypoints", work / "a.pkl", "--dtype", "f16",
       "--out", f16)
    py("recast", f16, "--dtype", "f32", "--out", wide)
    assert f16.stat().st_size < 0.52 * f32.stat().st_size
    inp = work / "f16_input.f32"
    np.random.default_rng(3).uniform(-2, 2, (3, 128, 128)).astype("<f4").tofile(inp)
    outs = {}
    for m in (f32, f16, wide):
        d = work / f"f16_out_{m.stem}"
        run([CLI, "predict", "--weights", m, "--input-tensor", inp, "--out", d])
        outs[m] = {n: (d / n).read_bytes() for n in ("roi_logits.f32", "x_logits.f32", "y_logits.f32",
                                                      "seg_logits.f32", "x_id.i32", "y_id.i32")}
    assert outs[f16] == outs[wide]
    for n in ("x_id.i32", "y_id.i32"):
        a, b = (np.frombuffer(outs[m][n], "<i4") for m in (f32, f16))
        assert (a == b).mean() >= 0.9, (n, (a == b).mean())


@pytest.mark.parametrize("obj_index", [0, 1])
def test_lm_multi_object(work, obj_index):
    golden_vs_c(work, "hrnet_w18", 5, ["a.pkl", "b.pkl"], obj_index, obj_ids=(1, 5))
