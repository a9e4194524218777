"""The learned path of a query: hint sentences -> token ids -> text graph (d_T) -> scan of d_O -> TOA offset on
the top-1 tile, or all of it in the one joined session where the bundle allows (toloc_edge.joined_graph).

It owns its state: the tokenizer, the lazily created sessions, the database rows (which tiles retrieval may
return) and their widened descriptors. After construction nothing is mutated except what is created lazily
under a lock (sessions, descriptors), and onnxruntime's `run` is thread-safe.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from toloc_edge.answer import Candidate, StageClock
from toloc_edge.bundle import schema
from toloc_edge.bundle.graphs import check_graph
from toloc_edge.bundle.reader import Bundle
from toloc_edge.errors import BundleError
from toloc_edge.hints import HintReader, Hints
from toloc_edge.joined_graph import NAME as JOINED_NAME
from toloc_edge.joined_graph import TILE, joined_model
from toloc_edge.retrieval import Descriptors, DescriptorScan, scans_on_one_thread_fp32, unit_descriptors
from toloc_edge.sessions import LazySession, available_cores
from toloc_edge.token_ids import BundleTokenizer

if TYPE_CHECKING:
    import onnxruntime as ort


class LearnedPath:
    """The bundle's graphs and descriptors, ready to run the paper's path for one query or a batch."""

    def __init__(self, bundle: Bundle, reader: HintReader, threads: int) -> None:
        self.bundle = bundle
        self.threads = threads
        # The scan of a large d_O runs between the two graphs, when onnxruntime's threads are idle: it may use
        # every core whatever the graphs' intra-op setting (1M tiles: 42.6 ms on one core, 23.5 on two).
        self.scan_workers = available_cores()
        manifest = bundle.manifest
        try:
            tok_json = bundle.blob(schema.TOKENIZER).decode("utf-8")
            self.tokenizer = BundleTokenizer(tok_json, manifest["tokenizer"])
        except (KeyError, TypeError, ValueError) as exc:
            raise BundleError(f"bundle manifest lacks a usable templates/tokenizer entry: {exc}") from exc
        empty = [reader.sentence(direction, ()) for direction in reader.directions]
        if not self.tokenizer.starts_with_prefix(self.tokenizer.encode([empty])):
            raise BundleError("bundle text graph was exported for hint prefixes its own tokenizer does not produce")
        self.centres_xy_m = np.asarray(bundle.array(schema.TILE_CENTRES), dtype=np.float64)
        self.tile_ids = np.arange(len(self.centres_xy_m))
        # d_O widened to float32 (a large int8 d_O kept int8: retrieval.unit_descriptors) and its scan, on first use:
        # the default search without a prior never reads them (10 ms of a fresh `localize` at 10K tiles)
        self._d_o: Descriptors | None = None
        self._scan: DescriptorScan | None = None
        self._descriptor_lock = threading.Lock()
        self._trim_padding = _padding_is_inert(manifest.get("model_config", {}))
        self._text_length_is_free: bool | None = None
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
        rows, dim = len(self.tile_ids), self.bundle.payload(schema.D_O).shape[1]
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
        """The joined graph over these database rows, and the arrays behind it."""
        bundle, rows = self.bundle, self.tile_ids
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
                np.ascontiguousarray(np.asarray(self.d_o).T),
                memory,
                scale,
                books,
            )
        except ValueError as exc:
            raise BundleError(f"bundle graphs cannot be joined: {exc}") from exc

    def _descriptors(self) -> tuple[Descriptors, DescriptorScan]:
        """(d_O as float32 unit rows, its scan), built together once on first use; no lock once built."""
        if self._scan is None:
            with self._descriptor_lock:
                if self._scan is None:
                    self._d_o = unit_descriptors(self.bundle.array(schema.D_O))
                    self._scan = DescriptorScan(self._d_o, self.scan_workers)
        assert self._d_o is not None
        return self._d_o, self._scan

    @property
    def d_o(self) -> Descriptors:
        """[Z, D] float32 unit tile descriptors of the database (from INT8_MIN_ROWS stored int8 rows, UnitRows:
        indexing widens the rows asked for)."""
        return self._descriptors()[0]

    @property
    def scan(self) -> DescriptorScan:
        """The top-k scan over d_O."""
        return self._descriptors()[1]

    def restrict(self, mask: np.ndarray) -> None:
        """Retrieve only among tiles where `mask` [Z] is true (one split, for evaluation); not thread-safe."""
        self.tile_ids = np.flatnonzero(mask)
        d_o = np.ascontiguousarray(self.d_o[self.tile_ids])
        self._d_o, self._scan = d_o, DescriptorScan(d_o, self.scan_workers)
        self.centres_xy_m = self.centres_xy_m[self.tile_ids]
        self.joined_session_1 = self._joined_session()

    def warm_up(self) -> None:
        """Create the single-query sessions and the widened descriptors now (else the first query pays)."""
        self.text_session_1.get()
        self.toa_session_1.get()
        if self.joined_session_1 is not None:
            self.joined_session_1.get()
        _ = self.scan

    def close(self) -> None:
        """Drop the sessions and the widened descriptors (what Localizer.close releases)."""
        for session in (self.text_session, self.toa_session, self.text_session_1, self.toa_session_1):
            session.close()
        if self.joined_session_1 is not None:
            self.joined_session_1.close()
        with self._descriptor_lock:
            self._d_o = self._scan = None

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
        memory = self.bundle.memory_f32(self.tile_ids[tiles])
        feeds = {"d_T": d_t, "hint_tokens": hint_tokens, "memory": memory}
        session = self.toa_session_1 if len(tiles) == 1 else self.toa_session
        (offset,) = session.get().run(["offset_m"], feeds)
        return np.asarray(offset, dtype=np.float64)

    def stages(self, hints: Hints, clock: StageClock) -> QueryStages:
        """The learned stages of one query, run only when its answer needs them."""
        return QueryStages(self, hints, clock)


class QueryStages:
    """The learned half of one query (tokenize, text graph, retrieval, TOA), each run at most once and only when
    the answer needs it; their times land in the query's clock (0 for a stage that did not run)."""

    def __init__(self, path: LearnedPath, hints: Hints, clock: StageClock) -> None:
        self._path = path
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
            token_ids = self._path.token_ids([self._hints.sentences], self._path.text_session_1.get())
            self._clock.lap("tokenize")
            self._text = self._path.encode(token_ids)
            self._clock.lap("text_graph")
        return self._text

    def top(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """(indices [1, >= k], cosine scores [1, >= k]) of the best tiles."""
        if self._top is None or self._top[0].shape[1] < min(k, self._path.d_o.shape[0]):
            d_t, _ = self.text()
            self._clock.lap(None)
            self._top = self._path.scan.top_k(d_t, k)
            self._clock.lap("retrieval")
        return self._top

    def answer(self, top_k_tiles: int) -> tuple[int, np.ndarray]:
        """(database row of the top-1 tile, offset_m float64 [2] from its centre) by the paper's path: the joined
        session when it exists and no tiles are asked for, else text graph, retrieval and TOA apart."""
        joined = self._path.joined_session_1
        if top_k_tiles == 0 and joined is not None:
            session = joined.get()
            token_ids = self._path.token_ids([self._hints.sentences], session)
            self._clock.lap("tokenize")
            row, offset = self._path.joined_answer(session, token_ids)
            self._clock.lap("joined_graph")
            return row, offset
        d_t, hint_tokens = self.text()
        idx, _ = self.top(max(1, top_k_tiles))
        self._clock.lap(None)
        offset = self._path.offsets(d_t, hint_tokens, idx[:, 0])[0]
        self._clock.lap("toa")
        return int(idx[0, 0]), offset

    def candidates(self, k: int) -> tuple[Candidate, ...]:
        """The top-k tiles as Candidates, best first."""
        idx, scores = self.top(k)
        ids, centres = self._path.tile_ids, self._path.centres_xy_m
        return tuple(
            Candidate(int(ids[t]), float(s), (float(centres[t, 0]), float(centres[t, 1])))
            for t, s in zip(idx[0, :k], scores[0, :k], strict=True)
        )


def _padding_is_inert(model_config: dict[str, Any]) -> bool:
    """Whether trailing padding cannot change the text features: a causal tower pooled at EOS/argmax.

    Then the text graph may run on ids cut to the longest hint of the batch (when its L axis is dynamic): the
    pooled token attends only to what precedes it. Measured on the pilot model: identical d_T, 2.4x faster.
    """
    return bool(model_config.get("text_causal")) and model_config.get("text_pool") in ("eos", "argmax")
