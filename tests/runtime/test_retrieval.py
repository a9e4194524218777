"""Top-K retrieval: argpartition order equals a stable full sort; int8 rows barely change the top 10."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from toloc_edge import retrieval
from toloc_edge.retrieval import (
    DescriptorScan,
    Int8Scan,
    UnitRows,
    order_top_k,
    quantize_db_int8,
    quantize_query_u8,
    quantized_rows_t,
    top_k,
    unit_descriptors,
    widen_descriptors,
)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 300), st.integers(1, 20), st.integers(0, 10_000))
def test_top_k_equals_a_stable_full_sort(z: int, k: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    scores = np.round(rng.standard_normal((3, z)), 1).astype(np.float32)  # rounding makes ties common
    expected = np.argsort(-scores, axis=1, kind="stable")[:, :k]
    assert np.array_equal(order_top_k(scores, k), expected)


def test_fp16_descriptors_are_widened_to_unit_float32_rows() -> None:
    rng = np.random.default_rng(0)
    raw = rng.standard_normal((50, 16)).astype(np.float16) * 3
    wide = widen_descriptors(raw)
    assert wide.dtype == np.float32 and wide.flags.c_contiguous
    assert np.allclose(np.linalg.norm(wide, axis=1), 1.0, atol=1e-5)


@pytest.mark.parametrize("workers", [2, 3])
@pytest.mark.parametrize("z", [7, 1000, 4099])
def test_threaded_scan_gives_the_one_thread_answer_with_ties(workers: int, z: int) -> None:
    rng = np.random.default_rng(z)
    d_o = rng.standard_normal((z, 16)).astype(np.float32)
    d_o[::5] = d_o[2]  # many exact ties, spread over every row block
    d_t = rng.standard_normal((4, 16)).astype(np.float32)
    d_t[1] = d_o[2]
    want = top_k(d_o, d_t, 10)
    got = top_k(d_o, d_t, 10, workers=workers, min_elements=0)
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], want[1])


def test_int8_scan_gives_the_fp32_top_10_and_its_exact_scores() -> None:
    rng = np.random.default_rng(1)
    d_o = widen_descriptors(rng.standard_normal((3000, 32)).astype(np.float32))
    d_t = widen_descriptors(rng.standard_normal((40, 32)).astype(np.float32))
    scan = DescriptorScan(d_o, workers=1, int8_min_rows=0)
    got_idx, got_scores = scan.top_k(d_t, 10)
    want_idx, want_scores = top_k(d_o, d_t, 10)
    assert scan.uses_int8
    np.testing.assert_array_equal(got_idx, want_idx)
    np.testing.assert_array_equal(got_scores, want_scores)


def test_int8_scan_graph_accumulates_exact_int32_dot_products() -> None:
    rng = np.random.default_rng(2)
    d_o = widen_descriptors(rng.standard_normal((500, 16)).astype(np.float32))
    d_t = widen_descriptors(rng.standard_normal((3, 16)).astype(np.float32))
    scan = Int8Scan(d_o, threads=1)
    q, _ = quantize_db_int8(d_o)
    query = quantize_query_u8(d_t).astype(np.int32) - 128
    (scores,) = scan._session.run(["scores"], {"query_u8": quantize_query_u8(d_t)})
    np.testing.assert_array_equal(scores, query @ q.astype(np.int32).T)


def test_small_databases_keep_the_fp32_scan() -> None:
    d_o = widen_descriptors(np.eye(8, dtype=np.float32))
    scan = DescriptorScan(d_o, workers=1)
    idx, _ = scan.top_k(d_o[3:4], 2)
    assert not scan.uses_int8 and idx[0, 0] == 3


@pytest.mark.parametrize("k", [1, 3, 10])
def test_fp32_scan_gives_the_reference_top_k_with_ties(k: int) -> None:
    rng = np.random.default_rng(k)
    # eighths: every dot product is exact in float32 whatever the summation order, so ties stay ties
    d_o = rng.integers(-4, 5, size=(700, 16)).astype(np.float32) / 8
    d_o[::7] = d_o[3]
    d_t = rng.integers(-4, 5, size=(5, 16)).astype(np.float32) / 8
    d_t[2] = d_o[3]
    scan = DescriptorScan(d_o, workers=1)
    got_idx, got_scores = scan.top_k(d_t, k)
    want_idx, want_scores = top_k(d_o, d_t, k)
    assert not scan.uses_int8
    np.testing.assert_array_equal(got_idx, want_idx)
    np.testing.assert_array_equal(got_scores, want_scores)


def _stored_int8(rows: int, dim: int, seed: int) -> np.ndarray:
    """d_O as `bundle build --quantize pq` stores it: int8 rows, each scaled to a peak of 127."""
    raw = np.random.default_rng(seed).standard_normal((rows, dim)).astype(np.float32)
    peak = np.abs(raw).max(axis=1, keepdims=True)
    return np.rint(raw / peak * 127).astype(np.int8)


def test_stored_int8_rows_widen_bit_for_bit_as_the_float32_copy_did() -> None:
    stored = _stored_int8(3000, 32, 3)
    rows = UnitRows(stored)
    wide = widen_descriptors(stored)
    picks = np.array([2999, 0, 17, 17])
    np.testing.assert_array_equal(rows[picks], wide[picks])
    np.testing.assert_array_equal(rows[5], wide[5])
    np.testing.assert_array_equal(np.asarray(rows), wide)
    assert rows.stored is stored and rows.shape == wide.shape


def test_a_large_stored_int8_d_o_stays_int8_and_small_ones_widen() -> None:
    stored = _stored_int8(300, 16, 4)
    held = unit_descriptors(stored, int8_min_rows=300)
    assert isinstance(held, UnitRows) and held.stored is stored
    assert isinstance(unit_descriptors(stored, int8_min_rows=301), np.ndarray)
    assert isinstance(unit_descriptors(stored.astype(np.float16), int8_min_rows=0), np.ndarray)


def test_the_scan_of_stored_int8_rows_gives_the_widened_top_10_and_its_exact_scores() -> None:
    stored = _stored_int8(3000, 32, 5)
    d_t = widen_descriptors(np.random.default_rng(6).standard_normal((40, 32)).astype(np.float32))
    scan = DescriptorScan(UnitRows(stored), workers=1)
    got_idx, got_scores = scan.top_k(d_t, 10)
    want_idx, want_scores = top_k(widen_descriptors(stored), d_t, 10)
    assert scan.uses_int8
    np.testing.assert_array_equal(got_idx, want_idx)
    np.testing.assert_array_equal(got_scores, want_scores)


def test_stored_int8_rows_quantize_block_by_block_to_the_widened_int8_rows(monkeypatch: pytest.MonkeyPatch) -> None:
    stored = _stored_int8(1000, 16, 7)
    monkeypatch.setattr(retrieval, "_NORM_CHUNK_ROWS", 96)  # many blocks, the last one short
    got = quantized_rows_t(UnitRows(stored))
    want, _ = quantize_db_int8(widen_descriptors(stored))
    assert got.flags.c_contiguous
    np.testing.assert_array_equal(got, want.T)
