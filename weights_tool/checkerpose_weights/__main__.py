"""`python -m checkerpose_weights SUBCOMMAND ...`

    convert          official checkpoint + keypoints -> .ckpw               (convert/converter.py)
    inspect          validate a .ckpw file and print header/config/tensors  (this file, format/reader.py)
    set-metadata     rewrite the object metadata of a .ckpw, tensors kept    (convert/metadata.py)
    recast           rewrite a .ckpw with F16 (or F32) float weights          (convert/dtype.py)
    make-checkpoint  synthetic official-format checkpoint for tests         (reference/synthetic.py)
    make-keypoints   synthetic FPS keypoint pickle for tests                (reference/synthetic.py)
    golden           reference outputs of the PyTorch model                 (reference/golden.py)
    compare          compare two golden directories                         (reference/golden.py)
    synth-bop        synthetic BOP dataset from the pybullet meshes         (data/synth.py)
    gt-codes         ground-truth keypoint codes of a BOP split (tests)     (data/gt_codes.py)
    train            train a network on a BOP split, resumable              (data/train.py)
    evaluate         PyTorch + OpenCV pose metrics on a BOP split           (data/evaluate.py)
    visibility       HPR visibility and self-occlusion r_so of a mesh       (convert/visibility.py)

Exit status: 0 ok, 1 bad file or input (one line on stderr), 2 usage error. The modules of
each subcommand are imported only when it runs, so `inspect` never imports torch.
"""

import argparse
import json
import sys

from . import __version__
from .format import ARCH_NAMES, BACKBONE_NAMES

# subcommand -> (module, add_args, run, help)
_SUBCOMMANDS = {
    "convert": ("convert.converter", "add_convert_args", "run_convert",
                "convert an official checkpoint and its keypoints to a .ckpw file"),
    "inspect": (None, None, None, "validate a .ckpw file and print its header, config and tensors"),
    "set-metadata": ("convert.metadata", "add_set_metadata_args", "run_set_metadata",
                     "rewrite the recommended decoding, names and symmetries of a .ckpw (tensors kept)"),
    "recast": ("convert.dtype", "add_recast_args", "run_recast",
               "rewrite a .ckpw with its float weights stored as F16 or F32 (config and keypoints kept)"),
    "make-checkpoint": ("reference.synthetic", "add_make_checkpoint_args", "run_make_checkpoint",
                        "write a synthetic official-format checkpoint (tests)"),
    "make-keypoints": ("reference.synthetic", "add_make_keypoints_args", "run_make_keypoints",
                       "write a synthetic FPS keypoint pickle (tests)"),
    "golden": ("reference.golden", "add_golden_args", "run_golden",
               "run the PyTorch reference model and store its outputs"),
    "compare": ("reference.golden", "add_compare_args", "run_compare", "compare two golden output directories"),
    "synth-bop": ("data.synth", "add_synth_bop_args", "run_synth_bop",
                  "render a synthetic BOP dataset (duck 1, mug 2, lego 3, can 4, can_plain 5) with the numpy rasteriser"),
    "train": ("data.train", "add_train_args", "run_train",
              "train a CheckerPose network on a BOP split (CPU-sized recipe, resumable)"),
    "evaluate": ("data.evaluate", "add_evaluate_args", "run_evaluate",
                 "PyTorch reference + OpenCV pose metrics on a BOP split (bop-run's counterpart)"),
    "gt-codes": ("data.gt_codes", "add_gt_codes_args", "run_gt_codes",
                 "ground-truth keypoint codes of a BOP split (oracle input for decode + PnP tests)"),
    "visibility": ("convert.visibility", "add_visibility_args", "run_visibility",
                   "overall HPR visibility of a mesh's vertices and its self-occlusion r_so"),
}


def _import(module):
    import importlib
    return importlib.import_module("." + module, __package__)


def _add_inspect_args(p):
    p.add_argument("file", help=".ckpw file")
    p.add_argument("--json", action="store_true", help="machine-readable output")
    p.add_argument("--no-check-finite", action="store_true",
                   help="skip the finite check of every F32 weight")
    return p


def format_inspect(f):
    """The stable text form of `inspect` for a validated CkpwFile."""
    h, c = f.header, f.config
    out = []
    out.append("header")
    for k in ("version_major", "version_minor", "header_size", "alignment", "file_size", "n_tensors",
              "flags", "dir_offset", "dir_size", "config_offset", "config_size", "data_offset",
              "data_size"):
        out.append("  %-20s %d" % (k, h[k]))
    out.append("  %-20s 0x%08x" % ("meta_crc32c", h["meta_crc32c"]))
    out.append("  %-20s 0x%08x" % ("header_crc32c", h["header_crc32c"]))
    out.append("config")
    for k, v in c.items():
        if k == "arch":
            s = "%d (%s)" % (v, ARCH_NAMES.get(v, "?"))
        elif k == "backbone":
            s = "%d (%s)" % (v, BACKBONE_NAMES.get(v, "?"))
        elif k == "channel_order":
            s = "%d (%s)" % (v, "BGR" if v else "RGB")
        elif isinstance(v, float):
            s = "%.9g" % v
        elif k == "objects":
            for i, o in enumerate(v):
                out.append("  %-20s %s" % ("object %d" % i, json.dumps(o, sort_keys=True)))
            continue
        elif isinstance(v, list):
            s = " ".join(("%.9g" % x) if isinstance(x, float) else str(x) for x in v)
        else:
            s = str(v)
        out.append("  %-20s %s" % (k, s))
    out.append("tensors")
    out.append("  %4s  %-63s  %-5s  %-20s  %12s  %12s  %-10s" % ("#", "name", "dtype", "shape", "offset",
                                                                  "nbytes", "crc32c"))
    for t in f.tensors:
        out.append("  %4d  %-63s  %-5s  %-20s  %12d  %12d  0x%08x" % (
            t.index, t.name, t.dtype_name, "x".join(str(d) for d in t.shape), t.offset, t.nbytes, t.crc32c))
    return "\n".join(out) + "\n"


def _run_inspect(args):
    from .format.reader import read_file
    f = read_file(args.file, check_finite=not args.no_check_finite)
    if args.json:
        sys.stdout.write(json.dumps(f.to_json_dict(), indent=1) + "\n")
    else:
        sys.stdout.write(format_inspect(f))
    return 0


def _parser_for(argv):
    """Top-level parser; only the chosen subcommand's module is imported (lazily)."""
    ap = argparse.ArgumentParser(prog="python -m checkerpose_weights",
                                 description="offline tools for checkerpose .ckpw weight files")
    ap.add_argument("--version", action="version", version="checkerpose-weights " + __version__)
    sub = ap.add_subparsers(dest="command", metavar="SUBCOMMAND")
    sub.required = True
    chosen = next((a for a in argv if not a.startswith("-")), None)
    for name, (module, add, _run, help_text) in _SUBCOMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if name == "inspect":
            _add_inspect_args(p)
        elif name == chosen:
            getattr(_import(module), add)(p)
    return ap


def main(argv=None):
    argv = list(sys.argv[1:] if argv is None else argv)
    from .format.reader import CkpwError
    prog = "checkerpose_weights"
    try:
        ap = _parser_for(argv)
    except ImportError as e:
        print("%s: cannot load the subcommand: %s" % (prog, e), file=sys.stderr)
        return 1
    args = ap.parse_args(argv)  # exits with status 2 on usage errors
    try:
        if args.command == "inspect":
            return _run_inspect(args)
        module, _add, run, _help = _SUBCOMMANDS[args.command]
        rc = getattr(_import(module), run)(args)
        return 0 if rc is None else int(rc)
    except CkpwError as e:
        print("%s %s: error: CKP_E_%s: %s" % (prog, args.command, e.code, e.message), file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    except Exception as e:  # bad input (ConvertError, ValueError, OSError, ...): one line
        msg = " ".join(str(e).split()) or type(e).__name__
        known = isinstance(e, (ValueError, OSError)) or type(e).__name__.endswith("Error")
        print("%s %s: error: %s%s" % (prog, args.command, "" if known else type(e).__name__ + ": ", msg),
              file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
