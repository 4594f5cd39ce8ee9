#!/bin/sh
# first_run_quiet.sh CLI SOURCE_DIR WORK — the first `checkerpose estimate` on a fresh (empty)
# PoCL kernel cache prints the tool's own output only: nothing on stderr (the OpenCL compiler's
# diagnostics go to the library's log callback, and the kernels have none), exit 0, and the
# pose on stdout.
set -eu
cli=$1 src=$2 work=$3
rm -rf "$work"
mkdir -p "$work/pocl-cache"
. "$src/examples/data/duck_sample/sample.env"
POCL_CACHE_DIR="$work/pocl-cache" "$cli" estimate --weights "$src/examples/models/duck_small.ckpw" \
  --image "$src/examples/data/duck_sample/rgb.png" --bbox "$BBOX" --K "$K" >"$work/out" 2>"$work/err"
if [ -s "$work/err" ]; then
  echo "first_run_quiet: the first run wrote to stderr:" >&2
  cat "$work/err" >&2
  exit 1
fi
grep -q '^pose (model -> camera):' "$work/out" || { echo "first_run_quiet: no pose printed" >&2; cat "$work/out" >&2; exit 1; }
echo "first_run_quiet: stderr empty on a fresh kernel cache"
