"""A walk over a region index: the shards that fit the walk so far, each with its own grid filter and a weight.

A walk starts in every usable shard from its first description (toloc_edge.walk_path.Tracker on the shard's own
description grid), each shard weighted by the sum over its standable cells of P(text | cell): one prior over the
region's cells, so a shard is as likely as the text's likelihood mass on it. Each later step is fused by every
shard's walk, a shard's weight multiplied by how well its belief explains the step (the step's evidence,
log P(text | belief): the same observer model in every shard, so the evidences compare). Shards left below
SHARD_MIN_SHARE of the total leave the walk, and the heaviest shard answers, its confidence times its share (the
chance that the walker is in that shard at all). A shard whose belief the step does not fit (lost) leaves the
walk; when every shard's does, the walk starts again in every shard from that description, and says so. A walk
that crosses from one shard into another is lost there and starts again, the shard it entered among the rest.
Starting costs one search of every shard (not bounded as a single region query is: a walk needs the likelihood
mass of each, not only the best description).
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable, Iterator
from dataclasses import replace
from typing import TYPE_CHECKING, Any

from toloc_edge.motion import MotionModel
from toloc_edge.walk_path import Step, Tracker, WalkStep, track_steps

if TYPE_CHECKING:
    from toloc_edge.region_localizer import RegionLocalizer

# a shard whose share of the walk's probability falls below this leaves it
SHARD_MIN_SHARE = 1e-6


class RegionWalk:
    """One walk over a region index, step by step (the module docstring)."""

    def __init__(self, region: RegionLocalizer, motion: MotionModel | None = None) -> None:
        self.region = region
        self.motion = motion
        self.walks: dict[str, tuple[Tracker, float]] = {}  # shard id -> its walk, the log of its weight
        self.steps_done = 0

    def track(self, steps: Iterable[Step | dict[str, Any]]) -> Iterator[WalkStep]:
        """One WalkStep per step, as each is answered (toloc_edge.walk_path.track_steps)."""
        return track_steps(self, steps)

    def step(self, step: Step) -> WalkStep:
        """Fuse one more step into this walk and answer it (UsageError for a text without a hint); its time_ms is
        that of every shard's step together."""
        start = time.perf_counter()
        stepped = {shard: (walk.step(step), log_weight) for shard, (walk, log_weight) in self.walks.items()}
        kept = {shard: (answered, log_weight) for shard, (answered, log_weight) in stepped.items() if not answered.lost}
        if kept:
            log_weights = {
                shard: log_weight + (0.0 if answered.log_evidence is None else answered.log_evidence)
                for shard, (answered, log_weight) in kept.items()
            }
            answers = {shard: answered for shard, (answered, _) in kept.items()}
            self.walks = {shard: (self.walks[shard][0], log_weights[shard]) for shard in kept}
            out = self._answer(answers, log_weights, step)
        else:
            out = self._start(step, lost=bool(self.walks))
        self.steps_done += 1
        return replace(out, step=self.steps_done, time_ms=(time.perf_counter() - start) * 1e3)

    def _start(self, step: Step, lost: bool) -> WalkStep:
        """The walk from this description alone, in every usable shard, each weighted by its evidence."""
        self.walks, answers = {}, {}
        for shard, localizer in self.region.shard_localizers().items():
            walk = localizer.walk(self.motion)
            answers[shard] = walk.step(Step(step.text, None))
            evidence = answers[shard].log_evidence
            self.walks[shard] = (walk, -math.inf if evidence is None else evidence)
        log_weights = {shard: log_weight for shard, (_, log_weight) in self.walks.items()}
        return replace(self._answer(answers, log_weights, step), lost=lost, started=True)

    def _answer(self, answers: dict[str, WalkStep], log_weights: dict[str, float], step: Step) -> WalkStep:
        """The heaviest shard's step, its confidence times the shard's share; shards below SHARD_MIN_SHARE leave."""
        top = max(log_weights.values())
        total = sum(math.exp(v - top) for v in log_weights.values())
        shares = {shard: math.exp(v - top) / total for shard, v in log_weights.items()}
        for shard in [s for s, share in shares.items() if share < SHARD_MIN_SHARE]:
            self.walks.pop(shard, None)
            shares.pop(shard)
        order = sorted(shares, key=lambda s: -shares[s])  # stable: the region's order among equal shares
        best = answers[order[0]]
        return replace(
            best,
            confidence_10m=best.confidence_10m * shares[order[0]],
            moved_m=step.moved_m,
            shard=order[0],
            shard_shares=tuple((shard, shares[shard]) for shard in order),
        )
