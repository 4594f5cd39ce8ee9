#!/bin/sh
# compare_estimate.sh HOST_TOOL EMULATOR TARGET_TOOL SRC WORK — `checkerpose estimate` with the
# demo model on the shipped sample, once with the host's tool and once with the cross-built one
# under the emulator (EMULATOR: a ;-list, as CMAKE_CROSSCOMPILING_EMULATOR), with the decoding
# settings stored in the model file; the two poses must agree within 1e-3 degrees and 1e-3 mm
# (both poses and their difference: stdout and WORK/summary.txt).
set -eu
host=$1 emu=$(printf '%s' "$2" | tr ';' ' ') target=$3 src=$4 work=$5
rm -rf "$work"
mkdir -p "$work"
. "$src/examples/data/duck_sample/sample.env"
run() {
  "$@" estimate --weights "$src/examples/models/duck_small.ckpw" \
    --image "$src/examples/data/duck_sample/rgb.png" --bbox "$BBOX" --K "$K" \
    --json "$out" >/dev/null
}
# the host's tool finds the host's OpenCL platforms: the test environment's OCL_ICD_VENDORS names
# the target's (the sysroot's arm64 PoCL), for the run under the emulator only
target_vendors=${OCL_ICD_VENDORS-}
out=$work/host.json
(unset OCL_ICD_VENDORS; run "$host")
[ -n "$target_vendors" ] && export OCL_ICD_VENDORS="$target_vendors"
out=$work/target.json
# shellcheck disable=SC2086
run $emu "$target"
status=0
python3 - "$work/host.json" "$work/target.json" >"$work/summary.txt" 2>&1 <<'PY' || status=$?
import json, math, sys
a, b = (json.load(open(p)) for p in sys.argv[1:3])
for name, r in (("host", a), ("target", b)):
    print("%-6s status %s  R %s  t_mm %s" % (name, r["status"], r["R"], r["t_mm"]))
assert a["status"] == b["status"] == "CKP_OK", (a["status"], b["status"])
Ra, Rb = a["R"], b["R"]
tr = sum(Ra[i] * Rb[i] for i in range(9))  # trace(Ra^T Rb), both row-major
deg = math.degrees(math.acos(max(-1.0, min(1.0, (tr - 1) / 2))))
mm = math.dist(a["t_mm"], b["t_mm"])
print("rotation difference %.3g deg, translation difference %.3g mm" % (deg, mm))
assert deg <= 1e-3 and mm <= 1e-3, "the target's pose differs from the host's"
PY
cat "$work/summary.txt"
exit "$status"
