"""Paired warm latency of this tree against a baseline commit, on one machine at one time, as JSON.

    python -m tools.bench_pair --baseline-tree /work/c611e70 --queries runs/speed/data/helsinki \
        --rounds 40 --out docs/results/bench_pair.json

A shared host's speed drifts by tens of percent within a minute, so one long run per tree in turn
compares different minutes. Here each tree runs in its own long-lived worker process (its default bundle, one
intra-op thread, warmed up), and the two answer the same small batches of queries in turn, ABBA within each round.
Per path (the paper's retrieval + TOA path, and the default `localize` path of each tree) it reports the pooled
p50 and p99 of per-query wall time (the `localize` call), and the median over rounds of this tree's p50 over the
baseline's p50 in the same round: the paired ratio, the figure that survives the drift.
"""

from __future__ import annotations

import argparse
import inspect
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

WARMUP_QUERIES = 50


def _read_texts(data: Path, split: str) -> list[str]:
    """The dataset's query texts of one split, the sentences joined as a user would type them."""
    lines = (data / f"queries_{split}.jsonl").read_text(encoding="utf-8").splitlines()
    return [" ".join(json.loads(line)["hints"]) for line in lines if line.strip()]


def _call_for(localizer: Any, path: str) -> Any:
    """A one-argument call of this tree's `localize` for a path, whichever API the tree has."""
    params = inspect.signature(localizer.localize).parameters
    if "method" in params:  # this tree: method="toa" is the paper's path, method="search" the default
        method = "toa" if path == "paper" else "search"
        return lambda text: localizer.localize(text, method=method)
    # c611e70 and earlier: TOA alone is the paper's path; re-ranking inside the top tiles was the default
    from toloc_edge.runtime import RERANK_TILES

    rerank = 0 if path == "paper" else RERANK_TILES
    return lambda text: localizer.localize(text, rerank_tiles=rerank)


def worker(data: Path, split: str) -> None:
    """Answer timing requests on stdin ({"path", "start", "n"} per line) with per-query milliseconds on stdout."""
    import toloc_edge
    from toloc_edge.runtime import Localizer

    texts = _read_texts(data, split)
    localizer = Localizer.open(Path(toloc_edge.__file__).parent / "data" / "default.tolb", threads=1)
    localizer.warm_up()  # sessions, per-tile geo terms, search index: what `bench` does before timing
    calls = {path: _call_for(localizer, path) for path in ("paper", "default")}
    for call in calls.values():
        for text in texts[:WARMUP_QUERIES]:
            call(text)
    print(json.dumps({"ready": True, "queries": len(texts)}), flush=True)
    for line in sys.stdin:
        request = json.loads(line)
        call = calls[request["path"]]
        times_ms = []
        for i in range(request["start"], request["start"] + request["n"]):
            text = texts[i % len(texts)]
            t0 = time.perf_counter()
            call(text)
            times_ms.append((time.perf_counter() - t0) * 1e3)
        print(json.dumps(times_ms), flush=True)


class _Worker:
    """One tree's worker process, spoken to line by line."""

    def __init__(self, tree: Path, data: Path, split: str) -> None:
        env = {**os.environ, "PYTHONPATH": str(tree), "OMP_NUM_THREADS": "1"}
        cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", str(data), "--split", split]
        self.proc = subprocess.Popen(cmd, cwd=tree, env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        self._read()  # the worker's "ready" line, once it is warmed up

    def _read(self) -> Any:
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()
        if not line:
            raise SystemExit(f"worker exited with status {self.proc.wait()}")
        return json.loads(line)

    def run(self, path: str, start: int, n: int) -> list[float]:
        assert self.proc.stdin is not None
        self.proc.stdin.write(json.dumps({"path": path, "start": start, "n": n}) + "\n")
        self.proc.stdin.flush()
        result: list[float] = self._read()
        return result

    def close(self) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.close()
        self.proc.wait()


def _pct(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return round(ordered[min(len(ordered) - 1, int(q * len(ordered)))], 4)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worker", type=Path, help=argparse.SUPPRESS)
    parser.add_argument("--baseline-tree", type=Path)
    parser.add_argument("--queries", type=Path, help="Dataset folder whose queries both trees answer.")
    parser.add_argument(
        "--baseline-queries", type=Path, help="The baseline answers this folder's queries instead (its own protocol's)."
    )
    parser.add_argument("--split", default="val")
    parser.add_argument("--rounds", type=int, default=40)
    parser.add_argument("--batch", type=int, default=25, help="Queries per turn; each round is ABBA, per path.")
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    if args.worker is not None:
        worker(args.worker, args.split)
        return
    if args.baseline_tree is None or args.queries is None or args.out is None:
        parser.error("--baseline-tree, --queries and --out are required")
    from toloc_edge.bench import machine_info

    here = Path(__file__).resolve().parents[1]
    data = args.queries.resolve()
    base_data = (args.baseline_queries or args.queries).resolve()
    load_start = os.getloadavg()
    workers = {
        "baseline": _Worker(args.baseline_tree.resolve(), base_data, args.split),
        "main": _Worker(here, data, args.split),
    }
    times: dict[str, dict[str, list[float]]] = {w: {"paper": [], "default": []} for w in workers}
    round_ratios: dict[str, list[float]] = {"paper": [], "default": []}
    start = 0
    for r in range(args.rounds):
        for path in ("paper", "default"):
            got: dict[str, list[float]] = {"baseline": [], "main": []}
            order = ("baseline", "main", "main", "baseline") if r % 2 == 0 else ("main", "baseline", "baseline", "main")
            for turn, name in enumerate(order):
                got[name] += workers[name].run(path, start + (turn // 2) * args.batch, args.batch)
            for name in workers:
                times[name][path] += got[name]
            round_ratios[path].append(statistics.median(got["main"]) / statistics.median(got["baseline"]))
        start += 2 * args.batch
        print(f"round {r + 1}/{args.rounds}", file=sys.stderr, flush=True)
    for w in workers.values():
        w.close()
    summary = {
        name: {path: {"p50_ms": _pct(t, 0.5), "p99_ms": _pct(t, 0.99), "queries": len(t)} for path, t in paths.items()}
        for name, paths in times.items()
    }
    report = {
        "command": f"python -m tools.bench_pair --baseline-tree {args.baseline_tree} --queries {args.queries} "
        + (f"--baseline-queries {args.baseline_queries} " if args.baseline_queries else "")
        + f"--rounds {args.rounds} --batch {args.batch} --out {args.out}",
        "baseline_tree": str(args.baseline_tree),
        "queries": {"main": str(args.queries), "baseline": str(args.baseline_queries or args.queries)},
        "machine": machine_info(),
        "load_average_1m_start_end": [round(load_start[0], 2), round(os.getloadavg()[0], 2)],
        "threads": 1,
        "paths": {"paper": "retrieval + TOA, no re-ranking", "default": "each tree's default `localize` path"},
        **summary,
        "main_over_baseline": {
            path: {
                "paired_p50_ratio_median": round(statistics.median(ratios), 3),
                "paired_p50_ratio_iqr": [_pct(ratios, 0.25), _pct(ratios, 0.75)],
                "pooled_p50_ratio": round(summary["main"][path]["p50_ms"] / summary["baseline"][path]["p50_ms"], 3),
                "pooled_p99_ratio": round(summary["main"][path]["p99_ms"] / summary["baseline"][path]["p99_ms"], 3),
            }
            for path, ratios in round_ratios.items()
        },
    }
    args.out.write_text(json.dumps(report, indent=1) + "\n", encoding="utf-8")
    print(json.dumps({k: report[k] for k in ("main_over_baseline", "baseline", "main")}, indent=1))


if __name__ == "__main__":
    main()
