"""Small but real checks of the reference network's semantics (doc/network.md §2)."""

import argparse
import json
import os
import pickle
import shutil
import sys
import types
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch
import torch.nn as nn

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from checkerpose_weights.convert.checkpoint import load_checkpoint  # noqa: E402
from checkerpose_weights.convert.safe_pickle import load_fps_pkl  # noqa: E402
from checkerpose_weights.reference import network as R  # noqa: E402
from checkerpose_weights.reference.synthetic import (  # noqa: E402
    add_make_checkpoint_args,
    add_make_keypoints_args,
    make_checkpoint,
    make_keypoints,
    make_random_model,
    run_make_checkpoint,
    run_make_keypoints,
)
from checkerpose_weights.reference.golden import (  # noqa: E402
    add_compare_args,
    add_golden_args,
    compare_golden,
    random_roi_tensor,
    read_golden,
    run_compare,
    run_golden,
    write_golden,
)

torch.set_num_threads(min(2, torch.get_num_threads()))

SMALL = dict(n_keypoints=64, graph_k=8, input_size=128, code_bits=5, num_filters=32,
             query_dims=(32, 16, 8))


def _rand_bn(c, gen, neg=True):
    bn = nn.BatchNorm2d(c)
    with torch.no_grad():
        g = torch.rand(c, generator=gen) + 0.5
        if neg:
            g[::2] *= -1.0
        bn.weight.copy_(g)
        bn.bias.copy_(torch.randn(c, generator=gen) * 0.3)
        bn.running_mean.copy_(torch.randn(c, generator=gen) * 0.5)
        bn.running_var.copy_(torch.rand(c, generator=gen) * 1.5 + 0.5)
    return bn.eval()


def _edge_case(c=3, c_out=5, n=10, k=4, seed=0):
    gen = torch.Generator().manual_seed(seed)
    x = torch.randn(2, c, n, generator=gen)
    pts = torch.randn(n, 3, generator=gen)
    idx = R.knn_graph(R.pc_normalize(pts.numpy()), k)
    ec = R.EdgeConv(c, c_out, 0.2).eval()
    with torch.no_grad():
        ec.conv[0].weight.copy_(torch.randn(c_out, 2 * c, 1, 1, generator=gen))
    ec.conv[1].load_state_dict(_rand_bn(c_out, gen).state_dict())
    return x, idx, ec


# --------------------------------------------------------------------------------------
# EdgeConv
# --------------------------------------------------------------------------------------


@torch.no_grad()
def test_edgeconv_literal_matches_naive_loop():
    x, idx, ec = _edge_case()
    out = ec(x, idx)
    w = ec.conv[0].weight[:, :, 0, 0].double()
    bn = ec.conv[1]
    s = bn.weight.double() / torch.sqrt(bn.running_var.double() + bn.eps)
    b, c, n = x.shape
    expect = torch.empty(b, w.shape[0], n, dtype=torch.float64)
    for bi in range(b):
        for i in range(n):
            best = None
            for j in idx[i].tolist():
                xi, xj = x[bi, :, i].double(), x[bi, :, j].double()
                e = torch.cat([xj - xi, xi])  # difference FIRST
                y = s * (w @ e - bn.running_mean.double()) + bn.bias.double()
                y = torch.where(y > 0, y, 0.2 * y)  # BN then LeakyReLU 0.2 before the max
                best = y if best is None else torch.maximum(best, y)
            expect[bi, :, i] = best
    assert torch.allclose(out.double(), expect, atol=1e-5, rtol=1e-5)
    # and the order of the concat matters: swapping the halves gives something else
    wrong = ec.conv[0].weight.clone()
    ec.conv[0].weight.copy_(torch.cat([wrong[:, c:], wrong[:, :c]], dim=1))
    assert not torch.allclose(ec(x, idx), out, atol=1e-3)


@torch.no_grad()
def test_edgeconv_factorised_equals_literal():
    x, idx, ec = _edge_case(c=16, c_out=24, n=40, k=7, seed=3)
    lit = ec(x, idx)
    bn = ec.conv[1]
    fac = R.edgeconv_factorised(x, idx, ec.conv[0].weight, bn.weight, bn.bias, bn.running_mean,
                                bn.running_var, 0.2, bn.eps)
    assert (bn.weight < 0).any()
    rel = (fac - lit).norm() / lit.norm()
    assert rel < 1e-5, rel
    ec.factorised = True
    assert torch.allclose(ec(x, idx), lit, atol=1e-5)
    # using max everywhere (ignoring the sign of s) is wrong: the test has teeth
    s = bn.weight / torch.sqrt(bn.running_var + bn.eps)
    bad = R.edgeconv_factorised(x, idx, ec.conv[0].weight, bn.weight.abs(), bn.bias,
                                bn.running_mean, bn.running_var, 0.2, bn.eps)
    assert not torch.allclose(bad * torch.sign(s)[None, :, None], lit, atol=1e-3)


# --------------------------------------------------------------------------------------
# kNN
# --------------------------------------------------------------------------------------


def test_pc_normalize():
    p = np.random.default_rng(1).normal(size=(50, 3)) * 30 + 7
    q = R.pc_normalize(p)
    assert np.allclose(q.mean(0), 0, atol=1e-12)
    assert np.isclose(np.linalg.norm(q, axis=1).max(), 1.0)
    assert np.allclose(q * np.linalg.norm(p - p.mean(0), axis=1).max() + p.mean(0), p)


def test_knn_includes_self_and_matches_float64_bruteforce():
    xyz = make_keypoints(5, 600)["xyz"][:512]
    normed = R.pc_normalize(xyz)
    idx = R.knn_graph(normed, 20)
    assert idx.dtype == torch.int64 and tuple(idx.shape) == (512, 20)
    d = ((normed[:, None, :] - normed[None, :, :]) ** 2).sum(-1)
    for i in range(512):
        row = idx[i].tolist()
        assert row[0] == i  # self is the top-1 (distance 0), topk sorted descending
        assert len(set(row)) == 20
        assert set(row) == set(np.argsort(d[i], kind="stable")[:20].tolist())
        # topk order: non-increasing -d^2
        assert np.all(np.diff(d[i, row]) >= -1e-6)


# --------------------------------------------------------------------------------------
# patch gather
# --------------------------------------------------------------------------------------


def test_gather_patches_order_hand_built():
    c, hp = 2, 9  # grid H = 8, P is 9x9
    p = torch.zeros(1, c, hp, hp)
    for ch in range(c):
        for yy in range(hp):
            for xx in range(hp):
                p[0, ch, yy, xx] = 1000 * ch + 10 * yy + xx
    x_id = torch.tensor([[1, 0, 3]])
    y_id = torch.tensor([[2, 3, 0]])
    out = R.gather_patches(p, x_id, y_id)
    assert tuple(out.shape) == (1, 3, 4 * c)
    for n in range(3):
        x, y = int(x_id[0, n]), int(y_id[0, n])
        expect = []
        for yy, xx in ((2 * y, 2 * x), (2 * y + 2, 2 * x), (2 * y, 2 * x + 2), (2 * y + 2, 2 * x + 2)):
            expect += [1000 * ch + 10 * yy + xx for ch in range(c)]  # TL, BL, TR, BR
        assert out[0, n].tolist() == expect


@torch.no_grad()
def test_patch_generator_window_and_roi_multiply():
    """The 2x2 conv (padding 1, bias) samples cover the 4x4 window rows 2y-1..2y+2, and the
    patch is multiplied by the initial roi bit before pre_graph_module."""
    model = R.build_model("resnet34", [make_keypoints(2, 128)["xyz"]], **SMALL)
    blk = model.refine_net[0]
    conv = blk.local_feat_ext_block.patch_generator
    h = 8
    fmap = torch.zeros(1, conv.in_channels, h, h)
    fmap[0, :, 3, 5] = 1.0  # pixel (row 3, col 5)
    p = conv(fmap)
    assert tuple(p.shape[-2:]) == (h + 1, h + 1)
    # P[Y, X] covers input rows Y-1..Y, cols X-1..X: the pixel hits P[3..4, 5..6]
    wsum = conv.weight.sum(dim=1)  # [C, 2, 2]
    assert torch.allclose(p[0, :, 4, 6], wsum[:, 0, 0] + conv.bias, atol=1e-6)
    assert torch.allclose(p[0, :, 3, 5], wsum[:, 1, 1] + conv.bias, atol=1e-6)
    assert torch.allclose(p[0, :, 0, 0], conv.bias, atol=1e-6)  # border: bias only
    # cell (x=2, y=1): window rows 1..4, cols 3..6; pixel (3,5) is in the BR quadrant
    n = model.cfg.n_keypoints
    x_id = torch.full((1, n), 2)
    y_id = torch.full((1, n), 1)
    got = R.gather_patches(p, x_id, y_id)[0, 0]
    cq = conv.out_channels
    assert torch.allclose(got[:cq], conv.bias)  # TL: P[2,4], no pixel
    assert torch.allclose(got[3 * cq:], p[0, :, 4, 6])  # BR
    # roi multiply: record what enters pre_graph_module
    seen = {}
    def grab(mod, inp):
        seen["x"] = inp[0]

    hook = blk.pre_graph_module.register_forward_pre_hook(grab)
    roi = torch.zeros(1, n)
    roi[0, ::2] = 1.0
    g = torch.randn(1, n, model.cfg.init_dim)
    blk(fmap, x_id, y_id, roi, g, model.knn_idx[0])
    hook.remove()
    inp = seen["x"][0]
    assert torch.equal(inp[1::2, : 4 * cq], torch.zeros_like(inp[1::2, : 4 * cq]))
    assert torch.allclose(inp[0, : 4 * cq], got)
    assert torch.equal(inp[:, 4 * cq:], g[0])  # concat order [patch, graph]


# --------------------------------------------------------------------------------------
# whole-network data flow on a small config
# --------------------------------------------------------------------------------------


def _ids_from_bits(logits):
    ids = torch.zeros(logits.shape[1], dtype=torch.int64)
    for t in range(logits.shape[0]):
        ids = 2 * ids + (logits[t] > 0).to(torch.int64)
    return ids


@pytest.fixture(scope="module")
def small_model():
    return make_random_model("hrnet_w18", 4, [make_keypoints(9, 256)["xyz"]], **SMALL)


@torch.no_grad()
def test_small_model_data_flow(small_model, monkeypatch):
    m = small_model
    cfg = m.cfg
    rec = {}
    def post(key):
        def hook(mod, inp, out):
            rec[key] = out
        return hook

    def pre(key):
        def hook(mod, inp):
            rec[key] = inp[0]
        return hook

    hooks = [
        m.init_net.conv1x1.register_forward_hook(post("emb")),
        m.init_net.pre_query_block[0].register_forward_pre_hook(pre("g0")),
        m.init_net.mlp.register_forward_hook(post("init")),
        m.up_net[-1].register_forward_hook(post("up_last")),
    ]
    calls = []
    real = R.gather_patches

    def spy(p, x_id, y_id):
        calls.append((p.shape[-1] - 1, x_id.clone(), y_id.clone()))
        return real(p, x_id, y_id)

    monkeypatch.setattr(R, "gather_patches", spy)
    x = torch.randn(1, 3, cfg.input_size, cfg.input_size, generator=torch.Generator().manual_seed(0))
    out = m(x)
    for h in hooks:
        h.remove()
    n, bits, ib = cfg.n_keypoints, cfg.code_bits, cfg.init_bits
    grid = 2 ** bits
    assert tuple(out["roi_logits"].shape) == (n,)
    assert tuple(out["x_logits"].shape) == (bits, n) == tuple(out["y_logits"].shape)
    assert tuple(out["seg_logits"].shape) == (2, grid, grid)
    assert out["x_id"].dtype == torch.int64 and tuple(out["x_id"].shape) == (n,)
    # init embedding: channel i's map flattened row-major is keypoint i's feature
    assert torch.equal(rec["g0"][0].t(), rec["emb"][0].reshape(n, -1))
    # init head split [roi, x MSB..LSB, y MSB..LSB]
    init = rec["init"][0]
    assert torch.equal(out["roi_logits"], init[:, 0])
    assert torch.equal(out["x_logits"][:ib], init[:, 1:1 + ib].t())
    assert torch.equal(out["y_logits"][:ib], init[:, 1 + ib:1 + 2 * ib].t())
    # ids are the MSB-first bit codes of the logits
    assert torch.equal(out["x_id"], _ids_from_bits(out["x_logits"]))
    assert torch.equal(out["y_id"], _ids_from_bits(out["y_logits"]))
    assert 0 <= int(out["x_id"].min()) and int(out["x_id"].max()) < grid
    # stage s gathers at the ids known before it, on a grid feat*2^(s+1)
    assert len(calls) == cfg.stages
    for s, (h, xs, ys) in enumerate(calls):
        assert h == cfg.feat_size * 2 ** (s + 1)
        shift = cfg.stages - s
        assert torch.equal(xs[0], out["x_id"] >> shift)
        assert torch.equal(ys[0], out["y_id"] >> shift)
    # seg head is the 1x1 conv on the last decoder output
    assert torch.allclose(out["seg_logits"], m.seg_block(rec["up_last"])[0])
    # factorised EdgeConv gives the same network outputs
    m.set_factorised_edgeconv(True)
    try:
        out2 = m(x)
    finally:
        m.set_factorised_edgeconv(False)
    for k in ("roi_logits", "x_logits", "y_logits", "seg_logits"):
        assert torch.allclose(out[k], out2[k], atol=1e-4)


def test_decoder_layer_semantics(small_model):
    up0 = small_model.up_net[0][0]
    assert isinstance(up0, nn.ConvTranspose2d)
    assert (up0.kernel_size, up0.stride, up0.padding, up0.output_padding) == ((3, 3), (2, 2), (1, 1), (1, 1))
    for s in range(1, small_model.cfg.stages):
        up = small_model.up_net[s][0]
        assert isinstance(up, nn.UpsamplingBilinear2d)  # align_corners=True
        x = torch.arange(4.0).reshape(1, 1, 2, 2)
        assert torch.allclose(up(x)[0, 0, 0], torch.tensor([0.0, 1 / 3, 2 / 3, 1.0]))
    fuse = small_model.init_net.img_backbone.stage2[0].fuse_layers[0][1]
    assert isinstance(fuse[2], nn.Upsample) and fuse[2].mode == "nearest"
    # ConvTranspose layout out[o, 2iy-1+ky, 2ix-1+kx] += in[i,iy,ix] * W[i,o,ky,kx]
    with torch.no_grad():
        inp = torch.zeros(1, up0.in_channels, 4, 4)
        inp[0, 3, 1, 2] = 1.0
        o = up0(inp)
        assert tuple(o.shape[-2:]) == (8, 8)
        for ky in range(3):
            for kx in range(3):
                assert torch.allclose(o[0, :, 2 * 1 - 1 + ky, 2 * 2 - 1 + kx], up0.weight[3, :, ky, kx])


@torch.no_grad()
def test_multi_object_graphs():
    k1, k2 = make_keypoints(11, 200)["xyz"], make_keypoints(12, 200)["xyz"]
    m = make_random_model("resnet34", 5, [k1, k2], **SMALL)
    assert tuple(m.knn_idx.shape) == (2, 64, 8)
    assert not torch.equal(m.knn_idx[0], m.knn_idx[1])
    single = R.PoseNetGNNskip(m.cfg, [k2])
    single.load_state_dict(m.state_dict(), strict=True)
    single.eval()
    x = torch.randn(1, 3, 128, 128, generator=torch.Generator().manual_seed(2))
    a, b = m(x, obj_index=1), single(x)
    for k in R.OUTPUT_NAMES:
        assert torch.equal(a[k], b[k])
    assert not torch.equal(m(x, obj_index=0)["x_logits"], a["x_logits"])
    with pytest.raises(IndexError):
        m(x, obj_index=2)


# --------------------------------------------------------------------------------------
# make-checkpoint / make-keypoints / golden / compare
# --------------------------------------------------------------------------------------


def _ns(adder, argv):
    return adder(argparse.ArgumentParser()).parse_args(argv)


@pytest.fixture(scope="module")
def fps_pkl(tmp_path_factory):
    p = tmp_path_factory.mktemp("kp") / "obj_000001.pkl"
    assert run_make_keypoints(_ns(add_make_keypoints_args, ["--seed", "3", "--n", "1024", "--out", str(p)])) == 0
    return p


def test_make_keypoints_format(fps_pkl):
    d = load_fps_pkl(fps_pkl)
    assert d["npoint"] == 1024 and d["xyz"].shape == (1024, 3) and d["xyz"].dtype == np.float64
    assert d["id"].dtype == np.int64 and len(set(d["id"].tolist())) == 1024
    ext = d["xyz"].max(0) - d["xyz"].min(0)
    assert np.all(ext > 40) and np.all(ext < 160)  # LINEMOD-object sized, mm
    # FPS: each new point is the farthest from those before it, so the min distance to
    # earlier points does not increase
    # (the bounding-box centre of the cloud seeds the sampling as a virtual first point)
    xyz = d["xyz"][:200]
    centre = np.zeros((1, 3))  # the cloud is centred on its bounding box
    mind = [np.min(np.linalg.norm(np.vstack([centre, xyz[:i]]) - xyz[i], axis=1)) for i in range(200)]
    assert np.all(np.diff(mind) <= 1e-9)
    again = make_keypoints(3, 1024)
    assert np.array_equal(again["xyz"], d["xyz"])


@pytest.mark.parametrize("backbone", ["hrnet_w18", "resnet34"])
@torch.no_grad()
def test_make_checkpoint_load_strict_forward(backbone, fps_pkl, tmp_path):
    ck = tmp_path / "ck"
    assert run_make_checkpoint(_ns(add_make_checkpoint_args, [
        "--backbone", backbone, "--seed", "7", "--out", str(ck), "--keypoints", str(fps_pkl)])) == 0
    assert zipfile.is_zipfile(ck)
    obj = load_checkpoint(ck)
    assert set(obj) == {"model_state_dict", "optimizer_state_dict", "iteration_step", "best_score"}
    assert obj["optimizer_state_dict"] == {}
    assert type(obj["iteration_step"]) is int
    assert type(obj["best_score"]) is np.float64
    sd = obj["model_state_dict"]
    gam = torch.cat([v for k, v in sd.items() if k.endswith("conv.1.weight")])
    assert (gam < 0).any() and (gam > 0).any()  # EdgeConv BN gammas of both signs
    rv = torch.cat([v for k, v in sd.items() if k.endswith("running_var")])
    rm = torch.cat([v for k, v in sd.items() if k.endswith("running_mean")])
    assert float(rv.min()) > 0.3 and float(rv.max()) < 3.0 and float(rv.std()) > 0.1
    assert float(rm.abs().mean()) > 0.05
    assert all(int(v) > 0 for k, v in sd.items() if k.endswith("num_batches_tracked"))
    model = R.PoseNetGNNskip(R.config_from_state_dict(sd), [load_fps_pkl(fps_pkl)["xyz"]])
    model.load_state_dict(sd, strict=True)
    model.eval().set_factorised_edgeconv(True)  # exact; keeps the test quick
    x = random_roi_tensor(1, 256, model.cfg.mean, model.cfg.std).unsqueeze(0)
    out = model(x)
    for k in ("roi_logits", "x_logits", "y_logits", "seg_logits"):
        v = out[k]
        assert torch.isfinite(v).all()
        assert 0.1 < float(v.std()) < 10.0 and float(v.abs().max()) < 50.0, (k, v.std(), v.abs().max())
        assert 0.1 < float((v > 0).float().mean()) < 0.9
    assert torch.equal(out["x_id"], _ids_from_bits(out["x_logits"]))
    assert torch.equal(out["y_id"], _ids_from_bits(out["y_logits"]))
    assert out["x_id"].unique().numel() > 16 and out["y_id"].unique().numel() > 16


def test_make_checkpoint_deterministic(tmp_path):
    kp = make_keypoints(1, 128)["xyz"]
    a = make_checkpoint("resnet34", 11, tmp_path / "a", [kp], **SMALL).state_dict()
    b = make_checkpoint("resnet34", 11, tmp_path / "b", [kp], **SMALL).state_dict()
    c = make_checkpoint("resnet34", 12, tmp_path / "c", [kp], **SMALL).state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert not torch.equal(a["init_net.conv1x1.weight"], c["init_net.conv1x1.weight"])


def test_golden_index_and_compare(tmp_path, fps_pkl, capsys):
    ck = tmp_path / "ck"
    make_checkpoint("hrnet_w18", 2, ck, [load_fps_pkl(fps_pkl)["xyz"]], **SMALL)
    g1, g2 = tmp_path / "g1", tmp_path / "g2"
    base = ["--checkpoint", str(ck), "--keypoints", str(fps_pkl), "--seed", "5", "--graph-k", "8"]
    assert run_golden(_ns(add_golden_args, base + ["--out", str(g1)])) == 0
    assert run_golden(_ns(add_golden_args, base + ["--out", str(g2), "--factorised"])) == 0
    index = json.loads((g1 / "index.json").read_text())
    n, bits, grid = 64, 5, 32
    expect = {
        "input": ("float32", [3, 128, 128]),
        "roi_logits": ("float32", [n]),
        "x_logits": ("float32", [bits, n]),
        "y_logits": ("float32", [bits, n]),
        "seg_logits": ("float32", [2, grid, grid]),
        "x_id": ("int32", [n]),
        "y_id": ("int32", [n]),
    }
    assert set(index["outputs"]) == set(expect)
    for name, (dt, shape) in expect.items():
        ent = index["outputs"][name]
        assert (ent["dtype"], ent["shape"]) == (dt, shape)
        raw = (g1 / ent["file"]).read_bytes()
        assert len(raw) == 4 * int(np.prod(shape))
    arr = read_golden(g1)
    xin = arr["input"]
    assert -2.2 < xin.min() < 0 < xin.max() < 2.7  # ImageNet-normalised uint8 values
    # ids stored as int32 are the bit codes of the stored logits
    assert np.array_equal(arr["x_id"], _ids_from_bits(torch.from_numpy(arr["x_logits"].copy())).numpy())
    # literal vs factorised EdgeConv agree within the compare tolerance
    assert run_compare(_ns(add_compare_args, [str(g1), str(g2)])) == 0
    assert "PASS" in capsys.readouterr().out

    # a perturbed logit fails
    g3 = tmp_path / "g3"
    shutil.copytree(g1, g3)
    bad = {k: v.copy() for k, v in arr.items()}
    bad["seg_logits"] = bad["seg_logits"] * 1.01
    write_golden(g3, bad)
    assert run_compare(_ns(add_compare_args, [str(g1), str(g3)])) == 1

    # an id flipped on a decisive bit fails; a flip on a near-tie bit is tolerated (with
    # N = 512 one mismatch is 99.8 % agreement; with N = 64 it would be below 99.5 %)
    t = 2  # the row of bit t is the (bits-1-t)-th binary digit
    rng = np.random.default_rng(0)
    ref = {k: v.copy() for k, v in arr.items()}
    for name in ("x_logits", "y_logits"):
        ref[name] = rng.normal(size=(bits, 512)).astype(np.float32)
    ref["roi_logits"] = rng.normal(size=512).astype(np.float32)
    ref["x_logits"][t, 0] = 5e-4  # near tie at keypoint 0
    ref["x_logits"][t, 1] = 2.0  # decisive at keypoint 1
    for name in ("x", "y"):
        ref[f"{name}_id"] = _ids_from_bits(torch.from_numpy(ref[f"{name}_logits"])).numpy().astype(np.int32)
    ga, gb = tmp_path / "ga", tmp_path / "gb"
    write_golden(ga, ref)
    flip0 = {k: v.copy() for k, v in ref.items()}
    flip0["x_id"][0] ^= 1 << (bits - 1 - t)
    write_golden(gb, flip0)
    ok, lines = compare_golden(ga, gb)
    assert ok, lines
    flip1 = {k: v.copy() for k, v in ref.items()}
    flip1["x_id"][1] ^= 1 << (bits - 1 - t)
    write_golden(gb, flip1)
    ok, lines = compare_golden(ga, gb)
    assert not ok and any("decisive=1" in ln for ln in lines)
    # two mismatches out of 64 keypoints: below 99.5 % agreement even if near-ties
    few = {k: v[..., :64].copy() if k.endswith(("_id", "_logits")) and k != "seg_logits" else v
           for k, v in ref.items()}
    few["x_logits"][t, 2] = -1e-4
    few["x_id"] = _ids_from_bits(torch.from_numpy(few["x_logits"])).numpy().astype(np.int32)
    write_golden(ga, few)
    flip2 = {k: v.copy() for k, v in few.items()}
    flip2["x_id"][[0, 2]] ^= 1 << (bits - 1 - t)
    write_golden(gb, flip2)
    ok, lines = compare_golden(ga, gb)
    assert not ok and any("decisive=0" in ln and "FAIL" in ln for ln in lines)


def _numpy1_style_checkpoint(path, obj):
    """torch.save, but naming numpy.float64's reconstructor as numpy 1.x writers do."""
    scalar = np.float64(1.0).__reduce__()[0]

    class Pickler(pickle._Pickler):
        def save_global(self, o, name=None):
            if o is scalar:
                self.write(pickle.GLOBAL + b"numpy.core.multiarray\nscalar\n")
                self.memoize(o)
                return
            return super().save_global(o, name)

    torch.save(obj, path, pickle_module=types.SimpleNamespace(Pickler=Pickler, __name__="np1pickle"))


def test_load_checkpoint_allowlist(tmp_path):
    sd = {"w": torch.arange(3.0)}
    # numpy 1.x global names (how the official files were written) load too
    p = tmp_path / "np1"
    _numpy1_style_checkpoint(p, {"model_state_dict": sd, "optimizer_state_dict": {},
                                 "iteration_step": 5, "best_score": np.float64(0.25)})
    with zipfile.ZipFile(p) as z:
        data = z.read([n for n in z.namelist() if n.endswith("data.pkl")][0])
    assert b"numpy.core.multiarray\nscalar" in data
    obj = load_checkpoint(p)
    assert obj["best_score"] == 0.25 and type(obj["best_score"]) is np.float64
    assert torch.equal(obj["model_state_dict"]["w"], sd["w"])
    # anything outside the allow-list is refused and never runs
    marker = tmp_path / "pwned"

    class Evil:
        def __reduce__(self):
            return (os.system, (f"touch {marker}",))

    q = tmp_path / "evil"
    torch.save({"model_state_dict": sd, "best_score": Evil()}, q)
    with pytest.raises(pickle.UnpicklingError):
        load_checkpoint(q)
    assert not marker.exists()
