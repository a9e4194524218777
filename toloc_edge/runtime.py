"""The on-device localizer: text -> five hints -> d_T -> top-K tiles -> TOA offset -> x, y -> lat, lon.

One loaded Localizer may answer from many threads at once: after construction nothing it holds is mutated
except the lazily created sessions, which are guarded by a lock, and onnxruntime's `run` is thread-safe.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from toloc_edge.bundle import schema
from toloc_edge.bundle.graphs import check_graph
from toloc_edge.bundle.reader import Bundle, open_bundle
from toloc_edge.errors import BundleError
from toloc_edge.grid_payload import GRID_BLOB, index_of_grid
from toloc_edge.hint_match import encode
from toloc_edge.hints import HintReader, Hints
from toloc_edge.joined_graph import NAME as JOINED_NAME
from toloc_edge.joined_graph import TILE, joined_model
from toloc_edge.place_search import (
    PRIOR_OFF_TEMPERATURE,
    PRIOR_TEMPERATURE,
    DescriptionIndex,
    NearestTile,
    SearchResult,
    search,
)
from toloc_edge.retrieval import DescriptorScan, scans_on_one_thread_fp32, widen_descriptors
from toloc_edge.sessions import DEFAULT_THREADS, LazySession, available_cores
from toloc_edge.shipped import resolve_bundle
from toloc_edge.tile_geo import TileGeo
from toloc_edge.token_ids import BundleTokenizer

if TYPE_CHECKING:
    import onnxruntime as ort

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

    @property
    def top(self) -> Candidate | None:
        """The learned top-1 tile, when tiles were asked for."""
        return self.candidates[0] if self.candidates else None

    def to_dict(self) -> dict[str, Any]:
        """The answer as `localize --json` prints it (JSON-ready, floats rounded, no timings)."""
        return answer_record(self, profile=False)


class Localizer:
    """A loaded bundle ready to localize text; build it once per process and share it between threads."""

    def __init__(self, bundle: Bundle, threads: int = DEFAULT_THREADS) -> None:
        self.bundle = bundle
        self.threads = threads
        # The scan of a large d_O runs between the two graphs, when onnxruntime's threads are idle: it may use
        # every core whatever the graphs' intra-op setting (1M tiles: 42.6 ms on one core, 23.5 on two).
        self.scan_workers = available_cores()
        manifest = bundle.manifest
        try:
            self.reader = HintReader(manifest["templates"])
            tok_json = bundle.blob(schema.TOKENIZER).decode("utf-8")
            self.tokenizer = BundleTokenizer(tok_json, manifest["tokenizer"])
        except (KeyError, TypeError, ValueError) as exc:
            raise BundleError(f"bundle manifest lacks a usable templates/tokenizer entry: {exc}") from exc
        empty = [self.reader.sentence(direction, ()) for direction in self.reader.directions]
        if not self.tokenizer.starts_with_prefix(self.tokenizer.encode([empty])):
            raise BundleError("bundle text graph was exported for hint prefixes its own tokenizer does not produce")
        self.centres_xy_m = np.asarray(bundle.array(schema.TILE_CENTRES), dtype=np.float64)
        self.frame = bundle.frame
        self.geo = TileGeo(self.frame, self.centres_xy_m)
        self._tile_ids = np.arange(len(self.centres_xy_m))
        # d_O widened to float32 and its scan, on first use: the default search without a prior never reads them
        # (10 ms of a fresh `localize` at 10K tiles)
        self._d_o: np.ndarray | None = None
        self._scan: DescriptorScan | None = None
        self._descriptor_lock = threading.Lock()
        self._trim_padding = _padding_is_inert(manifest.get("model_config", {}))
        self._text_length_is_free: bool | None = None
        self._index: DescriptionIndex | None = None
        # whether the bundle carries the description grid that the place search needs
        self.can_search = GRID_BLOB in bundle.names() and "description_grid" in manifest
        self._class_index = {name: i for i, name in enumerate(self.reader.class_names)}
        self._index_lock = threading.Lock()
        self.nearest_tile = NearestTile(self.centres_xy_m)
        self._confidence = manifest.get("confidence")  # checked by the bundle contract on open
        fitted = self._confidence.get("prior_temperature") if isinstance(self._confidence, dict) else None
        self.prior_temperature = float(fitted) if fitted is not None else PRIOR_TEMPERATURE
        self._graph_dims: dict[str, int] = {}
        # One session per graph for batches, and one with the batch axis fixed to 1 for single queries: fixed, the
        # optimizer folds the graph's shape arithmetic (about 40 % fewer nodes).
        self.text_session = self._session(schema.TEXT_GRAPH, None)
        self.toa_session = self._session(schema.TOA_GRAPH, None)
        self.text_session_1 = self._session(schema.TEXT_GRAPH, 1)
        self.toa_session_1 = self._session(schema.TOA_GRAPH, 1)
        self.joined_session_1 = self._joined_session()

    def _session(self, name: str, batch: int | None) -> LazySession:
        """A lazy session for one graph (its batch axis fixed to `batch` unless None), its signature checked
        against the bundle when it is created."""
        bound = self._graph_dims
        return LazySession(
            lambda: self.bundle.blob(name),
            self.threads,
            name,
            lambda s: check_graph(self.bundle, name, s, bound, batch),
            fixed_dims=None if batch is None else {schema.BATCH_AXIS: batch},
        )

    def _joined_session(self) -> LazySession | None:
        """The paper's path of one query in one session (toloc_edge.joined_graph), or None where the bundle's
        graphs predate schema 2.4 (their names may clash) or the scan is not a one-thread fp32 scan (large d_O:
        the int8 and parallel scans stay outside any graph)."""
        minor = self.bundle.manifest["schema_version"][1]
        rows, dim = len(self._tile_ids), self.bundle.payload(schema.D_O).shape[1]
        if minor < 4 or not scans_on_one_thread_fp32(rows, dim):
            return None
        bound = self._graph_dims
        parts: list[tuple[bytes, dict[str, np.ndarray]]] = []

        def build() -> tuple[bytes, dict[str, np.ndarray]]:
            if not parts:
                # joined_model copies the graphs' nodes without parsing them: each graph must first load on its own,
                # so this path refuses every bundle that the three sessions and `bundle verify` refuse
                self.text_session_1.get()
                self.toa_session_1.get()
                parts.append(self._joined_parts())
            return parts[0]

        return LazySession(
            lambda: build()[0],
            self.threads,
            JOINED_NAME,
            lambda s: check_graph(self.bundle, JOINED_NAME, s, bound, 1),
            fixed_dims={schema.BATCH_AXIS: 1},
            external=lambda: build()[1],
        )

    def _joined_parts(self) -> tuple[bytes, dict[str, np.ndarray]]:
        """The joined graph over this localizer's database rows, and the arrays behind it."""
        bundle, rows = self.bundle, self._tile_ids
        whole = len(rows) == bundle.num_tiles
        memory = bundle.array(schema.PE_MEMORY)
        scale = bundle.array(schema.PE_MEMORY_SCALE) if schema.PE_MEMORY_SCALE in bundle.names() else None
        books = bundle.stacked_codebooks()[0] if schema.PE_MEMORY_CODEBOOK in bundle.names() else None
        if not whole:
            memory = np.ascontiguousarray(memory[rows])
            scale = None if scale is None else np.ascontiguousarray(scale[rows])
        try:
            return joined_model(
                bundle.blob(schema.TEXT_GRAPH),
                bundle.blob(schema.TOA_GRAPH),
                np.ascontiguousarray(self.d_o.T),
                memory,
                scale,
                books,
            )
        except ValueError as exc:
            raise BundleError(f"bundle graphs cannot be joined: {exc}") from None

    @classmethod
    def open(cls, path: str | Path | None = None, threads: int = DEFAULT_THREADS) -> Localizer:
        """Open and verify the bundle at `path` (None: the one shipped in the package), then build a Localizer."""
        return cls(open_bundle(resolve_bundle(path)), threads=threads)

    def _descriptors(self) -> tuple[np.ndarray, DescriptorScan]:
        """(d_O widened to float32, its scan), built together once on first use; no lock once built."""
        if self._scan is None:
            with self._descriptor_lock:
                if self._scan is None:
                    self._d_o = widen_descriptors(self.bundle.array(schema.D_O))
                    self._scan = DescriptorScan(self._d_o, self.scan_workers)
        assert self._d_o is not None
        return self._d_o, self._scan

    @property
    def d_o(self) -> np.ndarray:
        """[Z, D] float32 unit tile descriptors of the database."""
        return self._descriptors()[0]

    @property
    def scan(self) -> DescriptorScan:
        """The top-k scan over d_O."""
        return self._descriptors()[1]

    def restrict_database(self, mask: np.ndarray) -> None:
        """Retrieve only among tiles where `mask` [Z] is true (one split, for evaluation); not thread-safe."""
        self._tile_ids = np.flatnonzero(mask)
        d_o = np.ascontiguousarray(self.d_o[self._tile_ids])
        self._d_o, self._scan = d_o, DescriptorScan(d_o, self.scan_workers)
        self.centres_xy_m = self.centres_xy_m[self._tile_ids]
        self.nearest_tile = NearestTile(self.centres_xy_m)
        self.joined_session_1 = self._joined_session()

    def warm_up(self) -> None:
        """Create the single-query sessions, the widened descriptors, the per-tile geo terms and the description
        grid now (else the first query pays)."""
        self.text_session_1.get()
        self.toa_session_1.get()
        if self.joined_session_1 is not None:
            self.joined_session_1.get()
        _ = self.scan
        self.geo.precompute()
        if self.can_search:
            self.index()

    def index(self) -> DescriptionIndex:
        """The bundle's description grid as a search index, built once on first use (thread-safe)."""
        with self._index_lock:
            if self._index is None:
                if not self.can_search:
                    raise BundleError("this bundle carries no description grid; build it with --rerank-grid-m > 0")
                try:
                    grid = self.bundle.blob_view(GRID_BLOB)
                    self._index = index_of_grid(grid, self.bundle.manifest["description_grid"])
                except ValueError as exc:
                    raise BundleError(str(exc)) from exc
            return self._index

    def query_codes(self, hints: Hints) -> np.ndarray:
        """Codes [5, S] of a parsed query, S wide enough for every class of the manifest."""
        per_dir = [[self._class_index[c] for c in classes] for classes in hints.classes]
        return encode(per_dir, max(len(self._class_index), 1))

    def find(self, hints: Hints, text_descriptor: Callable[[], np.ndarray] | None) -> SearchResult | None:
        """The place search over the whole grid, the learned similarity of each place's nearest tile its prior.

        `text_descriptor` gives the query's d_T [D]; it is called only when several places tie (None, or a bundle
        whose fitted temperature is PRIOR_OFF_TEMPERATURE: no prior, the largest equally good place wins).
        """

        prior = None
        if text_descriptor is not None and self.prior_temperature < PRIOR_OFF_TEMPERATURE:
            descriptor = text_descriptor

            def prior(centroids: np.ndarray) -> np.ndarray:
                return self.d_o[self.nearest_tile(centroids)] @ descriptor()

        return search(self.index(), self.query_codes(hints), prior, temperature=self.prior_temperature)

    def confidence(self, found: SearchResult) -> float | None:
        """Calibrated P(within 10 m) of a search answer from the bundle's fit (None when it has none)."""
        if not isinstance(self._confidence, dict):
            return None
        weights = np.asarray(self._confidence["weights"], dtype=np.float64)
        return float(1.0 / (1.0 + np.exp(-(weights @ confidence_features(found)))))

    def encode(self, token_ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Text graph on token ids [B, 5, L] -> (d_T [B, D], hint_tokens [B, 5, H]), float32.

        A graph exported with the template's fixed prefix (see the bundle's tokenizer.fixed_prefix_ids) is only
        valid for ids that start with it; canonical hint sentences always do, anything else is refused.
        """
        if not self.tokenizer.starts_with_prefix(token_ids):
            raise ValueError("token ids do not start with the bundle's fixed hint prefix: pass canonical sentences")
        session = (self.text_session_1 if token_ids.shape[0] == 1 else self.text_session).get()
        if token_ids.shape[2] == self.tokenizer.context_length and self._pads_to_longest(session):
            token_ids = self.trim_padding(token_ids)  # ids made elsewhere, padded to L
        d_t, hint_tokens = session.run(["d_T", "hint_tokens"], {"token_ids": token_ids})
        return d_t, hint_tokens

    def _pads_to_longest(self, session: ort.InferenceSession) -> bool:
        """Whether ids for this session over the text graph may stop at the batch's longest hint: its L axis is
        free and the tower ignores trailing padding (read once: get_inputs() builds objects)."""
        if self._text_length_is_free is None:
            self._text_length_is_free = isinstance(session.get_inputs()[0].shape[2], str)
        return self._text_length_is_free and self._trim_padding

    def token_ids(self, hint_sets: Sequence[Sequence[str]], session: ort.InferenceSession) -> np.ndarray:
        """The ids of canonical hint sentences as `session` (over the text graph) takes them."""
        return self.tokenizer.encode(hint_sets, pad_to_longest=self._pads_to_longest(session))

    def joined_answer(self, session: ort.InferenceSession, token_ids: np.ndarray) -> tuple[int, np.ndarray]:
        """(database row of the top-1 tile, offset_m float64 [2]) of one query through the joined session (the
        paper's path in one call), its ids [1, 5, L] made by token_ids for that session."""
        tile, offset = session.run([TILE, "offset_m"], {"token_ids": token_ids})
        return int(tile[0]), np.asarray(offset[0], dtype=np.float64)

    def trim_padding(self, token_ids: np.ndarray) -> np.ndarray:
        """Ids cut to the batch's longest hint when padding cannot change the features, else unchanged (for ids
        made elsewhere; the runtime's own come from token_ids already cut)."""
        if not self._trim_padding:
            return token_ids
        used = int(np.max(np.count_nonzero(token_ids != self.tokenizer.pad_id, axis=-1)))
        return np.ascontiguousarray(token_ids[..., : max(used, 1)])

    def offsets(self, d_t: np.ndarray, hint_tokens: np.ndarray, tiles: np.ndarray) -> np.ndarray:
        """TOA graph on each query's tile (database rows `tiles` [B]) -> offset_m float64 [B, 2] (E, N)."""
        memory = self.bundle.memory_f32(self._tile_ids[tiles])
        feeds = {"d_T": d_t, "hint_tokens": hint_tokens, "memory": memory}
        session = self.toa_session_1 if len(tiles) == 1 else self.toa_session
        (offset,) = session.get().run(["offset_m"], feeds)
        return np.asarray(offset, dtype=np.float64)

    def localize(self, text: str, top_k_tiles: int = 0, method: str = "search") -> Answer:
        """Localize one query text; refuses text without a hint (UsageError).

        method "search" (the default, when the bundle has a description grid): the place of the whole grid whose
        description agrees best with the query, the learned similarity deciding between equally good places
        (toloc_edge.place_search); the text graph runs only when several places tie or tiles are asked for.
        "toa": the paper's path, retrieval then TOA on the top-1 tile. `top_k_tiles`: the learned top-K tiles
        to report in Answer.candidates (0: none).
        """
        clock = _Clock()
        hints = self.reader.read(text)
        clock.lap("hints")
        learned = _LearnedStages(self, hints, clock)
        found = (
            self.find(hints, lambda: learned.text(during="search")[0][0])
            if method == "search" and self.can_search
            else None
        )
        clock.lap("search")
        clock.zero("joined_graph")
        clock.zero("toa")
        if found is None and top_k_tiles == 0 and self.joined_session_1 is not None:
            joined = self.joined_session_1.get()
            token_ids = self.token_ids([hints.sentences], joined)
            clock.lap("tokenize")
            row, offset = self.joined_answer(joined, token_ids)
            clock.lap("joined_graph")
        elif found is None:
            d_t, hint_tokens = learned.text()
            idx, _ = learned.top(max(1, top_k_tiles))
            clock.lap(None)
            row = int(idx[0, 0])
            offset = self.offsets(d_t, hint_tokens, idx[:, 0])[0]
            clock.lap("toa")
        else:  # the answer is places[0]: one nearest-tile lookup serves every place
            place_rows, place_latlon = self.places_geo(found)
            row = place_rows[0]
            offset = np.asarray(found.position_xy) - self.centres_xy_m[row]
            clock.lap("toa")
        candidates = learned.candidates(top_k_tiles) if top_k_tiles > 0 else ()
        clock.lap(None)
        xy = self.centres_xy_m[row] + offset
        if found is None:
            lat, lon = self.geo.latlon(int(self._tile_ids[row]), offset)
            place_latlon, confidence = (), None
        else:
            (lat, lon), confidence = place_latlon[0], self.confidence(found)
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
            answer_tile=int(self._tile_ids[row]),
            confidence_10m=confidence,
            place_latlon=place_latlon,
        )

    def localize_batch(self, texts: Sequence[str], top_k_tiles: int = 0, method: str = "search") -> list[Answer]:
        """localize() of each text, in order; refuses (UsageError) at the first text without a hint."""
        return [self.localize(text, top_k_tiles, method) for text in texts]

    def places_geo(self, found: SearchResult) -> tuple[list[int], tuple[tuple[float, float], ...]]:
        """Each place's nearest tile (database row) and its (lat, lon) by the expansion around that tile."""
        centroids = np.array([[p.x_m, p.y_m] for p in found.places])
        rows = self.nearest_tile(centroids)
        latlon = self.geo.latlon_many(self._tile_ids[rows].tolist(), centroids - self.centres_xy_m[rows])
        return rows.tolist(), tuple(latlon)

    def predict_batch(
        self, sentence_sets: Sequence[Sequence[str]], k: int, method: str = "toa"
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[SearchResult | None]]:
        """Batched pipeline for evaluation: (top-k indices [B, k], scores [B, k], predicted xy [B, 2], the
        search result of each query under methods "search" and "hints" (None where TOA answered))."""
        d_t, hint_tokens = self.encode(self.token_ids(sentence_sets, self.text_session.get()))
        idx, scores = self.scan.top_k(d_t, k)
        xy = self.centres_xy_m[idx[:, 0]] + self.offsets(d_t, hint_tokens, idx[:, 0])
        found: list[SearchResult | None] = [None] * len(sentence_sets)
        if method in ("search", "hints") and self.can_search:
            for q, sentences in enumerate(sentence_sets):
                descriptor = (lambda row=d_t[q]: row) if method == "search" else None
                result = self.find(self.reader.read(" ".join(sentences)), descriptor)
                if result is not None:
                    xy[q] = result.position_xy
                found[q] = result
        return idx[:, :k], scores[:, :k], xy, found


class _LearnedStages:
    """The learned half of one query (tokenize, text graph, retrieval), each run at most once and only when the
    answer needs it; their times land in the query's clock (0 for a stage that did not run)."""

    def __init__(self, localizer: Localizer, hints: Hints, clock: _Clock) -> None:
        self._loc = localizer
        self._hints = hints
        self._clock = clock
        self._text: tuple[np.ndarray, np.ndarray] | None = None
        self._top: tuple[np.ndarray, np.ndarray] | None = None
        for stage in ("tokenize", "text_graph", "retrieval"):
            clock.zero(stage)

    def text(self, during: str | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(d_T [1, D], hint_tokens [1, 5, H]) of the query; the time so far counts to the stage `during`."""
        if self._text is None:
            self._clock.lap(during)
            token_ids = self._loc.token_ids([self._hints.sentences], self._loc.text_session_1.get())
            self._clock.lap("tokenize")
            self._text = self._loc.encode(token_ids)
            self._clock.lap("text_graph")
        return self._text

    def top(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """(indices [1, >= k], cosine scores [1, >= k]) of the best tiles."""
        if self._top is None or self._top[0].shape[1] < min(k, self._loc.d_o.shape[0]):
            d_t, _ = self.text()
            self._clock.lap(None)
            self._top = self._loc.scan.top_k(d_t, k)
            self._clock.lap("retrieval")
        return self._top

    def candidates(self, k: int) -> tuple[Candidate, ...]:
        """The top-k tiles as Candidates, best first."""
        idx, scores = self.top(k)
        loc = self._loc
        return tuple(
            Candidate(int(loc._tile_ids[t]), float(s), (float(loc.centres_xy_m[t, 0]), float(loc.centres_xy_m[t, 1])))
            for t, s in zip(idx[0, :k], scores[0, :k], strict=True)
        )


def confidence_features(found: SearchResult) -> np.ndarray:
    """What the 10 m confidence is fitted on: bias, log place count, log spread, the answer's share, score."""
    return np.array(
        [1.0, np.log(found.place_count), np.log1p(found.spread_m), found.places[0].share, found.score], dtype=np.float64
    )


def _padding_is_inert(model_config: dict[str, Any]) -> bool:
    """Whether trailing padding cannot change the text features: a causal tower pooled at EOS/argmax.

    Then the text graph may run on ids cut to the longest hint of the batch (when its L axis is dynamic): the
    pooled token attends only to what precedes it. Measured on the pilot model: identical d_T, 2.4x faster.
    """
    return bool(model_config.get("text_causal")) and model_config.get("text_pool") in ("eos", "argmax")


class _Clock:
    """Per-stage wall times in milliseconds, from perf_counter_ns."""

    def __init__(self) -> None:
        self._start = self._last = time.perf_counter_ns()
        self._laps: dict[str, float] = {}

    def lap(self, stage: str | None) -> None:
        now = time.perf_counter_ns()
        if stage is not None:
            self._laps[stage] = self._laps.get(stage, 0.0) + (now - self._last) / 1e6
        self._last = now

    def zero(self, stage: str) -> None:
        """Record `stage` as not run (0 ms) unless it runs later."""
        self._laps.setdefault(stage, 0.0)

    def done(self) -> dict[str, float]:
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
        "dropped_classes": list(hints.dropped_classes),
    }
    found = answer.search
    if found is not None:
        record["search"] = {
            "score": round(found.score, 4),
            "places_fitting_equally": found.place_count,
            "positions_fitting_equally": found.tied_cells,
            "spread_m": round(found.spread_m, 1),
            "picked_by": found.picked_by,
            "confidence_10m": None if answer.confidence_10m is None else round(answer.confidence_10m, 4),
            "places": [
                {
                    "lat_deg": round(lat, 7),
                    "lon_deg": round(lon, 7),
                    "x_m": round(p.x_m, 3),
                    "y_m": round(p.y_m, 3),
                    "positions": p.cells,
                    "share": round(p.share, 4),
                }
                for p, (lat, lon) in zip(found.places, answer.place_latlon, strict=True)
            ],
        }
    if profile:
        record["timings_ms"] = {k: round(v, 4) for k, v in answer.timings_ms.items()}
    return record
