#!/usr/bin/env bash
# tests/bench/train_lego_small.sh — the second object of issue 16's decoding x solver measurement:
# a small CheckerPose model of the pybullet lego brick (4-fold symmetric about y, so every
# metric is ADD-S), trained on a CPU on synthetic renders, then measured with decode_bench.py.
# About 1 h on a 2-core CPU that does nothing else. Run from the repository root after
# `bash .ci/setup`. Synthetic data: not comparable to LM / LM-O / YCB-V figures.
#   1. renders: lego, 3,000 train + 200 test images, 640x480, seed 11, camera 180-400 mm (the
#      brick is half the duck's size, so this gives RoIs of the duck's size in pixels)
#   2. training: the 'small' config (as the demo model), 1,000 steps of init-head pretraining
#      then 3,000 full steps, batch 16 (the demo model had 2,000 + 5,000). The trainer has no
#      symmetry-aware labels: the four equivalent poses of the brick get different codes, which is
#      what the official code does for objects it does not mark as symmetric.
#   3. conversion with the mesh, the object's name and symmetries (models_info.json) and the demo
#      model's recommended decoding
#   4. decode_bench.py on the test split: every decoding x solver combination
set -euo pipefail
PY=.venv/bin/python
DATA=${DATA:-out/lego_data}
RUN=${RUN:-out/lego_small_run}
OUT=${OUT:-out/lego_small.ckpw}
[ -f "$DATA/train/000003/scene_gt.json" ] ||
  $PY -m checkerpose_weights synth-bop --object lego --n-train 3000 --n-test 200 --seed 11 \
      --z-min 180 --z-max 400 --jobs 2 --out "$DATA"
$PY -m checkerpose_weights train --dataset "$DATA" --obj-id 3 --config small --out "$RUN" --steps 4000 \
    --pretrain-steps 1000 --batch 16 --lr 1e-3 --seed 1 ${RESUME:+--resume}
$PY -m checkerpose_weights convert --checkpoint "$RUN/checkpoints/4000" --model-ply "$DATA/models/obj_000003.ply" \
    --models-info "$DATA/models_info.json" --obj-id 3 --object-name 3=lego --decode-cell centre \
    --decode-mask-filter none --decode-ransac-px 5 --decode-ransac-iters 1000 --out "$OUT"
$PY tests/bench/decode_bench.py --build build --weights "$OUT" --dataset "$DATA" --object lego \
    --out out/decode_bench_lego
