"""Wall time of `toloc-edge bundle build --workers 1` against `--workers 2` on one extract, or on several as one
region (`bundle build A B ... --out REGION/`), taking turns (1, 2, 2, 1, or --order), then one build without dask
(unless --no-one-process); each run with the CPU model, its CPU seconds and the `uptime` load before and after it;
what 2 workers would reach keeping every core busy; and whether every build is byte-identical to the one-process
one (a region: every shard and the index), or with --no-one-process to the last run.

Usage: python -m tools.dask_build_bench EXTRACT [EXTRACT ...] OUT.json [--workdir DIR] [--order 1,2]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from tools.cpu_steal import cpu_jiffies, steal_share

ORDER = (1, 2, 2, 1)


def _uptime() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()


def _sha256(out: Path) -> str:
    """The bundle's sha256, or a region folder's: of every file's name and sha256, in name order."""
    if out.is_file():
        return hashlib.sha256(out.read_bytes()).hexdigest()
    digest = hashlib.sha256()
    for path in sorted(out.iterdir()):
        digest.update(path.name.encode() + hashlib.sha256(path.read_bytes()).digest())
    return digest.hexdigest()


def _build(extracts: list[Path], out: Path, workers: int | None) -> dict[str, Any]:
    """One CLI build: its wall seconds, its CPU seconds (the CLI and every process it started and waited for: the
    dask workers), the cores that kept busy on average, the load around it, the output's sha256 and the build's own
    report; and the share of the machine's CPU time stolen by the hypervisor meanwhile (a shared host's steal makes
    the wall time longer without more CPU seconds)."""
    command = [sys.executable, "-m", "toloc_edge", "bundle", "build", *map(str, extracts), "--out", str(out)]
    if workers is not None:
        command += ["--workers", str(workers)]
    before, jiffies = _uptime(), cpu_jiffies()
    used0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True)
    wall_s = time.perf_counter() - t0
    used1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu_s = (used1.ru_utime - used0.ru_utime) + (used1.ru_stime - used0.ru_stime)
    if done.returncode != 0:
        raise SystemExit(f"build failed ({done.returncode}): {done.stderr.strip().splitlines()[-1:]}")
    return {
        "workers": workers,
        "wall_s": round(wall_s, 2),
        "cpu_s": round(cpu_s, 2),
        "cores_busy": round(cpu_s / wall_s, 3),
        "uptime_before": before,
        "uptime_after": _uptime(),
        "steal_share": steal_share(jiffies, cpu_jiffies()),
        "sha256": _sha256(out),
        "report": json.loads(done.stdout.strip().splitlines()[-1]),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("paths", type=Path, nargs="+", help="the extracts, then the JSON to write")
    parser.add_argument("--workdir", type=Path, default=Path("/tmp/dask_build_bench"))
    parser.add_argument("--order", default=",".join(map(str, ORDER)), help="worker counts in turn, e.g. 1,2")
    parser.add_argument("--no-one-process", action="store_true", help="skip the build without dask")
    args = parser.parse_args()
    if len(args.paths) < 2:
        parser.error("give at least one extract and the JSON to write")
    extracts, out = args.paths[:-1], args.paths[-1]
    order = [int(w) for w in args.order.split(",")]
    args.workdir.mkdir(parents=True, exist_ok=True)
    with open("/proc/cpuinfo", encoding="ascii") as fh:
        cpu = next(line.split(":", 1)[1].strip() for line in fh if line.startswith("model name"))
    name = "{}.tolb" if len(extracts) == 1 else "{}"
    runs = [_build(extracts, args.workdir / name.format(f"w{i}"), w) for i, w in enumerate(order)]
    if not args.no_one_process:
        runs.append(_build(extracts, args.workdir / name.format("one"), None))
    walls = {w: [r["wall_s"] for r in runs if r["workers"] == w] for w in (1, 2)}
    tree = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    options = "" if args.order == ",".join(map(str, ORDER)) else f" --order {args.order}"
    options += " --no-one-process" if args.no_one_process else ""
    report = {
        "extract": " ".join(e.name for e in extracts),
        "cpu": cpu,
        "cores": len(os.sched_getaffinity(0)),
        "command": f"python -m tools.dask_build_bench {' '.join(map(str, args.paths))}{options}",
        "tree": tree,
        "order": [*order, *([] if args.no_one_process else ["one process"])],
        "runs": runs,
        "wall_s_by_workers": walls,
        # None where --order leaves 1 or 2 workers out
        "two_over_one_workers": round(sum(walls[2]) / sum(walls[1]), 3) if walls[1] and walls[2] else None,
        # the ratio 2 workers would reach by keeping every core busy the whole time, from the CPU seconds 1 worker
        # needed: a floor below it asks 2 workers for less CPU work than 1, not better parallelism
        "two_over_one_if_every_core_busy": round(
            sum(r["cpu_s"] for r in runs if r["workers"] == 1) / sum(walls[1]) / len(os.sched_getaffinity(0)), 3
        )
        if walls[1]
        else None,
        "bundles_identical_to_one_process" if not args.no_one_process else "bundles_identical_to_each_other": all(
            r["sha256"] == runs[-1]["sha256"] for r in runs
        ),
    }
    out.write_text(json.dumps(report, indent=1, sort_keys=True) + "\n")


if __name__ == "__main__":
    main()
