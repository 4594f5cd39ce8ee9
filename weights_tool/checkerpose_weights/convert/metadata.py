"""Per-object metadata of a v1.1 `.ckpw` file (FORMAT §4.1): recommended decoding, name and
BOP symmetries, from command-line options and a BOP `models_info.json`.

    convert ... --decode-cell centre --decode-ransac-px 5 --models-info models_info.json
    set-metadata IN.ckpw --out OUT.ckpw [the same options]   # rewrite only the config

`set-metadata` keeps every tensor bit-identical (the same bytes, hence the same CRCs) and
changes the config only: the way to give an existing file its recommended decoding.
"""

import json
import math

from ..format import CELL_MODES, DECODE_FIELDS, MASK_FILTERS

__all__ = ["add_metadata_args", "objects_from_args", "set_metadata", "add_set_metadata_args",
           "run_set_metadata", "MetadataError"]


class MetadataError(Exception):
    pass


def add_metadata_args(p):
    g = p.add_argument_group("object metadata stored in the file (FORMAT §4.1; the same for every "
                             "object slot unless models_info.json says otherwise)")
    g.add_argument("--decode-cell", choices=CELL_MODES,
                   help="recommended keypoint rule: the cell's top-left corner (official) or centre")
    g.add_argument("--decode-mask-filter", choices=MASK_FILTERS, help="recommended mask filter")
    g.add_argument("--decode-ransac-px", type=float, metavar="PX", help="recommended RANSAC threshold")
    g.add_argument("--decode-ransac-iters", type=int, metavar="N", help="recommended RANSAC iterations")
    g.add_argument("--decode-ransac-confidence", type=float, metavar="C",
                   help="recommended RANSAC confidence, in (0, 1)")
    g.add_argument("--models-info", metavar="models_info.json",
                   help="BOP models_info.json: symmetries (and an optional \"name\") of each object id")
    g.add_argument("--object-name", action="append", default=[], metavar="ID=NAME",
                   help="the name of object ID (wins over models_info.json); repeatable")
    return p


def _decode_from_args(args):
    given = {"cell_mode": args.decode_cell, "mask_filter": args.decode_mask_filter,
             "ransac_px": args.decode_ransac_px, "ransac_iterations": args.decode_ransac_iters,
             "ransac_confidence": args.decode_ransac_confidence}
    return {k: given[k] for k in DECODE_FIELDS if given[k] is not None}


def _read_models_info(path):
    try:
        with open(path, "rb") as f:
            info = json.loads(f.read().decode("utf-8"))
    except (OSError, ValueError) as e:
        raise MetadataError("cannot read models_info '%s': %s" % (path, getattr(e, "strerror", None) or e)) from None
    if not isinstance(info, dict):
        raise MetadataError("models_info '%s': the top level is not an object" % path)
    return info


def _names(pairs):
    out = {}
    for s in pairs:
        oid, sep, name = s.partition("=")
        if not sep or not oid.strip().isdigit():
            raise MetadataError("--object-name %r is not ID=NAME" % s)
        out[int(oid)] = name
    return out


def objects_from_args(args, obj_ids, base=None):
    """config["objects"] for the slots `obj_ids`: `base` (the current objects, or None) updated
    with the options given. Options not given keep what `base` has."""
    objs = [dict(o) for o in (base or [{} for _ in obj_ids])]
    dec = _decode_from_args(args)
    info = _read_models_info(args.models_info) if args.models_info else None
    names = _names(args.object_name)
    unknown = sorted(set(names) - set(obj_ids))
    if unknown:
        raise MetadataError("--object-name for object id %s, which the file does not hold (ids %s)"
                            % (unknown[0], obj_ids))
    for oid, o in zip(obj_ids, objs):
        if dec:
            o["decode"] = dict(o.get("decode") or {}, **dec)
        if info is not None:
            e = info.get(str(oid))
            if e is None:
                raise MetadataError("models_info '%s' has no entry for object id %d" % (args.models_info, oid))
            o["symmetries_discrete"] = [[float(x) for x in m] for m in e.get("symmetries_discrete", [])]
            o["symmetries_continuous"] = [{"axis": [float(x) for x in c["axis"]],
                                           "offset": [float(x) for x in c.get("offset", [0, 0, 0])]}
                                          for c in e.get("symmetries_continuous", [])]
            if isinstance(e.get("name"), str):
                o["name"] = e["name"]
        if oid in names:
            o["name"] = names[oid]
    return objs


def describe(objs, obj_ids):
    """One line per slot, for the tools' output."""
    lines = []
    for oid, o in zip(obj_ids, objs):
        dec = o.get("decode") or {}
        lines.append("  obj %d: name %r, %d discrete + %d continuous symmetries, decoding %s" % (
            oid, o.get("name", ""), len(o.get("symmetries_discrete") or []),
            len(o.get("symmetries_continuous") or []),
            ", ".join("%s %s" % (k, dec[k]) for k in DECODE_FIELDS if k in dec) or "official defaults"))
    return lines


def set_metadata(src, out, args, official_decoding=False):
    """Rewrite the config of `src` into `out`; the tensors are copied byte for byte."""
    from ..format.reader import read_file
    from ..format.writer import write_ckpw
    f = read_file(src)
    cfg = dict(f.config)
    ids = list(cfg["obj_ids"])
    base = [dict(o) for o in cfg["objects"]]
    if official_decoding:
        for o in base:
            o["decode"] = {}
    cfg["objects"] = objects_from_args(args, ids, base)
    tensors = [(t.name, f.array(t.name)) for t in f.tensors]
    write_ckpw(out, cfg, tensors)
    g = read_file(out)
    for a, b in zip(f.tensors, g.tensors):  # R19: only the config changes
        if (a.name, a.dtype, a.shape, a.nbytes, a.crc32c) != (b.name, b.dtype, b.shape, b.nbytes, b.crc32c) \
                or f.array(a.name).tobytes() != g.array(b.name).tobytes():
            raise MetadataError("tensor '%s' changed while rewriting the config" % a.name)
    return g


def add_set_metadata_args(p):
    p.add_argument("file", help="the .ckpw file to read (any supported version)")
    p.add_argument("--out", required=True, help="the rewritten .ckpw (may be the input: written atomically)")
    p.add_argument("--official-decoding", action="store_true",
                   help="drop the stored decoding recommendations first (back to the official defaults)")
    return add_metadata_args(p)


def run_set_metadata(args):
    for v, lo, what in ((args.decode_ransac_px, 0.0, "--decode-ransac-px"),
                        (args.decode_ransac_confidence, 0.0, "--decode-ransac-confidence")):
        if v is not None and not (math.isfinite(v) and v > lo):
            raise MetadataError("%s %r must be a finite value > 0" % (what, v))
    g = set_metadata(args.file, args.out, args, official_decoding=args.official_decoding)
    print("%s: v%d.%d, config %d bytes, %d tensors unchanged" % (
        args.out, g.header["version_major"], g.header["version_minor"], g.header["config_size"],
        len(g.tensors)))
    for line in describe(g.config["objects"], g.config["obj_ids"]):
        print(line)
    return 0
