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
Starting costs the likelihood of the text over every shard's map (not bounded as a single region query is: a
walk needs the likelihood mass of each, not only the best description); only the answering shard runs the single
search and sums up its belief (Tracker.fuse, then Tracker.answer). Later steps run a shard's lost test (the text
over its whole map) heaviest shard first, and not at all for a shard that a shard keeping the walk already
outweighs below SHARD_MIN_SHARE: it leaves either way.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable, Iterator
from dataclasses import replace
from typing import TYPE_CHECKING, Any

from toloc_edge.motion import MotionModel
from toloc_edge.walk_path import Fused, Step, Tracker, WalkStep, track_steps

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
        pending = {shard: walk.fuse_pending(step) for shard, (walk, _) in self.walks.items()}
        weights = {shard: self.walks[shard][1] + pending[shard].log_evidence for shard in pending}
        fused: dict[str, Fused] = {}
        top = None  # the weight of the heaviest shard that keeps the walk (not lost), once one is found
        for shard in sorted(weights, key=lambda s: -weights[s]):
            if top is not None and weights[shard] < top + math.log(SHARD_MIN_SHARE):
                continue  # it leaves whatever its lost test would say: its share is below SHARD_MIN_SHARE
            fused[shard] = pending[shard].finish()
            if top is None and not fused[shard].lost:
                top = weights[shard]
        kept = [shard for shard in self.walks if shard in fused and not fused[shard].lost]
        if kept:
            self.walks = {shard: (self.walks[shard][0], weights[shard]) for shard in kept}
            out = self._answer(fused)
        else:
            out = self._start(step, lost=bool(self.walks))
        self.steps_done += 1
        return replace(out, step=self.steps_done, moved_m=step.moved_m, time_ms=(time.perf_counter() - start) * 1e3)

    def _start(self, step: Step, lost: bool) -> WalkStep:
        """The walk from this description alone, in every usable shard, each weighted by its evidence."""
        self.walks, fused = {}, {}
        for shard, localizer in self.region.shard_localizers().items():
            walk = localizer.walk(self.motion)
            fused[shard] = walk.fuse(Step(step.text, None))
            self.walks[shard] = (walk, fused[shard].log_evidence)
        return replace(self._answer(fused), lost=lost, started=True)

    def _answer(self, fused: dict[str, Fused]) -> WalkStep:
        """The heaviest shard's answer (the only shard that answers), its confidence times the shard's share;
        shards below SHARD_MIN_SHARE leave."""
        top = max(log_weight for _, log_weight in self.walks.values())
        total = sum(math.exp(log_weight - top) for _, log_weight in self.walks.values())
        shares = {shard: math.exp(log_weight - top) / total for shard, (_, log_weight) in self.walks.items()}
        for shard in [s for s, share in shares.items() if share < SHARD_MIN_SHARE]:
            self.walks.pop(shard)
            shares.pop(shard)
        order = sorted(shares, key=lambda s: -shares[s])  # stable: the region's order among equal shares
        best = self.walks[order[0]][0].answer(fused[order[0]])
        return replace(
            best,
            confidence_10m=best.confidence_10m * shares[order[0]],
            shard=order[0],
            shard_shares=tuple((shard, shares[shard]) for shard in order),
        )
