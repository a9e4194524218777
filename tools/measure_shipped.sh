#!/usr/bin/env bash
# Every accuracy figure of the shipped model and default bundle that README and docs/RESULTS.md show, re-measured
# into docs/results/ (then `toloc-edge report --results docs/results --out docs/RESULTS.md`). Needs the datasets
# runs/data/{helsinki,helsinki_n3,monaco} (README, "Training a model") and the torch checkpoint the shipped
# package was made from (or the package folder itself, export/models/default: its float16-rounded weights).
# 8 minutes on 2 cores here. Runtime timings are tools/bench_pair.py's and `toloc-edge bench`'s job.
#
#   bash tools/measure_shipped.sh runs/train_cont3/best.pt runs/final
#
# LAYOUT: the `bundle build` options of Monaco's bundle, as the default bundle's recipe builds Helsinki's.
set -euo pipefail
LAYOUT=${LAYOUT:---grid-stride-m 12.5 --quantize pq4}
CHECKPOINT=$1 WORK=$2
cd "$(dirname "$0")/.."
T="${TOLOC_EDGE:-.venv/bin/toloc-edge}"
R=docs/results
mkdir -p "$WORK"
stage() { echo "[$(date -u +%H:%M:%S)] $*" >&2; }

stage "torch evaluation on the val trajectory tiles (full listing and nearest-3)"
$T evaluate "$CHECKPOINT" --data runs/data/helsinki --split val --out $R/eval_torch_shipped_helsinki_val.json
$T evaluate "$CHECKPOINT" --data runs/data/helsinki_n3 --split val \
    --out $R/eval_torch_shipped_helsinki_val_nearest3.json

stage "the default bundle through the runtime: search (default), hints, TOA"
for method in search hints toa; do
  $T evaluate --bundle toloc_edge/data/default.tolb --data runs/data/helsinki --split val --method $method \
      --out $R/eval_default_helsinki_val_$method.json
done

stage "the learned path over the val trajectory tiles and Monaco's trajectory tiles (torch export)"
$T export --data runs/data/helsinki --split val --out "$WORK/valtiles.tolb"
$T evaluate --bundle "$WORK/valtiles.tolb" --data runs/data/helsinki --split val --method toa \
    --out $R/eval_valtiles_helsinki_val_toa.json
$T export --data runs/data/monaco --split test --out "$WORK/monaco_traj.tolb"
$T evaluate --bundle "$WORK/monaco_traj.tolb" --data runs/data/monaco --split test --method toa --max-queries 4000 \
    --out $R/eval_monacotiles_test_toa.json

stage "Monaco, never trained on: the torch-free bundle with the shipped calibration"
# shellcheck disable=SC2086
$T bundle build maps/data/monaco.osm.pbf --model export/models/default $LAYOUT --out "$WORK/monaco_raw.tolb"
$T bundle calibrate "$WORK/monaco_raw.tolb" --weights-from toloc_edge/data/default.tolb --out "$WORK/monaco.tolb"
for method in search hints toa; do
  $T evaluate --bundle "$WORK/monaco.tolb" --data runs/data/monaco --split test --method $method --max-queries 4000 \
      --out $R/eval_monaco_test_$method.json
done
stage "done"
