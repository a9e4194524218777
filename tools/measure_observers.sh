#!/usr/bin/env bash
# Accuracy under every observer preset, through the runtime on bundles, beside each preset's oracle over the same
# search space and queries (`oracle --bundle --observer`): Helsinki val on the default bundle, Monaco on its own.
# Usage: bash tools/measure_observers.sh HELSINKI_BUNDLE MONACO_BUNDLE [QUERIES]   (JSON under docs/results/)
set -euo pipefail
cd "$(dirname "$0")/.."
T="${TOLOC_EDGE:-.venv/bin/toloc-edge}"
HEL="$1"; MON="$2"; N="${3:-1000}"
PRESETS="${PRESETS:-full nearest-3 drop casual mix omit-one}"
for city in helsinki monaco; do
  if [ "$city" = helsinki ]; then B="$HEL"; D=runs/data/helsinki; S=val; else B="$MON"; D=runs/data/monaco; S=test; fi
  for p in $PRESETS; do
    $T evaluate --bundle "$B" --data "$D" --split "$S" --observer "$p" --max-queries "$N" --json \
      --out "docs/results/observer_${city}_${p}_search.json" > /dev/null
    $T oracle "$D" --bundle "$B" --split "$S" --observer "$p" --limit "$N" --json \
      --out "docs/results/observer_${city}_${p}_oracle.json" > /dev/null
    $T evaluate --bundle "$B" --data "$D" --split "$S" --observer "$p" --max-queries "$N" --method toa --json \
      --out "docs/results/observer_${city}_${p}_toa.json" > /dev/null
    echo "[$(date -u +%H:%M:%S)] $city $p done" >&2
  done
done
