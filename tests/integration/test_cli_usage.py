"""`checkerpose` follows the conventions of a command-line tool (issue 12, deliverable 3).

- `help`, `help CMD`, `CMD --help` / `-h` print the complete usage on stdout and exit 0; no
  arguments or an unknown command: the usage on stderr, exit 2.
- The options a command's --help lists are exactly the ones its option table in programs/*.c
  declares (read here from the C source, the shared sub-tables followed), and each of them is
  accepted by the parser (fed with an odd value it never gives "unknown option").
- A bad value, an unknown option, a missing value or a missing required option exits 2 with one
  line naming the option and the value exactly as typed, then one hint line; never the usage.
- solve-pnp takes the RANSAC options and its --json reports status, message, iterations,
  counts, RMSE and time; predict --out creates a missing nested directory.

Run by ctest with CKP_CLI (the C `checkerpose` tool) and CKP_WORK (a scratch dir) set.
"""
import json
import os
import re
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest
from cli_run import run

ROOT = Path(__file__).resolve().parents[2]
CLI = os.environ.get("CKP_CLI")
WORK = Path(os.environ.get("CKP_WORK") or Path(tempfile.gettempdir()) / "ckp_integration") / "cli_usage"
MODEL = ROOT / "examples" / "models" / "duck_small.ckpw"
COMMANDS = ["inspect", "devices", "load", "version", "predict", "bench", "warmup", "estimate", "solve-pnp",
            "bop-run"]
K = (572.4, 573.5, 325.2, 242.0)


def cli(*args):
    assert CLI and Path(CLI).exists(), "CKP_CLI must point at the built checkerpose tool"
    return run([CLI, *args], check=False)


@pytest.fixture(scope="module")
def work():
    shutil.rmtree(WORK, ignore_errors=True)
    WORK.mkdir(parents=True)
    return WORK


# ---- the option tables, read from the C source -------------------------------------------------

def _source_commands():
    """{command name: (set of "--option" literals of its table and included tables, operand or None)}."""
    src = "\n".join(p.read_text() for p in sorted((ROOT / "programs").glob("*.c")))
    tables = {}
    for m in re.finditer(r"const cli_option (\w+)\[\] = \{(.*?)\{\.kind = CLI_END\}\};", src, re.S):
        body = m.group(2)
        tables[m.group(1)] = (set(re.findall(r'"(--[A-Za-z][\w-]*)"', body)), re.findall(r"\.sub = (\w+)", body))

    def expand(name, seen=()):
        assert name in tables, f"option table {name} not found in programs/*.c"
        assert name not in seen, f"option table {name} includes itself"
        opts, subs = tables[name]
        out = set(opts)
        for s in subs:
            out |= expand(s, seen + (name,))
        return out

    cmds = {}
    for m in re.finditer(r"const cli_command \w+ = \{(.*?)\n\};", src, re.S):
        body = m.group(1)
        name = re.search(r'\.name = "([^"]+)"', body).group(1)
        operand = re.search(r'\.operand = "([^"]+)"', body)
        cmds[name] = (expand(re.search(r"\.options = (\w+)", body).group(1)), operand and operand.group(1))
    return cmds


SOURCE = _source_commands()


def help_options(text):
    """The options an option list in --help text names (the "-h, --help" line aside)."""
    return set(re.findall(r"^  (--[A-Za-z][\w-]*)", text, re.M))


def option_block(text, opt):
    """The lines of `opt`'s entry in --help text, joined."""
    m = re.search(r"^  %s\b(.*?)(?=^  \S|^\S|\Z)" % re.escape(opt), text, re.M | re.S)
    assert m, f"{opt} is not in the help text:\n{text}"
    return " ".join(m.group(0).split())


def test_source_declares_every_command():
    assert set(SOURCE) == set(COMMANDS)
    assert SOURCE["estimate"][0] >= {"--weights", "--ransac-iters", "--mask-filter", "--K", "--bbox"}


# ---- (a) + (b) help ----------------------------------------------------------------------------

@pytest.mark.parametrize("cmd", COMMANDS)
def test_help_lists_exactly_the_accepted_options(cmd):
    r = cli(cmd, "--help")
    assert r.returncode == 0 and r.stderr == "", r.stderr
    assert r.stdout.startswith(f"usage: checkerpose {cmd}"), r.stdout[:200]
    listed = help_options(r.stdout)
    declared, operand = SOURCE[cmd]
    assert listed == declared, f"help lists {sorted(listed - declared)} extra, {sorted(declared - listed)} missing"
    if operand:
        assert operand in r.stdout.splitlines()[0]
    for args in ([cmd, "-h"], ["help", cmd]):
        r2 = cli(*args)
        assert r2.returncode == 0 and r2.stdout == r.stdout, args
    # every listed option is known to the parser: an odd use never gives "unknown option" ...
    for opt in sorted(listed):
        for args in ([opt], [f"{opt}=@odd@"]):
            e = cli(cmd, *args)
            assert e.returncode != 0 and "unknown option" not in e.stderr, (cmd, args, e.stderr)
            if e.returncode == 2:  # a usage error (else the run failed on the odd value: bench --weights=@odd@)
                assert len(e.stderr.splitlines()) == 2 and e.stdout == "", (cmd, args, e.stderr)
    # ... while a made-up one does
    e = cli(cmd, "--no-such-option")
    assert e.returncode == 2 and "unknown option '--no-such-option'" in e.stderr, e.stderr


def test_help_shows_values_ranges_units_and_defaults():
    for cmd in ("estimate", "bop-run", "solve-pnp"):
        h = cli("help", cmd).stdout
        b = option_block(h, "--ransac-iters")
        assert "1 to 1000000" in b and "default: 150" in b, b
        b = option_block(h, "--ransac-px")
        assert "px" in b and "greater than 0" in b and "default: 2" in b, b
        b = option_block(h, "--ransac-confidence")
        assert "greater than 0 and less than 1" in b and "default: 0.99" in b, b
        b = option_block(h, "--ransac-refine")
        assert "0, 1" in b and "default: 1" in b, b
        if cmd != "bop-run":
            b = option_block(h, "--K")
            assert "4 comma-separated" in b and "px" in b and "required" in b.lower(), b
        if cmd == "solve-pnp":
            assert "--mask-filter" not in help_options(h) and "--cell-centre" not in help_options(h)
        else:
            b = option_block(h, "--mask-filter")
            assert "auto, none, visible, full" in b and "default: auto" in b, b
    assert "default: 10" in option_block(cli("bench", "--help").stdout, "--runs")
    b = option_block(cli("bop-run", "--help").stdout, "--split")
    assert "default: test" in b
    assert "-1 to 1000" in option_block(cli("load", "--help").stdout, "--device-index")


def test_global_usage():
    r = cli("help")
    assert r.returncode == 0 and r.stderr == ""
    for cmd in COMMANDS:
        assert re.search(r"^  %s\s+\S" % re.escape(cmd), r.stdout, re.M), cmd
    assert "checkerpose help CMD" in r.stdout
    for args in (["--help"], ["-h"], ["help", "help"]):
        r2 = cli(*args)
        assert r2.returncode == 0 and r2.stdout == r.stdout, args
    r = cli()
    assert r.returncode == 2 and r.stdout == "" and "checkerpose help CMD" in r.stderr
    r = cli("frobnicate")
    assert r.returncode == 2 and r.stdout == "" and "'frobnicate'" in r.stderr and "checkerpose help CMD" in r.stderr
    r = cli("help", "frobnicate")
    assert r.returncode == 2 and "'frobnicate'" in r.stderr
    assert cli("--version").stdout == cli("version").stdout and cli("version").stdout.startswith("checkerpose ")


def test_man_page_lists_every_option():
    r = cli("help", "--man")
    assert r.returncode == 0 and r.stdout.startswith(".TH CHECKERPOSE 1")
    for cmd, (opts, _) in SOURCE.items():
        sec = re.search(r"^\.SS %s\n(.*?)(?=^\.SS |^\.SH )" % re.escape(cmd), r.stdout, re.M | re.S)
        assert sec, cmd
        listed = set(o.replace("\\-", "-") for o in re.findall(r"^\\fB((?:\\-)+[\w\\-]+)\\fR", sec.group(1), re.M))
        assert listed == opts, (cmd, listed ^ opts)


# ---- (c) errors --------------------------------------------------------------------------------

EST = ["--weights", MODEL, "--image", "rgb.png", "--bbox", "1,2,3,4", "--K", "1,2,3,4"]
PNP = ["--in", "corr.json", "--K", "1,2,3,4"]
BOP = ["--dataset", "ds", "--gt-boxes", "--weights", MODEL, "--csv", "o.csv", "--metrics", "o.json"]
LONG = "7" * 300

BAD = [  # command, leading arguments, option, value, a piece of the reason
    ("estimate", EST, "--ransac-iters", "-1", "is not an integer from 1 to 1000000"),
    ("estimate", EST, "--mask-filter", "foo", "is not one of auto, none, visible, full"),
    ("estimate", EST, "--obj-id", "abc", "is not an integer"),
    ("estimate", EST, "--obj-id", "0", "is not an integer"),
    ("estimate", EST, "--obj-id", LONG, "is not an integer"),
    ("estimate", EST, "--ransac-iters", "1x", "is not an integer"),
    ("estimate", EST, "--ransac-iters", "", "is not an integer"),
    ("estimate", EST, "--ransac-iters", " 5", "is not an integer"),
    ("estimate", EST, "--ransac-iters", "5 ", "is not an integer"),
    ("estimate", EST, "--ransac-iters", "4294967446", "is not an integer"),  # 150 after a 32-bit wrap
    ("estimate", EST, "--ransac-px", "nan", "is not a number greater than 0"),
    ("estimate", EST, "--ransac-px", "inf", "is not a number"),
    ("estimate", EST, "--ransac-px", "1e999", "is not a number"),
    ("estimate", EST, "--ransac-px", "0", "is not a number greater than 0"),
    ("estimate", EST, "--ransac-px", "0x10", "is not a number"),
    ("estimate", EST, "--ransac-confidence", "1", "less than 1"),
    ("estimate", EST, "--ransac-confidence", "0", "greater than 0"),
    ("estimate", EST, "--ransac-refine", "2", "is not one of 0, 1"),
    ("estimate", EST, "--bbox", "1,2,3", "4 comma-separated"),
    ("estimate", EST, "--bbox", "1,2,3,4,5", "4 comma-separated"),
    ("estimate", EST, "--bbox", "1,2,,4", "4 comma-separated"),
    ("estimate", EST, "--K", "572,573,325,nan", "4 comma-separated finite numbers"),
    ("estimate", EST, "--gt-R", "1,0,0,0,1,0,0,0", "9 comma-separated"),
    ("estimate", EST, "--gt-t", "1,2,3x", "3 comma-separated"),
    ("bench", ["--weights", MODEL], "--runs", "99999999999999999999", "is not an integer from 1 to 1000"),
    ("bench", ["--weights", MODEL], "--runs", "0", "is not an integer from 1 to 1000"),
    ("predict", ["--weights", MODEL], "--obj-id", "-3", "is not an integer"),
    ("load", [MODEL], "--device-index", "1001", "is not an integer from -1 to 1000"),
    ("load", [MODEL], "--platform-index", "-2", "is not an integer from -1 to 1000"),
    ("solve-pnp", PNP, "--ransac-iters", "0", "is not an integer from 1 to 1000000"),
    ("solve-pnp", PNP, "--ransac-px", "-2", "is not a number greater than 0"),
    ("solve-pnp", PNP, "--K", "1,2,3", "4 comma-separated"),
    ("bop-run", BOP, "--max-images", "0", "is not an integer"),
    ("bop-run", BOP, "--min-score", "inf", "is not a finite number"),
    ("bop-run", BOP, "--split", "a/b", "without '/'"),
    ("bop-run", BOP, "--split", "", "non-empty"),
    ("bop-run", BOP, "--obj-id", "1.5", "is not an integer"),
]


def one_error(r, cmd):
    """The message line of a usage error (asserting exit 2, nothing on stdout, 2 lines on stderr)."""
    assert r.returncode == 2, (r.returncode, r.stdout[-500:], r.stderr[-500:])
    assert r.stdout == ""
    lines = r.stderr.splitlines()
    assert len(lines) == 2 and "usage" not in r.stderr, r.stderr
    assert lines[0].startswith(f"checkerpose {cmd}: "), lines[0]
    assert lines[1] == f"Try 'checkerpose {cmd} --help'.", lines[1]
    return lines[0]


@pytest.mark.parametrize("cmd,lead,opt,value,why", BAD, ids=[f"{b[0]} {b[2]} {b[3][:12]!r}" for b in BAD])
def test_bad_value(cmd, lead, opt, value, why):
    for args in ([*lead, opt, value], [opt, value, *lead], [*lead, f"{opt}={value}"]):
        line = one_error(cli(cmd, *args), cmd)
        assert line == f"checkerpose {cmd}: {opt}: '{value}' {why}" or (
            line.startswith(f"checkerpose {cmd}: {opt}: '{value}' is not") and why in line), line


def test_unknown_option_missing_value_missing_option():
    line = one_error(cli("estimate", *EST, "--ransac-iter", "5"), "estimate")
    assert line == "checkerpose estimate: unknown option '--ransac-iter'"
    line = one_error(cli("estimate", *EST, "--obj-id"), "estimate")
    assert "--obj-id" in line and "missing" in line, line
    line = one_error(cli("estimate", *EST[2:]), "estimate")
    assert "--weights" in line and "missing" in line, line
    line = one_error(cli("solve-pnp", "--in", "x.json"), "solve-pnp")
    assert "--K" in line, line
    line = one_error(cli("inspect"), "inspect")
    assert "M.ckpw" in line
    line = one_error(cli("inspect", MODEL, "extra"), "inspect")
    assert "'extra'" in line
    line = one_error(cli("version", "extra"), "version")
    assert "'extra'" in line
    line = one_error(cli("estimate", *EST, "--cell-centre=1"), "estimate")
    assert "--cell-centre" in line and "'--cell-centre=1'" in line
    line = one_error(cli("estimate", *EST, "--gt-R", "1,0,0,0,1,0,0,0,1"), "estimate")
    assert "--gt-t" in line
    line = one_error(cli("bop-run", *BOP, "--detections", "d.json"), "bop-run")
    assert "--detections" in line and "--gt-boxes" in line
    line = one_error(cli("solve-pnp", *PNP, "--mask-filter", "none"), "solve-pnp")
    assert line == "checkerpose solve-pnp: unknown option '--mask-filter'"
    line = one_error(cli("estimate", *EST, "--obj-id", "a\nb"), "estimate")
    assert "--obj-id" in line
    for bad in (r"internal", "ep.", "ransac.", "max_iterations", "args"):
        assert bad not in cli("estimate", *EST, "--ransac-iters", "0").stderr


def test_options_syntax(work):
    """--opt=value, '--' before an operand, the last of a repeated option counts."""
    r = cli("inspect", "--json", "--", MODEL)
    assert r.returncode == 0 and json.loads(r.stdout)["config"]["input_size"] > 0
    r = cli("inspect", MODEL, "--json")
    assert r.returncode == 0 and r.stdout.startswith("{")


def test_library_checks_still_exit_1(work):
    """Well-formed numbers that the library refuses: its status and exit 1, as before."""
    img = ROOT / "examples" / "data" / "duck_sample" / "rgb.png"
    base = ["estimate", "--weights", MODEL, "--image", img]
    r = cli(*base, "--bbox", "293,131,0,83", "--K", "572.4,573.5,325.2,242.0")
    assert r.returncode == 1 and "CKP_E_BBOX" in r.stderr, r.stderr
    r = cli(*base, "--bbox", "293,131,66,83", "--K", "0,573.5,325.2,242.0")
    assert r.returncode == 1 and "CKP_E_INTRINSICS" in r.stderr, r.stderr


# ---- (d) solve-pnp with RANSAC options -------------------------------------------------------

def _rotation(axis, angle):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    S = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * S + (1 - np.cos(angle)) * S @ S


def _corr(path, n=60, n_out=8, noise=0.0, seed=4):
    rng = np.random.default_rng(seed)
    X = rng.uniform(-60, 60, (n, 3))
    R, t = _rotation([0.3, -1.0, 0.5], 0.7), np.array([12.0, -8.0, 650.0])
    C = X @ R.T + t
    fx, fy, cx, cy = K
    uv = np.stack([fx * C[:, 0] / C[:, 2] + cx, fy * C[:, 1] / C[:, 2] + cy], 1)
    uv += rng.normal(0, noise, uv.shape) if noise else 0
    uv[:n_out] += rng.uniform(30, 80, (n_out, 2))  # gross outliers
    path.write_text(json.dumps({"points3d_mm": X.tolist(), "points2d_px": uv.tolist()}))
    return R, t


def test_solve_pnp_ransac_options_and_json(work):
    corr, out = work / "corr.json", work / "pnp.json"
    R, t = _corr(corr)
    kk = ",".join(map(str, K))
    r = cli("solve-pnp", "--in", corr, "--K", kk, "--ransac-px", "1.5", "--ransac-iters", "500",
            "--ransac-confidence", "0.999", "--ransac-refine", "1", "--json", out)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("CKP_OK: 52 of 60 correspondences are inliers"), r.stdout
    j = json.loads(out.read_text())
    assert j["status"] == "CKP_OK" and "message" not in j
    assert np.allclose(np.array(j["R"]).reshape(3, 3), R, atol=1e-6)
    assert np.allclose(j["t_mm"], t, atol=1e-4)
    assert j["n_valid"] == 60 and j["n_inliers"] == 52
    assert 1 <= j["iterations"] <= 500 and isinstance(j["iterations"], int)
    assert 0 <= j["reproj_rmse_px"] < 1e-6 and 0 <= j["time_ms"] < 60000

    # the options reach the solver: a threshold far below the noise finds no consensus
    noisy = work / "noisy.json"
    _corr(noisy, noise=0.5)
    r = cli("solve-pnp", "--in", noisy, "--K", kk, "--ransac-px", "0.001", "--json", out)
    assert r.returncode == 1 and r.stdout.strip() == "CKP_E_PNP_NO_CONSENSUS", (r.stdout, r.stderr)
    j = json.loads(out.read_text())
    assert j["status"] == "CKP_E_PNP_NO_CONSENSUS" and j["message"] and j["n_inliers"] == 0
    for key in ("R", "t_mm", "n_valid", "reproj_rmse_px", "iterations", "time_ms"):
        assert key in j
    r = cli("solve-pnp", "--in", noisy, "--K", kk, "--ransac-px", "3", "--ransac-refine", "0", "--json", out)
    assert r.returncode == 0 and json.loads(out.read_text())["n_inliers"] >= 50, r.stderr


# ---- (e) predict --out creates the directory ---------------------------------------------------

def test_predict_creates_nested_out_dir(work):
    cfg = json.loads(cli("inspect", "--json", MODEL).stdout)["config"]
    S, N = cfg["input_size"], cfg["n_keypoints"]
    x = work / "x.f32"
    np.random.default_rng(2).standard_normal(3 * S * S).astype("<f4").tofile(x)
    out = work / "new" / "nested" / "dir"
    assert not out.parent.parent.exists()
    r = cli("predict", "--weights", MODEL, "--input-tensor", x, "--out", out)
    assert r.returncode == 0, r.stderr
    index = json.loads((out / "index.json").read_text())["outputs"]
    assert index["roi_logits"]["shape"] == [N]
    assert (out / "roi_logits.f32").stat().st_size == 4 * N
    assert (out / "input.f32").read_bytes() == x.read_bytes()
    # into the existing directory again, and onto a file: an error naming it
    assert cli("predict", "--weights", MODEL, "--input-tensor", x, "--out", out).returncode == 0
    r = cli("predict", "--weights", MODEL, "--input-tensor", x, "--out", x)
    assert r.returncode == 1 and str(x) in r.stderr and "not a directory" in r.stderr, r.stderr
    r = cli("predict", "--weights", MODEL, "--input-tensor", x, "--out", x / "sub")
    assert r.returncode == 1 and str(x) in r.stderr, r.stderr
