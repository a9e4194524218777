"""The figures of several `toloc-edge evaluate --bundle ... --observer PRESET --out F.json` reports in one small JSON
(their per-query arrays left out), for docs/results/ and the RESULTS table of every query of a split.

    python -m tools.summarize_observers runs/obs/helsinki_*.json --out docs/results/observers_all_helsinki.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

KEPT_METRICS = ("SR@5m", "SR@10m", "SR@25m")


def summary(report: dict[str, Any]) -> dict[str, Any]:
    """One evaluate report's observer, query count, SR and confidence calibration."""
    calibration = report.get("calibration_10m") or {}
    return {
        "observer": report.get("observer") or "dataset",
        "queries": report["queries"],
        **{key: round(float(report["metrics"][key]), 2) for key in KEPT_METRICS},
        "ece_10m": calibration.get("ece"),
        "ece_if_calibrated": calibration.get("ece_if_calibrated"),
        "bundle": report["bundle"],
        "data": report["data"],
        "split": report["split"],
        "method": report["method"],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("reports", type=Path, nargs="+")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--note", default="", help="how the reports were made (command, machine, load)")
    args = parser.parse_args()
    rows = [summary(json.loads(path.read_text(encoding="utf-8"))) for path in args.reports]
    args.out.write_text(json.dumps({"note": args.note, "rows": rows}, indent=1, sort_keys=True) + "\n")
    print(json.dumps(rows))


if __name__ == "__main__":
    main()
