"""PyTorch reference of the official CheckerPose network (``PoseNet_GNNskip``).

Written from ``doc/network.md`` (§2).  The module tree reproduces the
official state_dict key names, shapes, dtypes and order exactly (both the timm
``hrnet_w18`` features backbone with ``feature_location='incre'`` and the timm
``resnet34`` features backbone), so official checkpoints load with
``load_state_dict(strict=True)``.

The static kNN graph is not part of the state_dict (a non-persistent buffer): it is
computed at construction from the keypoints, one graph per object (LM multi-object
variant: ``forward(x, obj_index)`` selects the graph).

Generalisation of the official hard-coded sizes (the official config is the default):

* ``feat = input_size / 32`` is the F4 grid; ``init_dim = feat**2`` is the init
  embedding length, ``init_bits = log2(feat)`` the bits per axis of the init head
  (official 8 -> 64-d, 3 bits, head ``Linear(64 -> 1 + 2*3)``).
* ``stages = code_bits - init_bits`` refinement stages (official 6 - 3 = 3; 1..4: the
  decoder's skip connections are F3, F2, F1 for ``up_net.1..3``).  Stage s works on a
  grid ``feat * 2**(s+1)``.
* decoder width ``num_filters`` (official 256: up_net outputs, patch generator input,
  seg head input).
* refinement graph width ``G = query_dims[0]`` (official 256); the patch generator has
  ``G // 4`` output channels (official 64) so the 4 gathered samples make a G-wide patch
  vector; ``local_k`` must be 2.  ``pre_graph_module`` is
  ``Linear(G + g_prev -> G), LReLU, Linear(G -> G), LReLU`` with ``g_prev =
  init_dim`` for stage 0 and ``G`` after; EdgeConvs are ``G -> G``; ``query_block.mlps``
  is ``Linear(G -> query_dims[1]), LReLU, Linear(query_dims[1] -> query_dims[2]), LReLU,
  Linear(query_dims[2] -> 2)``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

__all__ = [
    "CheckerPoseConfig",
    "default_config",
    "config_from_state_dict",
    "pc_normalize",
    "knn_graph",
    "edgeconv_literal",
    "edgeconv_factorised",
    "gather_patches",
    "EdgeConv",
    "HRNetW18Features",
    "ResNetFeatures",
    "PoseNetGNNskip",
    "build_model",
    "OUTPUT_NAMES",
]

OUTPUT_NAMES = ("roi_logits", "x_logits", "y_logits", "seg_logits", "x_id", "y_id")

BN_EPS = 1e-5

# --------------------------------------------------------------------------------------
# configuration
# --------------------------------------------------------------------------------------

BACKBONES = ("hrnet_w18", "resnet34", "resnet18")
RESNET_LAYER_BLOCKS = {"resnet34": (3, 4, 6, 3), "resnet18": (2, 2, 2, 2)}

# The project's small CPU-trainable configuration (timm-style resnet18 of base width 32, 128²
# input, 64 keypoints, final grid 32x32): same layer types as the official model.
SMALL_CONFIG = dict(backbone="resnet18", backbone_width=32, n_keypoints=64, graph_k=20,
                    input_size=128, code_bits=5, num_filters=64, query_dims=(64, 64, 32))
NAMED_CONFIGS = {"official": {}, "small": SMALL_CONFIG}


@dataclass(frozen=True)
class CheckerPoseConfig:
    """Network configuration; the defaults are the official hrnet_w18 LM/LM-O/YCB-V config."""

    backbone: str = "hrnet_w18"
    backbone_width: int = 0  # ResNet base width; 0 = the official 64 (hrnet: must be 0)
    n_keypoints: int = 512
    graph_k: int = 20
    init_gnn_layers: int = 2
    refine_gnn_layers: int = 3
    code_bits: int = 6  # network_res_log2: final grid 2**code_bits
    local_k: int = 2
    num_filters: int = 256
    query_dims: Tuple[int, int, int] = (256, 256, 64)
    input_size: int = 256
    edge_slope: float = 0.2
    mlp_slope: float = 0.01
    padding_ratio: float = 1.5
    mean: Tuple[float, float, float] = (0.485, 0.456, 0.406)
    std: Tuple[float, float, float] = (0.229, 0.224, 0.225)
    channel_order: str = "BGR"

    # ---- derived sizes ------------------------------------------------------------
    @property
    def feat_size(self) -> int:
        return self.input_size // 32

    @property
    def init_dim(self) -> int:
        return self.feat_size * self.feat_size

    @property
    def init_bits(self) -> int:
        return int(round(math.log2(self.feat_size)))

    @property
    def stages(self) -> int:
        return self.code_bits - self.init_bits

    @property
    def patch_channels(self) -> int:
        return self.query_dims[0] // (self.local_k * self.local_k)

    @property
    def graph_dim(self) -> int:
        return self.query_dims[0]

    @property
    def backbone_channels(self) -> Tuple[int, int, int, int]:
        """Channels of F1..F4."""
        if self.backbone == "hrnet_w18":
            return (128, 256, 512, 1024)
        w = self.resnet_width
        return (w, 2 * w, 4 * w, 8 * w)

    @property
    def resnet_width(self) -> int:
        return self.backbone_width or 64

    def validate(self) -> "CheckerPoseConfig":
        if self.backbone not in BACKBONES:
            raise ValueError(f"backbone must be one of {BACKBONES}, got {self.backbone!r}")
        if self.backbone == "hrnet_w18" and self.backbone_width:
            raise ValueError("backbone_width must be 0 for hrnet_w18")
        if self.backbone_width and (self.backbone_width % 8 or not 8 <= self.backbone_width <= 256):
            raise ValueError("backbone_width must be 0 or a multiple of 8 in 8..256")
        if self.input_size % 32 or self.input_size < 64:
            raise ValueError("input_size must be a multiple of 32 and >= 64")
        fs = self.feat_size
        if fs & (fs - 1):
            raise ValueError("input_size/32 must be a power of two (init ids are bit codes)")
        if not 1 <= self.stages <= 4:
            raise ValueError(
                f"code_bits - init_bits must be 1..4 (got {self.code_bits} - {self.init_bits})"
            )
        if self.local_k != 2:
            raise ValueError("only local_k == 2 is defined (official)")
        if self.query_dims[0] % (self.local_k * self.local_k):
            raise ValueError("query_dims[0] must be divisible by local_k**2 = 4")
        if not 1 <= self.graph_k <= self.n_keypoints:
            raise ValueError("graph_k must be in 1..n_keypoints")
        if self.n_keypoints < 1:
            raise ValueError("n_keypoints must be >= 1")
        if len(self.query_dims) != 3 or min(self.query_dims) < 1:
            raise ValueError("query_dims must be 3 positive ints")
        if self.init_gnn_layers < 0 or self.refine_gnn_layers < 0:
            raise ValueError("GNN layer counts must be >= 0")
        if self.channel_order not in ("BGR", "RGB"):
            raise ValueError("channel_order must be 'BGR' or 'RGB'")
        return self

    def to_dict(self) -> dict:
        d = asdict(self)
        d["query_dims"] = list(self.query_dims)
        d["mean"] = list(self.mean)
        d["std"] = list(self.std)
        return d


def default_config(backbone: str = "hrnet_w18", **overrides) -> CheckerPoseConfig:
    """Official defaults for ``backbone`` (both official variants share the head config)."""
    cfg = CheckerPoseConfig(backbone=backbone)
    if "query_dims" in overrides:
        overrides["query_dims"] = tuple(int(v) for v in overrides["query_dims"])
    for key in ("mean", "std"):
        if key in overrides:
            overrides[key] = tuple(float(v) for v in overrides[key])
    return replace(cfg, **overrides).validate()


def named_config(name: str) -> CheckerPoseConfig:
    """The CheckerPoseConfig of a NAMED_CONFIGS entry ("official": hrnet_w18 defaults, "small")."""
    base = dict(NAMED_CONFIGS[name])
    return default_config(base.pop("backbone", "hrnet_w18"), **base)


def config_from_state_dict(sd: Dict[str, torch.Tensor], **overrides) -> CheckerPoseConfig:
    """Infer the architecture config from a (possibly official) state_dict.

    ``graph_k`` and the slopes/pre-processing are not visible in the weights: they keep
    the official defaults unless given in ``overrides``.
    """
    if "init_net.img_backbone.stage2.0.branches.0.0.conv1.weight" in sd:
        backbone = "hrnet_w18"
    elif "init_net.img_backbone.layer4.0.conv1.weight" in sd:
        backbone = "resnet34" if "init_net.img_backbone.layer3.5.conv1.weight" in sd else "resnet18"
    else:
        raise ValueError("state_dict has neither an hrnet_w18 nor a resnet backbone")
    width = 0
    if backbone != "hrnet_w18":
        width = int(sd["init_net.img_backbone.conv1.weight"].shape[0])
        width = 0 if width == 64 else width
    n_kp = int(sd["init_net.conv1x1.weight"].shape[0])
    init_dim = int(sd["init_net.mlp.weight"].shape[1])
    feat = int(round(math.sqrt(init_dim)))
    if feat * feat != init_dim:
        raise ValueError(f"init embedding {init_dim} is not a square grid")
    stages = 0
    while f"refine_net.{stages}.pre_graph_module.0.weight" in sd:
        stages += 1

    def count(prefix: str) -> int:
        n = 0
        while f"{prefix}.{n}.conv.0.weight" in sd:
            n += 1
        return n

    init_bits = int(round(math.log2(feat)))
    kw = dict(
        backbone=backbone,
        backbone_width=width,
        n_keypoints=n_kp,
        input_size=feat * 32,
        code_bits=init_bits + stages,
        init_gnn_layers=count("init_net.pre_query_block"),
        refine_gnn_layers=count("refine_net.0.pre_query_block"),
        num_filters=int(sd["up_net.0.0.weight"].shape[1]),
        query_dims=(
            int(sd["refine_net.0.query_block.mlps.0.weight"].shape[1]),
            int(sd["refine_net.0.query_block.mlps.0.weight"].shape[0]),
            int(sd["refine_net.0.query_block.mlps.2.weight"].shape[0]),
        ),
    )
    kw.update(overrides)
    return default_config(**kw)


# --------------------------------------------------------------------------------------
# keypoints and the static graph
# --------------------------------------------------------------------------------------


def pc_normalize(points) -> np.ndarray:
    """Subtract the mean, divide by the max distance to the mean (float64 math).

    Accepts a numpy array or tensor [N, 3]; returns a float64 numpy array [N, 3].
    """
    p = points.detach().cpu().numpy() if isinstance(points, torch.Tensor) else np.asarray(points)
    p = p.astype(np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points must be [N, 3], got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError("points contain non-finite values")
    c = p - p.mean(axis=0)
    m = np.sqrt((c * c).sum(axis=1)).max()
    if not m > 0:
        raise ValueError("degenerate keypoints (all equal)")
    return c / m


def knn_graph(normed, k: int) -> torch.Tensor:
    """Static kNN graph on normalised points: LongTensor [N, k].

    Row i holds the indices of the k largest ``-||p_i - p_j||^2`` (float32, torch.topk,
    sorted descending, so normally the point itself comes first); self is included.
    """
    p = torch.as_tensor(np.asarray(normed, dtype=np.float32) if not isinstance(normed, torch.Tensor) else normed)
    p = p.to(torch.float32)
    n = p.shape[0]
    if not 1 <= k <= n:
        raise ValueError(f"k={k} must be in 1..{n}")
    diff = p[:, None, :] - p[None, :, :]
    neg_d2 = -(diff * diff).sum(-1)
    return neg_d2.topk(k, dim=-1, largest=True, sorted=True).indices.to(torch.int64)


# --------------------------------------------------------------------------------------
# EdgeConv
# --------------------------------------------------------------------------------------


def _edge_features(x: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """x [B, C, N], idx [N, k] -> e [B, 2C, N, k] = concat[x_j - x_i, x_i]."""
    b, c, n = x.shape
    k = idx.shape[1]
    xj = x[:, :, idx.reshape(-1)].reshape(b, c, n, k)
    xi = x.unsqueeze(-1).expand(b, c, n, k)
    return torch.cat([xj - xi, xi], dim=1)


def edgeconv_literal(x: torch.Tensor, idx: torch.Tensor, conv: nn.Conv2d, bn: nn.BatchNorm2d,
                     slope: float) -> torch.Tensor:
    """Official form: max_j LReLU(BN(W · concat[x_j − x_i, x_i])) ; x [B,C,N] -> [B,C',N]."""
    e = _edge_features(x, idx)
    y = F.leaky_relu(bn(conv(e)), slope)
    return y.max(dim=-1).values


def edgeconv_factorised(x: torch.Tensor, idx: torch.Tensor, weight: torch.Tensor,
                        gamma: torch.Tensor, beta: torch.Tensor, mean: torch.Tensor,
                        var: torch.Tensor, slope: float, eps: float = BN_EPS) -> torch.Tensor:
    """The exact cheaper form of doc/network.md §2.3 (eval-mode BN).

    W = [Wa | Wb]; A = Wa·X, B = (Wb − Wa)·X; s = γ/√(σ²+eps);
    x'_ic = LReLU(s_c·(M_ic + B_ic − μ_c) + β_c), M = max_j A_jc if s_c ≥ 0 else min_j A_jc.
    """
    b, c, n = x.shape
    w = weight.reshape(weight.shape[0], 2 * c)
    wa, wb = w[:, :c], w[:, c:]
    a = torch.einsum("oc,bcn->bon", wa, x)
    bb = torch.einsum("oc,bcn->bon", wb - wa, x)
    k = idx.shape[1]
    an = a[:, :, idx.reshape(-1)].reshape(b, -1, n, k)
    s = gamma / torch.sqrt(var + eps)
    m = torch.where((s >= 0)[None, :, None], an.max(-1).values, an.min(-1).values)
    y = s[None, :, None] * (m + bb - mean[None, :, None]) + beta[None, :, None]
    return F.leaky_relu(y, slope)


class EdgeConv(nn.Module):
    """``conv`` = Sequential(Conv2d(2C->C', 1x1, no bias), BatchNorm2d(C'), LeakyReLU)."""

    def __init__(self, c_in: int, c_out: int, slope: float):
        super().__init__()
        self.slope = slope
        self.conv = nn.Sequential(
            nn.Conv2d(2 * c_in, c_out, kernel_size=1, bias=False),
            nn.BatchNorm2d(c_out, eps=BN_EPS),
            nn.LeakyReLU(slope),
        )
        self.factorised = False  # switch to the (exact, eval-only) factorised form

    def forward(self, x: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
        conv, bn = self.conv[0], self.conv[1]
        if self.factorised and not self.training:
            return edgeconv_factorised(x, idx, conv.weight, bn.weight, bn.bias,
                                       bn.running_mean, bn.running_var, self.slope, bn.eps)
        e = _edge_features(x, idx)
        return self.conv(e).max(dim=-1).values


# --------------------------------------------------------------------------------------
# backbone building blocks (timm attribute names)
# --------------------------------------------------------------------------------------


def _bn(c: int) -> nn.BatchNorm2d:
    return nn.BatchNorm2d(c, eps=BN_EPS)


def _conv3x3(cin: int, cout: int, stride: int = 1) -> nn.Conv2d:
    return nn.Conv2d(cin, cout, 3, stride=stride, padding=1, bias=False)


class BasicBlock(nn.Module):
    expansion = 1

    def __init__(self, inplanes: int, planes: int, stride: int = 1,
                 downsample: Optional[nn.Module] = None):
        super().__init__()
        self.conv1 = _conv3x3(inplanes, planes, stride)
        self.bn1 = _bn(planes)
        self.act1 = nn.ReLU()
        self.conv2 = _conv3x3(planes, planes)
        self.bn2 = _bn(planes)
        self.act2 = nn.ReLU()
        self.downsample = downsample

    def forward(self, x):
        shortcut = x if self.downsample is None else self.downsample(x)
        y = self.act1(self.bn1(self.conv1(x)))
        y = self.bn2(self.conv2(y))
        return self.act2(y + shortcut)


class Bottleneck(nn.Module):
    expansion = 4

    def __init__(self, inplanes: int, planes: int, stride: int = 1,
                 downsample: Optional[nn.Module] = None):
        super().__init__()
        out = planes * self.expansion
        self.conv1 = nn.Conv2d(inplanes, planes, 1, bias=False)
        self.bn1 = _bn(planes)
        self.act1 = nn.ReLU()
        self.conv2 = _conv3x3(planes, planes, stride)
        self.bn2 = _bn(planes)
        self.act2 = nn.ReLU()
        self.conv3 = nn.Conv2d(planes, out, 1, bias=False)
        self.bn3 = _bn(out)
        self.act3 = nn.ReLU()
        self.downsample = downsample

    def forward(self, x):
        shortcut = x if self.downsample is None else self.downsample(x)
        y = self.act1(self.bn1(self.conv1(x)))
        y = self.act2(self.bn2(self.conv2(y)))
        y = self.bn3(self.conv3(y))
        return self.act3(y + shortcut)


def _proj(cin: int, cout: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 1, stride=stride, bias=False), _bn(cout))


def _make_blocks(block, inplanes: int, planes: int, n: int, stride: int = 1) -> nn.Sequential:
    down = None
    if stride != 1 or inplanes != planes * block.expansion:
        down = _proj(inplanes, planes * block.expansion, stride)
    layers = [block(inplanes, planes, stride, down)]
    for _ in range(1, n):
        layers.append(block(planes * block.expansion, planes))
    return nn.Sequential(*layers)


# --------------------------------------------------------------------------------------
# HRNet-W18 (timm HighResolutionNetFeatures, feature_location='incre', out_indices 1..4)
# --------------------------------------------------------------------------------------


class HighResolutionModule(nn.Module):
    def __init__(self, in_chs: Sequence[int], channels: Sequence[int], num_blocks: int,
                 multi_scale_output: bool = True):
        super().__init__()
        nb = len(channels)
        self.num_branches = nb
        self.multi_scale_output = multi_scale_output
        self.branches = nn.ModuleList(
            [_make_blocks(BasicBlock, in_chs[i], channels[i], num_blocks) for i in range(nb)]
        )
        self.fuse_layers = nn.ModuleList()
        if nb > 1:
            for i in range(nb if multi_scale_output else 1):
                row = nn.ModuleList()
                for j in range(nb):
                    if j > i:
                        row.append(nn.Sequential(
                            nn.Conv2d(channels[j], channels[i], 1, bias=False),
                            _bn(channels[i]),
                            nn.Upsample(scale_factor=2 ** (j - i), mode="nearest"),
                        ))
                    elif j == i:
                        row.append(nn.Identity())
                    else:
                        chain = []
                        for step in range(i - j):
                            if step == i - j - 1:
                                chain.append(nn.Sequential(
                                    _conv3x3(channels[j], channels[i], 2), _bn(channels[i])))
                            else:
                                chain.append(nn.Sequential(
                                    _conv3x3(channels[j], channels[j], 2), _bn(channels[j]),
                                    nn.ReLU()))
                        row.append(nn.Sequential(*chain))
                self.fuse_layers.append(row)
        self.fuse_act = nn.ReLU()

    def forward(self, xs: List[torch.Tensor]) -> List[torch.Tensor]:
        xs = [branch(x) for branch, x in zip(self.branches, xs)]
        if self.num_branches == 1:
            return xs
        out = []
        for i, row in enumerate(self.fuse_layers):
            y = None
            for j, f in enumerate(row):
                t = f(xs[j])
                y = t if y is None else y + t
            out.append(self.fuse_act(y))
        return out


class HRNetW18Features(nn.Module):
    """timm ``hrnet_w18`` features_only, feature_location='incre', out_indices=(1,2,3,4)."""

    STAGES = (  # (num_modules, channels)
        (1, (18, 36)),
        (4, (18, 36, 72)),
        (3, (18, 36, 72, 144)),
    )
    INCRE_PLANES = (32, 64, 128, 256)

    def __init__(self):
        super().__init__()
        self.conv1 = nn.Conv2d(3, 64, 3, stride=2, padding=1, bias=False)
        self.bn1 = _bn(64)
        self.act1 = nn.ReLU()
        self.conv2 = nn.Conv2d(64, 64, 3, stride=2, padding=1, bias=False)
        self.bn2 = _bn(64)
        self.act2 = nn.ReLU()
        self.layer1 = _make_blocks(Bottleneck, 64, 64, 4)
        prev = [256]
        for si, (n_mod, chs) in enumerate(self.STAGES):
            setattr(self, f"transition{si + 1}", self._transition(prev, list(chs)))
            mods = []
            for _ in range(n_mod):
                mods.append(HighResolutionModule(list(chs), list(chs), 4, True))
            setattr(self, f"stage{si + 2}", nn.Sequential(*mods))
            prev = list(chs)
        self.incre_modules = nn.ModuleList(
            [_make_blocks(Bottleneck, c, p, 1) for c, p in zip(prev, self.INCRE_PLANES)]
        )

    @staticmethod
    def _transition(prev: List[int], cur: List[int]) -> nn.ModuleList:
        layers = nn.ModuleList()
        for i, c in enumerate(cur):
            if i < len(prev):
                if c != prev[i]:
                    layers.append(nn.Sequential(_conv3x3(prev[i], c), _bn(c), nn.ReLU()))
                else:
                    layers.append(nn.Identity())
            else:
                chain = []
                for j in range(i + 1 - len(prev)):
                    cin = prev[-1]
                    cout = c if j == i - len(prev) else cin
                    chain.append(nn.Sequential(_conv3x3(cin, cout, 2), _bn(cout), nn.ReLU()))
                layers.append(nn.Sequential(*chain))
        return layers

    def forward(self, x: torch.Tensor) -> List[torch.Tensor]:
        x = self.act1(self.bn1(self.conv1(x)))
        x = self.act2(self.bn2(self.conv2(x)))
        x = self.layer1(x)
        xs = [t(x) for t in self.transition1]
        ys = self.stage2(xs)
        xs = [ys[i] if isinstance(t, nn.Identity) else t(ys[-1]) for i, t in enumerate(self.transition2)]
        ys = self.stage3(xs)
        xs = [ys[i] if isinstance(t, nn.Identity) else t(ys[-1]) for i, t in enumerate(self.transition3)]
        ys = self.stage4(xs)
        return [m(y) for m, y in zip(self.incre_modules, ys)]


# --------------------------------------------------------------------------------------
# ResNet-18 / ResNet-34 (timm resnet18/34 features_only, out_indices 1..4), base width w
# --------------------------------------------------------------------------------------


class ResNetFeatures(nn.Module):
    def __init__(self, blocks: Sequence[int] = (3, 4, 6, 3), width: int = 64):
        super().__init__()
        w = width
        self.conv1 = nn.Conv2d(3, w, 7, stride=2, padding=3, bias=False)
        self.bn1 = _bn(w)
        self.act1 = nn.ReLU()
        self.maxpool = nn.MaxPool2d(3, stride=2, padding=1)
        self.layer1 = _make_blocks(BasicBlock, w, w, blocks[0])
        self.layer2 = _make_blocks(BasicBlock, w, 2 * w, blocks[1], stride=2)
        self.layer3 = _make_blocks(BasicBlock, 2 * w, 4 * w, blocks[2], stride=2)
        self.layer4 = _make_blocks(BasicBlock, 4 * w, 8 * w, blocks[3], stride=2)

    def forward(self, x: torch.Tensor) -> List[torch.Tensor]:
        x = self.maxpool(self.act1(self.bn1(self.conv1(x))))
        f1 = self.layer1(x)
        f2 = self.layer2(f1)
        f3 = self.layer3(f2)
        f4 = self.layer4(f3)
        return [f1, f2, f3, f4]


# --------------------------------------------------------------------------------------
# head: init net, decoder, refinement
# --------------------------------------------------------------------------------------


class InitNet(nn.Module):
    def __init__(self, cfg: CheckerPoseConfig):
        super().__init__()
        if cfg.backbone == "hrnet_w18":
            self.img_backbone = HRNetW18Features()
        else:
            self.img_backbone = ResNetFeatures(RESNET_LAYER_BLOCKS[cfg.backbone], cfg.resnet_width)
        c4 = cfg.backbone_channels[3]
        self.conv1x1 = nn.Conv2d(c4, cfg.n_keypoints, 1, bias=True)
        self.pre_query_block = nn.ModuleList(
            [EdgeConv(cfg.init_dim, cfg.init_dim, cfg.edge_slope) for _ in range(cfg.init_gnn_layers)]
        )
        self.mlp = nn.Linear(cfg.init_dim, 1 + 2 * cfg.init_bits)


class LocalFeatExt(nn.Module):
    def __init__(self, c_in: int, c_out: int, k: int):
        super().__init__()
        self.patch_generator = nn.Conv2d(c_in, c_out, k, stride=1, padding=1, bias=True)


def gather_patches(p: torch.Tensor, x_id: torch.Tensor, y_id: torch.Tensor) -> torch.Tensor:
    """p [B, C, H+1, H+1] (2x2 conv output), ids [B, N] in [0, H/2) -> [B, N, 4C].

    Samples P[2y,2x] (TL), P[2y+2,2x] (BL), P[2y,2x+2] (TR), P[2y+2,2x+2] (BR), concatenated
    in that order.
    """
    b, c, hp, wp = p.shape
    flat = p.reshape(b, c, hp * wp)
    yy, xx = 2 * y_id, 2 * x_id
    parts = []
    for dy, dx in ((0, 0), (2, 0), (0, 2), (2, 2)):
        lin = (yy + dy) * wp + (xx + dx)  # [B, N]
        g = torch.gather(flat, 2, lin.unsqueeze(1).expand(b, c, lin.shape[1]))  # [B, C, N]
        parts.append(g.transpose(1, 2))
    return torch.cat(parts, dim=2)


class QueryNet(nn.Module):
    def __init__(self, g: int, q1: int, q2: int, slope: float):
        super().__init__()
        self.mlps = nn.Sequential(
            nn.Linear(g, q1), nn.LeakyReLU(slope),
            nn.Linear(q1, q2), nn.LeakyReLU(slope),
            nn.Linear(q2, 2),
        )


class RefineBlock(nn.Module):
    def __init__(self, cfg: CheckerPoseConfig, g_prev: int):
        super().__init__()
        g = cfg.graph_dim
        self.local_feat_ext_block = LocalFeatExt(cfg.num_filters, cfg.patch_channels, cfg.local_k)
        self.pre_graph_module = nn.Sequential(
            nn.Linear(4 * cfg.patch_channels + g_prev, g), nn.LeakyReLU(cfg.mlp_slope),
            nn.Linear(g, g), nn.LeakyReLU(cfg.mlp_slope),
        )
        self.pre_query_block = nn.ModuleList(
            [EdgeConv(g, g, cfg.edge_slope) for _ in range(cfg.refine_gnn_layers)]
        )
        self.query_block = QueryNet(g, cfg.query_dims[1], cfg.query_dims[2], cfg.mlp_slope)

    def forward(self, fmap, x_id, y_id, roi_bit, graph_feat, idx):
        """fmap [B,F,H,H]; ids [B,N]; roi_bit [B,N] float 0/1; graph_feat [B,N,g_prev]."""
        p = self.local_feat_ext_block.patch_generator(fmap)
        patch = gather_patches(p, x_id, y_id) * roi_bit.unsqueeze(-1)
        h = self.pre_graph_module(torch.cat([patch, graph_feat], dim=2))  # [B,N,G]
        h = h.transpose(1, 2)  # [B,G,N]
        for layer in self.pre_query_block:
            h = layer(h, idx)
        h = h.transpose(1, 2)  # [B,N,G]
        return self.query_block.mlps(h), h  # [B,N,2], [B,N,G]


def _upsample_stage(cin: int, cout: int, first: bool) -> nn.Sequential:
    if first:
        return nn.Sequential(
            nn.ConvTranspose2d(cin, cout, 3, stride=2, padding=1, output_padding=1, bias=False),
            _bn(cout), nn.ReLU(),
            nn.Conv2d(cout, cout, 3, padding=1, bias=False), _bn(cout), nn.ReLU(),
            nn.Conv2d(cout, cout, 3, padding=1, bias=False), _bn(cout), nn.ReLU(),
        )
    return nn.Sequential(
        nn.UpsamplingBilinear2d(scale_factor=2),  # align_corners=True
        nn.Conv2d(cin, cout, 3, padding=1, bias=False), _bn(cout), nn.ReLU(),
        nn.Conv2d(cout, cout, 3, padding=1, bias=False), _bn(cout), nn.ReLU(),
    )


class PoseNetGNNskip(nn.Module):
    """The official ``PoseNet_GNNskip`` (state_dict-compatible)."""

    def __init__(self, cfg: CheckerPoseConfig, keypoints_list: Sequence):
        super().__init__()
        cfg.validate()
        self.cfg = cfg
        if len(keypoints_list) < 1:
            raise ValueError("need at least one keypoint set")
        self.init_net = InitNet(cfg)
        f = cfg.num_filters
        c1, c2, c3, c4 = cfg.backbone_channels
        skips = [None, c3, c2, c1]
        ups = []
        for s in range(cfg.stages):
            cin = c4 if s == 0 else f + skips[s]
            ups.append(_upsample_stage(cin, f, s == 0))
        self.up_net = nn.ModuleList(ups)
        self.refine_net = nn.ModuleList(
            [RefineBlock(cfg, cfg.init_dim if s == 0 else cfg.graph_dim) for s in range(cfg.stages)]
        )
        self.seg_block = nn.Conv2d(f, 2, 1, bias=True)

        normed, graphs = [], []
        for kp in keypoints_list:
            arr = kp.detach().cpu().numpy() if isinstance(kp, torch.Tensor) else np.asarray(kp)
            if arr.ndim != 2 or arr.shape[1] != 3 or arr.shape[0] < cfg.n_keypoints:
                raise ValueError(f"keypoints must be [>= {cfg.n_keypoints}, 3], got {arr.shape}")
            nrm = pc_normalize(arr[: cfg.n_keypoints])
            normed.append(torch.from_numpy(nrm.astype(np.float32)))
            graphs.append(knn_graph(nrm, cfg.graph_k))
        # plain (non-persistent) buffers: NOT part of the state_dict, like the official code
        self.register_buffer("keypoints_normed", torch.stack(normed), persistent=False)
        self.register_buffer("knn_idx", torch.stack(graphs), persistent=False)

    @property
    def n_objects(self) -> int:
        return int(self.knn_idx.shape[0])

    def set_factorised_edgeconv(self, on: bool = True) -> "PoseNetGNNskip":
        for m in self.modules():
            if isinstance(m, EdgeConv):
                m.factorised = on
        return self

    def forward_batch(self, x: torch.Tensor, obj_index: int = 0,
                      stages: Optional[int] = None) -> Dict[str, torch.Tensor]:
        """``stages`` limits the active refinement stages (official progressive training; 0 =
        the init head only, as in the pretraining; then ``seg_logits`` is None)."""
        cfg = self.cfg
        n_stages = cfg.stages if stages is None else stages
        if not 0 <= n_stages <= cfg.stages:
            raise ValueError(f"stages must be in 0..{cfg.stages}")
        if x.dim() != 4 or x.shape[1] != 3 or x.shape[2] != cfg.input_size or x.shape[3] != cfg.input_size:
            raise ValueError(f"input must be [B,3,{cfg.input_size},{cfg.input_size}], got {tuple(x.shape)}")
        if not 0 <= obj_index < self.n_objects:
            raise IndexError(f"obj_index {obj_index} out of range 0..{self.n_objects - 1}")
        idx = self.knn_idx[obj_index]
        b = x.shape[0]
        n = cfg.n_keypoints
        ib = cfg.init_bits

        feats = self.init_net.img_backbone(x)
        f4 = feats[3]
        emb = self.init_net.conv1x1(f4).reshape(b, n, cfg.init_dim)  # row-major 8x8 per keypoint
        g = emb.transpose(1, 2)  # [B, init_dim, N]
        for layer in self.init_net.pre_query_block:
            g = layer(g, idx)
        graph_feat = g.transpose(1, 2)  # [B, N, init_dim]
        init_logits = self.init_net.mlp(graph_feat)  # [B, N, 1+2ib]
        roi_logits = init_logits[:, :, 0]
        x_bits = [init_logits[:, :, 1 + t] for t in range(ib)]
        y_bits = [init_logits[:, :, 1 + ib + t] for t in range(ib)]
        x_id = torch.zeros(b, n, dtype=torch.int64, device=x.device)
        y_id = torch.zeros_like(x_id)
        for t in range(ib):
            x_id = 2 * x_id + (x_bits[t] > 0).to(torch.int64)
            y_id = 2 * y_id + (y_bits[t] > 0).to(torch.int64)
        roi_bit = (roi_logits > 0).to(x.dtype)

        skips = [None, feats[2], feats[1], feats[0]]
        up = None
        for s in range(n_stages):
            inp = f4 if s == 0 else torch.cat([up, skips[s]], dim=1)
            up = self.up_net[s](inp)
            logits, graph_feat = self.refine_net[s](up, x_id, y_id, roi_bit, graph_feat, idx)
            x_bits.append(logits[:, :, 0])
            y_bits.append(logits[:, :, 1])
            x_id = 2 * x_id + (logits[:, :, 0] > 0).to(torch.int64)
            y_id = 2 * y_id + (logits[:, :, 1] > 0).to(torch.int64)
        seg = self.seg_block(up) if up is not None else None
        return {
            "roi_logits": roi_logits,
            "x_logits": torch.stack(x_bits, dim=1),
            "y_logits": torch.stack(y_bits, dim=1),
            "seg_logits": seg,
            "x_id": x_id,
            "y_id": y_id,
        }

    def forward(self, x: torch.Tensor, obj_index: int = 0) -> Dict[str, torch.Tensor]:
        """x [1,3,H,W] -> roi_logits [N], x_logits/y_logits [code_bits,N] (MSB first),
        seg_logits [2,G,G], x_id/y_id [N] int64."""
        if x.dim() != 4 or x.shape[0] != 1:
            raise ValueError("forward takes a batch of exactly 1; use forward_batch for more")
        out = self.forward_batch(x, obj_index)
        return {k: v[0] for k, v in out.items()}


def build_model(backbone: str, keypoints_list: Sequence, **config) -> PoseNetGNNskip:
    """Build the reference network (random PyTorch default init, eval mode)."""
    cfg = default_config(backbone, **config)
    model = PoseNetGNNskip(cfg, keypoints_list)
    return model.eval()
