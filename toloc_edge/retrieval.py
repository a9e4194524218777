"""Cosine top-K of text descriptors over tile descriptors d_O: one matrix product, then np.argpartition.

Large databases are scanned in contiguous row blocks on several threads (numpy releases the GIL in einsum and
argpartition); each block keeps its own top-K and the blocks are merged, which gives exactly the one-thread
answer. Below PARALLEL_MIN_ELEMENTS the hand-off to threads costs more than it saves.
"""

from __future__ import annotations

import itertools
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np

# Rows are re-normalized at load only when a stored row is off unit length by more than this (fp16 rounding of
# a unit vector stays well inside it).
_UNIT_TOLERANCE = 1e-2
# Z * D below which one thread scans alone: measured here, 2 threads pay off from about 30K tiles of D = 128.
PARALLEL_MIN_ELEMENTS = 1 << 22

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


def quantize_rows_int8(d_o: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Symmetric int8 per-row quantization of d_O: (int8 [Z, D], float32 scale [Z])."""
    mat = np.asarray(d_o, dtype=np.float32)
    scale = np.maximum(np.max(np.abs(mat), axis=1), 1e-12) / 127.0
    q = np.clip(np.rint(mat / scale[:, None]), -127, 127).astype(np.int8)
    return q, scale.astype(np.float32)


def top_k_int8(q: np.ndarray, scale: np.ndarray, d_t: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """top_k over int8 rows with per-row scales: the int8 matrix is widened block by block to bound memory."""
    block = 65536
    scores = np.empty((d_t.shape[0], q.shape[0]), dtype=np.float32)
    for start in range(0, q.shape[0], block):
        stop = min(start + block, q.shape[0])
        scores[:, start:stop] = scores_of(q[start:stop].astype(np.float32), d_t) * scale[start:stop]
    idx = order_top_k(scores, k)
    return idx, np.take_along_axis(scores, idx, axis=-1)
