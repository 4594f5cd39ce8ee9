"""`convert`: listing-shaped official checkpoints of both backbones -> .ckpw, end to end."""
import hashlib
import io
import os
import pickle
import re
import zipfile

import numpy as np
import pytest
import torch

from checkerpose_weights import __main__ as cli
from listings import read_listing
from checkerpose_weights.convert.converter import ConvertError, convert, infer_config, pc_normalize
from checkerpose_weights.convert.fold_bn import fold_conv, fold_conv_transpose, fold_edgeconv
from checkerpose_weights.convert.fps import farthest_point_sampling
from checkerpose_weights.convert.visibility import mesh_self_occlusion
from checkerpose_weights.format import schema
from checkerpose_weights.format.reader import read_file

torch.set_num_threads(1)
def listing(backbone):
    """[(key, shape, dtype)] of the official state-dict listing (tests/data)."""
    return read_listing(backbone)[0]


def random_state_dict(spec, seed):
    g = torch.Generator().manual_seed(seed)
    sd = {}
    for k, shape, dt in spec:
        if dt == "int64":
            sd[k] = torch.tensor(1234, dtype=torch.int64)
        elif k.endswith("running_var"):
            sd[k] = torch.rand(shape, generator=g) + 0.5
        elif k.endswith(".weight") and len(shape) == 1:  # BN gamma, some negative
            sd[k] = (torch.rand(shape, generator=g) * 3 - 1.5)
        else:
            sd[k] = torch.randn(shape, generator=g) * 0.05
    return sd


def save_official(sd, path, bare=False):
    obj = sd if bare else {"model_state_dict": sd,
                           "optimizer_state_dict": {"state": {}, "param_groups": [{"lr": 1e-4, "betas": (0.9, 0.999),
                                                                                    "eps": 1e-8, "params": [0, 1]}]},
                           "iteration_step": 380000, "best_score": np.float64(0.6125)}
    torch.save(obj, str(path))


def write_fps_pkl(path, seed, n=4096):
    rng = np.random.default_rng(seed)
    xyz = rng.uniform(-80, 80, (n, 3)) * np.array([1.0, 0.6, 0.3])
    with open(path, "wb") as f:
        pickle.dump({"npoint": n, "id": [np.int64(i) for i in range(n)], "xyz": xyz}, f)
    return xyz


@pytest.fixture(scope="module")
def hrnet(tmp_path_factory):
    d = tmp_path_factory.mktemp("hr")
    sd = random_state_dict(listing("hrnet_w18"), 1)
    save_official(sd, d / "ckpt")
    xyz1 = write_fps_pkl(d / "obj_000001.pkl", 11)
    xyz2 = write_fps_pkl(d / "obj_000002.pkl", 12)
    return d, sd, xyz1, xyz2


def test_hrnet_end_to_end(hrnet):
    d, sd, xyz1, _ = hrnet
    out = d / "m.ckpw"
    assert cli.main(["convert", "--checkpoint", str(d / "ckpt"), "--keypoints", str(d / "obj_000001.pkl"),
                     "--diameter-mm", "102.5", "--out", str(out)]) == 0
    f = read_file(str(out))
    cfg = f.config
    assert (cfg["backbone"], cfg["n_keypoints"], cfg["graph_k"], cfg["init_bits"], cfg["code_bits"]) == (1, 512, 20, 3, 6)
    assert (cfg["num_filters"], cfg["init_gnn_layers"], cfg["refine_gnn_layers"], cfg["query_dims"]) == (256, 2, 3, [256, 256, 64])
    assert cfg["input_size"] == 256 and cfg["n_objects"] == 1 and cfg["obj_ids"] == [1]
    assert cfg["diameter_mm"] == [102.5] and cfg["channel_order"] == 1
    assert cfg["source_sha256"] == hashlib.sha256((d / "ckpt").read_bytes()).hexdigest()
    assert cfg["torch_version"] == torch.__version__ and cfg["converter_version"] == "checkerpose-weights 0.1.0"
    assert len(f.tensors) == 723
    assert f.names() == [n for n, _, _ in schema.expected_tensors(cfg)]

    def bn(p):
        return [sd["%s.%s" % (p, s)].numpy() for s in ("weight", "bias", "running_mean", "running_var")]

    w, b = fold_conv(sd["init_net.img_backbone.conv1.weight"].numpy(), *bn("init_net.img_backbone.bn1"))
    np.testing.assert_array_equal(f.array("backbone.conv1.weight"), w)
    np.testing.assert_array_equal(f.array("backbone.conv1.bias"), b)
    key = "init_net.img_backbone.stage4.2.fuse_layers.3.0.2"
    w, b = fold_conv(sd[key + ".0.weight"].numpy(), *bn(key + ".1"))
    np.testing.assert_array_equal(f.array("backbone.stage4.2.fuse_layers.3.0.2.0.bias"), b)
    w, b = fold_conv_transpose(sd["up_net.0.0.weight"].numpy(), *bn("up_net.0.1"))
    np.testing.assert_array_equal(f.array("up_net.0.0.weight"), w)
    np.testing.assert_array_equal(f.array("up_net.0.0.bias"), b)
    w, b = fold_edgeconv(sd["refine_net.2.pre_query_block.1.conv.0.weight"].numpy(),
                         *bn("refine_net.2.pre_query_block.1.conv.1"))
    np.testing.assert_array_equal(f.array("refine_net.2.pre_query_block.1.conv.0.weight"), w)
    np.testing.assert_array_equal(f.array("init_net.mlp.weight"), sd["init_net.mlp.weight"].numpy())

    mm, nrm, knn = f.array("keypoints.mm"), f.array("keypoints.normalized"), f.array("keypoints.knn")
    np.testing.assert_array_equal(mm[0], xyz1[:512].astype(np.float32))
    np.testing.assert_array_equal(nrm[0], pc_normalize(xyz1[:512]).astype(np.float32))
    assert abs(np.linalg.norm(nrm[0].astype(np.float64), axis=1).max() - 1) < 1e-6
    # the graph: exact float64 neighbour sets agree with the stored float32 topk sets
    p = nrm[0].astype(np.float64)
    d2 = ((p[:, None, :] - p[None, :, :]) ** 2).sum(-1)
    exact = np.argsort(d2, axis=1, kind="stable")[:, :20]
    same = [set(a) == set(b) for a, b in zip(exact, knn[0])]
    assert sum(same) >= 510
    assert (knn[0] == np.arange(512)[:, None]).any(axis=1).all()


def test_lm_two_objects_and_determinism(hrnet):
    d, _, xyz1, xyz2 = hrnet
    kp = [str(d / "obj_000001.pkl"), str(d / "obj_000002.pkl")]
    cfg, n = convert(str(d / "ckpt"), str(d / "lm.ckpw"), keypoints=kp)
    assert n == 723 and cfg["n_objects"] == 2 and cfg["obj_ids"] == [1, 2]
    f = read_file(str(d / "lm.ckpw"))
    assert f.info("keypoints.knn").shape == (2, 512, 20)
    np.testing.assert_array_equal(f.array("keypoints.mm")[1], xyz2[:512].astype(np.float32))
    assert not np.array_equal(f.array("keypoints.knn")[0], f.array("keypoints.knn")[1])
    convert(str(d / "ckpt"), str(d / "lm5.ckpw"), keypoints=kp, obj_ids=[5, 9], diameters=[10.0, 20.0], graph_k=16)
    g = read_file(str(d / "lm5.ckpw"))
    assert g.config["obj_ids"] == [5, 9] and g.config["diameter_mm"] == [10.0, 20.0] and g.config["graph_k"] == 16
    convert(str(d / "ckpt"), str(d / "lm5b.ckpw"), keypoints=kp, obj_ids=[5, 9], diameters=[10.0, 20.0], graph_k=16)
    assert (d / "lm5.ckpw").read_bytes() == (d / "lm5b.ckpw").read_bytes()
    with pytest.raises(ConvertError, match="obj-id"):
        convert(str(d / "ckpt"), str(d / "x.ckpw"), keypoints=kp, obj_ids=[5])


def test_convert_dtype_f16(hrnet, tmp_path, capsys):
    """`--dtype f16`: the f32 file's weights rounded to nearest even, keypoints kept F32, half
    the size; a weight beyond the F16 range is refused naming it (nothing written)."""
    d = hrnet[0]
    kp = str(d / "obj_000001.pkl")
    convert(str(d / "ckpt"), str(tmp_path / "f32.ckpw"), keypoints=[kp])
    assert cli.main(["convert", "--checkpoint", str(d / "ckpt"), "--keypoints", kp, "--dtype", "f16",
                     "--out", str(tmp_path / "f16.ckpw")]) == 0
    f, h = read_file(str(tmp_path / "f32.ckpw")), read_file(str(tmp_path / "f16.ckpw"))
    assert h.config == f.config and h.names() == f.names()
    for t in f.tensors:
        a, b = f.array(t.name), h.array(t.name)
        want = a if t.name.startswith("keypoints.") else a.astype(np.float16)
        assert b.dtype == want.dtype and b.tobytes() == want.tobytes(), t.name
    assert os.path.getsize(tmp_path / "f16.ckpw") < 0.51 * os.path.getsize(tmp_path / "f32.ckpw")
    big = random_state_dict(listing("hrnet_w18"), 2)
    big["up_net.0.3.weight"][0, 0, 1, 1] = 7.0e4  # no BN gamma reaches it: stays 7e4 after folding
    big["up_net.0.4.weight"][:] = 1.0
    big["up_net.0.4.running_var"][:] = 1.0 - 1e-5
    big["up_net.0.4.running_mean"][:] = 0.0
    save_official(big, tmp_path / "big.pth")
    assert cli.main(["convert", "--checkpoint", str(tmp_path / "big.pth"), "--keypoints", kp, "--dtype", "f16",
                     "--out", str(tmp_path / "big.ckpw")]) == 1
    err = capsys.readouterr().err
    assert re.search(r"--dtype f16: tensor 'up_net.0.3.weight': element 4 = 699\d\d.* does not fit in F16|"
                     r"element 4 = 70000\.\d* does not fit in F16", err), err
    assert not (tmp_path / "big.ckpw").exists()


def _write_ply(path, pts):
    hdr = ("ply\nformat binary_little_endian 1.0\nelement vertex %d\nproperty float x\nproperty float y\n"
           "property float z\nproperty uchar red\nelement face 0\nproperty list uchar int vertex_indices\n"
           "end_header\n" % len(pts)).encode()
    rec = np.zeros(len(pts), dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("r", "u1")])
    rec["x"], rec["y"], rec["z"] = pts[:, 0], pts[:, 1], pts[:, 2]
    path.write_bytes(hdr + rec.tobytes())


def test_resnet34_bare_state_dict_from_ply(tmp_path):
    sd = random_state_dict(listing("resnet34"), 2)
    save_official(sd, tmp_path / "bare.pth", bare=True)
    pts = np.random.default_rng(3).normal(0, 30, (900, 3)).astype(np.float32)
    _write_ply(tmp_path / "obj.ply", pts)
    cfg, n = convert(str(tmp_path / "bare.pth"), str(tmp_path / "r.ckpw"), model_ply=[str(tmp_path / "obj.ply")],
                     self_occlusion=False)
    assert n == 153 and cfg["backbone"] == 2
    f = read_file(str(tmp_path / "r.ckpw"))
    assert f.config["self_occlusion"] == [[0.0, 0.0, 0.0]]  # skipped: "not computed"
    assert f.info("init_net.conv1x1.weight").shape == (512, 512, 1, 1)
    assert f.info("up_net.2.1.weight").shape == (256, 384, 3, 3)
    _, sel = farthest_point_sampling(pts.astype(np.float64), 512)
    np.testing.assert_array_equal(f.array("keypoints.mm")[0], sel.astype(np.float32))


def _shell_with_core(n_core, seed):
    """A dense sphere shell (r 40 mm, 642 points) around n_core points within 10 mm of its
    centre: the core is hidden from every viewpoint, the shell seen from about half of them."""
    from checkerpose_weights.convert.visibility import icosphere
    core = np.random.default_rng(seed).uniform(-1, 1, (4 * n_core, 3))
    core = core[np.linalg.norm(core, axis=1) < 1][:n_core] * 10
    return np.concatenate([icosphere(3) * 40, core]).astype(np.float32)


def test_self_occlusion_from_visibility_ply(hrnet, tmp_path, capsys):
    d = hrnet[0]
    _write_ply(tmp_path / "a.ply", _shell_with_core(700, 1))
    _write_ply(tmp_path / "b.ply", _shell_with_core(20, 2))
    out = tmp_path / "v.ckpw"
    args = ["convert", "--checkpoint", str(d / "ckpt"), "--keypoints", str(d / "obj_000001.pkl"),
            str(d / "obj_000002.pkl"), "--visibility-ply", str(tmp_path / "a.ply"), str(tmp_path / "b.ply"),
            "--visibility-viewpoints", "12", "--obj-id", "4", "9", "--out", str(out)]
    assert cli.main(args) == 0
    text = capsys.readouterr().out
    occl = read_file(str(out)).config["self_occlusion"]
    for row, ply, n_core in zip(occl, ("a.ply", "b.ply"), (700, 20)):
        assert row == [float(np.float32(x)) for x in mesh_self_occlusion(str(tmp_path / ply), 12)]
        # below 0.2 and 0.3: exactly the hidden core (no shell point has V < 1/3 here)
        assert row[0] == row[1] == float(np.float32(n_core / (642 + n_core))) <= row[2]
    assert "obj 4: self-occlusion r_so(0.2/0.3/0.4) = 0.5216/0.5216/" in text and text.count("(severe") == 1
    assert cli.main(args + ["--no-self-occlusion"]) == 0
    assert read_file(str(out)).config["self_occlusion"] == [[0.0] * 3, [0.0] * 3]
    with pytest.raises(ConvertError, match="1 --visibility-ply meshes for 2 keypoint sets"):
        convert(str(d / "ckpt"), str(out), keypoints=[str(d / "obj_000001.pkl"), str(d / "obj_000002.pkl")],
                visibility_ply=[str(tmp_path / "a.ply")])
    with pytest.raises(ConvertError, match="goes with --keypoints"):
        convert(str(d / "ckpt"), str(out), model_ply=[str(tmp_path / "a.ply")],
                visibility_ply=[str(tmp_path / "a.ply")])
    with pytest.raises(ConvertError, match="not an icosphere vertex count"):
        convert(str(d / "ckpt"), str(out), keypoints=[str(d / "obj_000001.pkl")],
                visibility_ply=[str(tmp_path / "a.ply")], visibility_viewpoints=100)
    with pytest.raises(ConvertError, match="nope.ply"):
        convert(str(d / "ckpt"), str(out), keypoints=[str(d / "obj_000001.pkl")],
                visibility_ply=[str(tmp_path / "nope.ply")])


def test_infer_config_non_official():
    cfg = schema.default_config("hrnet_w18", n_keypoints=64, init_bits=2, code_bits=4, input_size=128,
                                num_filters=32, query_dims=[32, 16, 8], init_gnn_layers=0, refine_gnn_layers=1)
    shapes = {k: s for k, s, _ in schema.official_state_dict_spec(cfg)}
    got = infer_config(shapes, graph_k=7)
    for k in ("backbone", "n_keypoints", "init_bits", "code_bits", "input_size", "num_filters", "query_dims",
              "init_gnn_layers", "refine_gnn_layers", "local_k"):
        assert got[k] == cfg[k], k
    assert got["graph_k"] == 7
    del shapes["init_net.conv1x1.weight"]
    with pytest.raises(ConvertError, match="conv1x1"):
        infer_config(shapes)
    with pytest.raises(ConvertError, match="backbone"):
        infer_config({"seg_block.weight": (2, 4, 1, 1)})


def test_refuses_nan_and_missing_keys(tmp_path, hrnet, capsys):
    sd = {"init_net.conv1x1.weight": torch.ones(4, 4, 1, 1), "seg_block.bias": torch.tensor([0.0, float("nan")])}
    save_official(sd, tmp_path / "nan.pth")
    with pytest.raises(ConvertError, match="'seg_block.bias' contains NaN"):
        convert(str(tmp_path / "nan.pth"), str(tmp_path / "x.ckpw"), keypoints=[str(hrnet[0] / "obj_000001.pkl")])
    assert cli.main(["convert", "--checkpoint", str(tmp_path / "nan.pth"), "--keypoints",
                     str(hrnet[0] / "obj_000001.pkl"), "--out", str(tmp_path / "x.ckpw")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "NaN" in err
    assert not (tmp_path / "x.ckpw").exists()
    small = random_state_dict(schema.official_state_dict_spec(schema.default_config(
        "hrnet_w18", n_keypoints=8, init_bits=1, code_bits=2, input_size=64, num_filters=4, query_dims=[4, 4, 4])), 4)
    del small["refine_net.0.query_block.mlps.4.bias"]
    save_official(small, tmp_path / "miss.pth")
    with pytest.raises(ConvertError, match="mlps.4.bias"):
        convert(str(tmp_path / "miss.pth"), str(tmp_path / "x.ckpw"), keypoints=[str(hrnet[0] / "obj_000001.pkl")],
                graph_k=4)
    with pytest.raises(SystemExit) as e:
        cli.main(["convert", "--out", "x"])
    assert e.value.code == 2


class _Evil:
    def __init__(self, func, arg):
        self.func, self.arg = func, arg

    def __reduce__(self):
        return (self.func, (self.arg,))


def _torch_zip_with_pickle(payload):
    buf = io.BytesIO()
    torch.save({"model_state_dict": {"a": torch.zeros(1)}}, buf)
    zin = zipfile.ZipFile(io.BytesIO(buf.getvalue()))
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", zipfile.ZIP_STORED) as zo:
        for info in zin.infolist():
            data = zin.read(info.filename)
            zo.writestr(info, payload if info.filename.endswith("data.pkl") else data)
    return out.getvalue()


@pytest.mark.parametrize("func,what", [(os.system, "system"), (eval, "eval")])
def test_refuses_non_allow_listed_globals(tmp_path, hrnet, capsys, func, what):
    marker = tmp_path / "pwned"
    arg = "touch %s" % marker if func is os.system else "open(%r, 'w').close()" % str(marker)
    payload = pickle.dumps({"model_state_dict": _Evil(func, arg)}, protocol=2)
    assert what.encode() in payload
    ck = tmp_path / "evil.ckpt"
    ck.write_bytes(_torch_zip_with_pickle(payload))
    with pytest.raises(ConvertError) as e:
        convert(str(ck), str(tmp_path / "x.ckpw"), keypoints=[str(hrnet[0] / "obj_000001.pkl")])
    msg = str(e.value)
    assert "weights_only" in msg and what in msg and "\n" not in msg
    assert not marker.exists()
    assert cli.main(["convert", "--checkpoint", str(ck), "--keypoints", str(hrnet[0] / "obj_000001.pkl"),
                     "--out", str(tmp_path / "x.ckpw")]) == 1
    assert capsys.readouterr().err.count("\n") == 1
    assert not marker.exists() and not (tmp_path / "x.ckpw").exists()
    # the same payload as an FPS keypoint pickle is refused by the restricted unpickler
    (tmp_path / "evil.pkl").write_bytes(payload)
    with pytest.raises(ConvertError):
        convert(str(hrnet[0] / "ckpt"), str(tmp_path / "x.ckpw"), keypoints=[str(tmp_path / "evil.pkl")])
    assert not marker.exists()


@pytest.mark.parametrize("backbone,width,n_layer3", [("resnet18", 32, 2), ("resnet18", 0, 2), ("resnet34", 16, 6)])
def test_infer_config_resnet_depth_and_width(backbone, width, n_layer3):
    """resnet18 vs resnet34 from the layer3 block count, the base width from conv1 (0 = 64)."""
    cfg = schema.default_config(backbone, backbone_width=width, n_keypoints=64, init_bits=2, code_bits=5,
                                input_size=128, num_filters=64, query_dims=[64, 64, 32])
    shapes = {k: s for k, s, _ in schema.official_state_dict_spec(cfg)}
    w = width or 64
    assert shapes[schema.OFFICIAL_PREFIX + "conv1.weight"] == (w, 3, 7, 7)
    assert shapes["init_net.conv1x1.weight"] == (64, 8 * w, 1, 1)
    assert shapes["up_net.2.1.weight"] == (64, 64 + 2 * w, 3, 3)
    assert sum(k.startswith(schema.OFFICIAL_PREFIX + "layer3.") and k.endswith("conv1.weight") for k in shapes) == n_layer3
    got = infer_config(shapes)
    for k in ("backbone", "backbone_width", "n_keypoints", "init_bits", "code_bits", "input_size", "num_filters"):
        assert got[k] == cfg[k], k
    # a ResNet with 3 blocks in layer3 is neither
    bad = {k: s for k, s in shapes.items() if ".layer3.1." not in k}
    with pytest.raises(ConvertError, match="layer3"):
        infer_config(bad)


def test_small_config_reference_matches_schema_and_converts(tmp_path):
    """The reference network of the named 'small' config has exactly the schema's state_dict and
    the converter infers it back (resnet18, width 32, 128², 64 keypoints, 5 bits)."""
    import torch

    from checkerpose_weights.reference.network import NAMED_CONFIGS, build_model, config_from_state_dict

    base = dict(NAMED_CONFIGS["small"])
    model = build_model(base.pop("backbone"), [np.random.default_rng(0).normal(0, 30, (64, 3))], **base)
    sd = model.state_dict()
    cfg = schema.default_config("resnet18", backbone_width=32, n_keypoints=64, init_bits=2, code_bits=5,
                                input_size=128, num_filters=64, query_dims=[64, 64, 32])
    spec = schema.official_state_dict_spec(cfg)
    assert [(k, tuple(s)) for k, s, _ in spec] == [(k, tuple(v.shape)) for k, v in sd.items()]
    rc = config_from_state_dict(sd)
    assert (rc.backbone, rc.backbone_width, rc.input_size, rc.code_bits, rc.n_keypoints) == ("resnet18", 32, 128, 5, 64)
    torch.save({"model_state_dict": sd, "optimizer_state_dict": {}, "iteration_step": 1, "best_score": 0.0},
               tmp_path / "small.pth")
    pts = np.random.default_rng(3).normal(0, 30, (300, 3)).astype(np.float32)
    _write_ply(tmp_path / "obj.ply", pts)
    ccfg, n = convert(str(tmp_path / "small.pth"), str(tmp_path / "s.ckpw"), model_ply=[str(tmp_path / "obj.ply")],
                      visibility_viewpoints=42)
    assert ccfg["backbone"] == 3 and ccfg["backbone_width"] == 32
    assert n == 121  # 118 weight/bias tensors of the folded layers + 3 keypoint tensors
    f = read_file(str(tmp_path / "s.ckpw"))
    assert f.config["backbone"] == 3 and f.config["backbone_width"] == 32
    # the --model-ply mesh is scored for self-occlusion (here with 42 viewpoints)
    want = mesh_self_occlusion(str(tmp_path / "obj.ply"), 42)
    assert f.config["self_occlusion"] == [[float(np.float32(x)) for x in want]]
    assert 0 < want[0] <= want[1] <= want[2] < 1  # a Gaussian blob hides its inner points
    assert f.info("backbone.layer4.1.conv2.weight").shape == (256, 256, 3, 3)


@pytest.mark.parametrize("backbone", ["resnet18", "hrnet_w18"])
def test_ckpw_unfolds_into_the_reference(tmp_path, backbone):
    """A converted file, un-folded into the PyTorch reference (BN = identity affine map with the
    folded bias), computes what the original checkpoint computes (non-trivial BN statistics)."""
    import torch

    from checkerpose_weights.reference.ckpw_model import load_reference
    from checkerpose_weights.reference.network import NAMED_CONFIGS
    from checkerpose_weights.reference.synthetic import make_random_model

    torch.set_num_threads(1)
    over = {k: v for k, v in NAMED_CONFIGS["small"].items() if k != "backbone"}
    if backbone == "hrnet_w18":
        over.pop("backbone_width")
    kps = np.random.default_rng(4).normal(0, 30, (200, 3))
    model = make_random_model(backbone, 3, [kps], **over)
    torch.save({"model_state_dict": model.state_dict(), "optimizer_state_dict": {}, "iteration_step": 1,
                "best_score": 0.0}, tmp_path / "m.pth")
    from checkerpose_weights.convert.safe_pickle import write_fps_pkl

    write_fps_pkl(tmp_path / "kp.pkl", {"npoint": len(kps), "id": np.arange(len(kps)), "xyz": kps})
    convert(str(tmp_path / "m.pth"), str(tmp_path / "m.ckpw"), keypoints=[str(tmp_path / "kp.pkl")])
    ref, kp_mm, _ = load_reference(str(tmp_path / "m.ckpw"))
    np.testing.assert_allclose(kp_mm, kps[:64], rtol=1e-6, atol=1e-4)
    x = torch.randn(1, 3, 128, 128, generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        a, b = model.eval()(x), ref(x)
    for k in ("roi_logits", "x_logits", "y_logits", "seg_logits"):
        rel = float((a[k] - b[k]).norm() / a[k].norm())
        assert rel <= 1e-5, (k, rel)
    agree = float(((a["x_id"] == b["x_id"]) & (a["y_id"] == b["y_id"])).float().mean())
    assert agree >= 0.98, agree
    # a wrong fold (BN eps ignored) would show: the check above is sensitive to the BN statistics
    assert any(float(m.running_var.sub(1).abs().max()) > 0.05 for m in model.modules()
               if isinstance(m, torch.nn.BatchNorm2d))


# ---- object ids (issue 19): from --obj-id or the file name, slots in ascending id order ---

@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """A tiny resnet18 checkpoint (width 8, 64², 16 keypoints) and FPS pickles of objects 1, 5, 9."""
    d = tmp_path_factory.mktemp("ids")
    cfg = schema.default_config("resnet18", backbone_width=8, n_keypoints=16, init_bits=1, code_bits=2,
                                input_size=64, num_filters=4, query_dims=[4, 4, 4], init_gnn_layers=1,
                                refine_gnn_layers=1)
    save_official(random_state_dict(schema.official_state_dict_spec(cfg), 5), d / "ckpt")
    xyz = {i: write_fps_pkl(d / ("obj_%06d.pkl" % i), 100 + i, n=64) for i in (1, 5, 9)}
    return d, xyz


def _kp(d, *ids):
    return [str(d / ("obj_%06d.pkl" % i)) for i in ids]


def test_obj_ids_from_pkl_names_sorted_with_their_inputs(tiny, tmp_path):
    """Ids from obj_NNNNNN.pkl; slots ascending whatever the argument order, each set's
    keypoints, diameter and visibility mesh kept with it; permuted arguments: the same bytes."""
    d, xyz = tiny
    core = {1: 60, 5: 20, 9: 5}  # hidden points: r_so(0.2) = core / (642 + core), told apart by object
    for i, n_core in core.items():
        _write_ply(tmp_path / ("mesh%d.ply" % i), _shell_with_core(n_core, i))

    def run(out, names, ids, perm, meshes=True):
        folder, pattern = names
        return convert(str(d / "ckpt"), str(out), keypoints=[str(folder / (pattern % i)) for i in perm],
                       obj_ids=list(perm) if ids else None, graph_k=4, diameters=[10.0 * i for i in perm],
                       visibility_ply=[str(tmp_path / ("mesh%d.ply" % i)) for i in perm] if meshes else None,
                       visibility_viewpoints=12)[0]

    for perm in ((1, 5, 9), (9, 1, 5)):
        cfg = run(tmp_path / ("m_%d%d%d.ckpw" % perm), (d, "obj_%06d.pkl"), False, perm)
        assert cfg["obj_ids"] == [1, 5, 9] and cfg["diameter_mm"] == [10.0, 50.0, 90.0]
    assert (tmp_path / "m_159.ckpw").read_bytes() == (tmp_path / "m_915.ckpw").read_bytes()
    f = read_file(str(tmp_path / "m_915.ckpw"))
    assert f.config["obj_ids"] == [1, 5, 9] and f.config["diameter_mm"] == [10.0, 50.0, 90.0]
    for slot, i in enumerate((1, 5, 9)):
        np.testing.assert_array_equal(f.array("keypoints.mm")[slot], xyz[i][:16].astype(np.float32))
        row = f.config["self_occlusion"][slot]
        assert row[0] == row[1] == float(np.float32(core[i] / (642 + core[i]))) <= row[2]
    # without meshes, and with explicit ids on files whose names hold none: the same rule
    for i in (1, 5, 9):
        (tmp_path / ("kp%d.pkl" % i)).write_bytes((d / ("obj_%06d.pkl" % i)).read_bytes())
    outs = set()
    for names, ids, perm in (((d, "obj_%06d.pkl"), False, (5, 9, 1)), ((d, "obj_%06d.pkl"), False, (1, 5, 9)),
                             ((tmp_path, "kp%d.pkl"), True, (9, 5, 1)), ((tmp_path, "kp%d.pkl"), True, (1, 5, 9))):
        assert run(tmp_path / "x.ckpw", names, ids, perm, meshes=False)["obj_ids"] == [1, 5, 9]
        outs.add((tmp_path / "x.ckpw").read_bytes())
    assert len(outs) == 1


def test_obj_ids_from_ply_names(tiny, tmp_path):
    d, _ = tiny
    pts = {i: np.random.default_rng(i).normal(0, 30, (200, 3)).astype(np.float32) for i in (3, 12)}
    for i, p in pts.items():
        _write_ply(tmp_path / ("obj_%06d.ply" % i), p)
    _write_ply(tmp_path / "obj_7.ply", pts[3] + 1)  # no leading zeros: id 7
    plys = [str(tmp_path / n) for n in ("obj_000012.ply", "obj_7.ply", "obj_000003.ply")]
    cfg, _ = convert(str(d / "ckpt"), str(tmp_path / "p.ckpw"), model_ply=plys, graph_k=4, self_occlusion=False)
    assert cfg["obj_ids"] == [3, 7, 12]
    mm = read_file(str(tmp_path / "p.ckpw")).array("keypoints.mm")
    for slot, p in enumerate((pts[3], pts[3] + 1, pts[12])):
        np.testing.assert_array_equal(mm[slot], farthest_point_sampling(p.astype(np.float64), 16)[1].astype(np.float32))


def test_explicit_obj_ids_win_and_the_printed_table(tiny, tmp_path, capsys):
    d, xyz = tiny
    out = tmp_path / "e.ckpw"
    kp = _kp(d, 1, 5)
    assert cli.main(["convert", "--checkpoint", str(d / "ckpt"), "--keypoints", *kp, "--obj-id", "9", "4",
                     "--graph-k", "4", "--out", str(out)]) == 0
    f = read_file(str(out))
    assert f.config["obj_ids"] == [4, 9]
    np.testing.assert_array_equal(f.array("keypoints.mm")[0], xyz[5][:16].astype(np.float32))
    assert capsys.readouterr().out.splitlines() == [
        "%s: resnet18, 16 keypoints x 2 object(s), 71 tensors" % out,
        "  slot 0: obj_id 4 <- %s (--obj-id; the file name says 5)" % kp[1],
        "  slot 1: obj_id 9 <- %s (--obj-id; the file name says 1)" % kp[0],
        "  obj 4: name '', 0 discrete + 0 continuous symmetries, decoding official defaults",
        "  obj 9: name '', 0 discrete + 0 continuous symmetries, decoding official defaults"]
    # from the names, given out of order
    kp = _kp(d, 9, 1, 5)
    assert cli.main(["convert", "--checkpoint", str(d / "ckpt"), "--keypoints", *kp, "--graph-k", "4",
                     "--out", str(out)]) == 0
    assert capsys.readouterr().out.splitlines()[1:4] == [
        "  slot 0: obj_id 1 <- %s (file name)" % kp[1], "  slot 1: obj_id 5 <- %s (file name)" % kp[2],
        "  slot 2: obj_id 9 <- %s (file name)" % kp[0]]
    # a single set: the name's id, an explicit one, or 1 for a name without an id (today's default)
    (tmp_path / "kp.pkl").write_bytes((d / "obj_000005.pkl").read_bytes())
    for keypoints, ids, want, how in ((_kp(d, 5), [], 5, "file name"), (_kp(d, 5), ["2"], 2, "--obj-id; the file name says 5"),
                                      ([str(tmp_path / "kp.pkl")], [], 1, "default: a single object"),
                                      ([str(tmp_path / "kp.pkl")], ["7"], 7, "--obj-id")):
        args = ["convert", "--checkpoint", str(d / "ckpt"), "--keypoints", *keypoints, "--graph-k", "4", "--out", str(out)]
        assert cli.main(args + (["--obj-id", *ids] if ids else [])) == 0
        assert read_file(str(out)).config["obj_ids"] == [want]
        assert capsys.readouterr().out.splitlines()[1:2] == ["  slot 0: obj_id %d <- %s (%s)" % (want, keypoints[0], how)]


def test_missing_obj_id_refused_naming_the_file(tiny, tmp_path, capsys):
    d, _ = tiny
    for name in ("kp.pkl", "myobj_000003.pkl", "obj_000003.pkl.bak", "obj_.pkl", "obj_3.npy"):
        (tmp_path / name).write_bytes((d / "obj_000005.pkl").read_bytes())
    # the ids are checked before the checkpoint is read
    with pytest.raises(ConvertError) as e:
        convert(str(tmp_path / "no.pth"), str(tmp_path / "x.ckpw"), keypoints=_kp(d, 1) + [str(tmp_path / "kp.pkl")])
    assert str(e.value) == ("no object id for %s: name each file obj_NNNNNN.pkl (or .ply) or give --obj-id, one per "
                            "keypoint set, in order" % (tmp_path / "kp.pkl"))
    for name in ("myobj_000003.pkl", "obj_000003.pkl.bak", "obj_.pkl", "obj_3.npy"):
        with pytest.raises(ConvertError, match="no object id for %s: " % re.escape(str(tmp_path / name))):
            convert(str(d / "ckpt"), str(tmp_path / "x.ckpw"), keypoints=[str(tmp_path / name)] + _kp(d, 5))
    with pytest.raises(ConvertError, match="no object id for .*kp.pkl, .*obj_.pkl: "):
        convert(str(d / "ckpt"), str(tmp_path / "x.ckpw"), keypoints=[str(tmp_path / "kp.pkl"), str(tmp_path / "obj_.pkl")])
    (tmp_path / "obj_000000.pkl").write_bytes((d / "obj_000005.pkl").read_bytes())
    with pytest.raises(ConvertError, match=r"obj_000000.pkl: the file name gives object id 0, not in 1 \.\. 2147483647"):
        convert(str(d / "ckpt"), str(tmp_path / "x.ckpw"), keypoints=[str(tmp_path / "obj_000000.pkl")])
    with pytest.raises(ConvertError, match=r"--obj-id 0 for .*obj_000005.pkl: object ids are 1 \.\. 2147483647"):
        convert(str(d / "ckpt"), str(tmp_path / "x.ckpw"), keypoints=_kp(d, 1, 5), obj_ids=[1, 0])
    assert cli.main(["convert", "--checkpoint", str(d / "ckpt"), "--keypoints", str(tmp_path / "kp.pkl"),
                     *_kp(d, 9), "--out", str(tmp_path / "x.ckpw")]) == 1
    err = capsys.readouterr().err
    assert err.startswith("checkerpose_weights convert: error: no object id for ") and err.count("\n") == 1
    assert str(tmp_path / "kp.pkl") in err and "obj_000009" not in err
    assert not (tmp_path / "x.ckpw").exists()


def test_duplicate_obj_id_refused_naming_both_files(tiny, tmp_path, capsys):
    d, _ = tiny
    (tmp_path / "b").mkdir()
    dup = tmp_path / "b" / "obj_000005.pkl"
    dup.write_bytes((d / "obj_000001.pkl").read_bytes())
    (tmp_path / "obj_5.pkl").write_bytes((d / "obj_000001.pkl").read_bytes())
    kp5 = _kp(d, 5)[0]
    # from the names (also obj_5 = obj_000005), from --obj-id; explicit ids also settle a clash of names
    for keypoints, ids, origin, files in (
            (_kp(d, 1, 5) + [str(dup)], None, "from the file names", [kp5, str(dup)]),
            ([str(tmp_path / "obj_5.pkl")] + _kp(d, 9, 5), None, "from the file names", [str(tmp_path / "obj_5.pkl"), kp5]),
            (_kp(d, 1, 5, 9), [3, 7, 3], "from --obj-id", _kp(d, 1, 9))):
        with pytest.raises(ConvertError) as e:
            convert(str(tmp_path / "no.pth"), str(tmp_path / "x.ckpw"), keypoints=keypoints, obj_ids=ids)
        oid = ids[0] if ids else 5
        assert str(e.value) == ("object id %d given to 2 keypoint sets (%s): %s; each object needs its own id"
                                % (oid, origin, ", ".join(files)))
    cfg, _ = convert(str(d / "ckpt"), str(tmp_path / "x.ckpw"), keypoints=[kp5, str(dup)], obj_ids=[5, 6], graph_k=4)
    assert cfg["obj_ids"] == [5, 6]
    assert cli.main(["convert", "--checkpoint", str(d / "ckpt"), "--keypoints", kp5, str(dup), "--out",
                     str(tmp_path / "y.ckpw")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "object id 5 given to 2 keypoint sets" in err and kp5 in err and str(dup) in err
    assert not (tmp_path / "y.ckpw").exists()


def test_reference_reads_f16_files(tmp_path):
    """The PyTorch reference of an F16 file (`evaluate --weights`, `ckpw_model`) holds exactly
    the widened weights: its state_dict equals that of the file recast to f32."""
    import torch

    from checkerpose_weights.convert.dtype import recast
    from checkerpose_weights.reference.ckpw_model import load_reference
    from checkerpose_weights.reference.network import NAMED_CONFIGS
    from checkerpose_weights.reference.synthetic import make_random_model
    from checkerpose_weights.convert.safe_pickle import write_fps_pkl

    torch.set_num_threads(1)
    over = {k: v for k, v in NAMED_CONFIGS["small"].items() if k != "backbone"}
    kps = np.random.default_rng(5).normal(0, 30, (200, 3))
    model = make_random_model("resnet18", 3, [kps], **over)
    torch.save({"model_state_dict": model.state_dict(), "optimizer_state_dict": {}, "iteration_step": 1,
                "best_score": 0.0}, tmp_path / "m.pth")
    write_fps_pkl(tmp_path / "kp.pkl", {"npoint": len(kps), "id": np.arange(len(kps)), "xyz": kps})
    convert(str(tmp_path / "m.pth"), str(tmp_path / "h.ckpw"), keypoints=[str(tmp_path / "kp.pkl")], dtype="f16")
    recast(str(tmp_path / "h.ckpw"), str(tmp_path / "w.ckpw"), "f32")
    (r16, k16, f16), (r32, k32, _) = load_reference(str(tmp_path / "h.ckpw")), load_reference(str(tmp_path / "w.ckpw"))
    assert f16.info("backbone.conv1.weight").dtype_name == "F16"
    a, b = r16.state_dict(), r32.state_dict()
    assert list(a) == list(b) and all(torch.equal(a[k], b[k]) for k in a)
    np.testing.assert_array_equal(k16, k32)
