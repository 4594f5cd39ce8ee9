"""The C++/OpenCV demo (examples/ckp_opencv_demo.cpp, `checkerpose_demo`) on the shipped sample
with no decoding flags: it must use the settings stored in the demo model and give the pose of
`checkerpose estimate` (the model card's pose), and with --official-decoding the pose of
`checkerpose estimate --official-decoding`. Both tools print R and t; they must agree to the
printed digits.

Run by ctest (cpp_demo_sample) with CKP_CLI, CKP_DEMO and CKP_WORK set.
"""
import json
import os
import re
import tempfile
from pathlib import Path

import numpy as np
from cli_run import run

ROOT = Path(__file__).resolve().parents[2]
CLI, DEMO = os.environ.get("CKP_CLI"), os.environ.get("CKP_DEMO")
WORK = Path(os.environ.get("CKP_WORK") or Path(tempfile.gettempdir()) / "ckp_cpp_demo")
MODEL = ROOT / "examples" / "models" / "duck_small.ckpw"
SAMPLE = ROOT / "examples" / "data" / "duck_sample"


def _numbers(text, name):
    m = re.search(r"^%s = \[([^\]]*)\]" % name, text, re.M)
    assert m, text
    return np.array([float(v) for v in m.group(1).replace(";", " ").split()])


def _compare(*flags):
    env = dict(re.findall(r'^(\w+)="?([^"\n]*)"?$', (SAMPLE / "sample.env").read_text(), re.M))
    args = ["--weights", MODEL, "--image", SAMPLE / "rgb.png", "--bbox", env["BBOX"], "--K", env["K"]]
    WORK.mkdir(parents=True, exist_ok=True)
    d = run([DEMO, *args, "--out", WORK / "demo.png", *flags])
    e = run([CLI, "estimate", *args, "--json", WORK / "estimate.json", *flags])
    ref = json.loads((WORK / "estimate.json").read_text())
    np.testing.assert_allclose(_numbers(d.stdout, "R"), ref["R"], rtol=0, atol=1e-6)
    np.testing.assert_allclose(_numbers(d.stdout, "t"), ref["t_mm"], rtol=0, atol=1e-3)
    dec_d = re.search(r"^decoding: (.*)$", d.stdout, re.M).group(1)
    dec_e = re.search(r"^decoding: (.*)$", e.stdout, re.M).group(1)
    assert dec_d == dec_e, (dec_d, dec_e)
    return dec_d, ref


def test_demo_uses_the_models_settings():
    assert DEMO and Path(DEMO).exists(), "CKP_DEMO must point at the built checkerpose_demo"
    dec, ref = _compare()
    assert dec.startswith("cell subcell (model), mask filter none (model), RANSAC 5 px (model)"), dec
    assert ref["n_inliers"] == 63


def test_demo_official_preset():
    dec, ref = _compare("--official-decoding")
    assert dec.count("(official default)") == 5, dec
