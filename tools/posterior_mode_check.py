"""How far the search's answer falls below the best point of its own posterior: each query's top mode (the answer,
toloc_edge.posterior) against the cell that holds the most posterior mass within CONFIDENCE_RADIUS_M, found by
brute force over every cell of that posterior, as JSON.

    python -m tools.posterior_mode_check --queries runs/dev/q_mix --limit 400 \
        --out docs/results/posterior_mode_check_mix.json

The modes are sought by bucket stencil sums, a greedy choice of buckets and a refinement among each chosen bucket's
3 x 3 buckets, so a point between two chosen buckets (or in a bucket a chosen one suppressed) can hold more mass
than any mode. This measures how often that happens on real queries. The posteriors are those the default
`localize` path builds on the shipped bundle (captured by wrapping the search's call of posterior_modes);
posteriors of more than --max-cells cells are skipped (the brute force is quadratic).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

import toloc_edge.likelihood_search as search
from toloc_edge.runtime import Localizer
from tools.report_io import print_and_save

# rows of the brute force's distance matrix at a time
_CHUNK = 512


def best_cell_mass(xy: np.ndarray, weight: np.ndarray, radius_m: float) -> tuple[float, int]:
    """(the most mass of `weight` within radius_m of any cell of `xy`, that cell's index)."""
    best, at = 0.0, 0
    for start in range(0, len(xy), _CHUNK):
        block = xy[start : start + _CHUNK]
        within = np.hypot(block[:, None, 0] - xy[None, :, 0], block[:, None, 1] - xy[None, :, 1]) <= radius_m
        masses = within.astype(np.float64) @ weight
        if masses.max() > best:
            best, at = float(masses.max()), start + int(np.argmax(masses))
    return best, at


def check(data: Path, split: str, limit: int, max_cells: int) -> dict[str, Any]:
    """The report: per posterior of at most max_cells cells, the answer's mass over the best cell's."""
    texts = [
        " ".join(json.loads(line)["hints"])
        for line in (data / f"queries_{split}.jsonl").read_text(encoding="utf-8").splitlines()
        if line.strip()
    ][:limit]
    captured: list[tuple[int, np.ndarray, np.ndarray, float, Any]] = []
    asked = [0]
    modes_of = search.posterior_modes

    def capturing(xy: np.ndarray, weight: np.ndarray, radius_m: float, max_modes: int, lattice_m: Any = None) -> Any:
        modes = modes_of(xy, weight, radius_m, max_modes, lattice_m)
        if len(xy) <= max_cells:
            captured.append((asked[0], xy.copy(), weight.copy(), radius_m, modes))
        return modes

    localizer = Localizer.open(None)
    search.posterior_modes = capturing
    try:
        for number, text in enumerate(texts):
            asked[0] = number
            localizer.localize(text)
    finally:
        search.posterior_modes = modes_of
    ratios, worst = [], None
    for number, xy, weight, radius_m, modes in captured:
        best, at = best_cell_mass(xy, weight, radius_m)
        ratio = float(modes.mass[0]) / best
        ratios.append(ratio)
        if worst is None or ratio < worst["ratio"]:
            gap = float(np.hypot(*(modes.xy[0] - xy[at])))
            worst = {"ratio": float(f"{ratio:.4g}"), "best_cell_xy": xy[at].tolist(), "answer_xy": modes.xy[0].tolist()}
            worst["query"] = number  # its line in the split's queries file, counted from 0
            worst["text"] = texts[number]
            worst["distance_m"] = round(gap, 1)
    share = np.array(ratios)
    return {
        "queries": len(texts),
        "posteriors_checked": len(share),
        "posteriors_over_max_cells": len(texts) - len(share),
        "answer_below_098_of_best": int((share < 0.98).sum()),
        "answer_below_090_of_best": int((share < 0.90).sum()),
        "answer_over_best_min": float(f"{share.min():.4g}") if len(share) else None,
        "worst": worst,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--queries", type=Path, required=True, help="Dataset folder whose queries are answered.")
    parser.add_argument("--split", default="val")
    parser.add_argument("--limit", type=int, default=400)
    parser.add_argument("--max-cells", type=int, default=6000)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    t0 = time.perf_counter()
    report = check(args.queries, args.split, args.limit, args.max_cells)
    report["command"] = (
        f"python -m tools.posterior_mode_check --queries {args.queries} --split {args.split} --limit {args.limit} "
        f"--max-cells {args.max_cells}" + (f" --out {args.out}" if args.out else "")
    )
    report["seconds"] = round(time.perf_counter() - t0, 1)
    print_and_save(report, args.out)


if __name__ == "__main__":
    main()
