"""BatchNorm folding (FORMAT §6): folded layers reproduce layer + eval-mode BN."""
from collections import OrderedDict

import numpy as np
import pytest
import torch
import torch.nn as nn
import torch.nn.functional as F

from checkerpose_weights.convert import fold_bn
from checkerpose_weights.convert.fold_bn import FoldError, fold_conv, fold_conv_transpose, fold_edgeconv, fold_state_dict

torch.set_num_threads(1)


def _bn(c, gen, eps=1e-5):
    bn = nn.BatchNorm2d(c, eps=eps).double().eval()
    with torch.no_grad():
        g = torch.rand(c, generator=gen, dtype=torch.float64) + 0.5
        g[::3] *= -1  # negative gamma on every third channel
        bn.weight.copy_(g.float().double())
        bn.bias.copy_(torch.randn(c, generator=gen).float().double())
        bn.running_mean.copy_(torch.randn(c, generator=gen).float().double())
        bn.running_var.copy_((torch.rand(c, generator=gen) * 2 + 0.05).float().double())
    return bn


def _params(bn):
    return [bn.weight.detach().float().numpy(), bn.bias.detach().float().numpy(),
            bn.running_mean.detach().float().numpy(), bn.running_var.detach().float().numpy()]


def _rel(a, b):
    a, b = a.detach(), b.detach()
    return float((a - b).abs().max() / b.abs().max())


@pytest.mark.parametrize("with_bias", [False, True])
def test_conv_bn(with_bias):
    gen = torch.Generator().manual_seed(1)
    conv = nn.Conv2d(6, 10, 3, padding=1, bias=with_bias).double()
    with torch.no_grad():
        conv.weight.copy_(conv.weight.float().double())
        if with_bias:
            conv.bias.copy_(conv.bias.float().double())
    bn = _bn(10, gen, eps=1e-3)
    x = torch.randn(2, 6, 9, 9, generator=gen, dtype=torch.float64)
    ref = bn(conv(x))
    w, b = fold_conv(conv.weight.detach().float().numpy(), *_params(bn), eps=1e-3,
                     bias=conv.bias.detach().float().numpy() if with_bias else None)
    assert w.dtype == np.float32 and b.dtype == np.float32 and b.shape == (10,)
    out = F.conv2d(x, torch.from_numpy(w).double(), torch.from_numpy(b).double(), padding=1)
    assert _rel(out, ref) <= 1e-6


def test_conv_transpose_bn():
    gen = torch.Generator().manual_seed(2)
    ct = nn.ConvTranspose2d(12, 8, 3, stride=2, padding=1, output_padding=1, bias=False).double()
    with torch.no_grad():
        ct.weight.copy_(ct.weight.float().double())
    bn = _bn(8, gen)
    x = torch.randn(1, 12, 5, 5, generator=gen, dtype=torch.float64)
    ref = bn(ct(x))
    w, b = fold_conv_transpose(ct.weight.detach().float().numpy(), *_params(bn))
    assert w.shape == (12, 8, 3, 3)
    out = F.conv_transpose2d(x, torch.from_numpy(w).double(), torch.from_numpy(b).double(), stride=2,
                             padding=1, output_padding=1)
    assert _rel(out, ref) <= 1e-6


def _edge_features(x, idx):
    # x (C, N), idx (N, K) -> (1, 2C, N, K) = concat[x_j - x_i, x_i] (difference first)
    xj = x[:, idx]
    xi = x[:, :, None].expand_as(xj)
    return torch.cat([xj - xi, xi], dim=0)[None]


def test_edgeconv_bn():
    gen = torch.Generator().manual_seed(3)
    c_in, c_out, n, k = 16, 12, 40, 6
    conv = nn.Conv2d(2 * c_in, c_out, 1, bias=False).double()
    with torch.no_grad():
        conv.weight.copy_(conv.weight.float().double())
    bn = _bn(c_out, gen)
    act = nn.LeakyReLU(0.2)
    x = torch.randn(c_in, n, generator=gen, dtype=torch.float64)
    idx = torch.randint(0, n, (n, k), generator=gen)
    idx[:, 0] = torch.arange(n)
    e = _edge_features(x, idx)
    ref = act(bn(conv(e))).max(dim=-1)[0]
    w, b = fold_edgeconv(conv.weight.detach().float().numpy(), *_params(bn))
    out = act(F.conv2d(e, torch.from_numpy(w).double(), torch.from_numpy(b).double())).max(dim=-1)[0]
    assert _rel(out, ref) <= 1e-6
    # the factorised form of doc/network.md §2.3 follows from the folded weights:
    # W' = [Wa | Wb]: y_ij = Wa x_j + (Wb - Wa) x_i + b, max_j is monotone after LeakyReLU
    wa, wb = torch.from_numpy(w[:, :c_in, 0, 0]).double(), torch.from_numpy(w[:, c_in:, 0, 0]).double()
    a = wa @ x
    fact = act(a[:, idx].max(dim=-1)[0] + (wb - wa) @ x + torch.from_numpy(b).double()[:, None])
    assert _rel(fact[None], ref) <= 1e-6


def test_bn_scale_shift_float64_and_errors():
    s, b = fold_bn.bn_scale_shift(np.float32([2.0]), np.float32([1.0]), np.float32([3.0]), np.float32([4.0]), eps=0.0)
    assert s.dtype == np.float64 and s[0] == 1.0 and b[0] == -2.0
    with pytest.raises(FoldError):
        fold_bn.bn_scale_shift([1.0], [0.0], [0.0], [-1.0])
    with pytest.raises(FoldError):
        fold_conv(np.zeros((3, 2, 1, 1), np.float32), *([np.ones(4, np.float32)] * 4))
    assert fold_bn.DEFAULT_EPS == 1e-5


def _bn_entries(prefix, c, rng):
    return [(prefix + ".weight", rng.uniform(-1.5, 1.5, c).astype(np.float32)),
            (prefix + ".bias", rng.standard_normal(c).astype(np.float32)),
            (prefix + ".running_mean", rng.standard_normal(c).astype(np.float32)),
            (prefix + ".running_var", rng.uniform(0.5, 2, c).astype(np.float32)),
            (prefix + ".num_batches_tracked", np.array(7, np.int64))]


def test_fold_state_dict_names_order_and_eps():
    rng = np.random.default_rng(0)
    sd = OrderedDict()
    sd["init_net.img_backbone.conv1.weight"] = rng.standard_normal((4, 3, 3, 3)).astype(np.float32)
    sd.update(_bn_entries("init_net.img_backbone.bn1", 4, rng))
    sd["init_net.img_backbone.layer1.0.downsample.0.weight"] = rng.standard_normal((5, 4, 1, 1)).astype(np.float32)
    sd.update(_bn_entries("init_net.img_backbone.layer1.0.downsample.1", 5, rng))
    sd["up_net.0.0.weight"] = rng.standard_normal((5, 6, 3, 3)).astype(np.float32)
    sd.update(_bn_entries("up_net.0.1", 6, rng))
    sd["seg_block.weight"] = rng.standard_normal((2, 6, 1, 1)).astype(np.float32)
    sd["seg_block.bias"] = rng.standard_normal(2).astype(np.float32)
    out = fold_state_dict(sd, eps={"up_net.0.1": 1e-3})
    assert [n for n, _ in out] == [
        "backbone.conv1.weight", "backbone.conv1.bias",
        "backbone.layer1.0.downsample.0.weight", "backbone.layer1.0.downsample.0.bias",
        "up_net.0.0.weight", "up_net.0.0.bias", "seg_block.weight", "seg_block.bias"]
    got = dict(out)
    w, b = fold_conv_transpose(sd["up_net.0.0.weight"], *[sd["up_net.0.1." + s] for s in
                                                          ("weight", "bias", "running_mean", "running_var")], eps=1e-3)
    np.testing.assert_array_equal(got["up_net.0.0.weight"], w)
    np.testing.assert_array_equal(got["up_net.0.0.bias"], b)
    w, b = fold_conv(sd["init_net.img_backbone.conv1.weight"],
                     *[sd["init_net.img_backbone.bn1." + s] for s in ("weight", "bias", "running_mean", "running_var")])
    np.testing.assert_array_equal(got["backbone.conv1.weight"], w)
    np.testing.assert_array_equal(got["seg_block.bias"], sd["seg_block.bias"])
    assert all(a.dtype == np.float32 for _, a in out)

    bad = OrderedDict(sd)
    del bad["init_net.img_backbone.conv1.weight"]
    with pytest.raises(FoldError, match="bn1"):
        fold_state_dict(bad)
    bad = OrderedDict(sd)
    del bad["up_net.0.1.running_var"]
    with pytest.raises(FoldError, match="running_var"):
        fold_state_dict(bad)
