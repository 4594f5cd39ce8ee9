"""Subprocess helpers shared by the integration tests (the C `checkerpose` tool and
`python -m checkerpose_weights`)."""
import subprocess
import sys


def run(cmd, check=True, env=None):
    """Run cmd (items str()-ed; env: the environment, default this one); with check, assert exit 0
    and show the output tails otherwise."""
    r = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, env=env)
    if check:
        assert r.returncode == 0, f"{cmd}\nexit {r.returncode}\nstdout: {r.stdout[-3000:]}\nstderr: {r.stderr[-3000:]}"
    return r


def py(*args, check=True):
    """`python -m checkerpose_weights ARGS` in this interpreter, as run()."""
    return run([sys.executable, "-m", "checkerpose_weights", *args], check=check)
