"""Acceptance test of the static k-NN graph (issue 3, deliverable 2).

For the keypoints of every fixture the integration tests use (make-keypoints seeds 11, 12, 21,
22) and for a multi-object (LM-style) model holding all four, the C library recomputes the graph
at model load (FLANN exact search, k = 20, self included) and compares its per-row neighbour sets
with the stored table; `checkerpose load` prints the result. The stored table must be the
reference's torch top-k: this test recomputes it here with the official `knn()` formula (torch,
float32) from the stored normalised keypoints and checks it first, so the C line compares FLANN
with torch.

Run by ctest (python_c_integration) with CKP_CLI and CKP_WORK set, or by hand:
  CKP_CLI=$PWD/build/examples/checkerpose .venv/bin/python -m pytest -q tests/integration/test_knn_fixtures.py
"""
import os
import re
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest
from cli_run import py

CLI = os.environ.get("CKP_CLI")
WORK = Path(os.environ.get("CKP_WORK") or Path(tempfile.gettempdir()) / "ckp_integration") / "knn"
SEEDS = (11, 12, 21, 22)
LINE = re.compile(r"k-NN graph\s*: FLANN sets equal the stored torch top-k sets in (\d+)/(\d+) rows")


@pytest.fixture(scope="module")
def work():
    WORK.mkdir(parents=True, exist_ok=True)
    for s in SEEDS:
        pkl = WORK / f"kp{s}.pkl"
        if not pkl.exists():
            py("make-keypoints", "--seed", s, "--out", pkl)
    ckpt = WORK / "resnet34.pth"
    if not ckpt.exists():
        py("make-checkpoint", "--backbone", "resnet34", "--seed", 3, "--out", ckpt)
    return WORK


def convert(work, seeds):
    out = work / ("model_" + "_".join(map(str, seeds)) + ".ckpw")
    if not out.exists():
        args = ["convert", "--checkpoint", work / "resnet34.pth"]
        for s in seeds:
            args += ["--keypoints", work / f"kp{s}.pkl"]
        if len(seeds) > 1:
            for i, _ in enumerate(seeds):
                args += ["--obj-id", i + 1]
        py(*args, "--out", out)
    return out


def torch_topk(normalized, k):
    """The official knn(): topk of -||p_i - p_j||^2 computed in float32 by torch."""
    import torch
    x = torch.as_tensor(np.asarray(normalized, dtype=np.float32)).t().unsqueeze(0)  # (1, 3, N)
    inner = -2 * torch.matmul(x.transpose(2, 1), x)
    xx = torch.sum(x ** 2, dim=1, keepdim=True)
    pairwise = -xx - inner - xx.transpose(2, 1)
    return pairwise.topk(k=k, dim=-1)[1][0].numpy()


def stored_tables(path):
    from checkerpose_weights.format import reader as ckpw_reader
    f = ckpw_reader.read_file(str(path))
    return f.array("keypoints.normalized"), f.array("keypoints.knn")


@pytest.mark.parametrize("seeds", [(s,) for s in SEEDS] + [SEEDS], ids=lambda s: "+".join(map(str, s)))
def test_flann_graph_equals_torch_topk(work, seeds):
    assert CLI and Path(CLI).exists(), "CKP_CLI must point at the built checkerpose tool"
    model = convert(work, seeds)
    nrm, knn = stored_tables(model)
    assert knn.shape == (len(seeds), 512, 20)
    for o in range(len(seeds)):
        ref = torch_topk(nrm[o], 20)
        assert np.array_equal(np.sort(ref, axis=1), np.sort(knn[o], axis=1)), \
            f"object {o}: the stored table is not torch's top-k"
        assert all(i in knn[o][i] for i in range(512)), "self must be in every row"
    r = subprocess.run([CLI, "load", str(model)], capture_output=True, text=True)
    assert r.returncode == 0, f"exit {r.returncode}\n{r.stdout}\n{r.stderr}"
    m = LINE.search(r.stdout)
    assert m, r.stdout
    rows = 512 * len(seeds)
    assert (int(m.group(1)), int(m.group(2))) == (rows, rows), r.stdout
    assert "differs from the stored" not in r.stderr, r.stderr
