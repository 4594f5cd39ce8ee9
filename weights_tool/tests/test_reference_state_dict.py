"""The reference network's state_dict equals the official listings exactly."""

import sys
from pathlib import Path

import numpy as np
import pytest
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from checkerpose_weights.reference.network import (  # noqa: E402
    CheckerPoseConfig,
    build_model,
    config_from_state_dict,
    default_config,
)
from listings import read_listing  # noqa: E402

torch.set_num_threads(min(2, torch.get_num_threads()))


def sd_entries(sd):
    return [(k, tuple(v.shape), str(v.dtype).replace("torch.", "")) for k, v in sd.items()]


def _keypoints(n=512, seed=0):
    return np.random.default_rng(seed).normal(size=(n, 3)) * 40.0


@pytest.mark.parametrize("backbone", ["hrnet_w18", "resnet34"])
def test_state_dict_matches_listing(backbone):
    ref, header = read_listing(backbone)
    model = build_model(backbone, [_keypoints()])
    sd = model.state_dict()
    got = sd_entries(sd)
    assert len(got) == len(ref) == header["entries"]
    for i, (g, r) in enumerate(zip(got, ref)):
        assert g == r, f"entry {i}: got {g}, listing {r}"
    n_params = sum(v.numel() for k, v in sd.items()
                   if v.dtype == torch.float32 and not k.endswith(("running_mean", "running_var")))
    assert n_params == header["parameters"]
    assert n_params == sum(p.numel() for p in model.parameters())
    # every num_batches_tracked is an int64 scalar; the kNN graph is not in the state_dict
    for k, v in sd.items():
        if k.endswith("num_batches_tracked"):
            assert v.dtype == torch.int64 and v.dim() == 0
    assert not any("knn" in k or "keypoint" in k for k in sd)
    # strict loading of an official-layout state_dict works and round-trips
    clone = build_model(backbone, [_keypoints(seed=1)])
    clone.load_state_dict(sd, strict=True)


@pytest.mark.parametrize("backbone", ["hrnet_w18", "resnet34"])
def test_config_from_state_dict_recovers_official(backbone):
    model = build_model(backbone, [_keypoints()])
    cfg = config_from_state_dict(model.state_dict())
    assert cfg == default_config(backbone)
    assert cfg.init_bits == 3 and cfg.stages == 3 and cfg.init_dim == 64
    assert cfg.patch_channels == 64


def test_official_defaults():
    c = CheckerPoseConfig()
    assert (c.backbone, c.n_keypoints, c.graph_k, c.init_gnn_layers, c.refine_gnn_layers) == \
        ("hrnet_w18", 512, 20, 2, 3)
    assert (c.code_bits, c.local_k, c.num_filters, tuple(c.query_dims), c.input_size) == \
        (6, 2, 256, (256, 256, 64), 256)
    assert (c.edge_slope, c.mlp_slope, c.padding_ratio, c.channel_order) == (0.2, 0.01, 1.5, "BGR")
    assert c.mean == (0.485, 0.456, 0.406) and c.std == (0.229, 0.224, 0.225)


def test_small_config_keeps_key_names():
    """A small config has the same key names as the official one; only shapes change."""
    ref, _ = read_listing("resnet34")
    small = build_model("resnet34", [_keypoints(64)], n_keypoints=64, graph_k=8, input_size=128,
                        code_bits=5, num_filters=32, query_dims=(32, 16, 8))
    got = sd_entries(small.state_dict())
    assert [k for k, _, _ in got] == [k for k, _, _ in ref]
    shapes = dict((k, s) for k, s, _ in got)
    assert shapes["init_net.conv1x1.weight"] == (64, 512, 1, 1)
    assert shapes["init_net.mlp.weight"] == (5, 16)  # 1 + 2*2 bits, 4x4 grid
    assert shapes["init_net.pre_query_block.0.conv.0.weight"] == (16, 32, 1, 1)
    assert shapes["refine_net.0.local_feat_ext_block.patch_generator.weight"] == (8, 32, 2, 2)
    assert shapes["refine_net.0.pre_graph_module.0.weight"] == (32, 32 + 16)
    assert shapes["refine_net.1.pre_graph_module.0.weight"] == (32, 64)
    assert shapes["refine_net.2.query_block.mlps.2.weight"] == (8, 16)
    assert shapes["up_net.2.1.weight"] == (32, 32 + 128, 3, 3)
    cfg = config_from_state_dict(small.state_dict(), graph_k=8)
    assert cfg == small.cfg


def test_invalid_configs_rejected():
    with pytest.raises(ValueError):
        default_config("hrnet_w18", input_size=96)  # 3x3 F4 grid: not a bit code
    with pytest.raises(ValueError):
        default_config("hrnet_w18", code_bits=3)  # no refinement stage
    with pytest.raises(ValueError):
        default_config("hrnet_w18", local_k=3)
    with pytest.raises(ValueError):
        default_config("vgg16")
