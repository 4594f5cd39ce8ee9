#!/usr/bin/env bash
# tests/bench/cold_start.sh — the first frame of a new process, three ways (issue 13's cold start):
#   cold    a fresh PoCL kernel cache and no program cache: the OpenCL C compile at context
#           creation, then PoCL's code generation of every (kernel, local size) at its first launch
#   cached  a fresh PoCL kernel cache, and the program cache that one earlier
#           `checkerpose warmup --program-cache DIR` wrote (ckp_context_params.program_cache_dir)
#   warm    a second process on the same PoCL kernel cache (what PoCL's own cache gives)
# Each row: `checkerpose warmup` (context, model load, warm-up pass = first forward pass, the next
# pass, and their sum "first frame"); median of ROUNDS rounds. Not a test: timings of this machine.
#   bash tests/bench/cold_start.sh [build] [model.ckpw] [rounds]
set -euo pipefail
BUILD=${1:-build}
MODEL=${2:-examples/models/duck_small.ckpw}
ROUNDS=${3:-3}
CLI="$BUILD/programs/checkerpose"
WORK=$(mktemp -d "${TMPDIR:-/tmp}/ckp-cold-XXXXXX")
trap 'rm -rf "$WORK"' EXIT
export POCL_AFFINITY=1
field() { sed -n "s/^$1 *: *\([0-9.]*\) ms.*/\1/p"; }
declare -A T
for r in $(seq "$ROUNDS"); do
  rm -rf "$WORK"/pocl-* "$WORK/pcache"; mkdir -m 700 "$WORK/pcache"
  # cold, and the program cache it writes after its warm-up
  POCL_CACHE_DIR="$WORK/pocl-a" "$CLI" warmup --weights "$MODEL" --program-cache "$WORK/pcache" > "$WORK/cold.txt"
  POCL_CACHE_DIR="$WORK/pocl-a" "$CLI" warmup --weights "$MODEL" > "$WORK/warm.txt"
  POCL_CACHE_DIR="$WORK/pocl-b" "$CLI" warmup --weights "$MODEL" --program-cache "$WORK/pcache" > "$WORK/cached.txt"
  grep -q "loaded from the program cache" "$WORK/cached.txt" || { cat "$WORK/cached.txt"; exit 1; }
  # the cold row without the one-time cost of writing the cache: a plain cold process
  POCL_CACHE_DIR="$WORK/pocl-c" "$CLI" warmup --weights "$MODEL" > "$WORK/plain.txt"
  for k in plain cold cached warm; do
    for f in context "warm-up pass" "first frame"; do
      T[$k,$f]="${T[$k,$f]:-} $(field "$f" < "$WORK/$k.txt")"
    done
  done
done
median() { tr ' ' '\n' | grep . | sort -g | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}'; }
"$CLI" devices | head -3
echo "model: $MODEL; median of $ROUNDS rounds (ms)"
printf '%-44s %10s %14s %12s\n' "start" "context" "first forward" "first frame"
for k in plain cold cached warm; do
  case $k in
    plain) name="cold (fresh PoCL cache, no program cache)";;
    cold) name="cold, writing the program cache";;
    cached) name="program cache (fresh PoCL cache)";;
    warm) name="warm PoCL cache (second process)";;
  esac
  printf '%-44s %10s %14s %12s\n' "$name" "$(echo "${T[$k,context]}" | median)" \
    "$(echo "${T[$k,warm-up pass]}" | median)" "$(echo "${T[$k,first frame]}" | median)"
done
