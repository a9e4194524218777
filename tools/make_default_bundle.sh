#!/usr/bin/env bash
# The recipe of toloc_edge/data/default.tolb, end to end on a 2-core CPU (datasets about 10 minutes, training
# 50 minutes by its --minutes budget, packaging, bundle build and calibration a few minutes):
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
$T model package runs/train_main/best.pt --out export/models/default
# Deployment: the torch-free build with the shipped package (25 m grid, 2 m description grid, PQ memory), then
# the prior's temperature and the 10 m confidence fitted on Helsinki train-region queries.
$T bundle build maps/data/helsinki.osm.pbf --out runs/default_raw.tolb --quantize pq
$T bundle calibrate runs/default_raw.tolb --data runs/data/helsinki --split train --out toloc_edge/data/default.tolb
$T bundle verify toloc_edge/data/default.tolb
