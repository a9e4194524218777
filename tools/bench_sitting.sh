#!/usr/bin/env bash
# One interleaved sitting of `toloc-edge bench` on this machine: a baseline commit (a git worktree, its own default
# bundle, its own protocol's queries) against this tree (the same queries, then its own full-listing queries),
# ROUNDS rounds at one intra-op thread (the runtime's default), then one run beside torch eager. Summarise with
# `python -m tools.bench_sitting_summary OUT_DIR --out docs/results/bench_sitting.json`.
#
#   bash tools/bench_sitting.sh /work/c611e70 /work/main/runs/speed/data/helsinki runs/data/helsinki \
#       runs/train_cont2/best.pt runs/lead2/sitting2
set -euo pipefail
BASE_TREE=$1 BASE_QUERIES=$2 QUERIES=$3 CHECKPOINT=$4 OUT=$5
ROUNDS=${ROUNDS:-3}
# BUNDLE: this tree's bundle to time [its default bundle]
MINE=()
if [[ -n "${BUNDLE:-}" ]]; then MINE=(--bundle "$(cd "$(dirname "$BUNDLE")" && pwd)/$(basename "$BUNDLE")"); fi
HERE=$(cd "$(dirname "$0")/.." && pwd)
PY=${PYTHON:-$HERE/.venv/bin/python}
mkdir -p "$OUT"
OUT=$(cd "$OUT" && pwd)
uptime > "$OUT/uptime_start.txt"
for round in $(seq 1 "$ROUNDS"); do
  (cd "$BASE_TREE" && PYTHONPATH="$BASE_TREE" "$PY" -m toloc_edge bench --data "$BASE_QUERIES" --queries 300 \
    --threads 1 --json --out "$OUT/baseline_$round.json" > /dev/null 2>> "$OUT/err.log")
  (cd "$HERE" && "$PY" -m toloc_edge bench "${MINE[@]}" --data "$BASE_QUERIES" --queries 300 --threads 1 --json \
    --out "$OUT/main_oldq_$round.json" > /dev/null 2>> "$OUT/err.log")
  (cd "$HERE" && "$PY" -m toloc_edge bench "${MINE[@]}" --data "$QUERIES" --queries 300 --threads 1 --json \
    --out "$OUT/main_$round.json" > /dev/null 2>> "$OUT/err.log")
done
(cd "$HERE" && "$PY" -m toloc_edge bench "${MINE[@]}" --data "$QUERIES" --queries 300 --threads 1 --threads 2 \
  --vs-torch "$CHECKPOINT" --json --out "$OUT/main_vs_torch.json" > /dev/null 2>> "$OUT/err.log")
uptime > "$OUT/uptime_end.txt"
