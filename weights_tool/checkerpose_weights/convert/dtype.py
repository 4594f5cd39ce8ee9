"""The storage dtype of a `.ckpw` file's float weights (FORMAT.md §6): F32 or F16.

`cast_weights` turns the float weights of a tensor list into float16 (round to nearest even,
numpy's `astype`) or back into float32 (exact); the keypoint tensors keep their dtypes (the 3D
keypoints in mm feed PnP and stay F32, the k-NN table is I32). A weight whose magnitude is
above the largest finite half (65504) is refused: it would be stored as Inf.

`recast` rewrites an existing file with another weight dtype, config and keypoints unchanged
(`python -m checkerpose_weights recast IN --dtype f16 --out OUT`); `convert --dtype f16` writes
F16 directly.
"""

import numpy as np

from ..format import schema

DTYPES = ("f32", "f16")
F16_MAX = 65504.0  # the largest finite IEEE binary16 value


class DtypeError(ValueError):
    pass


def cast_weights(tensors, dtype):
    """[(name, array)] with every float weight as float32 ('f32') or float16 ('f16')."""
    if dtype not in DTYPES:
        raise DtypeError("weight dtype %r is not one of %s" % (dtype, ", ".join(DTYPES)))
    out = []
    for name, arr in tensors:
        a = np.asarray(arr)
        if not schema.f16_allowed(name) or a.dtype.kind != "f":
            out.append((name, a))
            continue
        a32 = a.astype(np.float32)
        if dtype == "f32":
            out.append((name, a32))
            continue
        with np.errstate(invalid="ignore"):
            big = ~(np.abs(a32) <= F16_MAX)  # NaN included
        if big.any():
            k = int(np.flatnonzero(big.reshape(-1))[0])
            raise DtypeError("tensor '%s': element %d = %r does not fit in F16 (|v| <= %g); keep this "
                             "model in f32" % (name, k, float(a32.reshape(-1)[k]), F16_MAX))
        out.append((name, a32.astype(np.float16)))
    return out


def recast(src, out, dtype):
    """Rewrite `src` into `out` with float weights in `dtype`; returns the new file (CkpwFile)."""
    from ..format.reader import read_file
    from ..format.writer import write_ckpw
    f = read_file(src)
    tensors = cast_weights([(t.name, f.array(t.name)) for t in f.tensors], dtype)
    write_ckpw(out, dict(f.config), tensors)
    return read_file(out)


def add_recast_args(p):
    p.add_argument("file", help="the .ckpw file to read")
    p.add_argument("--dtype", required=True, choices=DTYPES, help="storage dtype of the float weights")
    p.add_argument("--out", required=True, help="the rewritten .ckpw (may be the input: written atomically)")
    return p


def run_recast(args):
    import os
    before = os.path.getsize(args.file)
    g = recast(args.file, args.out, args.dtype)
    n16 = sum(1 for t in g.tensors if t.dtype_name == "F16")
    print("%s: %d tensors (%d F16), %d -> %d bytes" % (args.out, len(g.tensors), n16, before,
                                                       os.path.getsize(args.out)))
    return 0
