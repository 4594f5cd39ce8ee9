"""Safe loading of official CheckerPose checkpoints (R19): `torch.load(map_location="cpu",
weights_only=True)` inside `torch.serialization.safe_globals(CHECKPOINT_SAFE_GLOBALS)`.

The only non-tensor object in the official files is `best_score`, a numpy.float64, pickled as
`numpy.core.multiarray.scalar(numpy.dtype('f8'), bytes)` (numpy 1.x writers, as in the 2023
checkpoints) or `numpy._core.multiarray.scalar` (numpy 2.x writers); the dtype's BUILD needs
`numpy.dtypes.Float64DType` on numpy >= 1.25. The allow-list holds just that; anything else in
the pickle is refused, and there is no fallback to unsafe loading.

    load_checkpoint(path)             the official dict (a bare state_dict comes back wrapped
                                      as {'model_state_dict': sd}); ValueError if neither
    load_checkpoint_bytes(raw, name)  the state_dict of checkpoint bytes (`convert`): every
                                      failure is a one-line ConvertError
"""

import io
import os
import warnings

import numpy as np

from . import ConvertError

__all__ = ["CHECKPOINT_SAFE_GLOBALS", "checkpoint_safe_globals", "load_checkpoint", "load_checkpoint_bytes"]


def checkpoint_safe_globals():
    """The allow-list `torch.load(weights_only=True)` needs for official checkpoints."""
    try:
        from numpy._core.multiarray import scalar  # numpy >= 2
    except ImportError:  # pragma: no cover - numpy 1.x
        from numpy.core.multiarray import scalar
    allow = [scalar, (scalar, "numpy.core.multiarray.scalar"), (scalar, "numpy._core.multiarray.scalar"),
             np.dtype]
    f64 = getattr(getattr(np, "dtypes", None), "Float64DType", None)
    if f64 is not None:
        allow.append(f64)
    return allow


CHECKPOINT_SAFE_GLOBALS = checkpoint_safe_globals()


def _torch_load(f):
    import torch
    with torch.serialization.safe_globals(CHECKPOINT_SAFE_GLOBALS):
        return torch.load(f, map_location="cpu", weights_only=True)


def load_checkpoint(path: "os.PathLike[str] | str") -> dict:
    """The official checkpoint dict of `path` (a bare state_dict is wrapped as
    ``{'model_state_dict': sd}``), loaded with the minimal allow-list."""
    import torch
    obj = _torch_load(path)
    if isinstance(obj, dict) and "model_state_dict" in obj:
        return obj
    if isinstance(obj, dict) and all(isinstance(v, torch.Tensor) for v in obj.values()):
        return {"model_state_dict": obj}
    raise ValueError(f"{path}: not a CheckerPose checkpoint (no model_state_dict)")


def one_line_error(exc):
    text = str(exc)
    for line in text.splitlines():
        if "GLOBAL" in line or "Unsupported" in line:  # torch's weights-only refusal line
            return line.strip().replace("WeightsUnpickler error: ", "")
    lines = [l.strip() for l in text.splitlines() if l.strip()]
    return "%s: %s" % (type(exc).__name__, lines[0] if lines else "")


def load_checkpoint_bytes(raw, name="checkpoint"):
    """The state_dict (key -> torch.Tensor, file order) of checkpoint bytes, loaded safely."""
    import torch
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # keep the one-line error contract of the CLI
            obj = _torch_load(io.BytesIO(raw))
    except Exception as e:  # weights-only refusals, bad zips, truncated files: no fallback
        raise ConvertError("%s: refused to load with torch.load(weights_only=True): %s"
                           % (name, one_line_error(e))) from None
    if isinstance(obj, dict) and "model_state_dict" in obj:
        sd = obj["model_state_dict"]
    else:
        sd = obj
    if not isinstance(sd, dict) or not sd:
        raise ConvertError("%s: neither a CheckerPose checkpoint dict with 'model_state_dict' nor a "
                           "state_dict" % name)
    for k, v in sd.items():
        if not isinstance(k, str) or not isinstance(v, torch.Tensor):
            raise ConvertError("%s: state_dict entry %r is not a named tensor" % (name, k))
    return sd
