"""Cosine top-K of text descriptors over tile descriptors d_O: one matrix product, then np.argpartition.

The runtime scans d_O in onnxruntime (DescriptorScan): below INT8_MIN_ROWS tiles one fp32 MatMul over rows
prepacked at session creation (Fp32Scan: 2x numpy's einsum loop at the default bundle's size, measured here);
from INT8_MIN_ROWS an int8 scan (Int8Scan: a quarter of the bytes, int32 accumulation in MatMulInteger) for a
short list, which is then re-scored exactly in fp32. Where the bundle stores d_O as int8, a large d_O stays int8 in
memory (UnitRows: the mapped rows and one norm per row): the scan's int8 copy is quantized from it block by block,
to the bytes the widened matrix gave, and only the short list is widened for the exact re-score (1M tiles of
D = 128: 136 MB held instead of 641 MB, docs/results/stored_int8_d_o.json).

`top_k` is the numpy reference scan: contiguous row blocks on several threads (numpy releases the GIL in einsum
and argpartition), each keeping its own top-K, merged to exactly the one-thread answer; below
PARALLEL_MIN_ELEMENTS the hand-off to threads costs more than it saves.
"""

from __future__ import annotations

import itertools
import threading
from typing import TYPE_CHECKING, TypeAlias

import numpy as np

from toloc_edge.scan_graph import DB_NAME, QUERY_ZERO_POINT, fp32_scan_model, int8_scan_model
from toloc_edge.sessions import make_session

if TYPE_CHECKING:
    from concurrent.futures import ThreadPoolExecutor

# Rows are re-normalized at load only when a stored row is off unit length by more than this (fp16 rounding of
# a unit vector stays well inside it).
_UNIT_TOLERANCE = 1e-2
# Rows per step when stored int8 rows are widened (norms, re-quantization), so the float32 scratch stays at a few MB.
_NORM_CHUNK_ROWS = 16_384
# Z * D below which one thread scans alone: measured here, 2 threads pay off from about 30K tiles of D = 128.
PARALLEL_MIN_ELEMENTS = 1 << 22
# Tiles from which the int8 scan answers: measured here (toloc-edge bench --scaling), it takes 0.46x the fp32
# scan's time at 20K tiles of D = 128 and loses to it at the default bundle's 1.4K (its short list costs more).
INT8_MIN_ROWS = 20_000
# The int8 short list re-scored in fp32: max(SHORTLIST_MIN, SHORTLIST_FACTOR * k) rows.
SHORTLIST_MIN = 64
SHORTLIST_FACTOR = 4
# The int8 rows use 7 bits: on x86 CPUs without VNNI, MatMulInteger's u8 x s8 kernel sums pairs of products in
# int16 with saturation (vpmaddubsw), so 255 * 127 * 2 overflows; 255 * 63 * 2 does not (measured on a 2-core AMD
# EPYC with AVX2 only: 8-bit rows gave 2 wrong scores in 1,500, 7-bit rows none).
DB_LEVELS = 63

_pools: dict[int, ThreadPoolExecutor] = {}
_pools_lock = threading.Lock()


def widen_descriptors(d_o: np.ndarray) -> np.ndarray:
    """d_O as a C-contiguous float32 [Z, D] matrix with unit rows, widened once at load (fp16 -> fp32)."""
    mat = np.ascontiguousarray(d_o, dtype=np.float32)
    norms = np.linalg.norm(mat, axis=1)
    if mat.size and np.max(np.abs(norms - 1.0)) > _UNIT_TOLERANCE:
        mat = mat / np.maximum(norms, 1e-12)[:, None]
    return mat


class UnitRows:
    """A stored int8 d_O [Z, D] read as float32 unit rows without a float32 copy: the int8 rows (the bundle's mapped
    array) and one norm per row. Indexing widens only the rows asked for, to the values widen_descriptors gives
    them bit for bit, so every score computed from them is today's."""

    def __init__(self, stored: np.ndarray) -> None:
        if stored.dtype != np.int8 or stored.ndim != 2:
            raise ValueError("UnitRows holds an int8 [Z, D] matrix")
        self.stored = stored
        self.shape: tuple[int, int] = (stored.shape[0], stored.shape[1])
        self.dtype = np.dtype(np.float32)
        norms = np.empty(stored.shape[0], dtype=np.float32)
        for start in range(0, stored.shape[0], _NORM_CHUNK_ROWS):
            rows = stored[start : start + _NORM_CHUNK_ROWS].astype(np.float32)
            norms[start : start + len(rows)] = np.linalg.norm(rows, axis=1)
        renormalize = stored.size and np.max(np.abs(norms - 1.0)) > _UNIT_TOLERANCE
        # None: the stored rows are unit rows already, as widen_descriptors leaves them
        self.norms: np.ndarray | None = np.maximum(norms, 1e-12) if renormalize else None

    def __len__(self) -> int:
        return self.shape[0]

    def __getitem__(self, rows: int | slice | np.ndarray | list[int]) -> np.ndarray:
        """The float32 unit rows `rows` (an index, a slice or an index array), as widen_descriptors would give them."""
        mat = self.stored[rows].astype(np.float32)
        if self.norms is None:
            return mat
        norms = self.norms[rows]
        return mat / (norms[..., None] if mat.ndim == 2 else norms)

    def __array__(self, dtype: np.dtype | None = None, copy: bool | None = None) -> np.ndarray:
        """Every row widened: the float32 copy this class exists to avoid, for callers that ask for a matrix."""
        mat = self[:]
        return mat if dtype is None else mat.astype(dtype)


# d_O as the runtime holds it: float32 unit rows, or a large stored int8 d_O kept int8 (unit_descriptors).
Descriptors: TypeAlias = "np.ndarray | UnitRows"


def unit_descriptors(d_o: np.ndarray, int8_min_rows: int | None = None) -> Descriptors:
    """d_O as the runtime holds it: int8 rows from `int8_min_rows` tiles (None: INT8_MIN_ROWS) stay int8 (UnitRows,
    scanned as stored); anything else widened to float32 unit rows (widen_descriptors)."""
    rows_from = INT8_MIN_ROWS if int8_min_rows is None else int8_min_rows
    if d_o.dtype == np.int8 and d_o.ndim == 2 and d_o.shape[0] >= rows_from:
        return UnitRows(d_o)
    return widen_descriptors(d_o)


def order_top_k(scores: np.ndarray, k: int) -> np.ndarray:
    """Indices of the k best scores of each row, best first; ties go to the lower tile index."""
    n = scores.shape[-1]
    k = min(k, n)
    if k == 1:  # argmax returns the first of tied maxima, the lowest tile index
        return np.argmax(scores, axis=-1).astype(np.int64)[:, None]
    part = np.argpartition(scores, n - k, axis=-1)[..., n - k :] if k < n else None
    out = np.empty((scores.shape[0], k), dtype=np.int64)
    for row in range(scores.shape[0]):
        if part is None:
            cand = np.arange(n)
        else:
            # argpartition breaks ties at the k-th score arbitrarily: take every tile tied with it.
            kth = scores[row, part[row]].min()
            cand = np.flatnonzero(scores[row] >= kth)
        order = np.lexsort((cand, -scores[row, cand]))
        out[row] = cand[order[:k]]
    return out


def scores_of(d_o: np.ndarray, d_t: np.ndarray) -> np.ndarray:
    """Cosine scores [B, Z] by numpy's own einsum loop, not BLAS.

    OpenBLAS's worker threads spin after each call and fight onnxruntime for the two cores: measured here,
    a BLAS matrix-vector product beside the sessions slowed the text graph 2.3x and itself 25x (0.6 -> 15 ms at
    Z = 5K). The einsum loop is single-threaded, memory-bound like BLAS at large Z, and summation-order fixed.
    """
    return np.einsum("zd,bd->bz", d_o, d_t.astype(np.float32, copy=False))


def _block_top_k(d_o: np.ndarray, d_t: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    scores = scores_of(d_o, d_t)
    idx = order_top_k(scores, k)
    return idx, np.take_along_axis(scores, idx, axis=-1)


def _pool(workers: int) -> ThreadPoolExecutor:
    """A shared pool of `workers` threads (concurrent.futures is imported here: 3 ms a fresh `localize` skips)."""
    from concurrent.futures import ThreadPoolExecutor

    with _pools_lock:
        if workers not in _pools:
            _pools[workers] = ThreadPoolExecutor(workers, thread_name_prefix="toloc-scan")
        return _pools[workers]


def top_k(
    d_o: np.ndarray, d_t: np.ndarray, k: int, workers: int = 1, min_elements: int = PARALLEL_MIN_ELEMENTS
) -> tuple[np.ndarray, np.ndarray]:
    """(indices [B, k], cosine scores [B, k]) of the best tiles for unit text descriptors d_t [B, D].

    With workers > 1 and d_O of at least min_elements values, row blocks are scanned on `workers` threads.
    """
    rows = d_o.shape[0]
    if workers <= 1 or d_o.size < min_elements or rows < 2 * workers:
        return _block_top_k(d_o, d_t, k)
    bounds = np.linspace(0, rows, workers + 1).astype(np.int64)
    futures = [_pool(workers).submit(_block_top_k, d_o[a:b], d_t, k) for a, b in itertools.pairwise(bounds)]
    parts = [f.result() for f in futures]
    cand = np.concatenate([idx + start for (idx, _), start in zip(parts, bounds, strict=False)], axis=1)
    cand_scores = np.concatenate([sc for _, sc in parts], axis=1)
    order = np.lexsort((cand, -cand_scores), axis=-1)[:, : min(k, rows)]
    idx = np.take_along_axis(cand, order, axis=-1)
    return idx, np.take_along_axis(cand_scores, order, axis=-1)


def quantize_db_int8(d_o: np.ndarray) -> tuple[np.ndarray, float]:
    """d_O as int8 in [-DB_LEVELS, DB_LEVELS] with one scale for the whole matrix (so int32 scores compare across
    rows): (q [Z, D], scale)."""
    mat = np.asarray(d_o, dtype=np.float32)
    scale = max(float(np.max(np.abs(mat))) if mat.size else 0.0, 1e-12) / DB_LEVELS
    return np.clip(np.rint(mat / scale), -DB_LEVELS, DB_LEVELS).astype(np.int8), scale


def quantized_rows_t(d_o: Descriptors) -> np.ndarray:
    """quantize_db_int8(d_o)'s rows transposed, int8 [D, Z] C-contiguous, as the int8 scan graph takes them; a
    UnitRows d_O is widened and quantized block by block (two passes: its peak, then the rows), so no float32
    copy of it ever exists and the int8 rows are bit for bit those of the whole widened matrix."""
    if not isinstance(d_o, UnitRows):
        return np.ascontiguousarray(quantize_db_int8(d_o)[0].T)
    rows, dim = d_o.shape
    blocks = range(0, rows, _NORM_CHUNK_ROWS)
    peak = max((float(np.max(np.abs(d_o[a : a + _NORM_CHUNK_ROWS]))) for a in blocks), default=0.0)
    scale = max(peak, 1e-12) / DB_LEVELS
    out = np.empty((dim, rows), dtype=np.int8)
    for a in blocks:
        block = np.clip(np.rint(d_o[a : a + _NORM_CHUNK_ROWS] / scale), -DB_LEVELS, DB_LEVELS).astype(np.int8)
        out[:, a : a + len(block)] = block.T
    return out


def quantize_query_u8(d_t: np.ndarray) -> np.ndarray:
    """Each query row as uint8 with zero point 128 and its own scale (a positive per-row scale keeps its order)."""
    mat = np.asarray(d_t, dtype=np.float32)
    scale = np.maximum(np.max(np.abs(mat), axis=1, keepdims=True), 1e-12) / 127.0
    return (np.clip(np.rint(mat / scale), -127, 127) + QUERY_ZERO_POINT).astype(np.uint8)


class Fp32Scan:
    """Top-K over d_O in one onnxruntime MatMul, the rows prepacked once at session creation."""

    def __init__(self, d_o: np.ndarray, threads: int) -> None:
        self.d_o = d_o
        self._db_t = np.ascontiguousarray(d_o.T)
        self._session = make_session(
            fp32_scan_model(d_o.shape[1], d_o.shape[0]), threads, "fp32 scan", external={DB_NAME: self._db_t}
        )

    def top_k(self, d_t: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """(indices [B, k], cosine scores [B, k]) of the best tiles for d_t [B, D]."""
        query = np.ascontiguousarray(d_t, dtype=np.float32)
        (scores,) = self._session.run(["scores"], {"query": query})
        idx = order_top_k(scores, k)
        if idx.shape == (1, 1):  # a single query's best tile: one lookup, not take_along_axis's index arrays
            return idx, scores[:, idx[0]]
        return idx, np.take_along_axis(scores, idx, axis=-1)


class Int8Scan:
    """Top-K over an int8 copy of d_O in onnxruntime, the short list re-scored exactly in fp32 against d_O.

    The answer equals top_k(d_o, ...) whenever the true top k lies in the int8 short list (measured: 100 % of
    queries on 1M synthetic tiles, docs/results/bench_retrieval.json).
    """

    def __init__(self, d_o: Descriptors, threads: int) -> None:
        self.d_o = d_o
        self._db_t = quantized_rows_t(d_o)
        self._session = make_session(
            int8_scan_model(d_o.shape[1], d_o.shape[0]), threads, "int8 scan", external={DB_NAME: self._db_t}
        )

    def top_k(self, d_t: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """(indices [B, k], exact fp32 cosine scores [B, k]) of the best tiles for d_t [B, D]."""
        rows = self.d_o.shape[0]
        k = min(k, rows)
        short = min(rows, max(SHORTLIST_MIN, SHORTLIST_FACTOR * k))
        (scores,) = self._session.run(["scores"], {"query_u8": quantize_query_u8(d_t)})
        cand = np.argpartition(scores, rows - short, axis=-1)[:, rows - short :] if short < rows else None
        out_idx = np.empty((d_t.shape[0], k), dtype=np.int64)
        out_scores = np.empty((d_t.shape[0], k), dtype=np.float32)
        for row in range(d_t.shape[0]):
            ids = np.arange(rows) if cand is None else np.sort(cand[row])
            exact = scores_of(self.d_o[ids], d_t[row : row + 1])
            best = order_top_k(exact, k)[0]
            out_idx[row] = ids[best]
            out_scores[row] = exact[0, best]
        return out_idx, out_scores


def scans_on_one_thread_fp32(rows: int, dim: int, int8_min_rows: int = INT8_MIN_ROWS) -> bool:
    """Whether DescriptorScan answers a d_O of this size by the fp32 scan on one thread: below `int8_min_rows`
    rows and PARALLEL_MIN_ELEMENTS values (the scan the joined paper's-path graph may hold, toloc_edge.runtime)."""
    return rows < int8_min_rows and rows * dim < PARALLEL_MIN_ELEMENTS


class DescriptorScan:
    """The runtime's scan of d_O: Fp32Scan, or Int8Scan from int8_min_rows tiles (always for UnitRows), on
    `workers` intra-op threads.

    The session is built on the first scan (thread-safe), so opening a bundle stays fast and a query that never
    scans (the default path) never pays for it.
    """

    def __init__(self, d_o: np.ndarray | UnitRows, workers: int, int8_min_rows: int = INT8_MIN_ROWS) -> None:
        self.d_o = d_o
        self.workers = workers
        self.uses_int8 = d_o.shape[0] >= int8_min_rows or isinstance(d_o, UnitRows)
        self._one_thread = scans_on_one_thread_fp32(d_o.shape[0], d_o.shape[1], int8_min_rows)
        self._scan: Fp32Scan | Int8Scan | None = None
        self._lock = threading.Lock()

    def top_k(self, d_t: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """(indices [B, k], cosine scores [B, k]) of the best tiles for unit text descriptors d_t [B, D]."""
        scan = self._scan
        if scan is None:
            with self._lock:
                if self._scan is None:
                    # one intra-op thread for a small fp32 scan (threads cost more than they save there)
                    threads = 1 if self._one_thread else self.workers
                    d_o = self.d_o
                    self._scan = Int8Scan(d_o, threads) if self.uses_int8 else Fp32Scan(np.asarray(d_o), threads)
                scan = self._scan
        return scan.top_k(d_t, k)
