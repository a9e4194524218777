"""Localize over a region index: every shard (or those near a point) answers, and the most likely shard's answer wins.

Each shard is a Localizer of its own bundle, opened (memory-mapped) on first use and checked against its index
entry (toloc_edge.bundle.region.open_shard). A query runs each shard's default search; `answer.search.score` is the
log-likelihood of the shard's best description under the observer model, comparable across shards because they
share the model, the templates and the observer styles (checked as each shard opens).

Each shard first bounds the best log-likelihood its descriptions could reach (Localizer.prepare); the shards are
searched from the highest bound down, and one whose bound lies more than TIE_NATS below the best found so far is
not searched, as it could neither answer nor fit equally (so the answer is the exhaustive scan's). Before a shard
after the first is searched, its descriptions' own bound (DescriptionScorer.description_bound: tighter, one gather
per direction) is compared the same way.

How the shards' answers combine (the one home of this rule):
- the shard whose best log-likelihood is highest answers; shards within TIE_NATS of it fit equally well;
- among those, each shard's posterior mass is its count of tied grid positions (a uniform prior over positions,
  every tied position carrying the same likelihood); the shard with the most answers (ties: index order);
- the places and positions that fit equally are counted over all tied shards, and the answering shard's
  calibrated P(within 10 m) is multiplied by its share of that mass (the chance that the right shard answered);
- a shard without a description grid (or `method="toa"`) is compared by its learned top-1 cosine instead, and only
  when no shard answered by search.
A missing or corrupt shard is refused (BundleError naming it) or, with `skip_bad_shards`, left out and listed in
each answer's `region.skipped_shards`.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from types import TracebackType
from typing import Any

from toloc_edge.answer import Answer
from toloc_edge.bundle.region import RegionIndex, Shard, open_shard, read_index
from toloc_edge.errors import BundleError, UsageError
from toloc_edge.likelihood_search import TIE_NATS
from toloc_edge.motion import MotionModel
from toloc_edge.region_walk import RegionWalk
from toloc_edge.runtime import BATCH_ERRORS, Localizer, PreparedQuery
from toloc_edge.sessions import DEFAULT_THREADS
from toloc_edge.walk_path import Step, WalkStep

EARTH_RADIUS_KM = 6371.0088
# what SearchResult.picked_by says when the shard with the most tied positions was chosen among equal shards
PICKED_BY_SHARD_SIZE = "shard size"


@dataclass(frozen=True)
class ShardFit:
    """One shard that fits a query as well as the answer: its id, places and positions that fit, its share of
    the region's posterior mass, and where its best place lies."""

    shard: str
    places: int
    positions: int
    share: float
    lat_deg: float
    lon_deg: float


@dataclass(frozen=True)
class RegionFit:
    """What a region answer adds to a shard's Answer: the answering shard, every shard fitting equally (the
    answering one first), the shards skipped as missing or corrupt (`skip_bad_shards`) and how many shards were
    searched (the others' bounds could not reach the answer)."""

    shard: str
    fitting: tuple[ShardFit, ...]
    skipped_shards: tuple[str, ...]
    searched_shards: int

    def record(self) -> dict[str, Any]:
        """The JSON keys a region answer adds to `localize --json`'s record."""
        return {
            "shard": self.shard,
            "shards_fitting_equally": [
                {
                    "shard": f.shard,
                    "places": f.places,
                    "positions": f.positions,
                    "share": round(f.share, 4),
                    "lat_deg": round(f.lat_deg, 7),
                    "lon_deg": round(f.lon_deg, 7),
                }
                for f in self.fitting
            ],
            "skipped_shards": list(self.skipped_shards),
            "searched_shards": self.searched_shards,
        }


def distance_to_bounds_km(lat_deg: float, lon_deg: float, bounds_deg: dict[str, float]) -> float:
    """Great-circle distance from a point to the nearest point of a lat/lon box (0 inside it)."""
    lat = min(max(lat_deg, bounds_deg["lat_min_deg"]), bounds_deg["lat_max_deg"])
    lon = min(max(lon_deg, bounds_deg["lon_min_deg"]), bounds_deg["lon_max_deg"])
    return haversine_km(lat_deg, lon_deg, lat, lon)


def haversine_km(lat0_deg: float, lon0_deg: float, lat1_deg: float, lon1_deg: float) -> float:
    """Great-circle distance between two points on a spherical Earth."""
    p0, p1 = math.radians(lat0_deg), math.radians(lat1_deg)
    dp, dl = p1 - p0, math.radians(lon1_deg - lon0_deg)
    h = math.sin(dp / 2) ** 2 + math.cos(p0) * math.cos(p1) * math.sin(dl / 2) ** 2
    return 2.0 * EARTH_RADIUS_KM * math.asin(min(1.0, math.sqrt(h)))


def shards_near(index: RegionIndex, lat_deg: float, lon_deg: float, radius_km: float) -> tuple[Shard, ...]:
    """The shards whose lat/lon bounds come within `radius_km` of the point; UsageError when none does."""
    if not (-90.0 <= lat_deg <= 90.0 and -180.0 <= lon_deg <= 180.0) or not radius_km > 0:
        raise UsageError(f"--near needs a latitude, longitude and a radius > 0, not {lat_deg}, {lon_deg}, {radius_km}")
    near = tuple(s for s in index.shards if distance_to_bounds_km(lat_deg, lon_deg, s.bounds_deg) <= radius_km)
    if not near:
        raise UsageError(f"no shard of {index.path} lies within {radius_km:g} km of {lat_deg:g}, {lon_deg:g}")
    return near


class RegionLocalizer:
    """A region index ready to localize text over its shards; shareable between threads like a Localizer.

    Nothing is read at open but the index; each shard opens on the first query that needs it.
    """

    def __init__(
        self,
        index: RegionIndex,
        shards: Sequence[Shard] | None = None,
        threads: int = DEFAULT_THREADS,
        skip_bad_shards: bool = False,
        exhaustive: bool = False,
    ) -> None:
        self.index = index
        self.exhaustive = exhaustive
        self.shards = tuple(index.shards if shards is None else shards)
        self.threads = threads
        self.skip_bad_shards = skip_bad_shards
        self.skipped: dict[str, str] = {}  # shard id -> the one line that refused it
        self.closed = False
        self._open: dict[str, Localizer] = {}
        self._observer: object = None
        self._lock = threading.RLock()  # _bad runs under it from _usable, and alone from localize

    @classmethod
    def open(
        cls,
        path: str | Path,
        threads: int = DEFAULT_THREADS,
        near: tuple[float, float] | None = None,
        radius_km: float | None = None,
        skip_bad_shards: bool = False,
        exhaustive: bool = False,
    ) -> RegionLocalizer:
        """Read the index at `path` (no shard is opened yet); `near` (lat, lon) with `radius_km` keeps only the
        shards whose bounds come that close; `exhaustive` searches every shard (no bound skips one)."""
        index = read_index(path)
        if (near is None) != (radius_km is None):
            raise UsageError("--near LAT,LON and --radius-km R go together")
        shards = None if near is None or radius_km is None else shards_near(index, *near, radius_km)
        return cls(index, shards, threads=threads, skip_bad_shards=skip_bad_shards, exhaustive=exhaustive)

    def close(self) -> None:
        """Close every opened shard; later localize calls are refused."""
        with self._lock:
            self.closed = True
            for localizer in self._open.values():
                localizer.close()
            self._open.clear()

    def __enter__(self) -> RegionLocalizer:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    @property
    def can_search(self) -> bool:
        """Whether any usable shard carries a description grid (opens the shards)."""
        return any(localizer.can_search for _, localizer in self._usable())

    @property
    def tile_size_m(self) -> float:
        """The tile size the shared model's shards are cut in (from the first usable shard)."""
        for _, localizer in self._usable():
            return float(localizer.bundle.manifest["tile_size_m"])
        raise self._none_usable()

    def warm_up(self) -> None:
        """Open every shard and warm it (else the first query pays)."""
        for _, localizer in self._usable():
            localizer.warm_up()

    def localize(self, text: str, top_k_tiles: int = 0, method: str = "search") -> Answer:
        """Localize one query over the shards (see the module docstring for how their answers combine); the
        arguments and refusals are Localizer.localize's.

        Every shard first bounds the best log-likelihood it could give (Localizer.prepare: one pass over its
        lists); the shards are searched from the highest bound down, and a shard whose bound (or, after the first,
        its descriptions' own bound) lies below the best found so far by more than TIE_NATS cannot fit as well as
        the answer, so it is not searched (the answer is the exhaustive scan's; `exhaustive` searches every shard
        anyway)."""
        k = top_k_tiles if method == "search" else max(top_k_tiles, 1)  # toa shards compare by top-1 cosine
        prepared: list[tuple[int, Shard, Localizer, PreparedQuery]] = []
        for i, (shard, localizer) in enumerate(self._usable()):
            try:
                prepared.append((i, shard, localizer, localizer.prepare(text, top_k_tiles=k, method=method)))
            except BundleError as exc:  # a payload found corrupt on first use
                self._bad(shard, f"region shard {shard.id!r}: {exc}")
        prepared.sort(key=lambda p: -p[3].best_bound)  # stable: index order among equal bounds
        answers: list[tuple[int, Shard, Answer]] = []
        best = -math.inf
        for i, shard, localizer, query in prepared:
            if not self.exhaustive and query.best_bound < best - TIE_NATS:
                continue
            # a shard after the first: its descriptions' own bound, tighter, before its whole search
            if (
                not self.exhaustive
                and answers
                and query.terms is not None
                and localizer.search_path.scorer().description_bound(query.terms) < best - TIE_NATS
            ):
                continue
            try:
                answer = localizer.answer(query)
            except BundleError as exc:
                self._bad(shard, f"region shard {shard.id!r}: {exc}")
                continue
            if answer.search is not None:
                best = max(best, answer.search.score)
            answers.append((i, shard, replace(answer, candidates=answer.candidates[:top_k_tiles])))
        if not answers:
            raise self._none_usable()
        answers.sort(key=lambda a: a[0])
        skipped = tuple(self.skipped)
        searched = [(s, a) for _, s, a in answers if a.search is not None]
        if not searched:
            _, shard, answer = max(answers, key=lambda a: a[2].top.score if a[2].top else -math.inf)
            fit = ShardFit(shard.id, 1, 1, 1.0, answer.lat_deg, answer.lon_deg)
            return replace(answer, region=RegionFit(shard.id, (fit,), skipped, len(answers)))
        return combine_answers(searched, skipped, len(answers))

    def localize_batch(
        self, texts: Sequence[str], top_k_tiles: int = 0, method: str = "search", errors: str = "raise"
    ) -> list[Answer | UsageError]:
        """localize() of each text, in order; `errors` as Localizer.localize_batch's ("raise": the first refused
        text raises its UsageError naming its index; "return": its place holds the UsageError)."""
        if errors not in BATCH_ERRORS:
            raise UsageError(f"errors must be one of {', '.join(BATCH_ERRORS)}, not {errors!r}")
        if isinstance(texts, str):
            raise UsageError("localize_batch takes a sequence of texts, not one str: use localize")
        out: list[Answer | UsageError] = []
        for i, text in enumerate(texts):
            try:
                out.append(self.localize(text, top_k_tiles, method))
            except UsageError as exc:
                if errors == "raise":
                    raise UsageError(f"text {i}: {exc}") from exc
                out.append(exc)
        return out

    def track(self, steps: Iterable[Step | dict[str, Any]], motion: MotionModel | None = None) -> Iterator[WalkStep]:
        """Fuse a walk over the region (toloc_edge.region_walk), as Localizer.track does on one bundle; each step
        also names the shard that answers and the shards still in play."""
        return self.walk(motion).track(steps)

    def walk(self, motion: MotionModel | None = None) -> RegionWalk:
        """A new walk over the region to feed step by step (RegionWalk.step)."""
        if self.closed:
            raise UsageError("this Localizer is closed; open the region index again")
        return RegionWalk(self, motion)

    def shard_localizers(self) -> dict[str, Localizer]:
        """Every usable shard's Localizer by shard id (opened on first need)."""
        return {shard.id: localizer for shard, localizer in self._usable()}

    def _usable(self) -> list[tuple[Shard, Localizer]]:
        """The selected shards that open, in index order, each opened on first need (a bad one is refused or,
        with skip_bad_shards, skipped)."""
        if self.closed:
            raise UsageError("this Localizer is closed; open the region index again")
        usable = []
        with self._lock:
            for shard in self.shards:
                if shard.id in self.skipped:
                    continue
                if shard.id not in self._open:
                    try:
                        self._open[shard.id] = self._open_one(shard)
                    except BundleError as exc:
                        self._bad(shard, str(exc))
                        continue
                usable.append((shard, self._open[shard.id]))
        return usable

    def _open_one(self, shard: Shard) -> Localizer:
        """A shard's Localizer, refused unless its observer styles are the region's (else scores do not compare)."""
        bundle = open_shard(self.index, shard)
        observer = bundle.manifest.get("observer")
        if self._open and observer != self._observer:
            bundle.close()
            raise BundleError(f"region shard {shard.id!r} carries other observer styles than the region's")
        self._observer = observer
        try:
            return Localizer(bundle, threads=self.threads)
        except BundleError as exc:
            bundle.close()
            raise BundleError(f"region shard {shard.id!r}: {exc}") from None

    def _bad(self, shard: Shard, line: str) -> None:
        """Refuse a bad shard, or skip it from now on when skip_bad_shards."""
        if not self.skip_bad_shards:
            raise BundleError(line)
        with self._lock:
            self.skipped[shard.id] = line
            bad = self._open.pop(shard.id, None)
        if bad is not None:
            bad.close()

    def _none_usable(self) -> BundleError:
        return BundleError(f"no shard of {self.index.path} could be used: {'; '.join(self.skipped.values())}")


def combine_answers(searched: list[tuple[Shard, Answer]], skipped: tuple[str, ...], searched_shards: int) -> Answer:
    """The region answer from the shards' search answers, in index order (the rule in the module docstring);
    `skipped`: the shards left out, as the answer lists them; `searched_shards`: how many were searched."""
    best = max(a.search.score for _, a in searched if a.search is not None)
    tied = [(s, a, a.search) for s, a in searched if a.search is not None and a.search.score >= best - TIE_NATS]
    mass = sum(found.tied_cells for _, _, found in tied)
    tied.sort(key=lambda t: -t[2].tied_cells)  # stable: index order among equals
    shard, answer, found = tied[0]
    fitting = tuple(
        ShardFit(s.id, f.place_count, f.tied_cells, f.tied_cells / mass, a.lat_deg, a.lon_deg) for s, a, f in tied
    )
    share = fitting[0].share
    spread_m = max(
        [f.spread_m for _, _, f in tied]
        + [1e3 * haversine_km(answer.lat_deg, answer.lon_deg, a.lat_deg, a.lon_deg) for _, a, _ in tied[1:]]
    )
    region_found = replace(
        found,
        tied_cells=mass,
        place_count=sum(f.place_count for _, _, f in tied),
        spread_m=spread_m,
        picked_by=found.picked_by if len(tied) == 1 else PICKED_BY_SHARD_SIZE,
    )
    confidence = None if answer.confidence_10m is None else answer.confidence_10m * share
    return replace(
        answer,
        search=region_found,
        confidence_10m=confidence,
        region=RegionFit(shard.id, fitting, skipped, searched_shards),
    )
