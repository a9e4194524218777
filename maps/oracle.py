"""The information limit: match each query's five hints against the hints generated at every candidate position.

Candidates lie on a regular grid (grid_m) over the split's region, the union of its 50 m tile windows. Each
candidate is described by the very generator that wrote the queries (maps.visibility), so nothing is written
twice. The score of a candidate for a query is toloc_edge.hint_match.score (mean per-direction Jaccard of the
named classes, plus a small bonus per identical ordered list), shared with the runtime's re-ranking.
A candidate matches exactly when all five sentences are identical. The prediction is the best-scoring
candidate; several tied at the best score predict their centroid, and the tie count is reported.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from maps.dataset import Dataset, QueryRecord
from maps.directions import DIRECTIONS
from maps.taxonomy import ALL_CLASSES
from maps.templates import LIST_LAST_SEPARATOR, LIST_SEPARATOR, MAX_CLASSES_PER_HINT, NONE_WORD
from maps.tiles import TILE_SIZE_M
from maps.visibility import PackedRaster, ordered_classes, polar_grid, seen_classes
from toloc_edge.hint_match import class_masks, encode, exact_matches, score
from toloc_edge.metrics import localization_report

CLASS_INDEX = {name: i for i, name in enumerate(ALL_CLASSES)}
DESCRIBE_BATCH = 16


def parse_sentence_classes(sentence: str) -> list[int]:
    """Class indices named by one generated sentence, in order (the inverse of templates.join_classes)."""
    semantic = sentence.rstrip(".").split(" of ", 1)[1]
    if semantic == NONE_WORD:
        return []
    head, _, last = semantic.rpartition(LIST_LAST_SEPARATOR)
    names = [*head.split(LIST_SEPARATOR), last] if head else [last]
    return [CLASS_INDEX[n] for n in names]


def describe_queries(queries: list[QueryRecord]) -> np.ndarray:
    """Codes [n, 5, S] of the queries' own sentences."""
    return np.stack([encode([parse_sentence_classes(s) for s in q.hints], MAX_CLASSES_PER_HINT) for q in queries])


def describe_positions(
    ds: Dataset, positions_xy: np.ndarray, progress: Callable[[int, int], None] | None = None
) -> np.ndarray:
    """Codes [n, 5, S] of the hints the generator writes at each position (vectorized polar sampling)."""
    polar = polar_grid(ds.grid.px_per_m)
    packed = PackedRaster.from_raster(ds.raster, ds.grid, polar)
    codes = np.zeros((len(positions_xy), len(DIRECTIONS), MAX_CLASSES_PER_HINT), dtype=np.uint8)
    for start in range(0, len(positions_xy), DESCRIBE_BATCH):
        batch = positions_xy[start : start + DESCRIBE_BATCH]
        seen, nearest = seen_classes(packed, batch, polar)
        for i, per_dir in enumerate(ordered_classes(seen, nearest, MAX_CLASSES_PER_HINT)):
            codes[start + i] = encode([[CLASS_INDEX[n] for n in names] for names in per_dir], MAX_CLASSES_PER_HINT)
        if progress is not None:
            progress(start + len(batch), len(positions_xy))
    return codes


def candidate_grid(ds: Dataset, split: str, grid_m: float) -> np.ndarray:
    """Grid positions (every grid_m) inside the union of the split's tile windows; [n, 2] metres."""
    centres = ds.tile_centres_xy[ds.tile_ids(split)]
    half = TILE_SIZE_M / 2.0
    x0, y0 = centres.min(axis=0) - half
    x1, y1 = centres.max(axis=0) + half
    xs = np.arange(x0 + grid_m / 2.0, x1, grid_m)
    ys = np.arange(y0 + grid_m / 2.0, y1, grid_m)
    covered = np.zeros((len(ys), len(xs)), dtype=bool)
    for cx, cy in centres:
        ix = slice(int(np.searchsorted(xs, cx - half)), int(np.searchsorted(xs, cx + half, side="right")))
        iy = slice(int(np.searchsorted(ys, cy - half)), int(np.searchsorted(ys, cy + half, side="right")))
        covered[iy, ix] = True
    gy, gx = np.nonzero(covered)
    return np.stack([xs[gx], ys[gy]], axis=1)


@dataclass(frozen=True)
class OracleResult:
    """Per-query predictions and ambiguity counts."""

    predicted_xy: np.ndarray  # [N, 2]
    top_k_xy: np.ndarray  # [N, K, 2] best candidates, best first
    tie_counts: np.ndarray  # [N] candidates tied at the best score
    exact_counts: np.ndarray  # [N] candidates whose five sentences equal the query's


def match(query: np.ndarray, candidates: np.ndarray, candidate_xy: np.ndarray, k: int = 10) -> OracleResult:
    """Best position, top-k positions, tie and exact-match counts for every query ([n, 5, S] codes each)."""
    n = len(query)
    masks = class_masks(candidates)
    predicted = np.zeros((n, 2))
    top_k = np.zeros((n, k, 2))
    ties = np.zeros(n, dtype=np.int64)
    exact = np.zeros(n, dtype=np.int64)
    for q in range(n):
        s = score(query[q], candidates, masks)
        best = s.max()
        tied = np.flatnonzero(s >= best - 1e-6)
        ties[q] = len(tied)
        predicted[q] = candidate_xy[tied].mean(axis=0)
        part = np.argpartition(-s, k)[:k]
        order = part[np.lexsort((part, -s[part]))]
        top_k[q] = candidate_xy[order]
        exact[q] = int(exact_matches(query[q], candidates).sum())
    return OracleResult(predicted, top_k, ties, exact)


def _nearest_tile_centres(ds: Dataset, split: str, xy: np.ndarray) -> np.ndarray:
    """For [..., 2] positions, the centre of the split's tile nearest each (Recall@K counts tiles)."""
    centres = ds.tile_centres_xy[ds.tile_ids(split)]
    flat = xy.reshape(-1, 2)
    out = np.empty_like(flat)
    for start in range(0, len(flat), 4096):
        chunk = flat[start : start + 4096]
        d2 = ((chunk[:, None, :] - centres[None, :, :]) ** 2).sum(axis=-1)
        out[start : start + 4096] = centres[np.argmin(d2, axis=1)]
    return out.reshape(xy.shape)


def _distribution(counts: np.ndarray) -> dict[str, float]:
    bins = {
        "0": counts == 0,
        "1": counts == 1,
        "2-5": (counts >= 2) & (counts <= 5),
        "6-20": (counts >= 6) & (counts <= 20),
        ">20": counts > 20,
    }
    summary = {f"share_{name}": round(float(mask.mean()), 4) for name, mask in bins.items()}
    summary.update({f"p{p}": float(np.percentile(counts, p)) for p in (25, 50, 75, 90)})
    summary["mean"] = float(counts.mean())
    return summary


def run_oracle(
    ds: Dataset,
    split: str,
    grid_m: float = 2.0,
    limit: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> dict:
    """The oracle's metrics on a split, in the layout of `evaluate`, plus ambiguity distributions."""
    t0 = time.perf_counter()
    queries = ds.queries(split)[:limit] if limit else ds.queries(split)
    cand_xy = candidate_grid(ds, split, grid_m)
    cands = describe_positions(ds, cand_xy, progress)
    t_describe = time.perf_counter() - t0
    result = match(describe_queries(queries), cands, cand_xy)
    positions = np.array([q.position_xy for q in queries])
    report = localization_report(_nearest_tile_centres(ds, split, result.top_k_xy), result.predicted_xy, positions)
    return {
        "method": "oracle",
        "split": split,
        "queries": len(queries),
        "Z": len(ds.tile_ids(split)),
        "grid_m": grid_m,
        "candidates": len(cand_xy),
        "metrics": report,
        "errors_m": [round(float(e), 2) for e in np.hypot(*(result.predicted_xy - positions).T)],
        "exact_match_count": _distribution(result.exact_counts),
        "tie_count": _distribution(result.tie_counts),
        "seconds_describe": round(t_describe, 2),
        "seconds_total": round(time.perf_counter() - t0, 2),
    }
