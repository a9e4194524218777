"""How the confidence's terse-text threshold (toloc_edge.search_path.TERSE_NAMED_CLASSES) was chosen: two-fold
cross-validation of the confidence fit on selection-region queries only, one evaluate report per observer.

    for p in full nearest-3 drop casual mix omit-one nearest-1 nearest-2; do
      toloc-edge evaluate --bundle toloc_edge/data/default.tolb --data runs/data/helsinki --split select \\
          --observer $p --out runs/cv/select_$p.json
    done
    python -m tools.terse_threshold_cv runs/cv/select_*.json --out docs/results/terse_threshold_cv_select.json

Each threshold T (0: no terse feature) adds max(0, T - classes named) to the seven features before it; the fit
(export.calibrate.fit_logistic) is made on every other query of each observer and its ECE measured on the rest,
then the halves swapped. The threshold with the lowest worst-observer ECE is the one to use.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from export.calibrate import fit_logistic
from toloc_edge import metrics

THRESHOLDS = (0, 4, 6, 8, 10, 12, 16)
# the features before the terse one: bias ... loglik_per_named_class (schema.NAMED_CONFIDENCE_FEATURES)
BASE_FEATURES = 7
NAMED_COLUMN = 5  # log1p(classes named)


def _features(base: np.ndarray, threshold: int) -> np.ndarray:
    if threshold == 0:
        return base
    return np.column_stack([base, np.maximum(0.0, threshold - np.expm1(base[:, NAMED_COLUMN]))])


def cross_validate(reports: dict[str, tuple[np.ndarray, np.ndarray]], threshold: int) -> dict[str, float]:
    """Held-out ECE per observer, averaged over the two folds."""
    eces: dict[str, list[float]] = {name: [] for name in reports}
    for fold in (0, 1):
        fit_x = np.concatenate([_features(x, threshold)[np.arange(len(x)) % 2 == fold] for x, _ in reports.values()])
        fit_y = np.concatenate([y[np.arange(len(y)) % 2 == fold] for _, y in reports.values()])
        weights = fit_logistic(fit_x, fit_y)
        for name, (x, y) in reports.items():
            held = np.arange(len(x)) % 2 != fold
            p = 1.0 / (1.0 + np.exp(-(_features(x, threshold)[held] @ weights)))
            eces[name].append(metrics.reliability(p, y[held])["ece"])
    return {name: round(float(np.mean(v)), 4) for name, v in eces.items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("reports", type=Path, nargs="+", help="evaluate --observer reports on the selection split")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    reports = {}
    for path in args.reports:
        report = json.loads(path.read_text(encoding="utf-8"))
        base = np.asarray(report["confidence_features"], dtype=np.float64)[:, :BASE_FEATURES]
        reports[report["observer"]] = (base, np.asarray(report["within_10m"], dtype=bool))
    rows = []
    for threshold in THRESHOLDS:
        per_observer = cross_validate(reports, threshold)
        rows.append(
            {
                "threshold": threshold,
                "worst_ece": max(per_observer.values()),
                "mean_ece": round(float(np.mean(list(per_observer.values()))), 4),
                "ece_by_observer": per_observer,
            }
        )
        print(f"T={threshold:2d}  worst {rows[-1]['worst_ece']:.4f}  mean {rows[-1]['mean_ece']:.4f}")
    best = min(rows, key=lambda r: (r["worst_ece"], r["mean_ece"]))
    out = {
        "split": sorted({json.loads(p.read_text(encoding="utf-8"))["split"] for p in args.reports}),
        "queries_per_observer": {name: len(y) for name, (_, y) in reports.items()},
        "rows": rows,
        "chosen": best["threshold"],
    }
    args.out.write_text(json.dumps(out, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    print(f"chosen: {best['threshold']}")


if __name__ == "__main__":
    main()
