"""Time and peak memory of `toloc-edge bundle build` on one extract, saved as JSON (docs/results/bundle_build_*.json).

    python -m tools.bundle_build_bench maps/data/monaco.osm.pbf --out docs/results/bundle_build_monaco.json

Runs the CLI under /usr/bin/time -v (wall clock, CPU share, maximum resident set) and records the machine's
load average before and after and the hypervisor's steal share meanwhile (tools.cpu_steal), since these 2-core
machines are shared.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import subprocess
import sys
import tempfile
from pathlib import Path

from tools.cpu_steal import cpu_jiffies, steal_share

_TIME_FIELDS = {
    "wall_clock": r"Elapsed \(wall clock\) time \(h:mm:ss or m:ss\): (\S+)",
    "user_s": r"User time \(seconds\): (\S+)",
    "system_s": r"System time \(seconds\): (\S+)",
    "cpu_percent": r"Percent of CPU this job got: (\d+)%",
    "max_rss_kb": r"Maximum resident set size \(kbytes\): (\d+)",
}


def _seconds(clock: str) -> float:
    parts = [float(p) for p in clock.split(":")]
    return sum(p * 60**i for i, p in enumerate(reversed(parts)))


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def run(osm: Path, extra: list[str]) -> dict:
    """One timed build into a temporary bundle; the builder's own report plus time -v and the machine."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "town.tolb"
        cli = [sys.executable, "-m", "toloc_edge", "bundle", "build", str(osm), "--out", str(out), *extra]
        load_before, jiffies = os.getloadavg(), cpu_jiffies()
        done = subprocess.run(["/usr/bin/time", "-v", *cli], capture_output=True, text=True, check=False)
        load_after, steal = os.getloadavg(), steal_share(jiffies, cpu_jiffies())
    if done.returncode != 0:
        raise SystemExit(f"bundle build failed ({done.returncode}): {done.stderr.strip().splitlines()[-1]}")
    timing = {k: re.search(p, done.stderr).group(1) for k, p in _TIME_FIELDS.items()}  # type: ignore[union-attr]
    report = json.loads(done.stdout)
    wall_s = _seconds(timing["wall_clock"])
    peak_mib = int(timing["max_rss_kb"]) / 1024
    mapped = report["mapped_km2"]
    return {
        "command": " ".join(["toloc-edge", "bundle", "build", str(osm), "--out", "town.tolb", *extra]),
        "wall_s": round(wall_s, 1),
        "user_s": float(timing["user_s"]),
        "system_s": float(timing["system_s"]),
        "cpu_percent": int(timing["cpu_percent"]),
        "peak_rss_mib": round(peak_mib, 1),
        "per_mapped_km2": {
            "wall_s": round(wall_s / mapped, 1),
            "cpu_s": round((float(timing["user_s"]) + float(timing["system_s"])) / mapped, 1),
            "bundle_mib": round(report["bundle_bytes"] / 2**20 / mapped, 2),
        },
        "estimate_line": next(line for line in done.stderr.splitlines() if line.startswith("estimate:")),
        "report": report,
        "machine": {
            "cpu": _cpu_model(),
            "cores": os.cpu_count(),
            "load_average_before": [round(x, 2) for x in load_before],
            "load_average_after": [round(x, 2) for x in load_after],
            "steal_share": steal,
        },
    }


def main() -> None:
    """Parse arguments, run, save."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("osm", type=Path)
    parser.add_argument("--out", type=Path, required=True)
    args, extra = parser.parse_known_args()
    result = run(args.osm, extra)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2, sort_keys=True) + "\n")
    print(json.dumps({k: result[k] for k in ("wall_s", "peak_rss_mib", "per_mapped_km2")}, sort_keys=True))


if __name__ == "__main__":
    main()
