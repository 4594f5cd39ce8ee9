#!/usr/bin/env bash
# tests/report_hardening.sh BUILD_DIR [FUZZ_LOG]
#
# Prints the hardening figures (issue 6, deliverable 6) from the tests' own outputs:
#   fuzzing         executions per harness and findings, parsed from FUZZ_LOG (the stdout of
#                   tests/fuzz/run_fuzzers.sh; omitted when not given); a harness of
#                   run_fuzzers.sh's default list missing from the log is a failure
#   malformed files tried and fraction with the expected code (runs test_malformed)
#   sanitizers      ASan+UBSan ctest runs clean/total (the last ctest run in the ASan build dir,
#                   or a fresh `ctest -L "unit|opencl"` there with CKP_REPORT_RUN_ASAN=1) and the
#                   LSan suppressions in force (from the test environment); valgrind from
#                   CKP_VALGRIND_LOG (the stdout of tests/valgrind/run_valgrind.sh) when given
#   fault injection OpenCL call sites covered/total and leaks (runs test_cl_faults); allocation
#                   sites covered along model load / session / estimate (runs test_alloc_faults);
#                   the other allocation-failure suites (ckp__alloc_fail_after loops) passed/total
#   error codes     produced/total (runs test_status_coverage)
#   CLI file cases  the command-line tool's file handling (doc/bad-inputs.md §3.7): ctest entries
#                   of label `cli` passed/total, and the cases they check (FIFO inputs, failing
#                   outputs, aliasing, ...) with the pass rate; a skipped case is listed with its
#                   reason (runs `ctest -L cli`)
# Env: CKP_ASAN_BUILD (default: BUILD_DIR/../build-asan), CKP_REPORT_RUN_ASAN=1,
#      CKP_VALGRIND_LOG=FILE. Exit status 1 when a figure shows a failure.
set -uo pipefail
build="$(cd "${1:?usage: report_hardening.sh BUILD_DIR [FUZZ_LOG]}" && pwd)" || exit 2
fuzz_log="${2:-}"
asan="${CKP_ASAN_BUILD:-$build/../build-asan}"
asan="$(cd "$asan" 2>/dev/null && pwd || echo "$asan")"
export POCL_CACHE_DIR="${POCL_CACHE_DIR:-$build/pocl-cache}"
bad=0
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT

echo "== fuzzing"
if [ -n "$fuzz_log" ] && [ -f "$fuzz_log" ]; then
  # run_fuzzers.sh table rows: fuzz_NAME EXECUTIONS EXEC/S SECONDS RESULT...
  awk '$1 ~ /^fuzz_/ { res = $5; for (i = 6; i <= NF; ++i) res = res " " $i;
                       f = (res == "ok") ? 0 : 1; nf += f; n++;
                       printf "  %-14s %14s executions  %s s  findings: %d%s\n", $1, $2, $4, f, f ? " (" res ")" : "" }
       /^total executions:/ { tot = $3 }
       END { if (n == 0) { print "  no harness rows in the log"; exit 1 }
             printf "  harnesses: %d, total executions: %s, findings: %d\n", n, tot, nf; exit nf ? 1 : 0 }' "$fuzz_log" || bad=1
  # the default harness list of run_fuzzers.sh: each must have a row
  here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
  defaults=$(sed -n 's/.*harnesses=(\([a-z_ ]*\)).*/\1/p' "$here/fuzz/run_fuzzers.sh" | head -1)
  missing=""
  for h in $defaults; do grep -q "^fuzz_$h " "$fuzz_log" || missing="$missing fuzz_$h"; done
  if [ -n "$missing" ]; then echo "  harnesses of the default list missing from the log:$missing"; bad=1
  else echo "  default harness list: $(echo $defaults | wc -w) of $(echo $defaults | wc -w) in the log"; fi
else
  echo "  (no FUZZ_LOG given: run tests/fuzz/run_fuzzers.sh DIR SECS > FUZZ_LOG)"
fi

echo "== malformed inputs (test_malformed)"
if "$build/tests/test_malformed" >"$tmp/malformed.txt" 2>&1; then :; else bad=1; echo "  test_malformed FAILED"; fi
grep -E "^malformed (weight|PNG) files[:,]" "$tmp/malformed.txt" | sed 's/^/  /'
awk '/^malformed (weight|PNG) files:/ { gsub(",", "", $4); n += $4; ok += $7 }
     END { if (n) printf "  total: %d malformed files, %d with the expected code (%.1f%%)\n", n, ok, 100 * ok / n;
           else { print "  no summary lines"; exit 1 } }' "$tmp/malformed.txt" || bad=1

echo "== sanitizers"
if [ -d "$asan" ]; then
  if [ "${CKP_REPORT_RUN_ASAN:-0}" = 1 ]; then
    ctest --test-dir "$asan" -L "unit|opencl" -j2 >"$tmp/asan.txt" 2>&1 || true
  fi
  last="$asan/Testing/Temporary/LastTest.log"
  if [ -f "$last" ]; then
    pass=$(grep -c '^Test Passed\.' "$last" || true)
    fail=$(grep -c '^Test Failed\.' "$last" || true)
    echo "  ASan+UBSan+LSan (gcc): $pass/$((pass + fail)) test executables clean (last ctest run in $asan)"
    [ "$fail" = 0 ] || bad=1
  else
    echo "  ASan+UBSan: no ctest run recorded in $asan"
  fi
  n_lsan=$(grep -o 'suppressions=[^:;" ]*' "$asan/tests/CTestTestfile.cmake" 2>/dev/null | sort -u | wc -l)
  echo "  LSan/ASan suppressions in force: $n_lsan"
else
  echo "  no ASan build at $asan"
fi
if [ -n "${CKP_VALGRIND_LOG:-}" ] && [ -f "$CKP_VALGRIND_LOG" ]; then
  line=$(grep -E '^valgrind: [0-9]+/[0-9]+ clean' "$CKP_VALGRIND_LOG" | tail -1)
  echo "  ${line:-valgrind: no summary line in $CKP_VALGRIND_LOG}"
  echo "$line" | awk '{ split($2, a, "/"); exit (a[1] == a[2] && a[2] > 0) ? 0 : 1 }' || bad=1
else
  echo "  valgrind: (set CKP_VALGRIND_LOG to the output of tests/valgrind/run_valgrind.sh)"
fi

echo "== fault injection"
if "$build/tests/test_cl_faults" >"$tmp/clf.txt" 2>&1; then :; else bad=1; echo "  test_cl_faults FAILED"; fi
grep -E "^cl fault sites covered:|^tolerated by design|^call sites reached only" "$tmp/clf.txt" | sed 's/^/  /'
grep -q "^cl fault sites covered: .* 0 leaks" "$tmp/clf.txt" || bad=1
if "$build/tests/test_alloc_faults" >"$tmp/allocf.txt" 2>&1; then :; else bad=1; echo "  test_alloc_faults FAILED"; fi
grep -E "^alloc fault sites covered:" "$tmp/allocf.txt" | sed 's/^/  /'
grep -q "^alloc fault sites covered: .* 0 leaks" "$tmp/allocf.txt" || bad=1
alloc_tests='^(test_context|test_weights|test_knn|test_image|test_malformed|test_graph_ops|test_map_ops)$'
ctest --test-dir "$build" -R "$alloc_tests" -j2 >"$tmp/alloc.txt" 2>&1
ares=$?
summary=$(grep -E "tests passed, [0-9]+ tests failed out of [0-9]+" "$tmp/alloc.txt")
echo "  allocation-failure suites (every allocation of the path failed once; LSan in the ASan build): ${summary:-no ctest summary}"
[ "$ares" = 0 ] || bad=1

echo "== error codes (test_status_coverage)"
if "$build/tests/test_status_coverage" >"$tmp/codes.txt" 2>&1; then :; else bad=1; echo "  test_status_coverage FAILED"; fi
grep -E "^status codes produced:|^not producible by design:" "$tmp/codes.txt" | sed 's/^/  /'

echo "== command-line file handling (ctest -L cli)"
ctest --test-dir "$build" -L cli -V >"$tmp/cli.txt" 2>&1
cres=$?
summary=$(grep -E "tests passed, [0-9]+ tests failed out of [0-9]+" "$tmp/cli.txt")
echo "  classes (one ctest entry each): ${summary:-no ctest summary}"
[ -n "$summary" ] && [ "$cres" = 0 ] || bad=1
# per entry: its test's line "cli cases: N NAME" (the tool runs it made and checked) and the
# pytest summary ("1 passed in ...", "1 failed", "1 skipped"); the runs of a failed test all
# count as failed cases
awk '/^[0-9]+: cli cases: / { n = $4 }
     /^[0-9]+: [0-9]+ (passed|failed|skipped)/ { r = $3; t += n; if (r ~ /^passed/) { ok += n; p++ }
                                                 else if (r ~ /^failed/) f++; else s++; n = 0 }
     /^[0-9]+: SKIPPED/ { sub(/^[0-9]+: /, ""); print "  " $0 }
     END { if (p + f + s == 0) { print "  no pytest summaries"; exit 1 }
           printf "  classes: %d passed, %d failed, %d skipped; CLI cases: %d tool runs, %d as expected (%.1f%%)\n",
                  p, f, s, t, ok, t ? 100 * ok / t : 0
           exit f ? 1 : 0 }' "$tmp/cli.txt" || bad=1

exit "$bad"
