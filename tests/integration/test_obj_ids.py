"""Object ids of the LM multi-object model: each id runs its own graph (issue 19).

The official LM model holds one k-NN graph per object id and indexes it with obj_id - 1; the
network weights are shared. From one tiny official-format checkpoint (make-checkpoint: resnet18
of base width 8, 64x64 input, 16 keypoints, 3 code bits, one GNN layer per stage, k = 4), with
keypoint files named as the official FPS pickles (obj_0000NN.pkl) and no --obj-id, `convert`
makes a subset file (objects 1, 5, 9, given out of order) and a full one (objects 1..15, the LM
count, shuffled). Both store their ids sorted (`checkerpose inspect --json`), and for each id
of the subset `checkerpose predict --obj-id N` writes bit-identical outputs from both files
(and different ones for different ids, so a slot mix-up shows).

The Python tools run in this process (`checkerpose_weights.__main__.main`, one torch import);
the C tool as a subprocess. Run by ctest with CKP_CLI (the C `checkerpose` tool) and CKP_WORK
(a scratch dir) set.
"""
import contextlib
import io
import json
import os
import random
import shutil
import struct
import tempfile
import zlib
from pathlib import Path

import numpy as np
import pytest
from cli_run import run

CLI = os.environ.get("CKP_CLI")
WORK = Path(os.environ.get("CKP_WORK") or Path(tempfile.gettempdir()) / "ckp_integration") / "obj_ids"
SUBSET, FULL = (1, 5, 9), tuple(range(1, 16))
TINY = ("--config", "small", "--backbone-width", 8, "--n-keypoints", 16, "--graph-k", 4, "--input-size", 64,
        "--code-bits", 3, "--num-filters", 8, "--query-dims", "8,8,8", "--init-gnn-layers", 1,
        "--refine-gnn-layers", 1)


def kp(work, i):
    return work / ("obj_%06d.pkl" % i)


def tool(*args):
    """`python -m checkerpose_weights ARGS` in this process (one torch import for the module):
    exit status 0, its stdout."""
    from checkerpose_weights.__main__ import main
    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        rc = main([str(a) for a in args])
    assert rc == 0, f"{args}: exit {rc}\n{text.getvalue()}"
    return text.getvalue()


def convert(work, name, ids):
    out = work / name
    text = tool("convert", "--checkpoint", work / "tiny.pth", "--keypoints", *[kp(work, i) for i in ids],
                "--graph-k", 4, "--out", out)
    return out, text


@pytest.fixture(scope="module")
def work():
    assert CLI and Path(CLI).exists(), "CKP_CLI must point at the built checkerpose tool"
    shutil.rmtree(WORK, ignore_errors=True)
    WORK.mkdir(parents=True)
    import torch
    torch.set_num_threads(1)
    tool("make-checkpoint", *TINY, "--seed", 19, "--out", WORK / "tiny.pth")
    for i in FULL:
        tool("make-keypoints", "--seed", 100 + i, "--n", 64, "--out", kp(WORK, i))
    np.random.default_rng(19).standard_normal(3 * 64 * 64).astype("<f4").tofile(WORK / "x.f32")
    return WORK


@pytest.fixture(scope="module")
def models(work):
    subset, text = convert(work, "subset.ckpw", (9, 1, 5))
    # one line per slot (where its id came from), then one per object (what v1.1 stores for it:
    # nothing was given, so no name, no symmetries, the official decoding)
    assert text.splitlines()[1:] == (
        ["  slot %d: obj_id %d <- %s (file name)" % (s, i, kp(work, i)) for s, i in enumerate(SUBSET)]
        + ["  obj %d: name '', 0 discrete + 0 continuous symmetries, decoding official defaults" % i
           for i in SUBSET]), text
    shuffled = list(FULL)
    random.Random(19).shuffle(shuffled)
    assert shuffled != sorted(shuffled)
    full, _ = convert(work, "full.ckpw", shuffled)
    return subset, full


def predict(work, model, obj_id):
    out = work / ("out_%s_%d" % (model.stem, obj_id))
    out.mkdir()
    run([CLI, "predict", "--weights", model, "--input-tensor", work / "x.f32", "--obj-id", obj_id, "--out", out])
    files = sorted(p.name for p in out.iterdir())
    assert "x_logits.f32" in files and "y_id.i32" in files, files
    return {f: (out / f).read_bytes() for f in files}


def test_stored_ids_sorted(models):
    for model, ids in zip(models, (SUBSET, FULL)):
        cfg = json.loads(run([CLI, "inspect", "--json", model]).stdout)["config"]
        assert cfg["n_objects"] == len(ids) and cfg["obj_ids"] == list(ids), cfg["obj_ids"]
    # each id's keypoints sit at its slot: the full file's slot k - 1, the subset's by rank
    from checkerpose_weights.format.reader import read_file
    sub, full = (read_file(str(m)) for m in models)
    for name in ("keypoints.mm", "keypoints.knn"):
        for slot, i in enumerate(SUBSET):
            assert np.array_equal(sub.array(name)[slot], full.array(name)[i - 1]), (name, i)


def test_each_id_predicts_the_same_from_subset_and_full(work, models):
    subset, full = models
    outs = {}
    for i in SUBSET:
        a, b = predict(work, subset, i), predict(work, full, i)
        assert a.keys() == b.keys()
        for f in a:
            assert a[f] == b[f], f"object {i}: {f} differs between the subset and the full file"
        outs[i] = a
    for i, j in ((1, 5), (5, 9), (1, 9)):
        assert outs[i]["x_logits.f32"] != outs[j]["x_logits.f32"], f"objects {i} and {j} ran the same graph"


def write_gray_png(path, w, h, value=128):
    """A w x h 8-bit gray PNG (filter 0 rows), written without an image library."""
    def chunk(tag, data):
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)
    raw = b"".join(b"\x00" + bytes([value]) * w for _ in range(h))
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 0))
                     + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))


@pytest.mark.parametrize("cmd", ["predict", "bench"])
def test_multi_object_file_needs_obj_id(work, models, cmd):
    """A file with several objects never runs a guessed one: without --obj-id, or with an id the
    file does not hold, the tool exits 1 naming the file and listing the ids it holds."""
    subset, _ = models
    base = [CLI, cmd, "--weights", subset]
    if cmd == "predict":
        base += ["--input-tensor", work / "x.f32", "--out", work / "out_refused"]
    else:
        base += ["--runs", 1]
    for extra, want in (((), "holds 3 objects (ids 1, 5, 9): name one with --obj-id"),
                        (("--obj-id", 2), "has no object id 2 (its ids: 1, 5, 9)")):
        r = run(base + list(extra), check=False)
        assert r.returncode == 1, (extra, r.returncode, r.stdout, r.stderr)
        assert want in r.stderr and str(subset) in r.stderr, r.stderr
        assert r.stderr.count("\n") == 1, r.stderr  # one message, no library status line after it
        assert not (work / "out_refused").exists()


def test_estimate_multi_object_file_needs_obj_id(work, models):
    subset, _ = models
    img = work / "gray.png"
    write_gray_png(img, 64, 64)
    r = run([CLI, "estimate", "--weights", subset, "--image", img, "--bbox", "8,8,40,40", "--K", "500,500,32,32"],
            check=False)
    assert r.returncode == 1 and "holds 3 objects (ids 1, 5, 9): name one with --obj-id" in r.stderr, r.stderr
    assert "CKP_" not in r.stderr and "pose" not in r.stdout, (r.stdout, r.stderr)
