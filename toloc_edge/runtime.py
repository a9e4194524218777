"""The on-device localizer: text -> five hints -> d_T -> top-K tiles -> TOA offset -> x, y -> lat, lon.

`Localizer` is a thin façade: it reads the hints, asks the search path (toloc_edge.search_path) for a place and
the learned path (toloc_edge.learned_path) for what the answer needs, and turns the result into an Answer
(toloc_edge.answer) in lat/lon. One loaded Localizer may answer from many threads at once: after construction
nothing it holds is mutated except what each path creates lazily under a lock, and onnxruntime's `run` is
thread-safe.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any, Literal, overload

import numpy as np

from toloc_edge.answer import METHODS, STAGES, Answer, Candidate, StageClock, answer_record
from toloc_edge.bundle import schema
from toloc_edge.bundle.reader import Bundle, open_bundle
from toloc_edge.bundle.region import is_index
from toloc_edge.errors import BundleError, UsageError
from toloc_edge.hints import HintReader, Hints
from toloc_edge.learned_path import LearnedPath
from toloc_edge.likelihood_search import StatementTerms
from toloc_edge.motion import MotionModel
from toloc_edge.place_search import DescriptionIndex, SearchResult
from toloc_edge.search_path import SearchPath, confidence_features
from toloc_edge.sessions import DEFAULT_THREADS, LazySession
from toloc_edge.shipped import resolve_bundle
from toloc_edge.tile_geo import TileGeo
from toloc_edge.token_ids import BundleTokenizer
from toloc_edge.walk import GridFilter
from toloc_edge.walk_path import Step, Tracker, WalkStep

if TYPE_CHECKING:
    from toloc_edge.region_localizer import RegionLocalizer
    from toloc_edge.retrieval import Descriptors, DescriptorScan

__all__ = [
    "METHODS",
    "STAGES",
    "Answer",
    "Candidate",
    "Localizer",
    "answer_record",
    "confidence_features",
]


BATCH_ERRORS = ("raise", "return")


@dataclass(frozen=True, eq=False)
class PreparedQuery:
    """A query read by Localizer.prepare, for Localizer.answer: its hints, the learned top-K tiles to report, the
    search's per-list terms (None when the query is not answered by search: method "toa", or no description
    grid) and the clock its stages are timed on."""

    hints: Hints
    top_k_tiles: int
    terms: StatementTerms | None
    clock: StageClock

    @property
    def best_bound(self) -> float:
        """An upper bound of the best log-likelihood the search can find on this map (+inf without a search)."""
        return math.inf if self.terms is None else self.terms.best_bound


class Localizer:
    """A loaded bundle ready to localize text; build it once per process and share it between threads.

    `with Localizer.open(path) as localizer:` closes it at the end (or call close()): the bundle's mapping and the
    sessions are released, and a closed Localizer refuses to localize (UsageError).
    """

    def __init__(self, bundle: Bundle, threads: int = DEFAULT_THREADS) -> None:
        self.bundle = bundle
        self.threads = threads
        try:
            self.reader = HintReader(bundle.manifest["templates"])
        except (KeyError, TypeError, ValueError) as exc:
            raise BundleError(f"bundle manifest lacks a usable templates/tokenizer entry: {exc}") from exc
        learned = self.learned_path = LearnedPath(bundle, self.reader, threads)
        self.search_path = SearchPath(bundle, self.reader, learned.centres_xy_m, lambda: learned.d_o)
        self.frame = bundle.frame
        self.geo = TileGeo(self.frame, np.asarray(bundle.array(schema.TILE_CENTRES), dtype=np.float64))
        self.closed = False
        self._grid_filter: GridFilter | None = None

    @classmethod
    def open(cls, path: str | Path | None = None, threads: int = DEFAULT_THREADS) -> Localizer | RegionLocalizer:
        """Open and verify the bundle at `path` (None: the one shipped in the package), then build a Localizer; a
        region index (toloc_edge.bundle.region) gives a RegionLocalizer over its shards instead, none opened yet."""
        where = resolve_bundle(path)
        if is_index(where):
            from toloc_edge.region_localizer import RegionLocalizer

            return RegionLocalizer.open(where, threads=threads)
        return cls(open_bundle(where), threads=threads)

    def close(self) -> None:
        """Release the sessions, descriptors, index and the bundle's mapping; later localize calls are refused."""
        self.closed = True
        self.learned_path.close()
        self.search_path.close()
        self.bundle.close()

    def __enter__(self) -> Localizer:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    # What callers read of the two paths, named where they always were.
    @property
    def tokenizer(self) -> BundleTokenizer:
        """The bundle's tokenizer."""
        return self.learned_path.tokenizer

    @property
    def centres_xy_m(self) -> np.ndarray:
        """[Z, 2] centres of the database rows in the local frame (every tile unless restricted)."""
        return self.learned_path.centres_xy_m

    @property
    def d_o(self) -> Descriptors:
        """[Z, D] float32 unit tile descriptors of the database (LearnedPath.d_o)."""
        return self.learned_path.d_o

    @property
    def scan(self) -> DescriptorScan:
        """The top-k scan over d_O."""
        return self.learned_path.scan

    @property
    def text_session(self) -> LazySession:
        """The text graph's session for batches."""
        return self.learned_path.text_session

    @property
    def text_session_1(self) -> LazySession:
        """The text graph's session for one query."""
        return self.learned_path.text_session_1

    @property
    def toa_session(self) -> LazySession:
        """The TOA graph's session for batches."""
        return self.learned_path.toa_session

    @property
    def joined_session_1(self) -> LazySession | None:
        """The joined session of one query, where the bundle allows one."""
        return self.learned_path.joined_session_1

    @property
    def can_search(self) -> bool:
        """Whether the bundle carries the description grid that the place search needs."""
        return self.search_path.can_search

    @property
    def prior_temperature(self) -> float:
        """The temperature of the learned prior between equally good places (settable, for calibration)."""
        return self.search_path.prior_temperature

    @prior_temperature.setter
    def prior_temperature(self, value: float) -> None:
        self.search_path.prior_temperature = value

    def encode(self, token_ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Text graph on token ids [B, 5, L] -> (d_T [B, D], hint_tokens [B, 5, H]) (LearnedPath.encode)."""
        return self.learned_path.encode(token_ids)

    def offsets(self, d_t: np.ndarray, hint_tokens: np.ndarray, tiles: np.ndarray) -> np.ndarray:
        """TOA graph on each query's database row `tiles` [B] -> offset_m [B, 2] (LearnedPath.offsets)."""
        return self.learned_path.offsets(d_t, hint_tokens, tiles)

    def trim_padding(self, token_ids: np.ndarray) -> np.ndarray:
        """Ids cut to the longest hint where padding is inert (LearnedPath.trim_padding)."""
        return self.learned_path.trim_padding(token_ids)

    def index(self) -> DescriptionIndex:
        """The bundle's description grid as a search index (SearchPath.index)."""
        return self.search_path.index()

    def find(self, hints: Hints, text_descriptor: Callable[[], np.ndarray] | None) -> SearchResult | None:
        """The place search of parsed hints (SearchPath.find)."""
        return self.search_path.find(hints, text_descriptor)

    def confidence(self, found: SearchResult) -> float | None:
        """Calibrated P(within 10 m) of a search answer (SearchPath.confidence)."""
        return self.search_path.confidence(found)

    def restrict_database(self, mask: np.ndarray) -> None:
        """Retrieve and place answers only among tiles where `mask` [Z] is true (one split, for evaluation);
        not thread-safe."""
        self.learned_path.restrict(mask)
        self.search_path.restrict(self.learned_path.centres_xy_m)

    def warm_up(self) -> None:
        """Create the single-query sessions, the widened descriptors, the per-tile geo terms and the description
        grid now (else the first query pays)."""
        self.learned_path.warm_up()
        self.geo.precompute()
        if self.can_search:
            self.index()

    def localize(self, text: str, top_k_tiles: int = 0, method: str = "search") -> Answer:
        """Localize one query text; refuses text without a hint (UsageError).

        method "search" (the default, when the bundle has a description grid): the point of the whole grid with
        the most posterior mass within 10 m under the observer model, the learned similarity weighing the
        candidates where several places fit equally (toloc_edge.likelihood_search); the text graph runs only
        when several places tie or tiles are asked for.
        "toa": the paper's path, retrieval then TOA on the top-1 tile. `top_k_tiles`: the learned top-K tiles
        to report in Answer.candidates (0: none). A text that is not a str, an unknown method or a negative
        `top_k_tiles` is refused (UsageError), as is any call after close().
        """
        return self.answer(self.prepare(text, top_k_tiles, method))

    def prepare(self, text: str, top_k_tiles: int = 0, method: str = "search") -> PreparedQuery:
        """The first half of localize: the text read and, for the search, its per-list terms with the upper bound
        of its best log-likelihood on this map (what a region compares before it searches a shard); refused as
        localize refuses."""
        self._check_query(text, top_k_tiles, method)
        clock = StageClock()
        hints = self.reader.read(text)
        clock.lap("hints")
        terms = self.search_path.terms(hints) if method == "search" and self.can_search else None
        clock.lap("search")
        return PreparedQuery(hints, top_k_tiles, terms, clock)

    def answer(self, query: PreparedQuery) -> Answer:
        """The second half of localize: the answer of a prepared query (made by this Localizer's prepare, answered
        once). The time between the two halves counts in no stage, only in the total."""
        hints, top_k_tiles, clock = query.hints, query.top_k_tiles, query.clock
        if self.closed:
            raise UsageError("this Localizer is closed; open the bundle again")
        clock.lap(None)
        stages = self.learned_path.stages(hints, clock)
        found = (
            self.search_path.find(hints, lambda: stages.text(during="search")[0][0], query.terms)
            if query.terms is not None
            else None
        )
        clock.lap("search")
        clock.zero("joined_graph")
        clock.zero("toa")
        tile_ids = self.learned_path.tile_ids
        if found is None:
            row, offset = stages.answer(top_k_tiles)
            place_latlon: tuple[tuple[float, float], ...] = ()
        else:  # the answer is places[0]: one nearest-tile lookup serves every place
            place_rows, place_latlon = self.places_geo(found)
            row = place_rows[0]
            offset = np.asarray(found.position_xy) - self.centres_xy_m[row]
            clock.lap("toa")
        candidates = stages.candidates(top_k_tiles) if top_k_tiles > 0 else ()
        clock.lap(None)
        xy = self.centres_xy_m[row] + offset
        if found is None:
            lat, lon = self.geo.latlon(int(tile_ids[row]), offset)
            confidence = None
        else:
            (lat, lon), confidence = place_latlon[0], self.search_path.confidence(found)
        clock.lap(None)
        return Answer(
            lat_deg=float(lat),
            lon_deg=float(lon),
            x_m=float(xy[0]),
            y_m=float(xy[1]),
            offset_m=(float(offset[0]), float(offset[1])),
            candidates=candidates,
            hints=hints,
            timings_ms=clock.done(),
            answered_by="search" if found is not None else "toa",
            search=found,
            answer_tile=int(tile_ids[row]),
            confidence_10m=confidence,
            place_latlon=place_latlon,
        )

    def _check_query(self, text: object, top_k_tiles: object, method: object) -> None:
        """Refuse (UsageError) what localize cannot answer, before any stage runs."""
        if self.closed:
            raise UsageError("this Localizer is closed; open the bundle again")
        if not isinstance(text, str):
            raise UsageError(f"query text must be a str, not {type(text).__name__}")
        if method not in METHODS:
            raise UsageError(f"method must be one of {', '.join(METHODS)}, not {method!r}")
        if isinstance(top_k_tiles, bool) or not isinstance(top_k_tiles, int | np.integer) or top_k_tiles < 0:
            raise UsageError(f"top_k_tiles must be a whole number >= 0, not {top_k_tiles!r}")

    @overload
    def localize_batch(
        self, texts: Sequence[str], top_k_tiles: int = ..., method: str = ..., errors: Literal["raise"] = ...
    ) -> list[Answer]: ...

    @overload
    def localize_batch(
        self, texts: Sequence[str], top_k_tiles: int = ..., method: str = ..., *, errors: Literal["return"]
    ) -> list[Answer | UsageError]: ...

    def localize_batch(
        self,
        texts: Sequence[str],
        top_k_tiles: int = 0,
        method: str = "search",
        errors: Literal["raise", "return"] = "raise",
    ) -> list[Answer] | list[Answer | UsageError]:
        """localize() of each text, in order.

        errors "raise": the first refused text (no hint, not a str) raises its UsageError, naming its index, and
        no answer is returned. errors "return": a refused text's place in the list holds its UsageError instead of
        an Answer, so one bad text does not lose the batch (`isinstance(item, Answer)` tells them apart).
        Arguments that hold for the whole batch (method, top_k_tiles) are refused before any text either way.
        """
        if errors not in BATCH_ERRORS:
            raise UsageError(f"errors must be one of {', '.join(BATCH_ERRORS)}, not {errors!r}")
        if isinstance(texts, str):
            raise UsageError("localize_batch takes a sequence of texts, not one str: use localize")
        self._check_query("", top_k_tiles, method)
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
        """Fuse a walk (toloc_edge.walk_path): steps are Step or {"text": ..., "moved_m": [east, north]} (or
        "moved": "30 m east"); one WalkStep per step, yielded as each is answered, the first as `localize`
        answers its text. A step that cannot be read raises UsageError naming it. `motion`: the motion model
        (default: MotionNoise's odometry noise)."""
        return self.walk(motion).track(steps)

    def walk(self, motion: MotionModel | None = None) -> Tracker:
        """A new walk to feed step by step (Tracker.step); BundleError for a bundle without a description grid."""
        if self.closed:
            raise UsageError("this Localizer is closed; open the bundle again")
        if not self.can_search:
            raise BundleError("this bundle carries no description grid; a walk needs one")
        if self._grid_filter is None:
            self._grid_filter = GridFilter(self.index())
        read, find = self.reader.read, self._find_as_localize
        return Tracker(self.search_path, self.frame, read, find, motion, self._grid_filter)

    def _find_as_localize(self, hints: Hints, terms: StatementTerms | None = None) -> SearchResult | None:
        """The search of parsed hints with the prior `localize` gives it (the text graph runs only on a tie);
        `terms`: the hints' per-list terms, made already."""
        stages = self.learned_path.stages(hints, StageClock())
        return self.search_path.find(hints, lambda: stages.text(during="search")[0][0], terms)

    def places_geo(self, found: SearchResult) -> tuple[list[int], tuple[tuple[float, float], ...]]:
        """Each place's nearest tile (database row) and its (lat, lon) by the expansion around that tile."""
        rows, offsets = self.search_path.place_rows(found)
        latlon = self.geo.latlon_many(self.learned_path.tile_ids[rows].tolist(), offsets)
        return rows.tolist(), tuple(latlon)

    def predict_batch(
        self, sentence_sets: Sequence[Sequence[str]], k: int, method: str = "toa"
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[SearchResult | None]]:
        """Batched pipeline for evaluation: (top-k indices [B, k], scores [B, k], predicted xy [B, 2], the
        search result of each query under methods "search" and "hints" (None where TOA answered)).

        Each query's sentences are read as `localize` reads its text (a sentence left out, or "", is not said);
        the learned path gets the reader's canonical sentences."""
        learned = self.learned_path
        hints = [self.reader.read(" ".join(sentences)) for sentences in sentence_sets]
        canonical = [h.sentences for h in hints]
        d_t, hint_tokens = learned.encode(learned.token_ids(canonical, learned.text_session.get()))
        idx, scores = learned.scan.top_k(d_t, k)
        xy = learned.centres_xy_m[idx[:, 0]] + learned.offsets(d_t, hint_tokens, idx[:, 0])
        found: list[SearchResult | None] = [None] * len(sentence_sets)
        if method in ("search", "hints") and self.can_search:
            for q, read in enumerate(hints):
                descriptor = (lambda row=d_t[q]: row) if method == "search" else None
                result = self.search_path.find(read, descriptor)
                if result is not None:
                    xy[q] = result.position_xy
                found[q] = result
        return idx[:, :k], scores[:, :k], xy, found
