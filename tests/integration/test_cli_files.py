"""File handling of the `checkerpose` tool (doc/bad-inputs.md §3.7, F1–F12; issue 14).

One test function per class of bad file use, each run by its own ctest entry (label `cli`):
FIFO inputs, failing outputs, aliasing, partial and stale outputs, duplicate scene ids, invalid
ground-truth rotations, and the memory bound of the JSON reader. Every tool run has a timeout,
so a hang fails the test instead of blocking it; every failing run must leave the file system
as it was (except a --json that records the failure), checked by snapshotting the test's
directory. A test creates, changes and removes files only below its own pytest tmp_path; the
read-only and full file system cases mount over a directory of tmp_path inside a private mount
namespace (`unshare -m`, root only), so nothing outside it is ever touched, and are skipped
with a message where that is not possible.

Run by ctest with CKP_CLI (the C `checkerpose` tool) set; the model is the shipped
examples/models/duck_small.ckpw and the image the README sample.
"""
import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
CLI = os.environ.get("CKP_CLI")
MODEL = ROOT / "examples" / "models" / "duck_small.ckpw"
SAMPLE = ROOT / "examples" / "data" / "duck_sample"
ENV = dict(re.findall(r'^(\w+)="?([^"\n]*)"?$', (SAMPLE / "sample.env").read_text(), re.M))
TIMEOUT = 60  # seconds: far above any run here; reaching it means the tool blocked


RUNS = []  # the tool runs (cases) of the current test, reported for tests/report_hardening.sh


@pytest.fixture(autouse=True)
def report_cases(request, capsys):
    RUNS.clear()
    yield
    with capsys.disabled():  # one line per test: "cli cases: N <test>" (runs made, asserted)
        print(f"\ncli cases: {len(RUNS)} {request.node.name}")


def cli(*args, cwd=None, timeout=TIMEOUT, prefix=()):
    """Run the tool; a run that does not end within `timeout` fails the test (it blocked)."""
    assert CLI and Path(CLI).exists(), "CKP_CLI must point at the built checkerpose tool"
    RUNS.append(args)
    t0 = time.monotonic()
    try:
        r = subprocess.run([*prefix, CLI, *[str(a) for a in args]], capture_output=True, text=True,
                           cwd=cwd, timeout=timeout)
    except subprocess.TimeoutExpired:
        pytest.fail(f"checkerpose {' '.join(map(str, args))} did not finish in {timeout} s (blocked)")
    r.elapsed = time.monotonic() - t0
    return r


def snapshot(d):
    """Every entry below d: its type and, for regular files, a hash of the content."""
    out = {}
    for p in sorted(Path(d).rglob("*")):
        if p.is_symlink():
            out[str(p)] = ("link", os.readlink(p))
        elif p.is_fifo():
            out[str(p)] = ("fifo",)
        elif p.is_dir():
            out[str(p)] = ("dir",)
        else:
            out[str(p)] = ("file", hashlib.sha256(p.read_bytes()).hexdigest())
    return out


def estimate_args(image=SAMPLE / "rgb.png", weights=MODEL):
    return ["estimate", "--weights", weights, "--image", image, "--bbox", ENV["BBOX"], "--K", ENV["K"]]


def corr_json(path, n=40):
    p3 = [[(7 * i) % 11 - 5.0, (5 * i) % 13 - 6.0, (3 * i) % 7 - 3.0] for i in range(n)]
    p2 = [[320 + 500 * x / (z + 600), 240 + 500 * y / (z + 600)] for x, y, z in p3]
    Path(path).write_text(json.dumps({"points3d_mm": p3, "points2d_px": p2}))


def make_dataset(d, scenes=("000001",), R=None, images=(0,), missing_rgb=()):
    """A small BOP dataset for the duck model (obj 1): scenes of the given images, the README
    sample as every rgb image, cam_R_m2c R (default the sample's GT) for every instance."""
    d = Path(d)
    (d / "models").mkdir(parents=True)
    (d / "models_info.json").write_text(json.dumps({"1": {"diameter": 96.46}}))
    (d / "models" / "obj_000001.ply").write_text(
        "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n"
        "end_header\n0 0 0\n40 0 0\n0 40 0\n0 0 40\n")
    gt_R = [float(v) for v in ENV["GT_R"].split(",")] if R is None else R
    gt_t = [float(v) for v in ENV["GT_T"].split(",")]
    K = [float(v) for v in ENV["K"].split(",")]
    cam_K = [K[0], 0, K[2], 0, K[1], K[3], 0, 0, 1]
    box = [float(v) for v in ENV["BBOX"].split(",")]
    for sc in scenes:
        s = d / "test" / sc
        (s / "rgb").mkdir(parents=True)
        (s / "scene_camera.json").write_text(json.dumps({str(i): {"cam_K": cam_K} for i in images}))
        (s / "scene_gt.json").write_text(json.dumps(
            {str(i): [{"cam_R_m2c": gt_R, "cam_t_m2c": gt_t, "obj_id": 1}] for i in images}))
        (s / "scene_gt_info.json").write_text(json.dumps(
            {str(i): [{"bbox_obj": box, "visib_fract": 0.9}] for i in images}))
        for i in images:
            if i not in missing_rgb:
                shutil.copy(SAMPLE / "rgb.png", s / "rgb" / ("%06d.png" % i))
    return d


def bop_args(ds, csv, metrics, *extra):
    return ["bop-run", "--dataset", ds, "--gt-boxes", "--weights", MODEL, "--csv", csv, "--metrics", metrics,
            *extra]


def can_mount(tmp_path):
    """Whether this process may mount in a private mount namespace (root with unshare)."""
    if os.geteuid() != 0 or not shutil.which("unshare"):
        return False
    m = tmp_path / "probe"
    m.mkdir()
    ok = subprocess.run(["unshare", "-m", "sh", "-c", f"mount -t tmpfs -o size=16k tmpfs '{m}'"],
                        capture_output=True).returncode == 0
    m.rmdir()
    return ok


def in_private_mount(setup):
    """A prefix that runs the tool after the shell commands `setup`, in a private mount namespace
    (the mounts vanish with the process)."""
    return ["unshare", "-m", "sh", "-c", setup + ' && exec "$0" "$@"']


# ---- F1–F3: inputs ----------------------------------------------------------------------------------

def test_fifo_inputs(tmp_path):
    """Every input given as a FIFO (nobody writes to it) is refused at once, naming the file."""
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    corr_json(tmp_path / "corr.json")
    ds = make_dataset(tmp_path / "ds")
    cases = {
        "estimate --image": estimate_args(image=fifo),
        "estimate --weights": estimate_args(weights=fifo),
        "solve-pnp --in": ["solve-pnp", "--in", fifo, "--K", "500,500,320,240"],
        "predict --input-tensor": ["predict", "--weights", MODEL, "--input-tensor", fifo, "--out", tmp_path / "p"],
        "bop-run --detections": ["bop-run", "--dataset", ds, "--detections", fifo, "--weights", MODEL,
                                 "--csv", tmp_path / "o.csv", "--metrics", tmp_path / "o.json"],
        "inspect": ["inspect", fifo],
    }
    before = snapshot(tmp_path)
    for what, args in cases.items():
        r = cli(*args)
        assert r.returncode == 1, (what, r.returncode, r.stderr)
        assert "not a regular file" in r.stderr and str(fifo) in r.stderr, (what, r.stderr)
    # the dataset's own files: scene_gt.json, models_info.json, a PLY, an rgb image
    scene = ds / "test" / "000001"
    for target in (scene / "scene_gt.json", ds / "models_info.json", ds / "models" / "obj_000001.ply",
                   scene / "rgb" / "000000.png"):
        target.rename(tmp_path / "saved")
        os.mkfifo(target)
        r = cli(*bop_args(ds, tmp_path / "o.csv", tmp_path / "o.json"))
        assert r.returncode == 1 and "not a regular file" in r.stderr and str(target) in r.stderr, r.stderr
        target.unlink()
        (tmp_path / "saved").rename(target)
    assert snapshot(tmp_path) == before
    # the ones refused before the OpenCL context exists answer within a second
    for args in (estimate_args(image=fifo), ["solve-pnp", "--in", fifo, "--K", "500,500,320,240"]):
        assert cli(*args).elapsed < 1.0


# ---- F4–F6: failing outputs -----------------------------------------------------------------------

def test_failing_outputs(tmp_path):
    """A directory or FIFO at the output path, a read-only directory, a full file system: exit
    non-zero naming the file; nothing at the output path is removed or replaced."""
    corr_json(tmp_path / "corr.json")
    pnp = ["solve-pnp", "--in", tmp_path / "corr.json", "--K", "500,500,320,240"]
    (tmp_path / "adir").mkdir()
    os.mkfifo(tmp_path / "afifo")
    before = snapshot(tmp_path)
    for target in (tmp_path / "adir", tmp_path / "afifo"):
        r = cli(*pnp, "--json", target)
        assert r.returncode == 1 and str(target) in r.stderr and "not a regular file" in r.stderr, r.stderr
        r = cli(*estimate_args(), "--overlay", target)
        assert r.returncode == 1 and str(target) in r.stderr, r.stderr
    assert snapshot(tmp_path) == before

    # a read-only directory holding an earlier result: it keeps it
    ro = tmp_path / "ro"
    ro.mkdir()
    (ro / "r.json").write_text('{"status": "earlier"}')
    if os.geteuid() != 0:
        ro.chmod(0o555)
        prefix = ()
    elif can_mount(tmp_path):
        prefix = in_private_mount(f"mount --bind '{ro}' '{ro}' && mount -o remount,bind,ro '{ro}'")
    else:
        prefix = None
    if prefix is not None:
        before = snapshot(tmp_path)
        r = cli(*pnp, "--json", ro / "r.json", prefix=prefix)
        assert r.returncode == 1 and str(ro / "r.json") in r.stderr, r.stderr
        r = cli(*estimate_args(), "--overlay", ro / "o.png", prefix=prefix)
        assert r.returncode == 1 and str(ro / "o.png") in r.stderr, r.stderr
        assert snapshot(tmp_path) == before
        ro.chmod(0o755)

    # a full file system: a 64 KiB tmpfs over a directory of tmp_path, filled up, holding an
    # earlier result; checked from inside the namespace (the mount vanishes with it)
    if not can_mount(tmp_path):
        pytest.skip("full file system case: needs root and `unshare -m` to mount a private tmpfs")
    full = tmp_path / "full"
    full.mkdir()
    script = """
        mount -t tmpfs -o size=64k tmpfs "$D" || exit 90
        printf '%s' '{"status": "earlier"}' > "$D/r.json"
        dd if=/dev/zero of="$D/fill" bs=1k 2>/dev/null
        "$CLI" solve-pnp --in "$IN" --K 500,500,320,240 --json "$D/r.json" >/dev/null 2>"$ERR"
        echo "rc=$?"
        cat "$D/r.json"; echo
        ls -A "$D" | tr '\\n' ' '
    """
    env = dict(os.environ, D=str(full), CLI=CLI, IN=str(tmp_path / "corr.json"), ERR=str(tmp_path / "err.txt"))
    RUNS.append(("solve-pnp", "--json", "on a full file system"))
    r = subprocess.run(["unshare", "-m", "sh", "-c", script], capture_output=True, text=True, env=env,
                       timeout=TIMEOUT)
    lines = r.stdout.splitlines()
    assert lines[:3] == ["rc=1", '{"status": "earlier"}', "fill r.json "], (r.stdout, r.stderr)
    err = (tmp_path / "err.txt").read_text()
    assert str(full / "r.json") in err and "No space left" in err, err
    assert not any(full.iterdir())  # the mount never reached the test's own directory


# ---- F8–F9: aliasing ----------------------------------------------------------------------------

def test_aliasing(tmp_path):
    """An output that is an input or another output, through ./, ../, a symbolic or a hard link,
    is refused before any work (exit 2, both options named); bop-run outputs inside the dataset."""
    sub = tmp_path / "sub"
    sub.mkdir()
    shutil.copy(MODEL, tmp_path / "m.ckpw")
    os.symlink("m.ckpw", tmp_path / "m_link.ckpw")
    os.link(tmp_path / "m.ckpw", tmp_path / "m_hard.ckpw")
    corr_json(tmp_path / "corr.json")
    ds = make_dataset(tmp_path / "ds")
    (tmp_path / "dets.json").write_text("{}")
    os.link(tmp_path / "dets.json", tmp_path / "dets_hard.json")
    est = ["estimate", "--weights", "m.ckpw", "--image", SAMPLE / "rgb.png", "--bbox", ENV["BBOX"], "--K", ENV["K"]]
    cases = [
        (tmp_path, est + ["--json", "./m.ckpw"], "--json", "--weights"),
        (sub, ["estimate", "--weights", "../m.ckpw", "--image", SAMPLE / "rgb.png", "--bbox", ENV["BBOX"], "--K",
               ENV["K"], "--json", "../sub/../m.ckpw"], "--json", "--weights"),
        (tmp_path, est + ["--overlay", "m_link.ckpw"], "--overlay", "--weights"),
        (tmp_path, est + ["--json", "m_hard.ckpw"], "--json", "--weights"),
        (tmp_path, est + ["--json", "out.json", "--overlay", "./out.json"], "--overlay", "--json"),
        (tmp_path, ["solve-pnp", "--in", "corr.json", "--K", "500,500,320,240", "--json", "sub/../corr.json"],
         "--json", "--in"),
        (tmp_path, ["bop-run", "--dataset", ds, "--detections", "dets.json", "--weights", MODEL, "--csv",
                    "o.csv", "--metrics", "dets_hard.json"], "--metrics", "--detections"),
        (tmp_path, bop_args(ds, "o.csv", "./o.csv"), "--metrics", "--csv"),
        (tmp_path, bop_args(ds, ds / "test" / "o.csv", "o.json"), "--csv", "--dataset"),
        (tmp_path, bop_args(ds, "o.csv", "ds/../ds/models/m.json"), "--metrics", "--dataset"),
        (tmp_path, ["predict", "--weights", "m.ckpw", "--input-tensor", "sub/input.f32", "--out", "sub"],
         "--out", "--input-tensor"),
    ]
    (sub / "input.f32").write_bytes(b"\0" * 16)
    before = snapshot(tmp_path)
    for cwd, args, out_opt, in_opt in cases:
        r = cli(*args, cwd=cwd)
        assert r.returncode == 2, (args, r.returncode, r.stderr)
        assert out_opt in r.stderr and in_opt in r.stderr, (args, r.stderr)
        assert r.elapsed < 1.0, (args, r.elapsed)
    assert snapshot(tmp_path) == before


# ---- F5–F7: partial and stale outputs -------------------------------------------------------------

def test_partial_and_stale_outputs(tmp_path):
    """A failed run never leaves a JSON that claims success, nor a partial CSV."""
    stale = '{"status": "CKP_OK", "R": [1, 0, 0, 0, 1, 0, 0, 0, 1], "t_mm": [0, 0, 100]}\n'
    (tmp_path / "not.png").write_bytes(b"not a PNG at all")
    corr_json(tmp_path / "corr.json")
    (tmp_path / "bad_corr.json").write_text('{"points3d_mm": [[0, 0, 0]], "points2d_px": [[1, 2], [3, 4]]}')
    good = json.loads((tmp_path / "corr.json").read_text())
    n = len(good["points3d_mm"])
    for name, conf in (("conf_short.json", [0.5] * (n - 1)), ("conf_type.json", [0.5] * (n - 1) + ["x"]),
                       ("conf_range.json", [0.5] * 3 + [1.5] + [0.5] * (n - 4))):
        (tmp_path / name).write_text(json.dumps(dict(good, confidence=conf)))
    runs = [
        (estimate_args(image=tmp_path / "not.png"), "CKP_E_IMAGE", "not.png"),
        (estimate_args(image=tmp_path / "missing.png"), "CKP_E_IO", "missing.png"),
        (estimate_args(weights=tmp_path / "not.png"), "CKP_E_FORMAT", "not.png"),
        (["solve-pnp", "--in", tmp_path / "bad_corr.json", "--K", "500,500,320,240"], "CKP_E_FORMAT", "2D points"),
        (["solve-pnp", "--in", tmp_path / "missing.json", "--K", "500,500,320,240"], "CKP_E_IO", "missing.json"),
        (["solve-pnp", "--in", tmp_path / "conf_short.json", "--K", "500,500,320,240"], "CKP_E_FORMAT",
         "'confidence'"),
        (["solve-pnp", "--in", tmp_path / "conf_type.json", "--K", "500,500,320,240"], "CKP_E_FORMAT",
         "'confidence'"),
        (["solve-pnp", "--in", tmp_path / "conf_range.json", "--K", "500,500,320,240"], "CKP_E_INVALID_ARG",
         "confidence[3]"),
    ]
    for args, status, needle in runs:
        out = tmp_path / "r.json"
        out.write_text(stale)
        r = cli(*args, "--json", out)
        assert r.returncode == 1, (args, r.stderr)
        got = json.loads(out.read_text())
        assert got["status"] == status and needle in got["message"], (args, got)
        assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []  # no temp file
    # a failing overlay: the JSON says so, although the estimate itself succeeded
    (tmp_path / "ov_dir").mkdir()
    out = tmp_path / "r.json"
    out.write_text(stale)
    r = cli(*estimate_args(), "--json", out, "--overlay", tmp_path / "ov_dir")
    got = json.loads(out.read_text())
    assert r.returncode == 1 and got["status"] == "CKP_E_IO" and "overlay" in got["message"], got

    # bop-run failing at its second image (no rgb file): no CSV, no metrics; earlier ones kept
    ds = make_dataset(tmp_path / "ds", images=(0, 1), missing_rgb=(1,))
    r = cli(*bop_args(ds, tmp_path / "new.csv", tmp_path / "new.json"))
    assert r.returncode == 1 and "000001.png" in r.stderr, r.stderr
    assert not (tmp_path / "new.csv").exists() and not (tmp_path / "new.json").exists()
    (tmp_path / "old.csv").write_text("earlier\n")
    (tmp_path / "old.json").write_text("{}\n")
    before = snapshot(tmp_path)
    r = cli(*bop_args(ds, tmp_path / "old.csv", tmp_path / "old.json"))
    assert r.returncode == 1 and snapshot(tmp_path) == before


# ---- F10: duplicate scene ids ------------------------------------------------------------------------

def test_duplicate_scene_ids(tmp_path):
    """Two scene directories of one id (000001 and 1 as a symbolic link, or 0000001) are refused,
    naming both."""
    for other in ("1", "0000001"):
        ds = make_dataset(tmp_path / ("ds" + other))
        if other == "1":
            os.symlink("000001", ds / "test" / other)
        else:
            shutil.copytree(ds / "test" / "000001", ds / "test" / other)
        before = snapshot(tmp_path)
        r = cli(*bop_args(ds, tmp_path / "o.csv", tmp_path / "o.json"))
        assert r.returncode == 1, r.stderr
        assert "000001" in r.stderr and f"test/{other}'" in r.stderr and "same scene 1" in r.stderr, r.stderr
        assert snapshot(tmp_path) == before
        assert r.elapsed < 1.0


# ---- F11: ground-truth rotations ----------------------------------------------------------------------

BAD_R = {
    "NaN": ["nan", 0, 0, 0, 1, 0, 0, 0, 1],
    "2I": [2, 0, 0, 0, 2, 0, 0, 0, 2],
    "zero": [0] * 9,
    "reflection": [1, 0, 0, 0, 1, 0, 0, 0, -1],
    "scaled": [1.01, 0, 0, 0, 1.01, 0, 0, 0, 1.01],
}


def test_invalid_gt_rotations(tmp_path):
    """--gt-R / --gt-t and cam_R_m2c must be finite rotations (||R^T R - I|| <= 1e-3, det > 0)."""
    t = ENV["GT_T"]
    for name, R in BAD_R.items():
        r = cli(*estimate_args(), "--gt-R", ",".join(map(str, R)), "--gt-t", t)
        assert r.returncode == 2 and "--gt-R" in r.stderr and "not" in r.stderr, (name, r.stderr)
        assert r.elapsed < 1.0
    r = cli(*estimate_args(), "--gt-R", ENV["GT_R"], "--gt-t", "0,inf,600")
    assert r.returncode == 2 and "--gt-t" in r.stderr, r.stderr
    # a rotation within the tolerance is accepted (the sample's own, rounded to 4 decimals)
    rounded = ",".join("%.4f" % float(v) for v in ENV["GT_R"].split(","))
    r = cli(*estimate_args(), "--gt-R", rounded, "--gt-t", t)
    assert r.returncode == 0 and "errors: rotation" in r.stdout, r.stderr
    for name, R in BAD_R.items():
        if name == "NaN":
            continue  # JSON has no NaN: the reader refuses it as a number already
        ds = make_dataset(tmp_path / ("ds_" + name), R=R)
        r = cli(*bop_args(ds, tmp_path / "o.csv", tmp_path / "o.json"))
        assert r.returncode == 1, (name, r.stderr)
        assert "000001/scene_gt.json: image 0, instance 0: cam_R_m2c is not a rotation" in r.stderr, r.stderr
        assert not (tmp_path / "o.csv").exists() and not (tmp_path / "o.json").exists()


# ---- F12: JSON memory ----------------------------------------------------------------------------------

def peak_rss_kib(args):
    """Peak resident set (KiB) of one tool run, measured in a fresh process of its own."""
    code = ("import resource, subprocess, sys; subprocess.run(sys.argv[1:], capture_output=True); "
            "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)")
    r = subprocess.run([sys.executable, "-c", code, CLI, *map(str, args)], capture_output=True, text=True,
                       timeout=TIMEOUT)
    return int(r.stdout)


def with_address_limit(kib):
    return ("sh", "-c", f'ulimit -v {int(kib)} && exec "$0" "$@"')


def test_json_memory_bound(tmp_path):
    """The JSON reader's peak memory is at most 18 x the input, the text included (F12); an array
    over the correspondence cap is refused while parsing, before anything is allocated."""
    pnp = ["solve-pnp", "--K", "500,500,320,240", "--in"]
    # 8 MB of [[0],[0],...]: 2 million elements, over the 1e6 cap: refused while parsing
    big = tmp_path / "big.json"
    big.write_text('{"points3d_mm": [' + ",".join(["[0]"] * 2_000_000) + '], "points2d_px": []}')
    r = cli(*pnp, big, prefix=with_address_limit(200 << 10))
    assert r.returncode == 1 and "too many elements" in r.stderr, r.stderr
    # under the cap: 999999 elements (~4 MB, the worst shape: 17 bytes of tree per byte) parse
    # within 18 x the input over the process baseline
    ok = tmp_path / "ok.json"
    ok.write_text('{"points3d_mm": [' + ",".join(["[0]"] * 999_999) + '], "points2d_px": []}')
    small = tmp_path / "small.json"
    small.write_text('{"points3d_mm": [[0]], "points2d_px": []}')
    base_kib, peak_kib = peak_rss_kib(pnp + [small]), peak_rss_kib(pnp + [ok])
    r = cli(*pnp, ok)
    assert r.returncode == 1 and "is not an array of 3 numbers" in r.stderr, r.stderr
    factor = (peak_kib - base_kib) * 1024 / ok.stat().st_size
    print(f"JSON reader: {ok.stat().st_size} bytes of [[0],...] -> peak RSS {peak_kib} KiB "
          f"(baseline {base_kib} KiB): {factor:.1f} x the input")
    assert factor <= 18.5, factor  # (the reader before took 111 x)
    # the same under an address-space limit far below the old reader's ~110 x
    r = cli(*pnp, ok, prefix=with_address_limit(4 * base_kib + 40 * ok.stat().st_size / 1024))
    assert r.returncode == 1 and "is not an array of 3 numbers" in r.stderr, r.stderr
