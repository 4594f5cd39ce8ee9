"""Format v1.0 files keep loading and behaving as before v1.1, and the v1.1 object slots drive the
tools (FORMAT.md §4.1).

The repository keeps the first release of the demo model, a v1.0 file, as its first 16,640 bytes
(tests/data/duck_small_v1_0.head: header, directory, the 1024-byte config and padding); its data
section is byte for byte the one of the shipped v1.1 file (examples/models/duck_small.ckpw,
re-converted with the model's decoding settings and name). The test puts the two together, checks
the result against the v1.0 release's SHA-256, then:

- v1.0 with no decoding flags == v1.1 with --official-decoding (estimate's pose JSON and bop-run's
  CSV, byte for byte), every setting reported as "official default";
- v1.0 with the model card's flags == v1.1 with no flags, the v1.1 settings reported as "model";
- the Python reader sees empty slots in the v1.0 file and the stored settings in the v1.1 file;
- bop-run takes the diameter and the symmetries from the model file when the dataset's
  models_info.json has no entry for the object, and says so.

Run by ctest (python_c_format_versions) with CKP_CLI and CKP_WORK set.
"""
import hashlib
import json
import os
import re
import struct
import tempfile
from pathlib import Path

import pytest
from cli_run import py, run

from checkerpose_weights.format.reader import read_file

ROOT = Path(__file__).resolve().parents[2]
CLI = os.environ.get("CKP_CLI")
WORK = Path(os.environ.get("CKP_WORK") or Path(tempfile.gettempdir()) / "ckp_format_versions")
V11 = ROOT / "examples" / "models" / "duck_small.ckpw"
V10_HEAD = ROOT / "tests" / "data" / "duck_small_v1_0.head"
V10_SHA256 = "4175ecd5fcff48fa33d4d52913611cd812aa0426c6447c3e380293807a0368cb"
SAMPLE = ROOT / "examples" / "data" / "duck_sample"
# the model card's settings as flags (what a v1.0 user had to pass)
DECODE = ["--cell", "subcell", "--mask-filter", "none", "--ransac-px", "5", "--ransac-iters", "1000"]
ALL_OFFICIAL = ("cell corner (official default), mask filter auto (official default), RANSAC 2 px "
                "(official default), 150 iterations (official default), confidence 0.99 (official default)")
MODEL_SET = ("cell subcell (model), mask filter none (model), RANSAC 5 px (model), 1000 iterations (model), "
             "confidence 0.99 (official default)")


@pytest.fixture(scope="module")
def v10():
    """The v1.0 release of the demo model, rebuilt from its kept head and the v1.1 data section."""
    WORK.mkdir(parents=True, exist_ok=True)
    head = V10_HEAD.read_bytes()
    data = V11.read_bytes()
    assert struct.unpack_from("<HH", data, 12) == (1, 1), "the shipped model is not a v1.1 file"
    v11_data_offset = struct.unpack_from("<Q", data, 72)[0]
    v10_data_offset = struct.unpack_from("<Q", head, 72)[0]
    assert v10_data_offset == len(head) == 16640
    assert struct.unpack_from("<HH", head, 12) == (1, 0)
    path = WORK / "duck_small_v1_0.ckpw"
    path.write_bytes(head + data[v11_data_offset:])
    assert hashlib.sha256(path.read_bytes()).hexdigest() == V10_SHA256, \
        "the v1.1 demo model's tensors are no longer those of its v1.0 release"
    return path


def _sample_args():
    env = dict(re.findall(r'^(\w+)="?([^"\n]*)"?$', (SAMPLE / "sample.env").read_text(), re.M))
    return ["--image", SAMPLE / "rgb.png", "--bbox", env["BBOX"], "--K", env["K"]]


def _estimate(model, name, *flags):
    out = WORK / (name + ".json")
    r = run([CLI, "estimate", "--weights", model, *_sample_args(), "--json", out, *flags])
    m = re.search(r"^decoding: (.*)$", r.stdout, re.M)
    assert m, r.stdout
    return out.read_bytes(), m.group(1)


def test_estimate_v10_is_the_official_preset_of_v11(v10):
    assert CLI and Path(CLI).exists(), "CKP_CLI must point at the built checkerpose tool"
    a, a_from = _estimate(v10, "v10_plain")
    b, b_from = _estimate(V11, "v11_official", "--official-decoding")
    assert a == b
    assert a_from == b_from == ALL_OFFICIAL
    c, c_from = _estimate(v10, "v10_flags", *DECODE)
    d, d_from = _estimate(V11, "v11_plain")
    assert c == d
    assert d_from == MODEL_SET
    assert c_from == MODEL_SET.replace("(model)", "(flag)")
    # the model's settings matter for this sample: the two presets give different poses
    assert json.loads(a)["R"] != json.loads(d)["R"]
    # one flag overrides one stored setting; the rest still come from the model
    e, e_from = _estimate(V11, "v11_px4", "--ransac-px", "4")
    assert e_from == MODEL_SET.replace("RANSAC 5 px (model)", "RANSAC 4 px (flag)")


def test_python_reader_sees_the_slots(v10):
    old, new = read_file(str(v10)), read_file(str(V11))
    assert old.header["version_minor"] == 0 and new.header["version_minor"] == 1
    assert old.config["objects"] == [{"name": "", "decode": {}, "symmetries_discrete": [],
                                      "symmetries_continuous": []}]
    o = new.config["objects"][0]
    assert o["name"] == "duck"
    assert o["decode"] == {"cell_mode": "subcell", "mask_filter": "none", "ransac_px": 5.0,
                           "ransac_iterations": 1000}
    assert o["symmetries_discrete"] == [] and o["symmetries_continuous"] == []
    # everything else of the config is the same
    skip = {"config_size", "objects"}
    assert {k: v for k, v in old.config.items() if k not in skip} == \
           {k: v for k, v in new.config.items() if k not in skip}


def _split():
    ds = WORK / "duck6"
    if not (ds / "test" / "000001" / "scene_gt.json").exists():
        py("synth-bop", "--object", "duck", "--n-train", 0, "--n-test", 6, "--seed", 7, "--jobs", 2, "--out", ds)
    return ds


def _bop_run(ds, model, name, *flags):
    csv, metrics = WORK / (name + ".csv"), WORK / (name + ".metrics.json")
    r = run([CLI, "bop-run", "--dataset", ds, "--split", "test", "--gt-boxes", "--weights", model,
             "--csv", csv, "--metrics", metrics, *flags])
    rows = [line.split(",")[:6] for line in csv.read_text().splitlines()[1:]]  # without the time column
    return rows, json.loads(metrics.read_text()), r.stderr


def test_bop_run_v10_and_v11(v10):
    ds = _split()
    a, am, a_err = _bop_run(ds, v10, "bop_v10_plain")
    b, bm, _ = _bop_run(ds, V11, "bop_v11_official", "--official-decoding")
    assert a == b and len(a) == 6
    assert "bop-run: obj 1: decoding: " + ALL_OFFICIAL in a_err
    c, cm, _ = _bop_run(ds, v10, "bop_v10_flags", *DECODE)
    d, dm, d_err = _bop_run(ds, V11, "bop_v11_plain")
    assert c == d
    assert "bop-run: obj 1: decoding: " + MODEL_SET in d_err
    assert dm["objects"][0]["decoding"] == MODEL_SET
    assert cm["all"]["add_pass"] == dm["all"]["add_pass"]
    assert am["all"]["add_pass"] == bm["all"]["add_pass"]
    assert dm["objects"][0]["symmetries_from"] == "models_info.json"


def test_bop_run_symmetries_from_the_model_file(v10):
    ds = _split()
    # a copy of the dataset whose models_info.json lists another object, not the duck
    bare = WORK / "duck6_bare"
    if not bare.exists():
        bare.mkdir()
        for p in ds.iterdir():
            if p.name != "models_info.json":
                (bare / p.name).symlink_to(p)
    (bare / "models_info.json").write_text('{"2": {"diameter": 150.0}}')
    # the stored diameter, no symmetries: ADD as with the dataset's entry
    rows, m, err = _bop_run(bare, V11, "bop_bare")
    assert "diameter 96.4624557 mm, 0 discrete + 0 continuous symmetries (the model file)" in err, err
    assert m["objects"][0]["symmetries_from"] == "the model file"
    assert m["objects"][0]["metric"] == "ADD"
    ref, refm, _ = _bop_run(ds, V11, "bop_ref")
    assert rows == ref and m["all"]["add_pass"] == refm["all"]["add_pass"]
    # a model whose slot lists a continuous symmetry about z: ADD-S, from the file
    info = json.loads((ds / "models_info.json").read_text())
    info["1"]["symmetries_continuous"] = [{"axis": [0, 0, 1], "offset": [0, 0, 0]}]
    info["1"]["name"] = "round duck"
    (WORK / "sym_info.json").write_text(json.dumps(info))
    sym = WORK / "duck_sym.ckpw"
    py("set-metadata", V11, "--out", sym, "--models-info", WORK / "sym_info.json")
    r = run([CLI, "inspect", sym])
    assert "round duck" in r.stdout, r.stdout
    rows, m, err = _bop_run(bare, sym, "bop_bare_sym")
    assert "0 discrete + 1 continuous symmetries (the model file)" in err, err
    assert m["objects"][0]["metric"] == "ADD-S"
    # the dataset's entry (no symmetries) wins over the file's
    rows, m, err = _bop_run(ds, sym, "bop_sym_ds")
    assert "0 discrete + 0 continuous symmetries (models_info.json)" in err, err
    assert m["objects"][0]["metric"] == "ADD"
