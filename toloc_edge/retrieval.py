"""Cosine top-K of text descriptors over tile descriptors d_O: one matrix product, then np.argpartition.

Large databases are scanned in contiguous row blocks on several threads (numpy releases the GIL in einsum and
argpartition); each block keeps its own top-K and the blocks are merged, which gives exactly the one-thread
answer. Below PARALLEL_MIN_ELEMENTS the hand-off to threads costs more than it saves.

From INT8_MIN_ROWS tiles the runtime scans an int8 copy instead (Int8Scan: a quarter of the bytes, int32
accumulation in onnxruntime's MatMulInteger) for a short list, then re-scores the short list exactly in fp32.
"""

from __future__ import annotations

import itertools
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from toloc_edge.scan_graph import DB_NAME, QUERY_ZERO_POINT, int8_scan_model
from toloc_edge.sessions import make_options

# Rows are re-normalized at load only when a stored row is off unit length by more than this (fp16 rounding of
# a unit vector stays well inside it).
_UNIT_TOLERANCE = 1e-2
# Z * D below which one thread scans alone: measured here, 2 threads pay off from about 30K tiles of D = 128.
PARALLEL_MIN_ELEMENTS = 1 << 22
# Tiles from which the int8 scan answers: measured here (toloc-edge bench --scaling), it takes 0.46x the fp32
# scan's time at 20K tiles of D = 128 and loses to it at the default bundle's 1.4K (its short list costs more).
INT8_MIN_ROWS = 20_000
# The int8 short list re-scored in fp32: max(SHORTLIST_MIN, SHORTLIST_FACTOR * k) rows.
SHORTLIST_MIN = 64
SHORTLIST_FACTOR = 4

_pools: dict[int, ThreadPoolExecutor] = {}
_pools_lock = threading.Lock()


def widen_descriptors(d_o: np.ndarray) -> np.ndarray:
    """d_O as a C-contiguous float32 [Z, D] matrix with unit rows, widened once at load (fp16 -> fp32)."""
    mat = np.ascontiguousarray(d_o, dtype=np.float32)
    norms = np.linalg.norm(mat, axis=1)
    if mat.size and np.max(np.abs(norms - 1.0)) > _UNIT_TOLERANCE:
        mat = mat / np.maximum(norms, 1e-12)[:, None]
    return mat


def order_top_k(scores: np.ndarray, k: int) -> np.ndarray:
    """Indices of the k best scores of each row, best first; ties go to the lower tile index."""
    n = scores.shape[-1]
    k = min(k, n)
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
    """d_O as int8 with one scale for the whole matrix (so int32 scores compare across rows): (q [Z, D], scale)."""
    mat = np.asarray(d_o, dtype=np.float32)
    scale = max(float(np.max(np.abs(mat))) if mat.size else 0.0, 1e-12) / 127.0
    return np.clip(np.rint(mat / scale), -127, 127).astype(np.int8), scale


def quantize_query_u8(d_t: np.ndarray) -> np.ndarray:
    """Each query row as uint8 with zero point 128 and its own scale (a positive per-row scale keeps its order)."""
    mat = np.asarray(d_t, dtype=np.float32)
    scale = np.maximum(np.max(np.abs(mat), axis=1, keepdims=True), 1e-12) / 127.0
    return (np.clip(np.rint(mat / scale), -127, 127) + QUERY_ZERO_POINT).astype(np.uint8)


class Int8Scan:
    """Top-K over an int8 copy of d_O in onnxruntime, the short list re-scored exactly in fp32 against d_O.

    The answer equals top_k(d_o, ...) whenever the true top k lies in the int8 short list (measured: 100 % of
    queries on 1M synthetic tiles, docs/results/bench_retrieval.json).
    """

    def __init__(self, d_o: np.ndarray, threads: int) -> None:
        import onnxruntime as ort

        self.d_o = d_o
        q, _ = quantize_db_int8(d_o)
        self._db_t = np.ascontiguousarray(q.T)
        opts = make_options(threads)
        self._db_value = ort.OrtValue.ortvalue_from_numpy(self._db_t)
        opts.add_external_initializers([DB_NAME], [self._db_value])
        model = int8_scan_model(d_o.shape[1], d_o.shape[0])
        # The session reads the rows through _db_value: both stay referenced for the session's lifetime.
        self._session: ort.InferenceSession = ort.InferenceSession(
            model, sess_options=opts, providers=["CPUExecutionProvider"]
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


class DescriptorScan:
    """The runtime's scan of d_O: fp32 row blocks on `workers` threads, or Int8Scan from int8_min_rows tiles.

    The int8 session is built on the first scan that needs it (thread-safe), so opening a bundle stays fast.
    """

    def __init__(self, d_o: np.ndarray, workers: int, int8_min_rows: int = INT8_MIN_ROWS) -> None:
        self.d_o = d_o
        self.workers = workers
        self.uses_int8 = d_o.shape[0] >= int8_min_rows
        self._int8: Int8Scan | None = None
        self._lock = threading.Lock()

    def top_k(self, d_t: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """(indices [B, k], cosine scores [B, k]) of the best tiles for unit text descriptors d_t [B, D]."""
        if not self.uses_int8:
            return top_k(self.d_o, d_t, k, workers=self.workers)
        with self._lock:
            if self._int8 is None:
                self._int8 = Int8Scan(self.d_o, self.workers)
        return self._int8.top_k(d_t, k)
