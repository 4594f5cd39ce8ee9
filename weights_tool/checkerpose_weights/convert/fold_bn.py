"""Folding of eval-mode BatchNorm into the layer that feeds it (FORMAT.md §6).

With s = gamma / sqrt(running_var + eps) and b = beta - s * running_mean:

* Conv2d / EdgeConv 1x1 conv, W[o, i, kh, kw]:  W' = s[o] * W[o],        bias' = s * bias0 + b
* ConvTranspose2d, W[i, o, kh, kw]:             W'[:, o] = s[o] * W[:, o], bias' = s * bias0 + b

(bias0 = 0 when the layer has no bias). All arithmetic is float64; results are stored float32.

eps: PyTorch keeps a BatchNorm's eps in the module, not in the state_dict, so a checkpoint
does not carry it. Every BatchNorm of the official CheckerPose model uses the PyTorch default
1e-5 (doc/network.md §2.2), which is `DEFAULT_EPS`. `fold_state_dict` takes either one
eps for all layers or a dict {bn_prefix: eps} (missing prefixes fall back to DEFAULT_EPS).

Which layer feeds a BN is decided by the naming rule in `format.schema.bn_source_layer`; the
ConvTranspose layers are `format.schema.CONV_TRANSPOSE_LAYERS` (`up_net.0.0`).
"""

import numpy as np

from ..format import schema

__all__ = ["DEFAULT_EPS", "FoldError", "bn_scale_shift", "fold_conv", "fold_conv_transpose",
           "fold_edgeconv", "fold_state_dict"]

DEFAULT_EPS = 1e-5


class FoldError(ValueError):
    """The state_dict cannot be folded; the message names the layer."""


def bn_scale_shift(gamma, beta, mean, var, eps=DEFAULT_EPS):
    """(s, b) in float64 for one BatchNorm layer."""
    g = np.asarray(gamma, dtype=np.float64)
    be = np.asarray(beta, dtype=np.float64)
    mu = np.asarray(mean, dtype=np.float64)
    v = np.asarray(var, dtype=np.float64)
    if not (g.shape == be.shape == mu.shape == v.shape) or g.ndim != 1:
        raise FoldError("BatchNorm parameters have mismatched shapes %s %s %s %s"
                        % (g.shape, be.shape, mu.shape, v.shape))
    denom = v + float(eps)
    if not np.all(denom > 0):
        raise FoldError("running_var + eps is not positive")
    s = g / np.sqrt(denom)
    return s, be - s * mu


def _finish(w, bias, what):
    w32 = w.astype(np.float32)
    b32 = bias.astype(np.float32)
    if not (np.isfinite(w32).all() and np.isfinite(b32).all()):
        raise FoldError("%s: folded values are not finite (float32 overflow?)" % what)
    return w32, b32


def fold_conv(weight, gamma, beta, mean, var, eps=DEFAULT_EPS, bias=None, what="conv"):
    """Conv2d (or Linear) weight [out, ...] followed by BN(out): (W', bias') float32."""
    w = np.asarray(weight, dtype=np.float64)
    s, b = bn_scale_shift(gamma, beta, mean, var, eps)
    if w.ndim < 2 or w.shape[0] != s.shape[0]:
        raise FoldError("%s: weight %s has %s output channels, BatchNorm has %d"
                        % (what, w.shape, w.shape[0] if w.ndim else "no", s.shape[0]))
    bias0 = np.zeros_like(s) if bias is None else np.asarray(bias, dtype=np.float64)
    if bias0.shape != s.shape:
        raise FoldError("%s: bias shape %s does not match %s" % (what, bias0.shape, s.shape))
    w2 = w * s.reshape((-1,) + (1,) * (w.ndim - 1))
    return _finish(w2, s * bias0 + b, what)


def fold_conv_transpose(weight, gamma, beta, mean, var, eps=DEFAULT_EPS, bias=None, what="convtranspose"):
    """ConvTranspose2d weight [in, out, kh, kw] followed by BN(out): (W', bias') float32."""
    w = np.asarray(weight, dtype=np.float64)
    s, b = bn_scale_shift(gamma, beta, mean, var, eps)
    if w.ndim != 4 or w.shape[1] != s.shape[0]:
        raise FoldError("%s: weight %s has %s output channels (dim 1), BatchNorm has %d"
                        % (what, w.shape, w.shape[1] if w.ndim > 1 else "no", s.shape[0]))
    bias0 = np.zeros_like(s) if bias is None else np.asarray(bias, dtype=np.float64)
    if bias0.shape != s.shape:
        raise FoldError("%s: bias shape %s does not match %s" % (what, bias0.shape, s.shape))
    w2 = w * s.reshape(1, -1, 1, 1)
    return _finish(w2, s * bias0 + b, what)


def fold_edgeconv(weight, gamma, beta, mean, var, eps=DEFAULT_EPS, what="edgeconv"):
    """EdgeConv 1x1 conv W[o, 2C, 1, 1] (no bias) followed by BN(o).

    The same algebra as `fold_conv`; keeping the sign of s inside W' is what keeps the max
    over neighbours exact (max_j(s*a_j) with the scale folded in, FORMAT §6).
    """
    return fold_conv(weight, gamma, beta, mean, var, eps=eps, what=what)


def _eps_for(eps, prefix):
    if isinstance(eps, dict):
        return float(eps.get(prefix, DEFAULT_EPS))
    return float(eps)


def fold_state_dict(state, eps=DEFAULT_EPS, conv_transpose=schema.CONV_TRANSPOSE_LAYERS):
    """Fold every BatchNorm of an official state_dict and rename the keys.

    `state`: ordered mapping key -> numpy array (the official keys). Returns the ordered list
    [(ckpw_name, float32 array)]: in `state` order, BN entries removed, each BN-fed layer's
    folded `.bias` right after its `.weight`.
    """
    keys = list(state)
    present = set(keys)
    fed = {}
    for bn in schema.bn_prefixes(keys):
        for suffix in schema.BN_SUFFIXES[:4]:
            if "%s.%s" % (bn, suffix) not in present:
                raise FoldError("BatchNorm '%s' has no '%s' entry" % (bn, suffix))
        src = schema.bn_source_layer(bn)
        if src is None or src + ".weight" not in present:
            raise FoldError("BatchNorm '%s': its input layer '%s' has no weight in the state_dict"
                            % (bn, src))
        if src in fed:
            raise FoldError("layer '%s' feeds two BatchNorms ('%s', '%s')" % (src, fed[src], bn))
        fed[src] = bn
    bn_keys = {"%s.%s" % (b, s) for b in fed.values() for s in schema.BN_SUFFIXES}
    out = []
    for k in keys:
        if k in bn_keys:
            continue
        layer, _, leaf = k.rpartition(".")
        if layer in fed:
            if leaf == "bias":
                continue
            if leaf != "weight":
                raise FoldError("unexpected entry '%s' on a BatchNorm-fed layer" % k)
            bn = fed[layer]
            args = [state["%s.%s" % (bn, s)] for s in ("weight", "bias", "running_mean", "running_var")]
            bias0 = state.get(layer + ".bias")
            fold = fold_conv_transpose if layer in conv_transpose else fold_conv
            w, b = fold(state[k], *args, eps=_eps_for(eps, bn), bias=bias0, what=layer)
            out.append((schema.rename(k), w))
            out.append((schema.rename(layer + ".bias"), b))
            continue
        a = np.asarray(state[k])
        if a.dtype.kind != "f":
            raise FoldError("entry '%s' has dtype %s; only BatchNorm counters may be integers" % (k, a.dtype))
        out.append((schema.rename(k), np.asarray(a, dtype=np.float32)))
    return out
