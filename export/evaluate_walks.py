"""`evaluate --walks`: walks generated over a dataset split's region, fused by the runtime, scored after each step.

A walk starts at one of the split's query positions (evenly spaced over the split) and moves along roads, paths
and cycleways (standable way pixels of the dataset raster) in steps of 15-30 m that stay inside the split's
tiles. The walker reports each move with odometry noise (ODOMETRY_NOISE of the distance, and as many radians of
heading), and describes each position as an observer preset says it (maps.observer, from the full visible lists
of maps.oracle). Everything is seeded. The runtime's Localizer.track fuses the steps; its first step is checked
against `localize` on the same text (the single-query figure).

Metrics after 1, 2, 3 and 5 descriptions: SR@5/10/25, the places still fitting, the ECE of the stated
confidence (the belief's mass within 10 m), lost flags, and per-step time and belief size.
"""

from __future__ import annotations

import math
import os
import platform
import time
import tracemalloc
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from maps.dataset import Dataset, load_dataset
from maps.observer import observe, preset, sentences_of
from maps.oracle import describe_positions
from maps.queries import standable_mask
from maps.taxonomy import WAY_CLASSES
from maps.templates import DEFAULT_LISTING
from maps.tiles import TILE_SIZE_M
from toloc_edge import metrics
from toloc_edge.errors import InputFileError
from toloc_edge.observer import Style
from toloc_edge.runtime import Localizer
from toloc_edge.walk_path import Step

ODOMETRY_NOISE = 0.05
STEP_RANGE_M = (15.0, 30.0)
WALKABLE = ("road", "path", "cycleway")
REPORT_STEPS = (1, 2, 3, 5)
# headings tried per step before the walker turns back the way it came
_TRIES = 48
_MEMORY_WALKS = 10


@dataclass(frozen=True)
class Walk:
    """A generated walk: true positions [n, 2], reported moves [n, 2] (row 0 unused) and texts [n]."""

    positions: np.ndarray
    moved_m: np.ndarray
    texts: list[str]

    def steps(self) -> list[Step]:
        """The walk as the runtime's steps (the first without a move)."""
        return [
            Step(text, None if i == 0 else (float(self.moved_m[i, 0]), float(self.moved_m[i, 1])))
            for i, text in enumerate(self.texts)
        ]


class _Region:
    """Where a walk may go: walkable pixels of the raster inside the split's tile windows."""

    def __init__(self, ds: Dataset, split: str) -> None:
        self.grid = ds.grid
        raster = ds.raster
        codes = [WAY_CLASSES.index(c) + 1 for c in WALKABLE]
        self.walkable = np.isin(raster[1], codes) & standable_mask(raster)
        self.standable = standable_mask(raster)
        centres = ds.tile_centres_xy[ds.tile_ids(split)]
        cell_m = TILE_SIZE_M / 10.0
        self._origin = centres.min(axis=0) - TILE_SIZE_M / 2.0
        shape = np.ceil((centres.max(axis=0) + TILE_SIZE_M / 2.0 - self._origin) / cell_m).astype(int) + 1
        self._cell_m = cell_m
        self._inside = np.zeros(shape, dtype=bool)
        lo = np.floor((centres - TILE_SIZE_M / 2.0 - self._origin) / cell_m).astype(int)
        for i, j in lo:
            self._inside[i : i + 10, j : j + 10] = True

    def ok(self, xy: np.ndarray, walkable: bool = True) -> np.ndarray:
        """[n] bool: positions inside the split's tiles on a walkable (or only standable) pixel."""
        ij = np.floor((xy - self._origin) / self._cell_m).astype(int)
        inside = np.all((ij >= 0) & (ij < self._inside.shape), axis=1)
        out = np.zeros(len(xy), dtype=bool)
        out[inside] = self._inside[ij[inside, 0], ij[inside, 1]]
        rc = self.grid.xy_to_pixel(xy)
        on = (rc[:, 0] >= 0) & (rc[:, 0] < self.grid.rows) & (rc[:, 1] >= 0) & (rc[:, 1] < self.grid.cols)
        out &= on
        mask = self.walkable if walkable else self.standable
        out[out] = mask[rc[out, 0], rc[out, 1]]
        return out


def generate_walks(ds: Dataset, split: str, count: int, steps: int, observer: str, seed: int = 0) -> list[Walk]:
    """`count` walks of `steps` descriptions each, seeded: geometry, odometry and wording."""
    records = ds.queries(split)
    if not records:
        raise InputFileError(f"{ds.root} holds no {split!r} queries")
    records = records[:: max(1, len(records) // count)][:count]
    region = _Region(ds, split)
    rng = np.random.default_rng(seed)
    paths = [_path(region, np.array(r.position_xy, dtype=np.float64), steps, rng) for r in records]
    every = np.concatenate(paths)
    visible = describe_positions(ds, every, DEFAULT_LISTING)
    params = preset(observer)
    words = np.random.default_rng(seed + 1)
    texts = [" ".join(s for s in sentences_of(observe(params, codes, words)) if s) for codes in visible]
    walks = []
    for w, path in enumerate(paths):
        true_moves = np.diff(path, axis=0, prepend=path[:1])
        walks.append(Walk(path, _odometry(true_moves, rng), texts[w * steps : (w + 1) * steps]))
    return walks


def _path(region: _Region, start: np.ndarray, steps: int, rng: np.random.Generator) -> np.ndarray:
    """[steps, 2] positions from `start`: each step 15-30 m, on a walkable pixel, heading kept roughly."""
    out = [start]
    heading = rng.uniform(0, 2 * math.pi)
    for _ in range(steps - 1):
        here = out[-1]
        turns = np.concatenate([rng.normal(0.0, 0.5, _TRIES // 2), rng.uniform(0, 2 * math.pi, _TRIES // 2)])
        headings = heading + turns
        dist = rng.uniform(*STEP_RANGE_M, _TRIES)
        cand = here + dist[:, None] * np.stack([np.cos(headings), np.sin(headings)], axis=1)
        ok = region.ok(cand)
        if not ok.any():
            ok = region.ok(cand, walkable=False)
        pick = int(np.flatnonzero(ok)[0]) if ok.any() else int(rng.integers(_TRIES))
        if not ok.any():  # nowhere to go inside the region: stay (a step with no move)
            cand[pick] = here
        heading = float(headings[pick])
        out.append(cand[pick])
    return np.stack(out)


def _odometry(true_moves: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """The moves as odometry reports them: length off by ODOMETRY_NOISE, heading by ODOMETRY_NOISE radians."""
    scale = 1.0 + rng.normal(0.0, ODOMETRY_NOISE, len(true_moves))
    turn = rng.normal(0.0, ODOMETRY_NOISE, len(true_moves))
    c, s = np.cos(turn), np.sin(turn)
    x, y = true_moves[:, 0], true_moves[:, 1]
    return np.stack([scale * (c * x - s * y), scale * (s * x + c * y)], axis=1)


def evaluate_walks(
    bundle: Path | None,
    data_dir: Path,
    split: str,
    walks: int,
    steps: int = 5,
    observer: str = "casual",
    seed: int = 0,
    oracle: bool = False,
) -> dict[str, Any]:
    """The walk report: per step count, SR@d, places fitting, ECE, lost share, time; the single-query check.
    `oracle`: every step is scored with the true parameters of the observer who wrote it (a reference, not an upper
    bound: one preset's likelihood only approximates its sampler; its confidence is not calibrated)."""
    ds = load_dataset(data_dir)
    generated = generate_walks(ds, split, walks, steps, observer, seed)
    localizer = Localizer.open(bundle)
    if oracle:
        localizer.search_path.styles = [Style(1.0, preset(observer))]
    localizer.warm_up()
    errors = np.zeros((len(generated), steps))
    confidence = np.zeros_like(errors)
    places = np.zeros_like(errors)
    cells = np.zeros_like(errors)
    lost = np.zeros_like(errors, dtype=bool)
    checked = np.zeros_like(errors, dtype=bool)
    times = np.zeros_like(errors)
    single_errors = np.zeros(len(generated))
    answers: list[list[dict[str, Any]]] = []
    for w, walk in enumerate(generated):
        track = list(localizer.track(walk.steps()))
        for k, step in enumerate(track):
            errors[w, k] = math.hypot(step.x_m - walk.positions[k, 0], step.y_m - walk.positions[k, 1])
            confidence[w, k], places[w, k], cells[w, k] = step.confidence_10m, step.place_count, step.cells
            lost[w, k], checked[w, k], times[w, k] = step.lost, step.map_checked, step.time_ms
        single = localizer.localize(walk.texts[0])
        single_errors[w] = math.hypot(single.x_m - walk.positions[0, 0], single.y_m - walk.positions[0, 1])
        answers.append([{"x_m": round(s.x_m, 2), "y_m": round(s.y_m, 2), "lost": s.lost} for s in track])
    per_step = {}
    for k in [s for s in REPORT_STEPS if s <= steps]:
        e = errors[:, k - 1]
        per_step[str(k)] = {
            **{key: round(v, 2) for key, v in metrics.success_rate(e).items()},
            "places_fitting_mean": round(float(places[:, k - 1].mean()), 3),
            "places_fitting_share_1": round(float((places[:, k - 1] == 1).mean()), 4),
            "calibration_10m": metrics.reliability(confidence[:, k - 1], e <= 10.0),
            "mean_confidence_10m": round(float(confidence[:, k - 1].mean()), 4),
            "lost_share": round(float(lost[:, k - 1].mean()), 4),
            "map_checked_share": round(float(checked[:, k - 1].mean()), 4),
            "belief_cells_p50": float(np.median(cells[:, k - 1])),
            "step_ms_p50": round(float(np.median(times[:, k - 1])), 3),
        }
    return {
        "bundle": str(bundle or "default"),
        "data": str(data_dir),
        "split": split,
        "observer": observer,
        "scored_with": "the true observer (oracle)" if oracle else "the bundle's observer styles",
        "walks": len(generated),
        "steps": steps,
        "seed": seed,
        "step_m": list(STEP_RANGE_M),
        "odometry_noise": ODOMETRY_NOISE,
        "motion_noise": vars(localizer.walk().motion.noise),
        "after_steps": per_step,
        "single_query": {
            **{key: round(v, 2) for key, v in metrics.success_rate(single_errors).items()},
            "first_step_equal": bool(np.allclose(single_errors, errors[:, 0], atol=1e-6)),
        },
        "step_ms": {
            "p50": round(float(np.median(times)), 3),
            "p95": round(float(np.percentile(times, 95)), 3),
            "p50_after_first": round(float(np.median(times[:, 1:])), 3) if steps > 1 else None,
        },
        "memory": _memory(localizer, generated[:_MEMORY_WALKS]),
        "machine": _machine(),
        "errors_m": np.round(errors, 2).tolist(),
        "walk_answers": answers,
        "walk_positions": [np.round(w.positions, 2).tolist() for w in generated],
    }


def _memory(localizer: Localizer, walks: list[Walk]) -> dict[str, Any]:
    """Peak traced allocation (tracemalloc: numpy's arrays included) of single queries and of a whole walk: against
    its first description alone, and against the heaviest of its descriptions asked alone (a step may search the
    whole map, as a single query of its text does; what the walk adds beyond that is its belief)."""
    first, heaviest, walk = [], [], []
    for w in walks:
        singles = []
        for text in w.texts:
            tracemalloc.start()
            localizer.localize(text)
            singles.append(tracemalloc.get_traced_memory()[1])
            tracemalloc.stop()
        first.append(singles[0])
        heaviest.append(max(singles))
        tracemalloc.start()
        list(localizer.track(w.steps()))
        walk.append(tracemalloc.get_traced_memory()[1])
        tracemalloc.stop()
    over_first = np.array(walk) / np.array(first)
    over_heaviest = np.array(walk) / np.array(heaviest)
    return {
        "walks": len(walks),
        "single_query_peak_mib_p50": round(float(np.median(first)) / 2**20, 2),
        "heaviest_single_query_peak_mib_p50": round(float(np.median(heaviest)) / 2**20, 2),
        "walk_peak_mib_p50": round(float(np.median(walk)) / 2**20, 2),
        "ratio_p50": round(float(np.median(over_first)), 3),
        "ratio_max": round(float(over_first.max()), 3),
        "ratio_to_heaviest_step_p50": round(float(np.median(over_heaviest)), 3),
        "ratio_to_heaviest_step_max": round(float(over_heaviest.max()), 3),
        "how": "tracemalloc peak after warm-up: a whole walk over its first description alone (ratio_*) and over "
        "the heaviest of its descriptions alone (ratio_to_heaviest_step_*)",
    }


def _machine() -> dict[str, Any]:
    """CPU and load beside the timings."""
    return {
        "cpu": platform.processor() or platform.machine(),
        "cores": os.cpu_count(),
        "load_avg_1m": round(os.getloadavg()[0], 2),
        "python": platform.python_version(),
        "when": time.strftime("%Y-%m-%d %H:%M:%S"),
    }


def format_walks(report: dict[str, Any]) -> str:
    """The walk report as a small table."""
    lines = [
        f"{report['split']}: {report['walks']} walks of {report['steps']} steps, observer {report['observer']}",
        "  after  SR@5   SR@10  SR@25  places  ECE    lost",
    ]
    for k, row in report["after_steps"].items():
        lines.append(
            f"  {k:>5s}  {row['SR@5m']:5.1f}  {row['SR@10m']:5.1f}  {row['SR@25m']:5.1f}  "
            f"{row['places_fitting_mean']:6.2f}  {row['calibration_10m']['ece']:.3f}  {row['lost_share']:.3f}"
        )
    single = report["single_query"]
    lines.append(f"  single query SR@10 {single['SR@10m']:.1f} (first step equal: {single['first_step_equal']})")
    lines.append(f"  step ms p50 {report['step_ms']['p50']}, p95 {report['step_ms']['p95']}")
    return "\n".join(lines)
