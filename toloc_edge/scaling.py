"""Retrieval scaling on SYNTHETIC descriptor sets (random unit vectors): time and memory against Z.

Options measured per Z: d_O held as float32 (fp16 in the bundle widens to this at load) scanned by 1 and by 2
threads (the runtime scans on every available core), int8 with per-row scale widened block by block per query,
and a float32 batch of 64 queries (per-query cost when batching).
Bundle bytes per tile are computed for fp32, fp16 and int8 PE memory from the bundle's real M, C and D.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np

from toloc_edge.bundle import schema
from toloc_edge.retrieval import quantize_rows_int8, top_k, top_k_int8
from toloc_edge.runtime import Localizer

SIZES = (10_000, 100_000, 1_000_000)
REPEATS = 15
K = 10
BATCH = 64
SCAN_THREADS = (1, 2)


def _time_ms(fn: Callable[[], object], repeats: int = REPEATS) -> dict[str, float]:
    """p50 and p95 wall milliseconds of `fn` after two warm-up calls."""
    fn()
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return {
        "p50": round(float(np.percentile(times, 50)), 3),
        "p95": round(float(np.percentile(times, 95)), 3),
    }


def _unit_rows(rng: np.random.Generator, rows: int, dim: int) -> np.ndarray:
    mat = rng.standard_normal((rows, dim), dtype=np.float32)
    mat /= np.linalg.norm(mat, axis=1, keepdims=True)
    return mat


def scale_one(z: int, dim: int, rng: np.random.Generator) -> dict[str, Any]:
    """Query time (ms) and resident bytes of each option at Z tiles; top-10 agreement of int8 with fp32."""
    d_o = _unit_rows(rng, z, dim)
    queries = _unit_rows(rng, BATCH, dim)
    q8, scale = quantize_rows_int8(d_o)
    one = queries[:1]
    exact, _ = top_k(d_o, queries, K)
    approx, _ = top_k_int8(q8, scale, queries, K)
    overlap = np.mean([len(set(a) & set(b)) / K for a, b in zip(exact, approx, strict=True)])
    batch_ms = _time_ms(lambda: top_k(d_o, queries, K), repeats=5)
    return {
        "Z": z,
        "fp32_ms_by_threads": {str(w): _time_ms(partial(top_k, d_o, one, K, workers=w)) for w in SCAN_THREADS},
        "fp32_bytes": int(d_o.nbytes),
        "int8_blockwise_ms": _time_ms(lambda: top_k_int8(q8, scale, one, K)),
        "int8_bytes": int(q8.nbytes + scale.nbytes),
        "fp32_batch64_per_query_ms": round(batch_ms["p50"] / BATCH, 4),
        "int8_top10_overlap_with_fp32": round(float(overlap), 4),
    }


def bytes_per_tile(localizer: Localizer) -> dict[str, Any]:
    """Bundle bytes per tile (d_O fp16 + PE memory + centre) for fp32, fp16 and int8 memory."""
    spec = localizer.bundle.payload(schema.PE_MEMORY)
    cells, channels = spec.shape[1], spec.shape[2]
    dim = localizer.d_o.shape[1]
    fixed = dim * 2 + 2 * 8
    return {
        "pe_memory_shape_per_tile": [cells, channels],
        "D": dim,
        "fp32": fixed + cells * channels * 4,
        "fp16": fixed + cells * channels * 2,
        "int8": fixed + cells * channels + 4,
        "note": "d_O stored fp16 (D * 2 bytes), centre float64 x 2, int8 adds a float32 scale per tile",
    }


def scaling_report(localizer: Localizer, sizes: tuple[int, ...] = SIZES, seed: int = 0) -> dict[str, Any]:
    """Retrieval time and memory against Z on synthetic descriptors of the bundle's width D."""
    rng = np.random.default_rng(seed)
    dim = int(localizer.d_o.shape[1])
    return {
        "data": "synthetic: random unit vectors, not a real map",
        "D": dim,
        "k": K,
        "scan": "numpy einsum + argpartition per row block, one block per thread (toloc_edge.retrieval.top_k)",
        "rows": [scale_one(z, dim, rng) for z in sizes],
        "bundle_bytes_per_tile": bytes_per_tile(localizer),
    }
