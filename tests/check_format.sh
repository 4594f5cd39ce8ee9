#!/usr/bin/env bash
# tests/check_format.sh — every tracked C, C++ and OpenCL C source is formatted as .clang-format
# says (clang-format 14, Debian 12). Lists the files that differ and exits 1; `--fix` formats
# them in place instead. Run by .ci/test after the set-up.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
cf=$(command -v clang-format-14 || command -v clang-format || true)
if [ -z "$cf" ]; then
  echo "check_format: clang-format not found (apt-get install clang-format)" >&2
  exit 1
fi
mapfile -t files < <(git ls-files -- '*.c' '*.h' '*.cpp' '*.cl' | grep -v -E '^tests/fuzz/corpus/')
if [ "${1:-}" = "--fix" ]; then
  "$cf" -i "${files[@]}"
  exit 0
fi
bad=()
for f in "${files[@]}"; do
  "$cf" --dry-run -Werror "$f" >/dev/null 2>&1 || bad+=("$f")
done
if [ "${#bad[@]}" -ne 0 ]; then
  printf 'check_format: %d file(s) differ from .clang-format (tests/check_format.sh --fix):\n' "${#bad[@]}" >&2
  printf '  %s\n' "${bad[@]}" >&2
  exit 1
fi
echo "check_format: ${#files[@]} files formatted as .clang-format says"
