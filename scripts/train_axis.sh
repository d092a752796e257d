#!/usr/bin/env bash
# The small network retrained on the axis-aligned objective of retarget()'s default (see
# docs/training.md, "Retraining on the axis-aligned objective"): the axis rest-length prior,
# distillation towards the axis method's mesh from the boxes, and the axis loss. CPU only;
# about 3.5 minutes (197 s) on 2 shared cores. Rated blind against the shipped weights
# (benchmarks/results/study_net_axis_ab): not shipped.
#   bash scripts/train_axis.sh [OUT]        # OUT defaults to runs/objectir_small_axis
# then:
#   objectir export OUT/last.pt -o OUT/objectir_small_axis.pt
#   python benchmarks/net.py --weights OUT/objectir_small_axis.pt --methods solver,axis,net
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
OUT="${1:-runs/objectir_small_axis}"
DATA="${OBJECTIR_UNLABELED:-../shared/data/unlabeled}"
OMP_NUM_THREADS=1 python -m objectir train \
    --arch objectir_small --prior axis \
    --synthetic 20000 --folder "$DATA/places50" --folder "$DATA/sigd16" --skimage \
    --source-weights 0.3,0.1,0.2,0.4 \
    --input-size 224x224 --input-aspects 0.6,2 --crop 0.6,1 --box-area 0.01,0.9 \
    --ratios 0.25,0.99 --enlarge-ratios 1.02,1.95 --enlarge-prob 0.5 --axes 0.85,0.075,0.075 \
    --batch-size 16 --lr 1e-4 --lr-decay 0.1 --lr-decay-steps 1200 \
    --paper-weight 0 --distill 1 --distill-target axis --axis-loss 1 --aspect 0 \
    --max-steps 1200 --seed 0 --workers 1 --threads 1 \
    --log-every 100 --val-every 300 --checkpoint-every 250 \
    --out "$OUT" -q
