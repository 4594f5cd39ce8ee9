"""train / evaluate: targets, losses, crops, checkpoints and resumption on a tiny synthetic split."""
import csv
import json
import os

import numpy as np
import pytest
import torch

pytest.importorskip("pybullet_data")

from checkerpose_weights.data import synth as S  # noqa: E402
from checkerpose_weights.data import train as T  # noqa: E402
from checkerpose_weights.__main__ import main  # noqa: E402
from checkerpose_weights.convert.checkpoint import load_checkpoint  # noqa: E402
from checkerpose_weights.data.gt_codes import crop_box, gt_ids  # noqa: E402
from checkerpose_weights.reference.network import named_config  # noqa: E402

torch.set_num_threads(min(2, torch.get_num_threads()))


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("duck")
    S.generate(str(out), ["duck"], n_train=6, n_test=3, seed=11, width=320, height=240)
    return str(out)


@pytest.fixture(scope="module")
def instances(dataset):
    cfg = named_config("small")
    kps = T.object_keypoints(dataset, 1, cfg.n_keypoints)
    return cfg, kps, T.load_instances(dataset, "train", 1, kps, 0.2, log=lambda s: None)


def test_batch_targets_are_the_official_codes(instances):
    cfg, kps, inst = instances
    assert len(inst) == 6
    b = T.make_batch(inst, np.random.default_rng(0), cfg, 4, augment=False)
    assert b["input"].shape == (4, 3, 128, 128) and b["x_bits"].shape == (4, cfg.code_bits, 64)
    # the bits (MSB first) re-assemble to gt_ids of the un-jittered box the batch used
    rng = np.random.default_rng(0)
    idx = rng.integers(0, len(inst), 4)
    for j, i in enumerate(idx):
        box = inst[int(i)].bbox_visib if rng.random() < 0.5 else inst[int(i)].bbox_obj
        xid, yid, roi = gt_ids(inst[int(i)].uv, crop_box(box, cfg.padding_ratio), cfg.code_bits)
        w = 2 ** np.arange(cfg.code_bits - 1, -1, -1)
        np.testing.assert_array_equal((b["x_bits"][j].numpy().T @ w).astype(int), xid)
        np.testing.assert_array_equal((b["y_bits"][j].numpy().T @ w).astype(int), yid)
        np.testing.assert_array_equal(b["roi"][j].numpy(), roi)
    # masks are binary and the visible mask lies inside the full mask
    assert set(np.unique(b["mask_visib"].numpy())) <= {0.0, 1.0}
    assert bool((b["mask_visib"] <= b["mask_full"]).all())


def test_crop_matches_opencv_within_one_level(instances):
    """The training crop (torch bilinear, no antialias) vs the evaluation crop (cv2.resize
    INTER_LINEAR, the official one): at most 1 grey level apart (OpenCV rounds fixed-point)."""
    cv2 = pytest.importorskip("cv2")
    from checkerpose_weights.data.evaluate import crop_square_resize

    cfg, _, inst = instances
    for k in range(len(inst)):
        B = crop_box(inst[k].bbox_obj, 1.5)
        ours, _ = T.crop_resize(inst[k], B, 128)
        # rebuild the full-image view of the pre-crop, shifted so B stays inside it
        img = inst[k].rgb
        theirs = crop_square_resize(cv2, img, [B[0] - inst[k].ox, B[1] - inst[k].oy, B[2], B[3]], 128)
        d = np.abs(ours.numpy().astype(int) - theirs.astype(int))
        assert d.max() <= 1, d.max()


def test_masked_bce_matches_the_official_definition():
    g = torch.Generator().manual_seed(0)
    logits = torch.randn(3, 4, 10, generator=g)
    target = (torch.rand(3, 4, 10, generator=g) > 0.5).float()
    mask = (torch.rand(3, 10, generator=g) > 0.3).float()
    got = T.masked_bce(logits, target, mask)
    p = torch.sigmoid(logits.double())
    ce = -(target * torch.log(p) + (1 - target) * torch.log(1 - p))
    want = (ce * mask[:, None, :]).sum() / (mask.sum() * 4)
    assert abs(float(got) - float(want)) <= 1e-6 * abs(float(want)) + 1e-7
    # keypoints outside the RoI do not contribute
    logits2 = logits + 100.0 * (1.0 - mask)[:, None, :]
    assert abs(float(T.masked_bce(logits2, target, mask)) - float(got)) <= 1e-6 * abs(float(got))
    zero_mask = torch.zeros(3, 10)
    assert float(T.masked_bce(logits, target, zero_mask)) == 0.0


def _run(args):
    assert main(["train"] + args) == 0


def _log_steps(run):
    with open(os.path.join(run, "train_log.csv"), newline="") as fh:
        rows = list(csv.DictReader(fh))
    return [int(r["step"]) for r in rows], rows


def test_train_checkpoints_and_resume_continue_the_run(dataset, tmp_path):
    common = ["--dataset", dataset, "--pretrain-steps", "2", "--batch", "2", "--log-every", "2", "--warmup", "2",
              "--seed", "5", "--threads", "1"]
    a, b = str(tmp_path / "a"), str(tmp_path / "b")
    _run(common + ["--out", a, "--steps", "6"])  # uninterrupted
    _run(common + ["--out", b, "--steps", "6", "--stop-after", "4"])  # interrupted after 4 ...
    assert T.list_checkpoints(b) == [4]
    with pytest.raises(SystemExit, match="--resume"):
        _run(common + ["--out", b, "--steps", "6"])
    _run(common + ["--out", b, "--steps", "6", "--resume"])  # ... and resumed
    assert T.list_checkpoints(b) == [4, 6]
    steps, rows = _log_steps(b)
    assert steps == [2, 4, 6] and rows[0]["phase"] == "pretrain" and rows[-1]["phase"] == "full"
    assert all(np.isfinite(float(r["loss"])) for r in rows)
    # the resumed run is the uninterrupted run: same log and the same weights
    steps_a, rows_a = _log_steps(a)
    assert steps_a == steps
    for ra, rb in zip(rows_a, rows):
        assert abs(float(ra["loss"]) - float(rb["loss"])) <= 1e-4 * abs(float(ra["loss"])) + 1e-6
    ck_a = load_checkpoint(os.path.join(a, "checkpoints", "6"))
    ck_b = load_checkpoint(os.path.join(b, "checkpoints", "6"))
    assert set(ck_a) == {"model_state_dict", "optimizer_state_dict", "iteration_step", "best_score"}
    assert ck_b["iteration_step"] == 6
    for k, v in ck_a["model_state_dict"].items():
        w = ck_b["model_state_dict"][k]
        if v.is_floating_point():
            assert torch.allclose(v, w, rtol=1e-4, atol=1e-6), k
        else:
            assert torch.equal(v, w), k
    # the checkpoint converts unchanged (official format) with the run's keypoints
    out = str(tmp_path / "m.ckpw")
    assert main(["convert", "--checkpoint", os.path.join(b, "checkpoints", "6"),
                 "--keypoints", os.path.join(b, "keypoints.pkl"), "--out", out]) == 0
    run = json.load(open(os.path.join(b, "run.json")))
    assert run["network"]["backbone"] == "resnet18" and run["network"]["backbone_width"] == 32
    # changing the recipe on resume is refused
    with pytest.raises(SystemExit, match="batch"):
        _run(common[:6] + ["--batch", "3"] + common[8:] + ["--out", b, "--steps", "8", "--resume"])


def test_evaluate_runs_and_counts_every_instance(dataset, tmp_path):
    pytest.importorskip("cv2")
    _run(["--dataset", dataset, "--out", str(tmp_path / "r"), "--steps", "2", "--pretrain-steps", "1",
          "--batch", "2", "--threads", "1", "--log-every", "1"])
    out = str(tmp_path / "e.json")
    assert main(["evaluate", "--dataset", dataset, "--checkpoint", str(tmp_path / "r" / "checkpoints" / "2"),
                 "--keypoints", str(tmp_path / "r" / "keypoints.pkl"), "--out", out, "--per-instance"]) == 0
    res = json.load(open(out))
    a = res["all"]
    assert a["n_instances"] == 3 == len(res["instances"])
    assert a["n_estimated"] + a["n_failed"] == a["n_instances"]
    for f in ("0.02", "0.05", "0.1"):
        assert 0.0 <= a["add_pass"][f] <= 1.0
