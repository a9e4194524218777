"""CPU seconds of the one-process `toloc-edge bundle build` of one extract, this tree against a baseline tree (a
`git worktree` of an older commit), taking turns (baseline, this, this, baseline, after one uncounted build of a
small extract with each, which compiles its numba kernels), with the load before each run and whether every run
wrote the same bundle: the paired ratio that a build-cost change is judged by.

Usage: python -m tools.build_pair --baseline-tree DIR EXTRACT OUT.json [--rounds 1]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parents[1]
WARMUP_EXTRACT = HERE / "tests" / "data" / "helsinki_crop.osm.pbf"


def _build(tree: Path, extract: Path, out: Path) -> dict[str, Any]:
    """One build with `tree`'s code: wall and CPU seconds (user + system of the CLI), load, the bundle's sha256."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    command = [sys.executable, "-m", "toloc_edge", "bundle", "build", str(extract.resolve()), "--out", str(out)]
    load = os.getloadavg()
    used0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True, cwd=tree, env=env)
    wall_s = time.perf_counter() - t0
    used1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise SystemExit(f"build with {tree} failed ({done.returncode}): {done.stderr.strip().splitlines()[-1:]}")
    report = json.loads(done.stdout.strip().splitlines()[-1])
    return {
        "wall_s": round(wall_s, 2),
        "cpu_s": round(used1.ru_utime - used0.ru_utime + used1.ru_stime - used0.ru_stime, 2),
        "load_average_1m_before": round(load[0], 2),
        "mapped_km2": report["mapped_km2"],
        "sha256": hashlib.sha256(out.read_bytes()).hexdigest(),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline-tree", type=Path, required=True)
    parser.add_argument("extract", type=Path)
    parser.add_argument("out", type=Path)
    parser.add_argument("--rounds", type=int, default=1, help="rounds of four turns (baseline, this, this, baseline)")
    args = parser.parse_args()
    trees = {"baseline": args.baseline_tree.resolve(), "this": HERE}
    order = ["baseline", "this", "this", "baseline"] * max(1, args.rounds)
    runs: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as work:
        for name, tree in trees.items():  # compiles and caches each tree's numba kernels, not counted
            _build(tree, WARMUP_EXTRACT, Path(work) / f"warmup_{name}.tolb")
        for turn, name in enumerate(order):
            run = _build(trees[name], args.extract, Path(work) / f"{turn}.tolb")
            runs.append({"tree": name, **run})
            line = f"{name}: {run['cpu_s']} CPU-s, {run['wall_s']} s wall, load {run['load_average_1m_before']}"
            print(line, file=sys.stderr, flush=True)
    cpu = {name: [r["cpu_s"] for r in runs if r["tree"] == name] for name in trees}
    km2 = runs[0]["mapped_km2"]
    with open("/proc/cpuinfo", encoding="ascii") as fh:
        model = next(line.split(":", 1)[1].strip() for line in fh if line.startswith("model name"))

    def commit(tree: Path) -> str:
        return subprocess.run(
            ["git", "-C", str(tree), "rev-parse", "--short", "HEAD"], capture_output=True, text=True
        ).stdout.strip()

    report = {
        "command": f"python -m tools.build_pair --baseline-tree {args.baseline_tree} {args.extract} {args.out}"
        + (f" --rounds {args.rounds}" if args.rounds != 1 else ""),
        "cpu": model,
        "cores": len(os.sched_getaffinity(0)),
        "baseline_commit": commit(trees["baseline"]),
        "this_commit": commit(HERE) + " (with the working tree's changes, if any)",
        "runs": runs,
        "cpu_s_per_mapped_km2": {name: round(sum(v) / len(v) / km2, 2) for name, v in cpu.items()},
        "this_over_baseline_cpu": round(sum(cpu["this"]) / sum(cpu["baseline"]), 3),
        "bundles_identical": len({r["sha256"] for r in runs}) == 1,
    }
    args.out.write_text(json.dumps(report, indent=1, sort_keys=True) + "\n")
    print(json.dumps({k: report[k] for k in ("cpu_s_per_mapped_km2", "this_over_baseline_cpu", "bundles_identical")}))


if __name__ == "__main__":
    main()
