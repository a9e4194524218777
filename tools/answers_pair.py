"""Whether this tree answers a dataset's queries exactly as a baseline commit does, as JSON: the check behind "the
same answers" of a speed change (tools/bench_pair.py times the two trees; this compares what they say).

    python -m tools.answers_pair --baseline-tree /work/wt_s12base --queries runs/data/helsinki \
        --queries runs/dev/q_mix --limit 1000 --out docs/results/answers_pair.json

Each tree answers in its own process (its code, its default bundle, one thread) and prints every answer's
`to_dict()` as one sorted JSON line; two answers are the same when their lines are equal byte for byte (position,
confidence, places and their shares, what was read).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any


def _texts(data: Path, split: str, limit: int) -> list[str]:
    """The split's first `limit` query texts, the sentences joined as a user would type them."""
    lines = (data / f"queries_{split}.jsonl").read_text(encoding="utf-8").splitlines()
    return [" ".join(json.loads(line)["hints"]) for line in lines if line.strip()][:limit]


def worker(data: Path, split: str, limit: int) -> None:
    """Print each answer of this tree's default path as one sorted JSON line."""
    from toloc_edge.runtime import Localizer

    localizer = Localizer.open(None, threads=1)
    for text in _texts(data, split, limit):
        print(json.dumps(localizer.localize(text).to_dict(), sort_keys=True, default=str), flush=True)


def _answers(tree: Path, data: Path, split: str, limit: int) -> list[str]:
    """One tree's answer lines, from a process of its own."""
    env = {**os.environ, "PYTHONPATH": str(tree), "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", str(data.resolve()), "--split", split]
    cmd += ["--limit", str(limit)]
    done = subprocess.run(cmd, cwd=tree, env=env, capture_output=True, text=True, check=True)
    return done.stdout.splitlines()


def compare(baseline: Path, queries: list[Path], split: str, limit: int) -> dict[str, Any]:
    """Per dataset: how many answers, how many the same, and the first that differs."""
    here = Path(__file__).resolve().parents[1]
    report: dict[str, Any] = {}
    for data in queries:
        ours, theirs = _answers(here, data, split, limit), _answers(baseline, data, split, limit)
        differ = [i for i, (a, b) in enumerate(zip(ours, theirs, strict=True)) if a != b]
        report[str(data)] = {"answers": len(ours), "same": len(ours) - len(differ), "first_differing": differ[:5]}
    return report


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--worker", type=Path, help=argparse.SUPPRESS)
    parser.add_argument("--baseline-tree", type=Path)
    parser.add_argument("--queries", type=Path, action="append", help="Dataset folder (repeatable).")
    parser.add_argument("--split", default="val")
    parser.add_argument("--limit", type=int, default=1000)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    if args.worker is not None:
        worker(args.worker, args.split, args.limit)
        return
    from tools.report_io import print_and_save  # here: a worker runs this file beside a baseline tree's tools

    if args.baseline_tree is None or not args.queries:
        parser.error("give --baseline-tree and at least one --queries")
    report = {
        "baseline_tree": str(args.baseline_tree),
        "split": args.split,
        "limit": args.limit,
        "datasets": compare(args.baseline_tree, args.queries, args.split, args.limit),
        "command": " ".join(["python -m tools.answers_pair", *sys.argv[1:]]),
    }
    print_and_save(report, args.out)


if __name__ == "__main__":
    main()
