"""`toloc-edge bench`: bundle load time, first-query and warm per-stage latency, queries/s and peak memory.

Numbers are measured, printed and saved; nothing here asserts on time. Each thread setting gets a fresh
Localizer (its own sessions). The cold first answer is timed as a fresh `toloc-edge localize` process.
"""

from __future__ import annotations

import os
import platform
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import onnxruntime

from toloc_edge.bundle.reader import open_bundle
from toloc_edge.runtime import STAGES, Localizer
from toloc_edge.sessions import available_cores

# The learned half of a query, whether it ran as three sessions or as the joined one: what `--vs-torch` compares.
LEARNED_STAGES = ("text_graph", "retrieval", "toa", "joined_graph")
LEARNED = "learned"

WARMUP_QUERIES = 30
COLD_RUNS = 5


def machine_info() -> dict[str, Any]:
    """CPU model, cores and library versions, reported beside every number."""
    cpu = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "cpu": cpu,
        "cores_available": available_cores(),
        "load_average_1m_at_start": round(os.getloadavg()[0], 2),
        "python": platform.python_version(),
        "onnxruntime": onnxruntime.__version__,
        "numpy": np.__version__,
        "tokenizers": _version_of("tokenizers"),
    }


def _version_of(package: str) -> str | None:
    """An installed package's version, None when it is not installed."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(package)
    except PackageNotFoundError:
        return None


def synthetic_texts(templates: dict[str, Any], count: int, seed: int = 0) -> list[str]:
    """Deterministic random queries in the template wording: 0-3 classes per hint, some hints None."""
    rng = np.random.default_rng(seed)
    classes = list(templates["classes"])
    texts = []
    for _ in range(count):
        parts = []
        for direction in templates["directions"]:
            picked = [classes[i] for i in rng.choice(len(classes), size=int(rng.integers(0, 4)), replace=False)]
            semantic = " and ".join(picked) if picked else templates["none_word"]
            if direction == templates["directions"][0]:
                parts.append(templates["top_template"].format(semantic=semantic))
            else:
                parts.append(templates["direction_template"].format(direction=direction, semantic=semantic))
        texts.append(" ".join(parts))
    return texts


def percentiles_ms(values: list[float]) -> dict[str, float]:
    """p50 / p95 / p99 / mean of a list of milliseconds."""
    arr = np.asarray(values, dtype=np.float64)
    return {
        "p50": round(float(np.percentile(arr, 50)), 4),
        "p95": round(float(np.percentile(arr, 95)), 4),
        "p99": round(float(np.percentile(arr, 99)), 4),
        "mean": round(float(arr.mean()), 4),
    }


def with_learned(timings_ms: dict[str, float]) -> dict[str, float]:
    """One query's stage laps (Answer.timings_ms) with LEARNED added: the learned stages' sum, however they ran."""
    return {**timings_ms, LEARNED: sum(timings_ms[stage] for stage in LEARNED_STAGES)}


def bench_threads(bundle: Path, texts: list[str], threads: int, method: str = "toa") -> dict[str, Any]:
    """Load, first query and warm latency per stage at one intra-op thread count, for one localize method."""
    t0 = time.perf_counter()
    localizer = Localizer.open(bundle, threads=threads)
    load_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    localizer.localize(texts[0], method=method)
    first_ms = (time.perf_counter() - t0) * 1e3
    localizer.warm_up()
    for text in texts[:WARMUP_QUERIES]:
        localizer.localize(text, method=method)
    stage_ms: dict[str, list[float]] = {s: [] for s in (*STAGES, LEARNED)}
    t0 = time.perf_counter()
    for text in texts:
        for stage, ms in with_learned(localizer.localize(text, method=method).timings_ms).items():
            stage_ms[stage].append(ms)
    wall_s = time.perf_counter() - t0
    return {
        "threads": threads,
        "method": method,
        "bundle_load_s": round(load_s, 4),
        "first_query_ms_incl_session_creation": round(first_ms, 3),
        "warm_ms": {stage: percentiles_ms(v) for stage, v in stage_ms.items()},
        "queries_per_s": round(len(texts) / wall_s, 1),
        "queries_timed": len(texts),
        "load_average_1m_after": round(os.getloadavg()[0], 2),
    }


def _wall_s(cmd: list[str]) -> tuple[float, str | None]:
    """Wall seconds of one fresh process running `cmd`, and the last stderr line if it failed.

    The child keeps bytecode caches as an installed package does (pip compiles them; an editable install writes
    them on first use): PYTHONDONTWRITEBYTECODE is dropped, else a checkout would be compiled on every run while
    numpy and onnxruntime load compiled.
    """
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    t0 = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, check=False, env=env)
    wall = time.perf_counter() - t0
    return wall, (done.stderr.strip().splitlines() or [""])[-1] if done.returncode != 0 else None


def cold_cli_seconds(bundle: Path, text: str) -> dict[str, Any]:
    """A fresh `toloc-edge localize --json` process (interpreter start to answer) beside a fresh process that
    only imports numpy and onnxruntime, the floor any answer pays: one unmeasured run of each, then COLD_RUNS of
    each, alternated, medians and their ratio."""
    cli = [sys.executable, "-c", "from toloc_edge.cli import main; main()", "localize", text]
    cli += ["--bundle", str(bundle), "--json"]
    floor = [sys.executable, "-c", "import numpy, onnxruntime"]
    walls: dict[str, list[float]] = {"cli": [], "floor": []}
    for cmd in (floor, cli):  # one unmeasured run each: bytecode caches written, files in the page cache
        _, error = _wall_s(cmd)
        if error is not None:
            return {"error": error}
    for _ in range(COLD_RUNS):
        for key, cmd in (("floor", floor), ("cli", cli)):
            wall, error = _wall_s(cmd)
            if error is not None:
                return {"error": error}
            walls[key].append(wall)
    cli_s, floor_s = statistics.median(walls["cli"]), statistics.median(walls["floor"])
    return {
        "median_s": round(cli_s, 3),
        "runs_s": [round(w, 3) for w in walls["cli"]],
        "imports_numpy_onnxruntime_median_s": round(floor_s, 3),
        "over_imports": round(cli_s / floor_s, 2),
    }


def synthetic_queries(bundle: Path, count: int) -> tuple[list[str], str]:
    """`count` synthetic queries in the bundle's own template wording, and a line saying so."""
    with open_bundle(bundle) as opened:
        templates = opened.manifest["templates"]
    return synthetic_texts(templates, count), "synthetic template sentences (seed 0)"


def bench_report(bundle: Path, texts: list[str], source: str, threads: list[int]) -> dict[str, Any]:
    """The runtime benchmark as one JSON-ready dict (the CLI adds the build side's --scaling and --vs-torch)."""
    report: dict[str, Any] = {
        "bundle": str(bundle),
        "bundle_bytes": bundle.stat().st_size,
        "queries_source": source,
        "machine": machine_info(),
        "runs": [bench_threads(bundle, texts, t) for t in threads],
        "search_runs": [bench_threads(bundle, texts, t, "search") for t in threads]
        if Localizer.open(bundle).can_search
        else [],
        "cold_cli_first_answer": cold_cli_seconds(bundle, texts[0]),
        "peak_rss_mib": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
    }
    return report


def format_report(report: dict[str, Any]) -> str:
    """Human-readable summary of a bench report."""
    m = report["machine"]
    lines = [f"{m['cpu']} ({m['cores_available']} cores), onnxruntime {m['onnxruntime']}, numpy {m['numpy']}"]
    for run in report["runs"] + report.get("search_runs", []):
        lines.append(
            f"threads {run['threads']}, method {run.get('method', 'toa')}: "
            f"load {run['bundle_load_s'] * 1e3:.1f} ms, first query "
            f"{run['first_query_ms_incl_session_creation']:.1f} ms, {run['queries_per_s']} q/s"
        )
        for stage, p in run["warm_ms"].items():
            lines.append(f"  {stage:>10s}  p50 {p['p50']:8.3f}  p95 {p['p95']:8.3f}  p99 {p['p99']:8.3f} ms")
    lines.append(f"cold CLI first answer: {report['cold_cli_first_answer']}")
    lines.append(f"peak RSS: {report['peak_rss_mib']} MiB")
    return "\n".join(lines)
