"""The tensor schema of a `.ckpw` file: which tensors a config implies (FORMAT.md §5, §6).

Two lists are derived from a config dict:

* `official_state_dict_spec(config)`: the state_dict of the official PyTorch model
  (`PoseNet_GNNskip`, keys with the `init_net.img_backbone.` prefix, BatchNorm layers with their
  five entries) as (key, shape, dtype) with dtype "float32" / "int64". For the two official
  configurations it reproduces `tests/data/official-state-dict-*.txt` line for line; it is
  what converter tests build fake checkpoints from.
* `expected_tensors(config)`: what the `.ckpw` file must hold, as (name, dtype_id, shape),
  in directory order: the official list with the renaming and BN-folding rules of FORMAT §6
  applied, then the three keypoint tensors. This is FORMAT §6.1, derived independently of
  the C table in lib/schema.c (tests compare both against the official listings).
  Every weight (each entry before the keypoint tensors) is listed as F32 and may also be
  stored as F16 (`dtype_accepted`); the keypoint tensors have exactly their dtype.

The writer and the independent reader both check files against `expected_tensors`; the BN
rule (`bn_source_layer`) is shared with `convert.fold_bn`. Nothing here imports numpy or torch.

Config dicts use the field names of FORMAT §4 (see `default_config`). The backbone layer
lists are fixed by the backbone; the heads depend on n_keypoints, init_bits, code_bits,
num_filters, init/refine GNN layer counts, query_dims and input_size.
"""

from . import (BACKBONE_HRNET_W18, BACKBONE_IDS, BACKBONE_NAMES, BACKBONE_RESNET18,
               BACKBONE_RESNET34, DTYPE_F16, DTYPE_F32, DTYPE_I32, RESNET_BLOCKS, RESNET_DEFAULT_WIDTH, KEYPOINTS_KNN, KEYPOINTS_MM, KEYPOINTS_NORMALIZED)
from .. import __version__

OFFICIAL_PREFIX = "init_net.img_backbone."
CKPW_PREFIX = "backbone."
BN_SUFFIXES = ("weight", "bias", "running_mean", "running_var", "num_batches_tracked")
# Layers whose weight is [in, out, kh, kw] (ConvTranspose2d); every other weight is [out, ...].
CONV_TRANSPOSE_LAYERS = frozenset({"up_net.0.0"})


def resnet_width(config):
    """The base width w of a ResNet backbone (config backbone_width, 0 = official 64)."""
    return int(config.get("backbone_width", 0)) or RESNET_DEFAULT_WIDTH


def feature_channels(config):
    """Channels of the backbone feature maps F1..F4 (doc/network.md §2.2)."""
    if config["backbone"] == BACKBONE_HRNET_W18:
        return (128, 256, 512, 1024)
    w = resnet_width(config)
    return (w, 2 * w, 4 * w, 8 * w)

MAX_STAGES = 3  # FORMAT §6.1: 1 <= S <= 3 in v1 (up_net.s, s >= 1, concatenates F3, F2)

OFFICIAL_MEAN = (0.485, 0.456, 0.406)
OFFICIAL_STD = (0.229, 0.224, 0.225)


def default_config(backbone="hrnet_w18", **overrides):
    """The official CheckerPose configuration (doc/network.md §1) as a config dict."""
    if isinstance(backbone, str):
        backbone = BACKBONE_IDS[backbone]
    cfg = {
        "config_size": 1024,
        "arch": 1,
        "backbone": backbone,
        "backbone_width": 0,
        "n_keypoints": 512,
        "graph_k": 20,
        "init_bits": 3,
        "code_bits": 6,
        "local_k": 2,
        "num_filters": 256,
        "init_gnn_layers": 2,
        "refine_gnn_layers": 3,
        "query_dims": [256, 256, 64],
        "input_size": 256,
        "channel_order": 1,
        "n_objects": 1,
        "flags": 0,
        "edge_slope": 0.2,
        "mlp_slope": 0.01,
        "padding_ratio": 1.5,
        "mean": list(OFFICIAL_MEAN),
        "std": list(OFFICIAL_STD),
        "obj_ids": [1],
        "diameter_mm": [0.0],
        "self_occlusion": [[0.0, 0.0, 0.0]],
        "converter_version": "checkerpose-weights " + __version__,
        "torch_version": "",
        "source_sha256": "0" * 64,
    }
    for k, v in overrides.items():
        if k not in cfg:
            raise KeyError("unknown config field %r" % k)
        cfg[k] = v
    if isinstance(cfg["backbone"], str):
        cfg["backbone"] = BACKBONE_IDS[cfg["backbone"]]
    return cfg


# ---- official state_dict generators -------------------------------------------------------

class _Spec:
    def __init__(self):
        self.items = []

    def conv(self, name, out_c, in_c, k, bias=False):
        kh, kw = (k, k) if isinstance(k, int) else k
        self.items.append((name + ".weight", (out_c, in_c, kh, kw), "float32"))
        if bias:
            self.items.append((name + ".bias", (out_c,), "float32"))

    def conv_transpose(self, name, in_c, out_c, k):
        self.items.append((name + ".weight", (in_c, out_c, k, k), "float32"))

    def linear(self, name, out_f, in_f):
        self.items.append((name + ".weight", (out_f, in_f), "float32"))
        self.items.append((name + ".bias", (out_f,), "float32"))

    def bn(self, name, c):
        for s in BN_SUFFIXES[:4]:
            self.items.append(("%s.%s" % (name, s), (c,), "float32"))
        self.items.append((name + ".num_batches_tracked", (), "int64"))


def _conv_bn(sp, p, i, out_c, in_c, k):
    """conv<i> (no bias) and its batch norm bn<i>, the unit of the residual blocks."""
    sp.conv("%s.conv%d" % (p, i), out_c, in_c, k)
    sp.bn("%s.bn%d" % (p, i), out_c)


def _downsample(sp, p, out_c, in_c):
    sp.conv(p + ".downsample.0", out_c, in_c, 1)
    sp.bn(p + ".downsample.1", out_c)


def _bottleneck(sp, p, in_c, planes, downsample):
    out_c = planes * 4
    for i, (o, c, k) in enumerate(((planes, in_c, 1), (planes, planes, 3), (out_c, planes, 1)), 1):
        _conv_bn(sp, p, i, o, c, k)
    if downsample:
        _downsample(sp, p, out_c, in_c)


def _basic_block(sp, p, in_c, out_c, downsample):
    _conv_bn(sp, p, 1, out_c, in_c, 3)
    _conv_bn(sp, p, 2, out_c, out_c, 3)
    if downsample:
        _downsample(sp, p, out_c, in_c)


def _hrnet_transition(sp, p, prev, new):
    for i, c in enumerate(new):
        if i < len(prev):
            if prev[i] != c:
                sp.conv("%s.%d.0" % (p, i), c, prev[i], 3)
                sp.bn("%s.%d.1" % (p, i), c)
        else:
            steps = i + 1 - len(prev)
            for j in range(steps):
                in_c = prev[-1]
                out_c = c if j == steps - 1 else in_c
                sp.conv("%s.%d.%d.0" % (p, i, j), out_c, in_c, 3)
                sp.bn("%s.%d.%d.1" % (p, i, j), out_c)


def _hrnet_stage(sp, p, n_modules, chans, n_blocks=4):
    n = len(chans)
    for m in range(n_modules):
        mp = "%s.%d" % (p, m)
        for b, c in enumerate(chans):
            for k in range(n_blocks):
                _basic_block(sp, "%s.branches.%d.%d" % (mp, b, k), c, c, False)
        for i in range(n):
            for j in range(n):
                fp = "%s.fuse_layers.%d.%d" % (mp, i, j)
                if j > i:
                    sp.conv(fp + ".0", chans[i], chans[j], 1)
                    sp.bn(fp + ".1", chans[i])
                elif j < i:
                    for k in range(i - j):
                        last = k == i - j - 1
                        out_c = chans[i] if last else chans[j]
                        sp.conv("%s.%d.0" % (fp, k), out_c, chans[j], 3)
                        sp.bn("%s.%d.1" % (fp, k), out_c)


def _hrnet_w18(sp, p):
    """timm hrnet_w18, features_only (HighResolutionNetFeatures, feature_location 'incre')."""
    sp.conv(p + "conv1", 64, 3, 3)
    sp.bn(p + "bn1", 64)
    sp.conv(p + "conv2", 64, 64, 3)
    sp.bn(p + "bn2", 64)
    in_c = 64
    for b in range(4):
        _bottleneck(sp, "%slayer1.%d" % (p, b), in_c, 64, b == 0)
        in_c = 256
    _hrnet_transition(sp, p + "transition1", [256], [18, 36])
    _hrnet_stage(sp, p + "stage2", 1, [18, 36])
    _hrnet_transition(sp, p + "transition2", [18, 36], [18, 36, 72])
    _hrnet_stage(sp, p + "stage3", 4, [18, 36, 72])
    _hrnet_transition(sp, p + "transition3", [18, 36, 72], [18, 36, 72, 144])
    _hrnet_stage(sp, p + "stage4", 3, [18, 36, 72, 144])
    for i, (c, planes) in enumerate(zip([18, 36, 72, 144], [32, 64, 128, 256])):
        _bottleneck(sp, "%sincre_modules.%d.0" % (p, i), c, planes, True)


def _resnet(sp, p, config):
    """timm resnet18 / resnet34 (features_only) of base width w."""
    w = resnet_width(config)
    sp.conv(p + "conv1", w, 3, 7)
    sp.bn(p + "bn1", w)
    in_c = w
    for li, n_blocks in enumerate(RESNET_BLOCKS[config["backbone"]]):
        c = w << li
        for b in range(n_blocks):
            _basic_block(sp, "%slayer%d.%d" % (p, li + 1, b), in_c, c, b == 0 and in_c != c)
            in_c = c


_BACKBONES = {BACKBONE_HRNET_W18: lambda sp, p, config: _hrnet_w18(sp, p),
              BACKBONE_RESNET34: _resnet, BACKBONE_RESNET18: _resnet}


def stages_of(config):
    return config["code_bits"] - config["init_bits"]


def init_dim_of(config):
    side = config["input_size"] // 32
    return side * side


def structural_problem(config):
    """A reason why the config cannot describe a v1 network (FORMAT §5, §6.1), or None.

    Only the relations the layer lists depend on (v1: 1..3 stages, query_dims[0] ==
    num_filters, a multiple of 4); the per-field ranges of §4 are the reader's business.
    """
    bb = config.get("backbone")
    if bb not in _BACKBONES:
        return "backbone %r is not one of %s" % (bb, sorted(BACKBONE_NAMES))
    bw = int(config.get("backbone_width", 0))
    if bb == BACKBONE_HRNET_W18 and bw:
        return "backbone_width %d is not allowed for hrnet_w18 (must be 0)" % bw
    if bw and (bw % 8 or not 8 <= bw <= 256):
        return "backbone_width %d is not 0 or a multiple of 8 in 8..256" % bw
    side = config["input_size"] // 32
    if config["input_size"] % 32 or side < 1:
        return "input_size %d is not a positive multiple of 32" % config["input_size"]
    if (1 << config["init_bits"]) != side:
        return ("2^init_bits = %d but the F4 grid is input_size/32 = %d"
                % (1 << config["init_bits"], side))
    s = stages_of(config)
    if not 1 <= s <= MAX_STAGES:
        return ("refinement stages = code_bits - init_bits = %d, must be 1..%d"
                % (s, MAX_STAGES))
    if (1 << config["code_bits"]) != (config["input_size"] // 16) << (s - 1):
        return "2^code_bits != input_size/16 * 2^(stages-1)"
    f = config["num_filters"]
    if f < 4 or f % 4:
        return "num_filters %d is not a positive multiple of 4 (4 patch samples of F/4)" % f
    if config["query_dims"][0] != f:
        return "query_dims[0] = %d must equal num_filters = %d" % (config["query_dims"][0], f)
    return None


def official_state_dict_spec(config):
    """[(key, shape, dtype_str)] of the official PyTorch state_dict for this config."""
    why = structural_problem(config)
    if why:
        raise ValueError(why)
    bb = config["backbone"]
    feats = feature_channels(config)
    c4 = feats[-1]
    n = config["n_keypoints"]
    d0 = init_dim_of(config)
    f = config["num_filters"]
    q0, q1, q2 = config["query_dims"]
    n_stages = stages_of(config)
    sp = _Spec()
    _BACKBONES[bb](sp, OFFICIAL_PREFIX, config)
    sp.conv("init_net.conv1x1", n, c4, 1, bias=True)
    for l in range(config["init_gnn_layers"]):
        sp.conv("init_net.pre_query_block.%d.conv.0" % l, d0, 2 * d0, 1)
        sp.bn("init_net.pre_query_block.%d.conv.1" % l, d0)
    sp.linear("init_net.mlp", 1 + 2 * config["init_bits"], d0)
    for s in range(n_stages):
        p = "up_net.%d" % s
        if s == 0:
            sp.conv_transpose(p + ".0", c4, f, 3)
            sp.bn(p + ".1", f)
            sp.conv(p + ".3", f, f, 3)
            sp.bn(p + ".4", f)
            sp.conv(p + ".6", f, f, 3)
            sp.bn(p + ".7", f)
        else:
            sp.conv(p + ".1", f, f + feats[-s - 1], 3)
            sp.bn(p + ".2", f)
            sp.conv(p + ".4", f, f, 3)
            sp.bn(p + ".5", f)
    for s in range(n_stages):
        p = "refine_net.%d" % s
        sp.conv(p + ".local_feat_ext_block.patch_generator", f // 4, f, config["local_k"],
                bias=True)
        g = d0 if s == 0 else q0
        sp.linear(p + ".pre_graph_module.0", q0, q0 + g)
        sp.linear(p + ".pre_graph_module.2", q0, q0)
        for l in range(config["refine_gnn_layers"]):
            sp.conv("%s.pre_query_block.%d.conv.0" % (p, l), q0, 2 * q0, 1)
            sp.bn("%s.pre_query_block.%d.conv.1" % (p, l), q0)
        sp.linear(p + ".query_block.mlps.0", q1, q0)
        sp.linear(p + ".query_block.mlps.2", q2, q1)
        sp.linear(p + ".query_block.mlps.4", 2, q2)
    sp.conv("seg_block", 2, f, 1, bias=True)
    return sp.items


# ---- renaming and BN folding rules (FORMAT §6) --------------------------------------------

def rename(key):
    """Official state_dict key -> `.ckpw` tensor name."""
    if key.startswith(OFFICIAL_PREFIX):
        return CKPW_PREFIX + key[len(OFFICIAL_PREFIX):]
    return key


def bn_source_layer(bn_prefix):
    """The layer that feeds BatchNorm `bn_prefix`: `P.bnN` <- `P.convN`, `P.K` <- `P.(K-1)`.

    Returns None when neither rule applies.
    """
    head, _, last = bn_prefix.rpartition(".")
    if not head:
        return None
    if last.startswith("bn") and last[2:].isdigit():
        return "%s.conv%s" % (head, last[2:])
    if last.isdigit() and int(last) >= 1 and str(int(last)) == last:
        return "%s.%d" % (head, int(last) - 1)
    return None


def bn_prefixes(keys):
    """The BatchNorm layer prefixes among state_dict keys (those with a `.running_mean`)."""
    out = []
    for k in keys:
        if k.endswith(".running_mean"):
            out.append(k[: -len(".running_mean")])
    return out


def folded_spec(official):
    """Apply FORMAT §6 to [(key, shape, dtype_str)]: [(name, shape)] in directory order.

    A BN-fed layer keeps its `.weight` and gets a `.bias` [C_out] right after it (replacing
    its own bias, if it had one); the BN entries disappear; names are renamed.
    """
    keys = [k for k, _, _ in official]
    bns = bn_prefixes(keys)
    shapes = {k: s for k, s, _ in official}
    fed = {}
    for b in bns:
        src = bn_source_layer(b)
        if src is None or src + ".weight" not in shapes:
            raise ValueError("BatchNorm %r: no feeding layer found" % b)
        fed[src] = b
    bn_keys = {"%s.%s" % (b, s) for b in bns for s in BN_SUFFIXES}
    out = []
    for k, shape, _ in official:
        if k in bn_keys:
            continue
        layer, _, leaf = k.rpartition(".")
        if layer in fed and leaf == "bias":
            continue  # replaced by the folded bias emitted after the weight
        out.append((rename(k), tuple(shape)))
        if layer in fed and leaf == "weight":
            c_out = shape[1] if layer in CONV_TRANSPOSE_LAYERS else shape[0]
            out.append((rename(layer + ".bias"), (c_out,)))
    return out


def keypoint_tensors(config):
    n_obj = config["n_objects"]
    n = config["n_keypoints"]
    return [
        (KEYPOINTS_MM, DTYPE_F32, (n_obj, n, 3)),
        (KEYPOINTS_NORMALIZED, DTYPE_F32, (n_obj, n, 3)),
        (KEYPOINTS_KNN, DTYPE_I32, (n_obj, n, config["graph_k"])),
    ]


def f16_allowed(name):
    """Whether tensor `name` may be stored as F16 in place of F32 (FORMAT §6): every float
    weight; not the keypoint tensors (3D geometry in mm that feeds PnP stays F32; the k-NN
    table is I32)."""
    return name not in (KEYPOINTS_MM, KEYPOINTS_NORMALIZED, KEYPOINTS_KNN)


def dtype_accepted(name, expected, found):
    """Whether a tensor listed by `expected_tensors` as `expected` may have dtype `found`."""
    return found == expected or (found == DTYPE_F16 and expected == DTYPE_F32 and f16_allowed(name))


def expected_tensors(config):
    """[(name, dtype_id, shape)] that a file with this config must hold, in directory order."""
    weights = [(name, DTYPE_F32, shape) for name, shape in folded_spec(official_state_dict_spec(config))]
    return weights + keypoint_tensors(config)
