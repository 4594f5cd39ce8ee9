#!/usr/bin/env bash
# tests/valgrind/run_valgrind.sh BUILD_DIR [TEST...]
#
# Runs a subset of fast test executables of BUILD_DIR (a plain, non-sanitizer build) under
# valgrind memcheck and fails on any error: invalid access, uninitialised use, or a definite
# leak. Possibly-lost blocks (PoCL worker threads, LLVM) are not errors. Suppressions:
# tests/valgrind/pocl.supp, exactly the two documented PoCL/glibc entries.
# The PoCL kernel cache is BUILD_DIR/pocl-cache, shared with the plain ctest run (warm);
# valgrind emulates another CPU, so its first run adds one cache entry per kernel variant.
# Env: VALGRIND (default valgrind).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
build="$(cd "${1:?usage: run_valgrind.sh BUILD_DIR [TEST...]}" && pwd)"
shift
tests=("$@")
[ ${#tests[@]} -eq 0 ] && tests=(test_image test_crop_opencv test_graph_ops) # test_knn: +74 s, pass it explicitly
vg="${VALGRIND:-valgrind}"
command -v "$vg" >/dev/null || { echo "run_valgrind.sh: $vg not found (apt-get install valgrind)" >&2; exit 2; }
supp="$here/pocl.supp"
n_supp=$(grep -c '^{' "$supp")
export POCL_CACHE_DIR="${POCL_CACHE_DIR:-$build/pocl-cache}"
mkdir -p "$POCL_CACHE_DIR"
logs="$build/valgrind-logs"
mkdir -p "$logs"

clean=0 total=0
for t in "${tests[@]}"; do
  exe="$build/tests/$t"
  [ -x "$exe" ] || { echo "run_valgrind.sh: $exe not built" >&2; exit 2; }
  total=$((total + 1))
  start=$(date +%s)
  rc=0
  (cd "$build/tests" && "$vg" --error-exitcode=99 --leak-check=full --show-leak-kinds=definite --num-callers=50 \
      --errors-for-leak-kinds=definite --suppressions="$supp" --log-file="$logs/$t.log" "$exe" \
      >"$logs/$t.out" 2>&1) || rc=$?
  secs=$(( $(date +%s) - start ))
  errs=$(sed -n 's/.*ERROR SUMMARY: \([0-9]*\) errors.*/\1/p' "$logs/$t.log" | tail -1)
  if [ "$rc" = 0 ] && [ "${errs:-x}" = 0 ]; then
    clean=$((clean + 1))
    printf '%-20s clean (%s s)\n' "$t" "$secs"
  else
    printf '%-20s FAILED: exit %s, %s valgrind error(s) (%s s); see %s\n' "$t" "$rc" "${errs:-?}" "$secs" "$logs/$t.log"
    grep -E "Invalid|uninitialised|definitely lost|ERROR SUMMARY" "$logs/$t.log" | head -10 || true
  fi
done
echo "valgrind: $clean/$total clean, suppressions in force: $n_supp"
[ "$clean" = "$total" ]
