#!/usr/bin/env bash
# The recipe of toloc_edge/data/default.tolb and export/models/default, end to end on a 2-core CPU: datasets,
# training in four wall-clock-budgeted runs (50 + 14 + 30 + 15 minutes: one from scratch with a 1-layer text tower,
# then three restarts of the learning-rate schedule from the best checkpoint so far, the last at batch 128), then
# packaging, the torch-free bundle build and calibration. Helsinki (train/val bands), Kotka and Borås (whole maps)
# -> tiny TOLoc trained on the generator over Helsinki train + Kotka + Borås (stage 1 PR, stage 2 PR + TOA, best select
# SR@10 checkpoint) -> bundle. Run in the background (`nohup bash tools/make_default_bundle.sh > recipe.log 2>&1 &`,
# 2-core AMD EPYC). Wall time: run end to end on a clean clone on 2026-12-20 (2-core Intel Xeon, other work
# beside it, load 1.5-4): 7,109 s (datasets 66 s, training 6,685 s, packaging, bundle build, calibration and verify
# 358 s); the runs are budgeted in minutes, so a loaded host trains fewer samples (that run: 0.84x the shipped
# model's, and below it on every learned row: docs/results/recipe_end_to_end.json).
set -euo pipefail
cd "$(dirname "$0")/.."
stage() { echo "[$(date -u +%H:%M:%S)] $*" >&2; }
trap 'stage "recipe ended with status $? after $SECONDS s"' EXIT
T="${TOLOC_EDGE:-.venv/bin/toloc-edge}"
stage datasets
$T maps build maps/data/helsinki.osm.pbf --out runs/data/helsinki
$T maps build maps/data/kotka.osm.pbf --split whole --out runs/data/kotka
$T maps build maps/data/boras.osm.pbf --split whole --out runs/data/boras
CITIES="--data runs/data/helsinki --data runs/data/kotka --data runs/data/boras"
stage "training (50 + 14 + 30 + 15 min)"
$T train $CITIES --out runs/train_main --text-layers 1 --minutes 50 --samples 1000000 --eval-every 6400 --seed 0
$T train $CITIES --out runs/train_cont --init-from runs/train_main/best.pt --pr-share 0 --lr 1.5e-4 \
    --warmup-steps 20 --minutes 14 --samples 1000000 --eval-every 6400 --seed 1
$T train $CITIES --out runs/train_cont2 --init-from runs/train_cont/best.pt --pr-share 0 --lr 1e-4 \
    --minutes 30 --samples 1000000 --eval-every 6400 --seed 2
$T train $CITIES --out runs/train_cont3 --init-from runs/train_cont2/best.pt --pr-share 0 --lr 5e-5 \
    --warmup-steps 20 --batch-size 128 --minutes 15 --samples 1000000 --eval-every 6400 --seed 3
stage "packaging, bundle build, calibration"
$T model package runs/train_cont3/best.pt --out export/models/default
# Deployment: the torch-free build with the shipped package (12.5 m grid, so a position is at most 6.25 m from its
# nearest tile centre in each axis; 2 m description grid over the 25 m grid's windows; PQ memory of 4 codes a
# token), then the 10 m confidence and the prior's temperature (off included) fitted and chosen on Helsinki
# select-region queries said by eight observer presets, the terse among them (nothing fitted on val, the
# reported split).
$T bundle build maps/data/helsinki.osm.pbf --model export/models/default --out runs/default_raw.tolb \
    --grid-stride-m 12.5 --quantize pq4
$T bundle calibrate runs/default_raw.tolb --data runs/data/helsinki --split select --select-split select \
    --out toloc_edge/data/default.tolb
$T bundle verify toloc_edge/data/default.tolb
