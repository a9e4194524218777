"""What a query's answer is, below both paths: the answer and candidate types, the stage clock and the JSON record.

The learned path (toloc_edge.learned_path), the search path (toloc_edge.search_path) and the façade
(toloc_edge.runtime) all import this module; it imports none of them.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from toloc_edge.hints import Hints
from toloc_edge.place_search import Place, SearchResult

if TYPE_CHECKING:
    from toloc_edge.region_localizer import RegionFit

# joined_graph: text graph, retrieval and TOA in one session (the paper's path where the bundle allows it,
# toloc_edge.joined_graph); text_graph, retrieval and toa are then 0, and the other way round.
STAGES = ("hints", "tokenize", "text_graph", "retrieval", "search", "toa", "joined_graph", "total")
METHODS = ("search", "toa")


@dataclass(frozen=True)
class Candidate:
    """One retrieved tile: bundle index, cosine score and centre in the local frame."""

    tile: int
    score: float
    centre_xy_m: tuple[float, float]


@dataclass(frozen=True)
class Answer:
    """A localized query: position, offset from its tile's centre, the learned top-K tiles if asked for, and what
    the reader noticed."""

    lat_deg: float
    lon_deg: float
    x_m: float
    y_m: float
    offset_m: tuple[float, float]
    candidates: tuple[Candidate, ...]
    hints: Hints
    timings_ms: dict[str, float]
    answered_by: str = "toa"
    search: SearchResult | None = None
    answer_tile: int = -1  # the tile whose centre offset_m is measured from (top-1, or the search's place)
    confidence_10m: float | None = None  # calibrated P(answer within 10 m), when the bundle carries a fit
    place_latlon: tuple[tuple[float, float], ...] = ()  # (lat, lon) of each of search.places
    region: RegionFit | None = None  # over a region index: the answering shard and the shards fitting as well

    @property
    def top(self) -> Candidate | None:
        """The learned top-1 tile, when tiles were asked for."""
        return self.candidates[0] if self.candidates else None

    def to_dict(self) -> dict[str, Any]:
        """The answer as `localize --json` prints it (JSON-ready, floats rounded, no timings)."""
        return answer_record(self, profile=False)

    def to_geojson(self) -> dict[str, Any]:
        """The answer and the places that fit as a GeoJSON FeatureCollection in WGS84 (toloc_edge.geojson)."""
        from toloc_edge.geojson import answer_geojson

        return answer_geojson(self)


class StageClock:
    """Per-stage wall times of one query in milliseconds, from perf_counter_ns."""

    def __init__(self) -> None:
        self._start = self._last = time.perf_counter_ns()
        self._laps: dict[str, float] = {}

    def lap(self, stage: str | None) -> None:
        """Add the time since the last lap to `stage` (None: to no stage)."""
        now = time.perf_counter_ns()
        if stage is not None:
            self._laps[stage] = self._laps.get(stage, 0.0) + (now - self._last) / 1e6
        self._last = now

    def zero(self, stage: str) -> None:
        """Record `stage` as not run (0 ms) unless it runs later."""
        self._laps.setdefault(stage, 0.0)

    def done(self) -> dict[str, float]:
        """Every stage's time, with the total up to the last lap."""
        self._laps["total"] = (self._last - self._start) / 1e6
        return self._laps


def answer_record(answer: Answer, profile: bool) -> dict[str, Any]:
    """The JSON object of one answer: rounded floats keep output bitwise stable; timings only if profiling."""
    hints = answer.hints
    record: dict[str, Any] = {
        "lat_deg": round(answer.lat_deg, 7),
        "lon_deg": round(answer.lon_deg, 7),
        "x_m": round(answer.x_m, 3),
        "y_m": round(answer.y_m, 3),
        "offset_m": [round(v, 3) for v in answer.offset_m],
        "tile": None if answer.top is None else answer.top.tile,
        "score": None if answer.top is None else round(answer.top.score, 6),
        "candidates": [
            {"tile": c.tile, "score": round(c.score, 6), "centre_xy_m": [round(v, 3) for v in c.centre_xy_m]}
            for c in answer.candidates
        ],
        "answered_by": answer.answered_by,
        "answer_tile": answer.answer_tile,
        "hints": list(hints.sentences),
        "missing_hints": list(hints.missing),
        "merged_hints": list(hints.merged),
        "unknown_words": list(hints.unknown_words),
        "unplaced_words": list(hints.unplaced),
        "dropped_classes": list(hints.dropped_classes),
        "denied": {d: list(c) for d, c in zip(hints.directions, hints.denied or (), strict=False) if c},
        "read_as": hints.read_as(),
    }
    found = answer.search
    if found is not None:
        record["search"] = {
            "score": round(found.score, 4),
            "places_fitting_equally": found.place_count,
            "positions_fitting_equally": found.tied_cells,
            "spread_m": round(found.spread_m, 1),
            "picked_by": found.picked_by,
            "explains_all": found.explains_all,
            "confidence_10m": None if answer.confidence_10m is None else round(answer.confidence_10m, 4),
            "places": place_records(found.places, answer.place_latlon),
        }
    if answer.region is not None:
        record.update(answer.region.record())
    if profile:
        record["timings_ms"] = {k: round(v, 4) for k, v in answer.timings_ms.items()}
    return record


def place_records(places: Sequence[Place], latlon: Sequence[tuple[float, float]]) -> list[dict[str, Any]]:
    """The JSON records of places (an answer's or a walk step's): lat/lon, local x/y, cells, share, rounded."""
    return [
        {
            "lat_deg": round(lat, 7),
            "lon_deg": round(lon, 7),
            "x_m": round(p.x_m, 3),
            "y_m": round(p.y_m, 3),
            "positions": p.cells,
            "share": round(p.share, 4),
        }
        for p, (lat, lon) in zip(places, latlon, strict=True)
    ]
