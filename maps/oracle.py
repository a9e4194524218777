"""The information limit: match each query's five hints against the hints generated at every candidate position.

Candidates lie on a regular grid (grid_m) over the split's region, the union of its 50 m tile windows, never
inside a building (no query stands there). Each candidate is described by the very generator that wrote the
queries (maps.visibility) under the dataset's listing protocol, so nothing is written twice. Matching is the
runtime's search without a learned prior (toloc_edge.likelihood_search: the observer likelihood, the answer at the
posterior's point with the most mass within 10 m), so the limit and `localize` share one scoring and one answer
rule.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from maps.dataset import Dataset, QueryRecord
from maps.directions import DIRECTIONS
from maps.queries import standable_mask
from maps.taxonomy import ALL_CLASSES
from maps.templates import DEFAULT_LISTING, Listing, template_manifest
from maps.tiles import TILE_SIZE_M
from maps.visibility import PackedRaster, ordered_codes, polar_grid, seen_classes
from toloc_edge.hint_match import encode
from toloc_edge.hints import HintReader
from toloc_edge.likelihood import ObserverLikelihood, Statement
from toloc_edge.likelihood_search import DescriptionScorer, search_likelihood
from toloc_edge.metrics import localization_report
from toloc_edge.observer import ObserverParams, Style
from toloc_edge.place_search import DescriptionIndex

DESCRIBE_BATCH = 4096


def dataset_listing(ds: Dataset) -> Listing:
    """The listing protocol a dataset's queries were written with (first-build datasets: nearest-3)."""
    return Listing.parse(str(ds.meta.get("listing", "nearest-3")))


def slots_for(listing: Listing) -> int:
    """Class slots a description needs under a listing: its cap, or every class."""
    return listing.cap if listing.cap is not None else len(ALL_CLASSES)


def describe_queries(queries: list[QueryRecord], listing: Listing) -> np.ndarray:
    """Codes [n, 5, S] of the queries' own sentences, read by the runtime's hint reader (one parser)."""
    reader = HintReader(template_manifest(listing))
    index = {name: i for i, name in enumerate(ALL_CLASSES)}
    slots = slots_for(listing)
    out = np.zeros((len(queries), len(DIRECTIONS), slots), dtype=np.uint8)
    for q, record in enumerate(queries):
        classes = reader.read(" ".join(record.hints)).classes
        out[q] = encode([[index[c] for c in per_dir] for per_dir in classes], slots)
    return out


def describe_positions(
    ds: Dataset, positions_xy: np.ndarray, listing: Listing, progress: Callable[[int, int], None] | None = None
) -> np.ndarray:
    """Codes [n, 5, S] of the hints the generator writes at each position (vectorized polar sampling)."""
    polar = polar_grid(ds.grid.px_per_m)
    packed = PackedRaster.from_raster(ds.raster, ds.grid, polar)
    slots = slots_for(listing)
    codes = np.zeros((len(positions_xy), len(DIRECTIONS), slots), dtype=np.uint8)
    for start in range(0, len(positions_xy), DESCRIBE_BATCH):
        batch = positions_xy[start : start + DESCRIBE_BATCH]
        seen, nearest = seen_classes(packed, batch, polar)
        codes[start : start + len(batch)] = ordered_codes(seen, nearest, slots)
        if progress is not None:
            progress(start + len(batch), len(positions_xy))
    return codes


def standable_positions(ds: Dataset, positions_xy: np.ndarray) -> np.ndarray:
    """[n] bool: positions a query may stand on (inside the raster and not inside a building)."""
    rc = ds.grid.xy_to_pixel(positions_xy)
    inside = (rc[:, 0] >= 0) & (rc[:, 0] < ds.grid.rows) & (rc[:, 1] >= 0) & (rc[:, 1] < ds.grid.cols)
    out = np.zeros(len(positions_xy), dtype=bool)
    out[inside] = standable_mask(ds.raster)[rc[inside, 0], rc[inside, 1]]
    return out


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
    xy = np.stack([xs[gx], ys[gy]], axis=1)
    return xy[standable_positions(ds, xy)]


@dataclass(frozen=True)
class OracleResult:
    """Per-query predictions and ambiguity counts."""

    predicted_xy: np.ndarray  # [N, 2]
    top_k_xy: np.ndarray  # [N, K, 2] best candidates, best first
    tie_counts: np.ndarray  # [N] candidates tied at the best score
    exact_counts: np.ndarray  # [N] candidates whose five sentences equal the query's
    place_counts: np.ndarray  # [N] places (clusters of tied candidates)


def statements_of(hint_sets: list[tuple[str, ...]]) -> list[Statement]:
    """What each query's sentences state (read by the runtime's hint reader, one parser): per direction the
    classes named, () for "nothing there", None for a direction not mentioned."""
    reader = HintReader(template_manifest())
    index = {name: i for i, name in enumerate(ALL_CLASSES)}
    out = []
    for hints in hint_sets:
        read = reader.read(" ".join(h for h in hints if h))
        named = tuple(
            None if d in read.missing else tuple(index[c] for c in classes)
            for d, classes in zip(reader.directions, read.classes, strict=True)
        )
        out.append(Statement(named, ((),) * len(named)))
    return out


def match(
    statements: list[Statement], candidates: np.ndarray, candidate_xy: np.ndarray, observer: ObserverParams, k: int = 10
) -> OracleResult:
    """Best position, top-k positions, tie, exact-match and place counts for every query, by the likelihood of
    the true observer against each candidate's full visible lists (codes [n, 5, S])."""
    n = len(statements)
    index = DescriptionIndex.of_codes(candidates, candidate_xy)
    likelihood = ObserverLikelihood(index.table, ALL_CLASSES, DIRECTIONS, [Style(1.0, observer)])
    scorer = DescriptionScorer(index, likelihood)
    predicted = np.zeros((n, 2))
    top_k = np.zeros((n, k, 2))
    ties = np.zeros(n, dtype=np.int64)
    exact = np.zeros(n, dtype=np.int64)
    places = np.zeros(n, dtype=np.int64)
    for q, statement in enumerate(statements):
        result = search_likelihood(scorer, statement, max_places=k)
        assert result is not None
        predicted[q] = result.position_xy
        ties[q], places[q] = result.tied_cells, result.place_count
        cand, loglik = scorer.log_likelihoods(statement)
        first = cand[np.argsort(-loglik, kind="stable")[:k]]
        top = [(p.x_m, p.y_m) for p in result.places]
        top += [tuple(xy) for xy in index.cells_of(first)[: k - len(top)]]
        top_k[q] = np.array((top + [top[-1]] * k)[:k])
        if all(named is not None for named in statement.named):
            identical = index.exact(encode([list(named or ()) for named in statement.named], index.table.slots))
            exact[q] = int(np.diff(index.starts)[identical]) if identical is not None else 0
    return OracleResult(predicted, top_k, ties, exact, places)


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
    observer: str | None = None,
) -> dict:
    """The oracle's metrics on a split, in the layout of `evaluate`, plus ambiguity distributions.

    The queries are the dataset's own, or, with `observer`, the split's positions as that preset says them; the
    likelihood is that of the observer who wrote them (the dataset's listing: `all` is the `full` preset,
    `nearest-N` itself), so no search over the same candidates can do better."""
    from maps.observed import observed_hints
    from maps.observer import preset

    t0 = time.perf_counter()
    listing = dataset_listing(ds)
    if observer is None:
        records = ds.queries(split)
        if limit:  # evenly spaced over the split, so a subset spreads over its whole region
            records = records[:: max(1, len(records) // limit)][:limit]
        hint_sets = [r.hints for r in records]
        positions = np.array([r.position_xy for r in records])
        params = preset("full" if listing.cap is None else listing.name)
    else:
        hint_sets, positions = observed_hints(ds, split, observer, limit=limit or 0)
        params = preset(observer)
    cand_xy = candidate_grid(ds, split, grid_m)
    cands = describe_positions(ds, cand_xy, DEFAULT_LISTING, progress)
    t_describe = time.perf_counter() - t0
    result = match(statements_of(hint_sets), cands, cand_xy, params)
    report = localization_report(_nearest_tile_centres(ds, split, result.top_k_xy), result.predicted_xy, positions)
    return {
        "method": "oracle",
        "observer": params.name,
        "listing": listing.name,
        "split": split,
        "queries": len(hint_sets),
        "Z": len(ds.tile_ids(split)),
        "grid_m": grid_m,
        "candidates": len(cand_xy),
        "metrics": report,
        "errors_m": [round(float(e), 2) for e in np.hypot(*(result.predicted_xy - positions).T)],
        "exact_match_count": _distribution(result.exact_counts),
        "tie_count": _distribution(result.tie_counts),
        "place_count": _distribution(result.place_counts),
        "seconds_describe": round(t_describe, 2),
        "seconds_total": round(time.perf_counter() - t0, 2),
    }
