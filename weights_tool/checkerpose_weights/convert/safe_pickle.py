"""Restricted unpickler for the official FPS keypoint files.

The official ``fps_202212/obj_XXXXXX.pkl`` files are plain pickles (``mmcv.dump``) of
``{"npoint": 4096, "id": [...np.int64...], "xyz": float64 array [4096, 3] (mm)}``.
Unpickling an untrusted file with :mod:`pickle` can run arbitrary code, so this module
resolves only an allow-list of numpy array / scalar / dtype reconstruction globals
(under both the numpy 1.x ``numpy.core`` and numpy 2.x ``numpy._core`` names); every
other global (``os.system``, ``builtins.eval``, ...) raises :class:`UnsafePickleError`
before anything is called.  The allowed callables are wrapped so that they can only
build numpy arrays, dtypes and numeric scalars.

`write_fps_pkl` writes that format (a plain pickle, like ``mmcv.dump``), for the synthetic
keypoints of `make-keypoints` and the keypoints of `train`.
"""

from __future__ import annotations

import importlib
import io
import os
import pickle
import warnings
from typing import Any, Dict

import numpy as np

__all__ = ["UnsafePickleError", "RestrictedUnpickler", "safe_loads", "safe_load", "load_fps_pkl",
           "write_fps_pkl", "MAX_PKL_BYTES"]

MAX_PKL_BYTES = 256 * 1024 * 1024


class UnsafePickleError(pickle.UnpicklingError):
    """Raised for a pickle that references a global outside the allow-list."""


def _numpy_attr(name: str, *modules: str) -> Any:
    for mod in modules:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                m = importlib.import_module(mod)
            return getattr(m, name)
        except (ImportError, AttributeError):
            continue
    raise ImportError(f"numpy has no {name} in {modules}")


_real_reconstruct = _numpy_attr("_reconstruct", "numpy._core.multiarray", "numpy.core.multiarray")
_real_scalar = _numpy_attr("scalar", "numpy._core.multiarray", "numpy.core.multiarray")
_real_frombuffer = _numpy_attr("_frombuffer", "numpy._core.numeric", "numpy.core.numeric")


class _NdarrayToken:
    """Stands for ``numpy.ndarray`` inside the pickle: usable only as ``_reconstruct``'s
    class argument (calling ``ndarray(shape)`` directly could allocate arbitrary memory)."""

    def __call__(self, *args, **kwargs):
        raise UnsafePickleError("numpy.ndarray may not be called directly")

    def __repr__(self) -> str:  # pragma: no cover
        return "<numpy.ndarray token>"


_NDARRAY = _NdarrayToken()


def _check_dtype(dt: Any) -> np.dtype:
    if not isinstance(dt, np.dtype):
        raise UnsafePickleError(f"expected a numpy dtype, got {type(dt).__name__}")
    if dt.hasobject:
        raise UnsafePickleError("object dtypes are not allowed")
    return dt


def _safe_reconstruct(cls: Any, shape: Any, typecode: Any) -> np.ndarray:
    if cls is not _NDARRAY:
        raise UnsafePickleError("_reconstruct may only build numpy.ndarray")
    if not isinstance(shape, tuple) or any(not isinstance(s, int) or s < 0 or s > 16 for s in shape):
        raise UnsafePickleError("unexpected _reconstruct shape")
    if typecode not in (b"b", "b"):
        raise UnsafePickleError("unexpected _reconstruct typecode")
    return _real_reconstruct(np.ndarray, shape, typecode)


def _safe_dtype(obj: Any, align: Any = False, copy: Any = False) -> np.dtype:
    if not isinstance(obj, str) or len(obj) > 8:
        raise UnsafePickleError("numpy.dtype only from a short type string")
    dt = np.dtype(obj, align=bool(align), copy=bool(copy))
    return _check_dtype(dt)


def _safe_scalar(dtype: Any, data: Any = None) -> Any:
    _check_dtype(dtype)
    if not isinstance(data, (bytes, bytearray)) or len(data) != dtype.itemsize:
        raise UnsafePickleError("numpy scalar payload has the wrong size")
    return _real_scalar(dtype, bytes(data))


def _safe_frombuffer(buf: Any, dtype: Any, shape: Any, order: Any) -> np.ndarray:
    _check_dtype(dtype)
    if not isinstance(buf, (bytes, bytearray, pickle.PickleBuffer)):
        raise UnsafePickleError("_frombuffer needs an in-band byte buffer")
    if order not in ("C", "F"):
        raise UnsafePickleError("bad array order")
    return _real_frombuffer(buf, dtype, shape, order)


def _safe_codecs_encode(obj: Any, encoding: Any = "utf-8", errors: Any = "strict") -> bytes:
    # protocol 2 writes bytes objects as _codecs.encode(str, 'latin1')
    if not isinstance(obj, str) or encoding not in ("latin1", "latin-1") or errors != "strict":
        raise UnsafePickleError("_codecs.encode only for latin1 byte strings")
    return obj.encode("latin1")


_ALLOWED: Dict[tuple, Any] = {
    ("numpy._core.multiarray", "_reconstruct"): _safe_reconstruct,
    ("numpy.core.multiarray", "_reconstruct"): _safe_reconstruct,
    ("numpy._core.multiarray", "scalar"): _safe_scalar,
    ("numpy.core.multiarray", "scalar"): _safe_scalar,
    ("numpy._core.numeric", "_frombuffer"): _safe_frombuffer,
    ("numpy.core.numeric", "_frombuffer"): _safe_frombuffer,
    ("numpy", "ndarray"): _NDARRAY,
    ("numpy", "dtype"): _safe_dtype,
    ("_codecs", "encode"): _safe_codecs_encode,
}


class RestrictedUnpickler(pickle.Unpickler):
    """Unpickler that resolves only the numpy array allow-list (see module docstring)."""

    def find_class(self, module: str, name: str) -> Any:  # noqa: D401
        try:
            return _ALLOWED[(module, name)]
        except KeyError:
            raise UnsafePickleError(f"global {module}.{name} is not allowed in a keypoint pickle") from None

    def persistent_load(self, pid: Any) -> Any:
        raise UnsafePickleError("persistent ids are not allowed")


def safe_loads(data: bytes) -> Any:
    if len(data) > MAX_PKL_BYTES:
        raise UnsafePickleError("pickle too large")
    return RestrictedUnpickler(io.BytesIO(data)).load()


def safe_load(path: "os.PathLike[str] | str") -> Any:
    size = os.path.getsize(path)
    if size > MAX_PKL_BYTES:
        raise UnsafePickleError(f"{path}: pickle too large ({size} bytes)")
    with open(path, "rb") as fh:
        return safe_loads(fh.read())


def load_fps_pkl(path: "os.PathLike[str] | str") -> dict:
    """Load an official FPS keypoint pickle safely and validate it.

    Returns ``{"npoint": int, "id": int64 array [n] (or None if absent), "xyz": float64
    array [n, 3] in mm}``.  Raises :class:`UnsafePickleError` for forbidden content and
    :class:`ValueError` for a well-formed pickle with the wrong structure.
    """
    obj = safe_load(path)
    if not isinstance(obj, dict):
        raise ValueError(f"{path}: expected a dict, got {type(obj).__name__}")
    if "xyz" not in obj:
        raise ValueError(f"{path}: no 'xyz' entry")
    xyz = obj["xyz"]
    if isinstance(xyz, list):
        xyz = np.asarray(xyz)
    if not isinstance(xyz, np.ndarray) or xyz.ndim != 2 or xyz.shape[1] != 3 or xyz.shape[0] < 1:
        raise ValueError(f"{path}: 'xyz' must be an array [n, 3]")
    if xyz.dtype.kind not in "fiu":
        raise ValueError(f"{path}: 'xyz' must be numeric")
    xyz = xyz.astype(np.float64)
    if not np.all(np.isfinite(xyz)):
        raise ValueError(f"{path}: 'xyz' has non-finite values")
    n = xyz.shape[0]
    npoint = obj.get("npoint", n)
    if isinstance(npoint, np.integer):
        npoint = int(npoint)
    if not isinstance(npoint, int) or isinstance(npoint, bool) or npoint != n:
        raise ValueError(f"{path}: 'npoint' ({npoint!r}) does not match len(xyz) ({n})")
    ids = obj.get("id")
    if ids is not None:
        arr = np.asarray(ids)
        if arr.dtype.kind not in "iu" or arr.shape != (n,):
            raise ValueError(f"{path}: 'id' must be {n} integers")
        ids = arr.astype(np.int64)
    return {"npoint": npoint, "id": ids, "xyz": xyz}


def write_fps_pkl(path: "os.PathLike[str] | str", fps: dict, protocol: int = 4) -> None:
    """Plain pickle like ``mmcv.dump`` (default protocol 4)."""
    with open(path, "wb") as fh:
        pickle.dump({"npoint": int(fps["npoint"]), "id": np.asarray(fps["id"], dtype=np.int64),
                     "xyz": np.asarray(fps["xyz"], dtype=np.float64)}, fh, protocol=protocol)
