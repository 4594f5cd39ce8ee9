"""The restricted unpickler for FPS keypoint files."""

import os
import pickle
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from checkerpose_weights.convert.safe_pickle import (  # noqa: E402
    UnsafePickleError,
    load_fps_pkl,
    safe_loads,
    write_fps_pkl,
)
from checkerpose_weights.reference.synthetic import make_keypoints  # noqa: E402


def _official(n=64, seed=0):
    rng = np.random.default_rng(seed)
    return {"npoint": n, "id": rng.permutation(10 * n)[:n].astype(np.int64),
            "xyz": rng.normal(size=(n, 3)) * 50.0}


@pytest.mark.parametrize("protocol", [2, 3, 4, 5])
def test_official_format_loads(tmp_path, protocol):
    d = _official()
    p = tmp_path / "obj_000001.pkl"
    p.write_bytes(pickle.dumps(d, protocol=protocol))
    got = load_fps_pkl(p)
    assert got["npoint"] == 64
    assert got["xyz"].dtype == np.float64 and np.array_equal(got["xyz"], d["xyz"])
    assert got["id"].dtype == np.int64 and np.array_equal(got["id"], d["id"])


def test_id_as_list_of_numpy_int64(tmp_path):
    # mmcv.dump of the official script: "id" is a list of np.int64 vertex indices
    d = _official()
    d["id"] = [np.int64(v) for v in d["id"]]
    p = tmp_path / "a.pkl"
    p.write_bytes(pickle.dumps(d, protocol=4))
    got = load_fps_pkl(p)
    assert got["id"].dtype == np.int64 and got["id"].tolist() == [int(v) for v in d["id"]]


def test_numpy1_global_names_load(tmp_path):
    # files written under numpy 1.x name numpy.core.multiarray instead of numpy._core
    raw = pickle.dumps(_official(), protocol=2)
    assert b"numpy._core.multiarray\n_reconstruct" in raw
    old = raw.replace(b"numpy._core.multiarray\n", b"numpy.core.multiarray\n")
    p = tmp_path / "np1.pkl"
    p.write_bytes(old)
    assert np.array_equal(load_fps_pkl(p)["xyz"], _official()["xyz"])


def test_make_keypoints_writes_official_format(tmp_path):
    p = tmp_path / "kp.pkl"
    write_fps_pkl(p, make_keypoints(0, 300))
    with open(p, "rb") as fh:  # plain pickle: a plain dict of numpy arrays
        obj = pickle.load(fh)
    assert type(obj) is dict and set(obj) == {"npoint", "id", "xyz"}
    assert obj["npoint"] == 300 and obj["id"].dtype == np.int64
    assert obj["xyz"].shape == (300, 3) and obj["xyz"].dtype == np.float64
    assert np.array_equal(load_fps_pkl(p)["xyz"], obj["xyz"])


class _Evil:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


class _EvalEvil:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (eval, (f"open({str(self.marker)!r}, 'w').close()",))


@pytest.mark.parametrize("protocol", [0, 2, 4, 5])
@pytest.mark.parametrize("evil", [_Evil, _EvalEvil])
def test_non_allowlisted_global_refused(tmp_path, protocol, evil):
    marker = tmp_path / "pwned"
    d = _official()
    d["xyz"] = evil(marker)
    p = tmp_path / "evil.pkl"
    p.write_bytes(pickle.dumps(d, protocol=protocol))
    with pytest.raises(UnsafePickleError):
        load_fps_pkl(p)
    assert not marker.exists()


def test_other_globals_refused():
    for mod, name in [("numpy", "load"), ("numpy", "frombuffer"), ("builtins", "getattr"),
                      ("subprocess", "Popen"), ("numpy.testing", "assert_"), ("torch", "load")]:
        raw = b"\x80\x02c" + mod.encode() + b"\n" + name.encode() + b"\n."
        with pytest.raises(UnsafePickleError):
            safe_loads(raw)


def test_allowed_callables_are_restricted():
    import codecs

    # _codecs.encode only as protocol 2 writes bytes (latin1), not e.g. zlib/bz2
    payload = pickle.dumps(codecs.encode(b"x" * 10, "zlib_codec"), protocol=2)
    assert safe_loads(payload) == codecs.encode(b"x" * 10, "zlib_codec")
    bomb = b"\x80\x02c_codecs\nencode\nX\x03\x00\x00\x00abcX\n\x00\x00\x00zlib_codec\x86R."
    with pytest.raises(UnsafePickleError):
        safe_loads(bomb)
    # numpy.ndarray cannot be called directly (arbitrary allocation)
    direct = b"\x80\x02cnumpy\nndarray\nJ\x00\xe1\xf5\x05\x85R."
    with pytest.raises(UnsafePickleError):
        safe_loads(direct)
    # object arrays are refused
    obj_arr = pickle.dumps(np.array([1, "a"], dtype=object), protocol=4)
    with pytest.raises(UnsafePickleError):
        safe_loads(obj_arr)


def test_structure_validated(tmp_path):
    p = tmp_path / "x.pkl"
    for bad in [[1, 2, 3], {"npoint": 4}, {"xyz": np.zeros((4, 2))},
                {"npoint": 5, "xyz": np.zeros((4, 3))},
                {"npoint": 4, "xyz": np.full((4, 3), np.nan)},
                {"npoint": 4, "id": np.arange(3), "xyz": np.zeros((4, 3))}]:
        p.write_bytes(pickle.dumps(bad, protocol=4))
        with pytest.raises(ValueError):
            load_fps_pkl(p)
