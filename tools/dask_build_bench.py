"""Wall time of `toloc-edge bundle build --workers 1` against `--workers 2` on one extract, taking turns (1, 2, 2, 1),
then one build without dask; each run with the CPU model and the `uptime` load before and after it, and whether
every bundle is byte-identical to the one-process one.

Usage: python -m tools.dask_build_bench EXTRACT OUT.json [--workdir DIR]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ORDER = (1, 2, 2, 1)


def _uptime() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()


def _build(extract: Path, out: Path, workers: int | None) -> dict[str, Any]:
    """One CLI build: its wall seconds, the load around it, the bundle's sha256 and the build's own report."""
    command = [sys.executable, "-m", "toloc_edge", "bundle", "build", str(extract), "--out", str(out)]
    if workers is not None:
        command += ["--workers", str(workers)]
    before = _uptime()
    t0 = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True)
    wall_s = time.perf_counter() - t0
    if done.returncode != 0:
        raise SystemExit(f"build failed ({done.returncode}): {done.stderr.strip().splitlines()[-1:]}")
    return {
        "workers": workers,
        "wall_s": round(wall_s, 2),
        "uptime_before": before,
        "uptime_after": _uptime(),
        "sha256": hashlib.sha256(out.read_bytes()).hexdigest(),
        "report": json.loads(done.stdout.strip().splitlines()[-1]),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("extract", type=Path)
    parser.add_argument("out", type=Path)
    parser.add_argument("--workdir", type=Path, default=Path("/tmp/dask_build_bench"))
    args = parser.parse_args()
    args.workdir.mkdir(parents=True, exist_ok=True)
    with open("/proc/cpuinfo", encoding="ascii") as fh:
        cpu = next(line.split(":", 1)[1].strip() for line in fh if line.startswith("model name"))
    runs = [_build(args.extract, args.workdir / f"w{i}.tolb", w) for i, w in enumerate(ORDER)]
    runs.append(_build(args.extract, args.workdir / "one.tolb", None))
    walls = {w: [r["wall_s"] for r in runs if r["workers"] == w] for w in (1, 2)}
    tree = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    report = {
        "extract": args.extract.name,
        "cpu": cpu,
        "cores": len(os.sched_getaffinity(0)),
        "command": f"python -m tools.dask_build_bench {args.extract} {args.out}",
        "tree": tree,
        "order": [*ORDER, "one process"],
        "runs": runs,
        "wall_s_by_workers": walls,
        "two_over_one_workers": round(sum(walls[2]) / sum(walls[1]), 3),
        "bundles_identical_to_one_process": all(r["sha256"] == runs[-1]["sha256"] for r in runs),
    }
    args.out.write_text(json.dumps(report, indent=1, sort_keys=True) + "\n")


if __name__ == "__main__":
    main()
