"""Fit the search's broad observer styles on a selection split: a coordinate search over their parameters, judged by
the default path's SR@10 averaged over the calibration observers, saved as JSON.

    python -m tools.fit_search_styles --data runs/data/helsinki --split select --queries 400 \
        --out docs/results/search_styles_fit_select.json

The search is never told who wrote a description, so its styles (toloc_edge.observer.default_search_styles) should
serve every kind of speaker at once: each trial sets them on the shipped bundle (the same search space, the learned
prior where places tie), answers the split's positions as each of export.calibrate.CALIBRATION_OBSERVERS says them
(the same queries for every trial), and scores the mean over observers of SR@10. One sweep tries every single
move (each probability of each style up or down by STEP, each decay by DECAY_STEP) from the written-down styles,
two trials at a time (one process a core); then the improving moves, best first, are combined while the mean
keeps rising. Only the selection split is read: the figures reported on Helsinki val and Monaco are not.

    python -m tools.fit_search_styles --added-styles docs/results/search_styles_terse_candidates.json \
        --out docs/results/search_styles_terse_select.json

tries instead each style of the file (a JSON list of {"weight": ..., "name": ..., ObserverParams' fields}) added to
the written-down ones, one at a time, with no search.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

from export.calibrate import CALIBRATION_OBSERVERS
from export.evaluate_bundle import read_queries, split_tile_mask
from toloc_edge import metrics
from toloc_edge.observer import ObserverParams, Style, default_search_styles
from toloc_edge.runtime import Localizer

# the parameters moved, and by how much
PROBABILITIES = ("keep_first", "keep_floor", "spurious", "neighbour_share", "say_none", "shuffle", "related_ground")
STEP = 0.1
DECAY_STEP = 0.05
# a move counts as improving when it raises the mean SR@10 by at least this many points
MIN_GAIN = 0.15

_QUERIES: dict[str, tuple[list[list[str]], np.ndarray]] = {}
_ARGS: dict[str, Any] = {}


def _init(data: str, split: str, queries: int, bundle: str) -> None:
    """A worker's queries (every observer's, the same in every worker) and bundle."""
    _ARGS.update(data=Path(data), split=split, bundle=Path(bundle))
    for observer in CALIBRATION_OBSERVERS:
        _QUERIES[observer] = read_queries(Path(data), split, observer, queries)


def _styles_of(spec: list[dict[str, Any]]) -> list[Style]:
    return [Style(float(s["weight"]), ObserverParams(**{k: v for k, v in s.items() if k != "weight"})) for s in spec]


def _spec_of(styles: list[Style]) -> list[dict[str, Any]]:
    return [{"weight": s.weight, **dataclasses.asdict(s.params)} for s in styles]


def trial(spec: list[dict[str, Any]]) -> dict[str, float]:
    """SR@10 per observer and their mean, the search assuming the styles `spec`."""
    localizer = Localizer.open(_ARGS["bundle"], threads=1)
    localizer.search_path.styles = _styles_of(spec)
    localizer.restrict_database(split_tile_mask(_ARGS["data"], _ARGS["split"], localizer.centres_xy_m))
    row = {}
    for observer, (hints, positions) in _QUERIES.items():
        xy = np.concatenate(
            [localizer.predict_batch(hints[i : i + 64], 1, "search")[2] for i in range(0, len(hints), 64)]
        )
        row[observer] = round(float((metrics.localization_errors_m(xy, positions) <= 10.0).mean() * 100), 3)
    row["mean"] = round(float(np.mean([row[o] for o in _QUERIES])), 3)
    return row


def moves(spec: list[dict[str, Any]]) -> list[tuple[str, list[dict[str, Any]]]]:
    """Every single move from `spec`: (its name, the moved spec)."""
    out = []
    for i, style in enumerate(spec):
        for key in (*PROBABILITIES, "keep_decay"):
            step = DECAY_STEP if key == "keep_decay" else STEP
            for sign in (-1, 1):
                value = round(min(1.0, max(0.0, style[key] + sign * step)), 4)
                if value == style[key]:
                    continue
                moved = [dict(s) for s in spec]
                moved[i][key] = value
                out.append((f"{style['name']}.{key} {style[key]} -> {value}", moved))
    return out


def combine(spec: list[dict[str, Any]], named_moves: list[tuple[str, list[dict[str, Any]]]]) -> list[dict[str, Any]]:
    """`spec` with every move of `named_moves` applied (each changes one parameter of one style)."""
    out = [dict(s) for s in spec]
    for _, moved in named_moves:
        for i, style in enumerate(moved):
            for key, value in style.items():
                if value != spec[i][key]:
                    out[i][key] = value
    return out


def _write_report(args: argparse.Namespace, start: float, fields: dict[str, Any]) -> None:
    """args.out: the command (the options given), what was judged and on what, `fields`, seconds and machine."""
    options = " ".join(f"--{k.replace('_', '-')} {v}" for k, v in vars(args).items() if k != "out" and v is not None)
    report = {
        "command": f"python -m tools.fit_search_styles {options} --out {args.out}",
        "objective": "mean over the calibration observers of the default path's SR@10 on the split",
        "observers": list(CALIBRATION_OBSERVERS),
        "split": args.split,
        "queries_per_observer": args.queries,
        **fields,
        "seconds": round(time.time() - start, 1),
        "machine": {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count()},
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=1) + "\n", encoding="utf-8")


def _try_added(args: argparse.Namespace) -> None:
    """Each style of args.added_styles added to the written-down ones, judged as the coordinate search judges."""
    start = time.time()
    base = _spec_of(default_search_styles())
    added = json.loads(args.added_styles.read_text(encoding="utf-8"))
    _styles_of(added)  # every entry must be a style before any trial runs
    specs = [base, *([*base, style] for style in added)]
    init = (str(args.data), args.split, args.queries, str(args.bundle))
    with ProcessPoolExecutor(args.workers, initializer=_init, initargs=init) as pool:
        rows = list(pool.map(trial, specs))
    trials = [{"added": None if i == 0 else added[i - 1], "sr10": row} for i, row in enumerate(rows)]
    for t in trials:
        print(f"{'written-down' if t['added'] is None else t['added']['name']}: {t['sr10']}", flush=True)
    _write_report(args, start, {"written_down": base, "trials": trials})


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=Path("runs/data/helsinki"))
    parser.add_argument("--split", default="select")
    parser.add_argument("--queries", type=int, default=400, help="queries per observer, evenly spaced")
    parser.add_argument("--bundle", type=Path, default=Path("toloc_edge/data/default.tolb"))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--added-styles", type=Path, help="JSON list of styles, each tried added to the written-down")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    if args.added_styles is not None:
        _try_added(args)
        return
    start = time.time()
    base = _spec_of(default_search_styles())
    log: list[dict[str, Any]] = []

    def note(name: str, spec: list[dict[str, Any]], row: dict[str, float]) -> None:
        log.append({"trial": name, "styles": spec, "sr10": row})
        print(f"[{time.time() - start:6.0f} s] {name}: mean {row['mean']:.3f} {row}", flush=True)

    init = (str(args.data), args.split, args.queries, str(args.bundle))
    with ProcessPoolExecutor(args.workers, initializer=_init, initargs=init) as pool:
        base_row = pool.submit(trial, base).result()
        note("written-down styles", base, base_row)
        single = moves(base)
        rows = list(pool.map(trial, [m for _, m in single]))
        for (name, moved), row in zip(single, rows, strict=True):
            note(name, moved, row)
        improving = sorted(
            [(row["mean"], name, moved) for (name, moved), row in zip(single, rows, strict=True)],
            key=lambda t: -t[0],
        )
        improving = [(n, m) for gain, n, m in improving if gain >= base_row["mean"] + MIN_GAIN]
        best_spec, best_row, taken = base, base_row, []
        for k in range(len(improving)):
            # one move per parameter: a later move of a parameter already moved is skipped
            moved_keys = {name.split(" ")[0] for name, _ in taken}
            if improving[k][0].split(" ")[0] in moved_keys:
                continue
            candidate = combine(base, [*taken, improving[k]])
            row = pool.submit(trial, candidate).result()
            note("combined: " + " + ".join(n for n, _ in [*taken, improving[k]]), candidate, row)
            if row["mean"] >= best_row["mean"] + MIN_GAIN:
                best_spec, best_row, taken = candidate, row, [*taken, improving[k]]
    written_down = {"styles": base, "sr10": base_row}
    fitted = {"styles": best_spec, "sr10": best_row, "moves": [n for n, _ in taken]}
    _write_report(args, start, {"written_down": written_down, "fitted": fitted, "trials": log})


if __name__ == "__main__":
    main()
