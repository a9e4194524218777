"""The walk path: several descriptions and the moves between them, fused by the grid filter into one answer a step.

This module wires three parts that know nothing of each other (nav2_amcl's shape): the observer likelihood of a
text at a description (toloc_edge.likelihood_search, through the search path), the motion model of a move
(toloc_edge.motion) and the histogram filter over the grid (toloc_edge.walk). The first step, and any step whose
text fits nowhere near the belief (lost), starts from that description alone: its answer is the single query's
(the same search, with its calibrated confidence). Later steps answer with the belief's point that holds the
most mass within 10 m, and that mass is the stated confidence: the belief is a proper posterior.

The lost test needs the text's likelihood over the whole map (a full search); it runs only when the text fits
the belief poorly (its log-evidence under CHECK_NATS_PER_DIRECTION per stated direction), so a walk that goes
as it should costs only the cells in play.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from toloc_edge.answer import place_records
from toloc_edge.errors import UsageError
from toloc_edge.geo import LocalFrame
from toloc_edge.hints import Hints
from toloc_edge.likelihood_search import StatementTerms
from toloc_edge.motion import MotionModel, check_move, parse_moved
from toloc_edge.place_search import Place, SearchResult
from toloc_edge.search_path import SearchPath
from toloc_edge.walk import Belief, GridFilter

# the lost test runs when a text's log-evidence under the belief falls below this per stated direction
CHECK_NATS_PER_DIRECTION = -4.0


@dataclass(frozen=True)
class Step:
    """One step of a walk: what the walker says, and the move since the last step (east, north metres; None:
    the first step, or no move)."""

    text: str
    moved_m: tuple[float, float] | None = None


def step_of_record(record: object) -> Step:
    """A step from its JSON object: {"text": ..., "moved_m": [east, north]} or {"text": ..., "moved": "30 m
    east"}; UsageError naming what is wrong."""
    if not isinstance(record, dict):
        raise UsageError('a step is a JSON object {"text": ..., "moved_m": [east, north]}')
    text = record.get("text")
    if not isinstance(text, str) or not text.strip():
        raise UsageError('a step needs a "text" with its description')
    unknown = set(record) - {"text", "moved_m", "moved"}
    if unknown:
        raise UsageError(f"unknown step field(s): {', '.join(sorted(unknown))}")
    if "moved_m" in record and "moved" in record:
        raise UsageError('give "moved_m" or "moved", not both')
    try:
        if "moved" in record:
            if not isinstance(record["moved"], str):
                raise ValueError('"moved" is a move in words, e.g. "30 m east"')
            moved: tuple[float, float] | None = parse_moved(record["moved"])
        elif record.get("moved_m") is not None:
            raw = record["moved_m"]
            if not isinstance(raw, list) or len(raw) != 2 or any(isinstance(v, bool) for v in raw):
                raise ValueError(f'"moved_m" is [east, north] in metres, not {raw!r}')
            moved = (raw[0], raw[1])
        else:
            moved = None
        if moved is not None:
            check_move(moved)
            moved = (float(moved[0]), float(moved[1]))
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    return Step(text, moved)


@dataclass(frozen=True)
class WalkStep:
    """The answer after one step of a walk: position, P(within 10 m) (`confidence_10m`: the search's calibrated
    confidence where the walk starts, else the belief's mass within 10 m), the places
    that still fit (shares of the belief) and their spread, whether the text fit nowhere near the belief
    (`lost`: the walk started again from it), and the single search when this step started the walk."""

    step: int
    lat_deg: float
    lon_deg: float
    x_m: float
    y_m: float
    confidence_10m: float
    places: tuple[Place, ...]
    place_latlon: tuple[tuple[float, float], ...]
    place_count: int
    spread_m: float
    cells: int
    lost: bool
    map_checked: bool
    started: bool
    moved_m: tuple[float, float] | None
    hints: Hints
    search: SearchResult | None
    time_ms: float
    # log P(text | the belief before it); where the step started the walk, the log of the sum over the map's
    # standable cells of P(text | cell) (its evidence under a prior of one per cell: what compares two maps)
    log_evidence: float | None = None
    shard: str | None = None  # over a region index: the shard that answers
    shard_shares: tuple[tuple[str, float], ...] = ()  # ... and every shard still in play, with its probability

    def to_dict(self) -> dict[str, Any]:
        """The step as `localize --walk` prints it (JSON-ready, floats rounded, no timing; over a region index
        also the answering shard and the shards still in play)."""
        region = (
            {}
            if self.shard is None
            else {
                "shard": self.shard,
                "shards_in_play": [{"shard": k, "share": round(v, 4)} for k, v in self.shard_shares],
            }
        )
        return {
            "step": self.step,
            "lat_deg": round(self.lat_deg, 7),
            "lon_deg": round(self.lon_deg, 7),
            "x_m": round(self.x_m, 3),
            "y_m": round(self.y_m, 3),
            "confidence_10m": round(self.confidence_10m, 4),
            "lost": self.lost,
            "map_checked": self.map_checked,
            "started_here": self.started,
            "moved_m": None if self.moved_m is None else [round(v, 3) for v in self.moved_m],
            "places_fitting": self.place_count,
            "spread_m": round(self.spread_m, 1),
            "belief_cells": self.cells,
            "places": place_records(self.places, self.place_latlon),
            "hints": list(self.hints.sentences),
            **region,
        }


@dataclass(frozen=True)
class Fused:
    """One step fused into a walk's belief, not yet answered (Tracker.fuse): its text read, whether the map was
    searched and the text fit nowhere near the belief, the text's per-list terms where the walk started there
    (None elsewhere), the step's log-evidence, and when the step began (perf_counter seconds)."""

    step: Step
    hints: Hints
    checked: bool
    lost: bool
    start_terms: StatementTerms | None
    log_evidence: float
    t0: float


@dataclass(frozen=True)
class PendingStep:
    """A step fused up to its lost test (Tracker.fuse_pending): its log-evidence under the belief (where the walk
    starts there: the map's summed), and `finish`, which completes the fusion and keeps the belief."""

    log_evidence: float
    finish: Callable[[], Fused]


class StepFuser(Protocol):
    """What fuses a walk step by step: one bundle's Tracker or a region's RegionWalk."""

    steps_done: int

    def step(self, step: Step) -> WalkStep: ...


def track_steps(walk: StepFuser, steps: Iterable[Step | dict[str, Any]]) -> Iterator[WalkStep]:
    """One WalkStep per step of `walk`, as each is answered; a step that cannot be read raises UsageError naming
    its number (the steps already answered stay answered)."""
    for raw in steps:
        try:
            yield walk.step(raw if isinstance(raw, Step) else step_of_record(raw))
        except UsageError as exc:
            raise UsageError(f"step {walk.steps_done + 1}: {exc}") from None


class Tracker:
    """One walk on one search path, step by step; `find` is the single search of parsed hints and, where made
    already, their per-list terms (the façade's, so the first step answers as `localize` does)."""

    def __init__(
        self,
        search_path: SearchPath,
        frame: LocalFrame,
        read: Callable[[str], Hints],
        find: Callable[[Hints, StatementTerms | None], SearchResult | None],
        motion: MotionModel | None = None,
        grid_filter: GridFilter | None = None,
    ) -> None:
        self.search_path = search_path
        self.frame = frame
        self.read = read
        self.find = find
        self.motion = motion or MotionModel()
        self.filter = grid_filter or GridFilter(search_path.index())
        self.belief: Belief | None = None
        self.steps_done = 0

    def track(self, steps: Iterable[Step | dict[str, Any]]) -> Iterator[WalkStep]:
        """One WalkStep per step, as each is answered (track_steps)."""
        return track_steps(self, steps)

    def step(self, step: Step) -> WalkStep:
        """Fuse one more step into this walk and answer it (UsageError for a text without a hint)."""
        return self.answer(self.fuse(step))

    def fuse(self, step: Step) -> Fused:
        """Fuse one more step into the belief without answering it (UsageError for a text without a hint): what a
        region's walk does in every shard, answering only from the heaviest (`answer`)."""
        return self.fuse_pending(step).finish()

    def fuse_pending(self, step: Step) -> PendingStep:
        """The step's log-evidence under the belief, and the call that completes its fusion (the lost test where
        the text fits the belief poorly, then the belief kept): a region's walk drops, unfinished, a shard the
        others already outweigh a millionfold, without its lost test."""
        start = time.perf_counter()
        hints = self.read(step.text)
        scorer = self.search_path.scorer()
        statement = self.search_path.statement(hints)

        def done(belief: Belief, checked: bool, lost: bool, terms: StatementTerms | None, evidence: float) -> Fused:
            self.belief = belief
            self.steps_done += 1
            return Fused(step, hints, checked, lost, terms, evidence, start)

        if self.belief is None:
            terms = scorer.terms(statement)  # made once: the map's likelihoods and the single search share them
            cand, loglik = scorer.log_likelihoods(statement, terms=terms)
            started = self._summed(self.filter.map_evidence(cand, loglik))
            return PendingStep(started, lambda: done(self.filter.start(cand, loglik), True, False, terms, started))
        grid_m = self.filter.grid.grid_m
        predicted = self.filter.predict(self.belief, self.motion.kernel(step.moved_m or (0.0, 0.0), grid_m))
        desc, inverse = np.unique(self.filter.descriptions_of(predicted.cells), return_inverse=True)
        posterior, evidence = self.filter.update(predicted, scorer.score(statement, desc)[inverse])
        if evidence >= CHECK_NATS_PER_DIRECTION * max(len(statement.stated), 1):
            return PendingStep(evidence, lambda: done(posterior, False, False, None, evidence))

        def checked() -> Fused:
            """The lost test: the text's likelihood over the whole map against the belief's."""
            terms = scorer.terms(statement)
            cand, loglik = scorer.log_likelihoods(statement, terms=terms)
            map_evidence = self.filter.map_evidence(cand, loglik)
            if not self.filter.lost(evidence, map_evidence):
                return done(posterior, True, False, None, evidence)
            return done(self.filter.start(cand, loglik), True, True, terms, self._summed(map_evidence))

        return PendingStep(evidence, checked)

    def answer(self, fused: Fused) -> WalkStep:
        """The WalkStep of the step fused last (`fused`): where the walk started there, the single search too."""
        search = None if fused.start_terms is None else self.find(fused.hints, fused.start_terms)
        return self._answer(fused, search)

    def _summed(self, map_evidence: float) -> float:
        """log of the sum over the map's standable cells of P(text | cell), from the mean (GridFilter.map_evidence)."""
        return map_evidence + math.log(len(self.filter.index.cells))

    def _answer(self, fused: Fused, search: SearchResult | None) -> WalkStep:
        """The WalkStep of the belief: the search's answer where the walk starts, else the belief's own."""
        assert self.belief is not None
        summary = self.filter.summary(self.belief, None if search is None else search.position_xy)
        # where the walk starts, its answer is the single search's, and so is its calibrated confidence; later
        # steps state the belief's own mass within 10 m
        stated = None if search is None else self.search_path.confidence(search)
        xy = np.array([summary.position_xy] + [(p.x_m, p.y_m) for p in summary.places], dtype=np.float64)
        latlon = [(float(lat), float(lon)) for lat, lon in self.frame.to_latlon(xy)]
        return WalkStep(
            step=self.steps_done,
            lat_deg=latlon[0][0],
            lon_deg=latlon[0][1],
            x_m=summary.position_xy[0],
            y_m=summary.position_xy[1],
            confidence_10m=summary.mass_near if stated is None else stated,
            places=summary.places,
            place_latlon=tuple(latlon[1:]),
            place_count=summary.place_count,
            spread_m=summary.spread_m,
            cells=summary.cells,
            lost=fused.lost,
            map_checked=fused.checked,
            started=search is not None,
            moved_m=fused.step.moved_m,
            hints=fused.hints,
            search=search,
            time_ms=(time.perf_counter() - fused.t0) * 1e3,
            log_evidence=fused.log_evidence,
        )


def read_steps(lines: Iterable[str | bytes]) -> Iterator[tuple[int, Step]]:
    """(line number, step) of JSON lines (blank lines skipped; lines of bytes must be UTF-8); a line that is not
    a step raises UsageError with its number."""
    for number, line in enumerate(lines, start=1):
        if isinstance(line, bytes):
            try:
                line = line.decode("utf-8")
            except UnicodeDecodeError:
                raise UsageError(f"line {number}: not UTF-8 text") from None
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except json.JSONDecodeError as exc:
            raise UsageError(f"line {number}: not JSON ({exc.msg})") from None
        try:
            yield number, step_of_record(record)
        except UsageError as exc:
            raise UsageError(f"line {number}: {exc}") from None
