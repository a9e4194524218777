"""Description-verified re-ranking over a synthetic description grid: agreement, tile rank, refusals."""

from __future__ import annotations

import zlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from toloc_edge.errors import BundleError
from toloc_edge.hint_match import ListTable, encode, score, score_ids
from toloc_edge.rerank import DescriptionLookup, grid_window_cells, grid_windows_cells, query_codes, rerank

GRID_M = 2.0


def _lookup() -> DescriptionLookup:
    """A 100 m x 100 m grid (50 x 50 cells) of empty descriptions with two marked cells."""
    codes = np.zeros((50, 50, 5, 3), dtype=np.uint8)
    codes[10, 40] = encode([[6], [0], [], [], [19]], 3)  # centre x = 81, y = 79
    codes[30, 5] = encode([[6], [0], [], [], [19, 24]], 3)  # centre x = 11, y = 39
    return DescriptionLookup(codes, x_min_m=0.0, y_max_m=100.0, grid_m=GRID_M)


def test_exactly_matching_cell_wins_inside_the_ranked_tiles() -> None:
    query = encode([[6], [0], [], [], [19]], 3)
    got = rerank(_lookup(), query, np.array([[75.0, 75.0], [20.0, 40.0]]), tile_half_m=25.0)
    assert got is not None
    assert got.position_xy == (81.0, 79.0) and got.tile_rank == 0 and got.tied_cells == 1


def test_better_agreement_in_a_lower_ranked_tile_beats_the_top_tile() -> None:
    query = encode([[6], [0], [], [], [19, 24]], 3)
    got = rerank(_lookup(), query, np.array([[75.0, 75.0], [20.0, 40.0]]), tile_half_m=25.0)
    assert got is not None and got.tile_rank == 1 and got.position_xy == (11.0, 39.0)


def test_ties_keep_the_highest_ranked_tile_and_give_the_centroid() -> None:
    query = encode([[], [], [], [], []], 3)
    lookup = DescriptionLookup(np.zeros((4, 4, 5, 3), dtype=np.uint8), 0.0, 8.0, GRID_M)
    got = rerank(lookup, query, np.array([[4.0, 4.0]]), tile_half_m=25.0)
    assert got is not None and got.tied_cells == 16 and got.position_xy == (4.0, 4.0)


def test_tiles_outside_the_grid_give_no_answer() -> None:
    assert rerank(_lookup(), encode([[]] * 5, 3), np.array([[500.0, 500.0]]), tile_half_m=25.0) is None


def test_window_holds_the_cells_whose_centres_lie_inside() -> None:
    lookup = _lookup()
    flat = lookup.window_cells((50.0, 50.0), 5.0)
    xy = lookup.cell_xy(flat)
    assert len(flat) == 36
    assert (xy[:, 0].min(), xy[:, 0].max(), xy[:, 1].min(), xy[:, 1].max()) == (45.0, 55.0, 45.0, 55.0)


def test_query_codes_follow_the_manifest_class_names() -> None:
    names = ["building", "road", "tree"]
    got = query_codes([("road",), ("tree", "building"), (), (), ("unknown",)], names, 3)
    assert got.tolist() == [[2, 0, 0], [3, 1, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0]]


def test_blob_round_trip_and_refusals() -> None:
    codes = _lookup().codes
    spec = {"rows": 50, "cols": 50, "directions": 5, "slots": 3, "x_min_m": 0.0, "y_max_m": 100.0, "grid_m": 2.0}
    blob = zlib.compress(codes.tobytes())
    assert np.array_equal(DescriptionLookup.from_blob(blob, spec).codes, codes)
    with pytest.raises(BundleError, match="manifest says"):
        DescriptionLookup.from_blob(blob, {**spec, "rows": 49})
    with pytest.raises(BundleError, match="corrupt zlib"):
        DescriptionLookup.from_blob(b"not zlib at all", spec)
    with pytest.raises(BundleError, match="implausible"):
        DescriptionLookup.from_blob(blob, {**spec, "rows": 10**9})
    with pytest.raises(BundleError, match="bad manifest"):
        DescriptionLookup.from_blob(blob, {"rows": 50})


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from([50, 250]))
def test_list_table_scores_equal_the_oracle_score_bit_for_bit(seed: int, classes: int) -> None:
    rng = np.random.default_rng(seed)
    codes = rng.integers(1, classes, size=(40, 30, 5, 3)).astype(np.uint8)
    codes[rng.random((40, 30, 5, 3)) < 0.4] = 0
    codes = np.sort(codes, axis=-1)[..., ::-1].copy()  # named classes first, as encode() writes them
    codes[::3, ::4] = codes[1, 1]  # repeated descriptions, so lists are shared between cells
    query = codes[rng.integers(40), rng.integers(30)].copy()
    query[rng.integers(5)] = 0
    table = ListTable.of(codes)
    flat = rng.permutation(40 * 30)[:700]
    want = score(query, codes.reshape(-1, 5, 3)[flat])
    np.testing.assert_array_equal(score_ids(query, table, table.take(flat)), want)


@settings(max_examples=80, deadline=None)
@given(st.integers(0, 10_000))
def test_all_windows_at_once_equal_one_window_at_a_time(seed: int) -> None:
    rng = np.random.default_rng(seed)
    rows, cols = (int(v) for v in rng.integers(1, 60, 2))
    grid_m, half_m = float(rng.uniform(0.5, 4.0)), float(rng.uniform(0.5, 30.0))
    centres = rng.uniform(-30.0, 150.0, size=(int(rng.integers(1, 12)), 2))
    one_by_one = [grid_window_cells(rows, cols, 0.0, 100.0, grid_m, c, half_m) for c in centres]
    flat, window = grid_windows_cells(rows, cols, 0.0, 100.0, grid_m, centres, half_m)
    np.testing.assert_array_equal(flat, np.concatenate(one_by_one))
    np.testing.assert_array_equal(window, np.repeat(np.arange(len(centres)), [len(w) for w in one_by_one]))
