"""`bench --scaling` (build side): retrieval on SYNTHETIC descriptors (random unit vectors), time and memory by Z.

Options measured per Z: d_O held as float32 (fp16 in the bundle widens to this at load) scanned by 1 and by 2
threads, the int8 scan the runtime uses from INT8_MIN_ROWS tiles (onnxruntime MatMulInteger over a prepacked
int8 copy, a short list re-scored in fp32) on 1 and 2 threads, and a float32 batch of 64 queries (per-query cost
when batching). The int8 answer is compared with the fp32 scan's: top-10 identical (same tiles, same order).
From INT8_MIN_ROWS, d_O stored as int8 (as `--quantize pq` writes it) is scanned two ways: widened to a float32
copy and re-quantized (the runtime before d_O stayed int8) and as stored (UnitRows); their top-10 must be identical.
Bundle bytes per tile are computed for fp32, fp16 and int8 PE memory from the bundle's real M, C and D.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np

from export.bundle_payload import descriptors_int8
from toloc_edge.bundle.schema import PQ_CODES_PER_TOKEN
from toloc_edge.retrieval import INT8_MIN_ROWS, Int8Scan, UnitRows, top_k, widen_descriptors
from toloc_edge.runtime import Localizer

SIZES = (10_000, 100_000, 1_000_000)
REPEATS = 15
AGREEMENT_QUERIES = 200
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


def stored_int8(d_o: np.ndarray, queries: np.ndarray, workers: int = SCAN_THREADS[-1]) -> dict[str, Any]:
    """d_O stored as int8 rows: the scan over a widened float32 copy against the scan of the stored rows (time,
    bytes the scan's arrays hold beside the mapped file, top-10 agreement)."""
    stored = descriptors_int8(d_o)
    rows, dim = stored.shape
    widened = Int8Scan(widen_descriptors(stored), workers)
    want = widened.top_k(queries, K)
    widened_ms = _time_ms(partial(widened.top_k, queries[:1], K))
    del widened
    as_stored = Int8Scan(UnitRows(stored), workers)
    got = as_stored.top_k(queries, K)
    return {
        "widened_ms": widened_ms,
        "as_stored_ms": _time_ms(partial(as_stored.top_k, queries[:1], K)),
        "widened_held_bytes": rows * dim * 4 + rows * dim,
        "as_stored_held_bytes": rows * 4 + rows * dim,
        "held_bytes_note": "beside the stored int8 rows (mapped from the bundle): widened = float32 copy + int8 "
        "copy for onnxruntime; as stored = one float32 norm per row + the int8 copy, quantized block by block",
        "top10_identical": round(float(np.mean(np.all(want[0] == got[0], axis=1))), 4),
        "top10_scores_identical": bool(np.array_equal(want[1], got[1])),
        "threads": workers,
    }


def scale_one(z: int, dim: int, rng: np.random.Generator) -> dict[str, Any]:
    """Query time (ms) and resident bytes of each option at Z tiles; top-10 agreement of int8 with fp32."""
    d_o = _unit_rows(rng, z, dim)
    queries = _unit_rows(rng, max(BATCH, AGREEMENT_QUERIES), dim)
    one = queries[:1]
    fp32_ms = {str(w): _time_ms(partial(top_k, d_o, one, K, workers=w)) for w in SCAN_THREADS}
    int8_ms, identical = {}, 0.0
    for workers in SCAN_THREADS:
        t0 = time.perf_counter()
        scan = Int8Scan(d_o, workers)
        build_s = time.perf_counter() - t0
        int8_ms[str(workers)] = {**_time_ms(partial(scan.top_k, one, K)), "build_s": round(build_s, 2)}
        if workers == SCAN_THREADS[-1]:
            exact = top_k(d_o, queries[:AGREEMENT_QUERIES], K, workers=workers)
            approx = scan.top_k(queries[:AGREEMENT_QUERIES], K)
            identical = float(np.mean(np.all(exact[0] == approx[0], axis=1)))
        del scan
    batch_ms = _time_ms(lambda: top_k(d_o, queries[:BATCH], K), repeats=5)
    best_fp32 = min(v["p50"] for v in fp32_ms.values())
    return {
        "Z": z,
        "fp32_ms_by_threads": fp32_ms,
        "fp32_bytes": int(d_o.nbytes),
        "int8_ms_by_threads": int8_ms,
        "int8_bytes": int(d_o.shape[0] * d_o.shape[1]),
        "int8_over_best_fp32_p50": round(min(v["p50"] for v in int8_ms.values()) / best_fp32, 3),
        "runtime_scan": "int8" if z >= INT8_MIN_ROWS else "fp32",
        "fp32_batch64_per_query_ms": round(batch_ms["p50"] / BATCH, 4),
        "int8_top10_identical_to_fp32": round(identical, 4),
        "agreement_queries": AGREEMENT_QUERIES,
        **({"stored_int8_d_o": stored_int8(d_o, queries[:AGREEMENT_QUERIES])} if z >= INT8_MIN_ROWS else {}),
    }


def bytes_per_tile(localizer: Localizer) -> dict[str, Any]:
    """Bundle bytes per tile of the tile arrays for fp32, fp16 and int8 PE memory (d_O fp16, centre float64) and
    for `--quantize pq` as written (d_O int8, centre float32, id int32, float16 codebooks) at this Z."""
    cells, channels = localizer.bundle.memory_dims()
    dim = localizer.d_o.shape[1]
    fixed = dim * 2 + 2 * 8
    codes = PQ_CODES_PER_TOKEN["pq"]
    codebooks = codes * 256 * (channels // codes) * 2
    return {
        "pe_memory_shape_per_tile": [cells, channels],
        "D": dim,
        "fp32": fixed + cells * channels * 4,
        "fp16": fixed + cells * channels * 2,
        "int8": fixed + cells * channels + 4,
        "pq": round(dim + 2 * 4 + 4 + cells * codes + codebooks / localizer.bundle.num_tiles, 1),
        "note": "fp32/fp16/int8: d_O fp16 (D * 2 bytes), centre float64 x 2, int8 adds a float32 scale per tile, "
        f"tile ids not counted; pq: d_O int8, centre float32 x 2, id int32, {codes} one-byte codes per "
        "token plus the float16 codebooks over Z; graphs and description grid in none (bundle info: all-in)",
    }


def scaling_report(localizer: Localizer, sizes: tuple[int, ...] = SIZES, seed: int = 0) -> dict[str, Any]:
    """Retrieval time and memory against Z on synthetic descriptors of the bundle's width D."""
    rng = np.random.default_rng(seed)
    dim = int(localizer.d_o.shape[1])
    return {
        "data": "synthetic: random unit vectors, not a real map",
        "D": dim,
        "k": K,
        "scan": "fp32: numpy einsum + argpartition per row block, one block per thread (retrieval.top_k); int8: "
        "onnxruntime MatMulInteger over a prepacked int8 copy, 64-row short list re-scored in fp32 (Int8Scan)",
        "rows": [scale_one(z, dim, rng) for z in sizes],
        "bundle_bytes_per_tile": bytes_per_tile(localizer),
    }
