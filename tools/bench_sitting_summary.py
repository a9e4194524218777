"""Medians and ratios of one interleaved bench sitting (tools/bench_sitting.sh), as JSON.

    python -m tools.bench_sitting_summary runs/lead2/sitting2 --baseline c611e70 --out docs/results/bench_sitting.json

Per round and file, the warm p50 and p99 (ms, one intra-op thread) of the paper's path (`runs`, method toa) and
of the default `localize` path (`search_runs` here; `rerank_runs` on a baseline whose default was re-ranking),
and the cold CLI answer; then the median over rounds and this tree over the baseline, on the baseline's queries
and on this tree's own.
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path
from typing import Any

PATHS = {"paper": ("runs",), "default": ("search_runs", "rerank_runs", "runs")}


def _path_ms(report: dict[str, Any], path: str) -> dict[str, float] | None:
    """(p50, p99) total ms at one thread of one path of a bench report."""
    for key in PATHS[path]:
        for run in report.get(key, []):
            if run["threads"] == 1:
                total = run["warm_ms"]["total"]
                return {"p50": total["p50"], "p99": total["p99"]}
    return None


def _summary(files: list[Path]) -> dict[str, Any]:
    reports = [json.loads(f.read_text()) for f in files]
    out: dict[str, Any] = {"files": [f.name for f in files]}
    for path in PATHS:
        rounds = [_path_ms(r, path) for r in reports]
        kept = [r for r in rounds if r is not None]
        out[path] = {
            "rounds": kept,
            "p50_median": round(statistics.median(r["p50"] for r in kept), 4),
            "p99_median": round(statistics.median(r["p99"] for r in kept), 4),
        }
    cold = [r["cold_cli_first_answer"] for r in reports if "median_s" in r.get("cold_cli_first_answer", {})]
    out["cold_cli_median_s"] = round(statistics.median(c["median_s"] for c in cold), 3)
    ratios = [c["over_imports"] for c in cold if "over_imports" in c]
    if ratios:
        out["cold_over_imports_median"] = round(statistics.median(ratios), 2)
        out["imports_numpy_onnxruntime_median_s"] = round(
            statistics.median(c["imports_numpy_onnxruntime_median_s"] for c in cold), 3
        )
    out["load_average_1m"] = [r["machine"].get("load_average_1m_at_start") for r in reports]
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path)
    parser.add_argument("--baseline", required=True, help="Name of the baseline commit, for the report.")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    groups = {
        name: sorted(args.folder.glob(f"{prefix}_[0-9]*.json"))
        for name, prefix in (("baseline", "baseline"), ("main_baseline_queries", "main_oldq"), ("main", "main"))
    }
    summary = {name: _summary(files) for name, files in groups.items()}
    base = summary["baseline"]
    ratios = {
        f"{name}_over_baseline": {
            path: round(summary[name][path]["p50_median"] / base[path]["p50_median"], 3) for path in PATHS
        }
        for name in ("main_baseline_queries", "main")
    }
    torch_path = args.folder / "main_vs_torch.json"
    vs_torch = json.loads(torch_path.read_text()).get("vs_torch") if torch_path.is_file() else None
    report = {
        "command": f"bash tools/bench_sitting.sh ...; python -m tools.bench_sitting_summary {args.folder} "
        f"--baseline {args.baseline} --out {args.out}",
        "baseline": args.baseline,
        "machine": json.loads(groups["main"][0].read_text())["machine"],
        "uptime": [(args.folder / f).read_text().strip() for f in ("uptime_start.txt", "uptime_end.txt")],
        **summary,
        "ratios_p50": ratios,
        "vs_torch": vs_torch and {k: v for k, v in vs_torch.items() if k not in ("runtime_runs", "torch_runs")},
    }
    args.out.write_text(json.dumps(report, indent=1) + "\n", encoding="utf-8")
    print(json.dumps({"ratios_p50": ratios, "cold": {k: summary[k].get("cold_over_imports_median") for k in summary}}))


if __name__ == "__main__":
    main()
