#!/usr/bin/env bash
# tests/check_standalone.sh — the repository stands alone: no tracked file refers to material
# outside it. Fails (exit 1, listing path:line) when a tracked file
#   - refers to the sibling reference folder of the checkout (the SIB pattern below, or any
#     spec/guide/data file of
#     such a folder by name), or to the environment variable that used to point at it (ENVVAR
#     below);
#   - cites a documentation page doc/NAME.md that does not exist in the repository, or cites one
#     of those pages by its bare name from outside doc/;
#   - holds an absolute path under a developer machine's work, home or root folder.
# Run by .ci/test before anything is installed, and by ctest (repo_standalone).
set -uo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
self=tests/check_standalone.sh
# The sibling folder's name, spelt in two parts so that this file does not match itself.
SIB="sha""red"
ENVVAR="CKP_""SHA""RED_DIR"
bad=0
report() { # $1 what, $2 the offending lines (path:line: text)
  local lines=$2
  if [ -n "$lines" ]; then
    printf '%s\n%s\n' "check_standalone: $1:" "$lines" >&2
    bad=1
  fi
}

report "references to material outside the repository" "$(git grep -n -I -E "(\\.\\./)+${SIB}\\b|\\b${SIB}/(spec|guides|data|hooks|README)|${ENVVAR}|"'official-network\.md|weights-file\.md|ecosystem-conventions\.md|sanitizers-and-fuzzing\.md|guides/[a-z-]+\.md|official-state-dict-[a-z0-9_]+\.txt|(^|[^/A-Za-z0-9_-])(bad-inputs|performance|style)\.md' \
  -- ":!$self" ':!doc' | grep -v -E 'tests/data/official-state-dict-')"

# doc/NAME.md citations must name an existing page.
report "citations of missing doc/ pages" "$(
  git grep -h -o -I -E '\bdoc/[A-Za-z0-9_-]+\.md' -- ":!$self" | sort -u | while read -r page; do
    [ -f "$page" ] || git grep -n -I -F "$page" -- ":!$self"
  done)"

# A doc page cited by its bare name (bad-inputs.md §3) from outside doc/ is ambiguous for a reader.
if [ -d doc ]; then
  report "doc pages cited without their doc/ folder" "$(
    for page in doc/*.md; do
      name=$(basename "$page")
      [ "$name" = README.md ] && continue
      git grep -n -I -E "(^|[^/A-Za-z0-9_-])${name//./\\.}" -- ":!doc" ":!$self"
    done)"
fi

report "absolute paths of a developer's machine" \
  "$(git grep -n -I -E '(^|[^A-Za-z0-9_.~-])/(wo''rk|ho''me|ro''ot)/[A-Za-z0-9_.-]' -- ":!$self")"

if [ "$bad" -ne 0 ]; then exit 1; fi
echo "check_standalone: no tracked file refers outside the repository"
