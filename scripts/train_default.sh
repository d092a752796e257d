#!/usr/bin/env bash
# The exact command that produced the shipped weights src/objectir/data/objectir_small.pt
# (see docs/training.md). CPU only; about 8 minutes (458 s) on 2 shared cores.
#   bash scripts/train_default.sh [OUT]        # OUT defaults to runs/objectir_small
# then:
#   objectir export OUT/last.pt -o src/objectir/data/objectir_small.pt --meta OUT/meta.json
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
OUT="${1:-runs/objectir_small}"
DATA="${OBJECTIR_UNLABELED:-../shared/data/unlabeled}"
OMP_NUM_THREADS=1 python -m objectir train \
    --arch objectir_small \
    --synthetic 20000 --folder "$DATA/places50" --folder "$DATA/sigd16" --skimage \
    --source-weights 0.3,0.1,0.2,0.4 \
    --input-size 224x224 --input-aspects 0.6,2 --crop 0.6,1 --box-area 0.01,0.9 \
    --ratios 0.25,0.99 --enlarge-ratios 1.02,1.95 --enlarge-prob 0.5 --axes 0.85,0.075,0.075 \
    --batch-size 16 --lr 1e-4 --lr-decay 0.1 --lr-decay-steps 1200 \
    --paper-weight 0.001 --distill 1 --aspect 1 \
    --max-steps 1200 --seed 0 --workers 1 --threads 1 \
    --log-every 100 --val-every 300 --checkpoint-every 250 \
    --out "$OUT" -q
