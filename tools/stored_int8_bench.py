"""d_O stored int8 at 1M synthetic tiles: the scan over a widened float32 copy against the scan of the stored rows.

Peak and held bytes traced (tracemalloc) while each Int8Scan is built, top-10 agreement on 200 queries, and the
query time of both on 40 single queries taking turns. Usage: python -m tools.stored_int8_bench OUT.json
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
import tracemalloc
from typing import Any

import numpy as np

from export.bundle_payload import descriptors_int8
from toloc_edge.retrieval import Int8Scan, UnitRows, widen_descriptors

TILES = 1_000_000
DIM = 128
K = 10
QUERIES = 200
ROUNDS = 40
THREADS = 2
KINDS = ("widened", "as_stored")


def _unit_rows(rng: np.random.Generator, rows: int) -> np.ndarray:
    mat = rng.standard_normal((rows, DIM), dtype=np.float32)
    mat /= np.linalg.norm(mat, axis=1, keepdims=True)
    return mat


def _built(kind: str, stored: np.ndarray) -> tuple[Int8Scan, dict[str, int]]:
    """The scan of one kind, and the bytes traced while it was built (held at the end, and at the peak)."""
    tracemalloc.start()
    scan = Int8Scan(widen_descriptors(stored) if kind == "widened" else UnitRows(stored), THREADS)
    held, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return scan, {"traced_held_bytes": held, "traced_peak_bytes": peak}


def _uptime() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()


def measure() -> dict[str, Any]:
    """Both scans on the same stored rows and queries."""
    rng = np.random.default_rng(0)
    stored = descriptors_int8(_unit_rows(rng, TILES))
    queries = _unit_rows(rng, QUERIES)
    with open("/proc/cpuinfo", encoding="ascii") as fh:
        cpu = next(line.split(":", 1)[1].strip() for line in fh if line.startswith("model name"))
    report: dict[str, Any] = {"uptime_before": _uptime(), "cpu": cpu}
    scans = {}
    for kind in KINDS:
        scans[kind], report[kind] = _built(kind, stored)
    tops = {kind: scan.top_k(queries, K) for kind, scan in scans.items()}
    times: dict[str, list[float]] = {kind: [] for kind in KINDS}
    for scan in scans.values():
        scan.top_k(queries[:1], K)
    for r in range(ROUNDS):
        for kind in KINDS if r % 2 == 0 else KINDS[::-1]:
            t0 = time.perf_counter()
            scans[kind].top_k(queries[r : r + 1], K)
            times[kind].append((time.perf_counter() - t0) * 1e3)
    for kind in KINDS:
        report[kind]["query_ms_p50"] = round(float(np.percentile(times[kind], 50)), 2)
        report[kind]["query_ms_p95"] = round(float(np.percentile(times[kind], 95)), 2)
    tree = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    return {
        **report,
        "uptime_after": _uptime(),
        "Z": TILES,
        "D": DIM,
        "k": K,
        "threads": THREADS,
        "data": "synthetic random unit rows stored as descriptors_int8 (as bundles store d_O)",
        "top10_identical": float(np.mean(np.all(tops["widened"][0] == tops["as_stored"][0], axis=1))),
        "top10_scores_identical": bool(np.array_equal(tops["widened"][1], tops["as_stored"][1])),
        "command": "python -m tools.stored_int8_bench OUT.json",
        "tree": tree,
    }


if __name__ == "__main__":
    with open(sys.argv[1], "w", encoding="utf-8") as out:
        json.dump(measure(), out, indent=1, sort_keys=True)
