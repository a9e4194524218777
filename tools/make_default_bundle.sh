#!/usr/bin/env bash
# The recipe of toloc_edge/data/default.tolb, end to end on a 2-core CPU (about 45 minutes):
# Helsinki datasets -> tiny TOLoc, stage 1 (PR, 400 steps) and stage 2 (PR + TOA, 200 steps) -> bundle.
set -euo pipefail
cd "$(dirname "$0")/.."
T="${TOLOC_EDGE:-.venv/bin/toloc-edge}"
$T maps build maps/data/helsinki.osm.pbf --out runs/data/helsinki
$T train --data runs/data/helsinki --out runs/helsinki_stage1 --epochs-pr 4 --epochs-joint 0 \
    --steps-per-epoch 100 --lr 7e-4 --threads 1 --seed 0
$T train --data runs/data/helsinki --init-from runs/helsinki_stage1/last.pt --epochs-pr 0 --epochs-joint 2 \
    --steps-per-epoch 100 --lr 1.5e-4 --warmup-steps 20 --threads 1 --pe-head toa --out runs/helsinki_tiny --seed 0
$T maps build maps/data/helsinki.osm.pbf --layout grid --stride-m 35 --split whole --out runs/data/helsinki_grid35
$T export runs/helsinki_tiny/last.pt --data runs/data/helsinki_grid35 --out toloc_edge/data/default.tolb \
    --quantize int8 --rerank-grid-m 2
$T bundle verify toloc_edge/data/default.tolb
