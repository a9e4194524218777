#!/usr/bin/env bash
# The recipe of toloc_edge/data/default.tolb, end to end on a 2-core CPU (datasets about 10 minutes, training
# 50 minutes by its --minutes budget, export and verification a few minutes):
# Helsinki (train/val bands), Kotka and Borås (whole maps) -> tiny TOLoc trained on the generator over
# Helsinki train + Kotka + Borås (stage 1 PR, stage 2 PR + TOA, best val SR@10 checkpoint) -> bundle.
set -euo pipefail
cd "$(dirname "$0")/.."
T="${TOLOC_EDGE:-.venv/bin/toloc-edge}"
$T maps build maps/data/helsinki.osm.pbf --out runs/data/helsinki
$T maps build maps/data/kotka.osm.pbf --split whole --out runs/data/kotka
$T maps build maps/data/boras.osm.pbf --split whole --out runs/data/boras
$T train --data runs/data/helsinki --data runs/data/kotka --data runs/data/boras --out runs/train_main \
    --minutes 50 --samples 1000000 --eval-every 6400 --seed 0
$T maps build maps/data/helsinki.osm.pbf --layout grid --stride-m 35 --split whole --out runs/data/helsinki_grid35
$T export runs/train_main/best.pt --data runs/data/helsinki_grid35 --out toloc_edge/data/default.tolb \
    --quantize int8 --rerank-grid-m 2
$T bundle verify toloc_edge/data/default.tolb
