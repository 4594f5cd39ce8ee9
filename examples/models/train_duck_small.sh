#!/usr/bin/env bash
# examples/models/train_duck_small.sh — how examples/models/duck_small.ckpw was made (about
# 1.5-2 h on a 2-core CPU). Run from the repository root after `bash .ci/setup`.
#   1. renders: the duck (pybullet_data), 6,000 train + 200 test images, 640x480, seed 7
#      (elevation 0-75 deg, all azimuths, in-plane +-30 deg, distance 350-800 mm; disjoint
#      train/test background families; an occluder in half the images; visib_fract >= 0.2)
#   2. training: the 'small' config (resnet18 of base width 32, 128x128 RoI, 64 keypoints,
#      32x32 final grid), 2,000 steps of init-head pretraining then 5,000 full steps, batch 16
#   3. conversion with the mesh (keypoints = the same FPS points, diameter, self-occlusion r_so),
#      the object's name and the model's recommended decoding stored in the file (FORMAT.md §4.1)
#   4. evaluation on the test split: C (bop-run) and PyTorch + OpenCV (evaluate)
set -euo pipefail
PY=.venv/bin/python
DATA=${DATA:-out/duck_data}
RUN=${RUN:-out/duck_small_run}
$PY -m checkerpose_weights synth-bop --object duck --n-train 6000 --n-test 200 --seed 7 --jobs 2 --out "$DATA"
$PY -m checkerpose_weights train --dataset "$DATA" --config small --out "$RUN" --steps 7000 --pretrain-steps 2000 \
    --batch 16 --lr 1e-3 --seed 1 ${RESUME:+--resume}
$PY -m checkerpose_weights convert --checkpoint "$RUN/checkpoints/7000" --model-ply "$DATA/models/obj_000001.ply" \
    --diameter-mm 96.46245588670755 --obj-id 1 --object-name 1=duck --decode-cell subcell --decode-mask-filter none \
    --decode-ransac-px 5 --decode-ransac-iters 1000 --out examples/models/duck_small.ckpw
# both evaluations take the decoding stored in the file (each prints it)
./build/programs/checkerpose bop-run --dataset "$DATA" --split test --gt-boxes --weights examples/models/duck_small.ckpw \
    --csv out/duck_small_c.csv --metrics out/duck_small_c.json
$PY -m checkerpose_weights evaluate --dataset "$DATA" --split test --weights examples/models/duck_small.ckpw \
    --out out/duck_small_py.json
