"""The oracle matcher: sentence parsing round trips, scoring, and recovering positions on a real crop."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from maps.dataset import QueryRecord, load_dataset
from maps.oracle import (
    candidate_grid,
    dataset_listing,
    describe_positions,
    describe_queries,
    match,
    run_oracle,
    standable_positions,
)
from maps.taxonomy import ALL_CLASSES
from maps.templates import Listing, sentence
from toloc_edge.hint_match import encode, score
from toloc_edge.place_search import DescriptionIndex


def test_reading_generated_sentences_gives_back_their_classes_in_order() -> None:
    lists = [[], ["road"], ["tree row", "bench"], ["building", "street lamp", "give way sign", "tree", "grass"]]
    five = [sentence(d, c) for d, c in zip(("top", "north", "south", "west", "east"), [["ATM"], *lists], strict=True)]
    record = QueryRecord(0, 0, (0.0, 0.0), (0.0, 0.0), tuple(five))  # type: ignore[arg-type]
    codes = describe_queries([record], Listing.parse("all"))[0]
    expected = [[ALL_CLASSES.index(c) for c in names] for names in [["ATM"], *lists]]
    assert codes.tolist() == encode(expected, len(ALL_CLASSES)).tolist()


def _codes(*lists: list[list[int]]) -> np.ndarray:
    return np.stack([encode(five, 3) for five in lists])


def test_identical_description_scores_highest_and_none_matches_none() -> None:
    query = encode([[0], [1], [], [], [2, 3]], 3)
    cands = _codes([[0], [1], [], [], [2, 3]], [[0], [1], [], [], [2]], [[4], [4], [4], [4], [4]])
    s = score(query, cands)
    assert np.isclose(s[0], 1.0 + 0.05)
    assert s[0] > s[1] > s[2]
    assert np.isclose(s[1], (4 + 0.5) / 5 + 0.04)
    assert np.isclose(s[2], 0.0)
    xy = np.array([[0.0, 0.0], [50.0, 0.0], [100.0, 0.0]])
    index = DescriptionIndex.of_codes(cands, xy)
    identical = index.exact(query)
    assert identical is not None and index.cells_of(np.array([identical])).tolist() == [[0.0, 0.0]]


def test_order_of_classes_only_breaks_ties() -> None:
    query = encode([[0], [1, 2], [], [], []], 3)
    cands = _codes([[0], [2, 1], [], [], []], [[0], [1, 2], [], [], []])
    s = score(query, cands)
    assert s[1] > s[0] and np.isclose(s[1] - s[0], 0.01)


def test_ties_form_places_and_the_largest_place_predicts_its_centroid() -> None:
    five = [[0], [1], [2], [3], [4]]
    query = _codes(five)
    cands = _codes(five, five, five, [[5], [1], [2], [3], [4]])
    xy = np.array([[0.0, 0.0], [2.0, 0.0], [200.0, 300.0], [1.0, 1.0]])
    result = match(query, cands, xy, k=2)
    assert result.tie_counts[0] == 3 and result.exact_counts[0] == 3 and result.place_counts[0] == 2
    assert np.allclose(result.predicted_xy[0], [1.0, 0.0])


def test_a_querys_own_position_matches_it_exactly(crop_dataset_dir: Path) -> None:
    ds = load_dataset(crop_dataset_dir)
    queries = ds.queries("val")[:20]
    listing = dataset_listing(ds)
    own = describe_positions(ds, np.array([q.position_xy for q in queries]), listing)
    assert listing.name == "all" and np.array_equal(own, describe_queries(queries, listing))


def test_no_candidate_stands_inside_a_building(crop_dataset_dir: Path) -> None:
    ds = load_dataset(crop_dataset_dir)
    assert standable_positions(ds, candidate_grid(ds, "val", 2.0)).all()


def test_candidate_grid_covers_the_split_tiles_only(crop_dataset_dir: Path) -> None:
    ds = load_dataset(crop_dataset_dir)
    grid = candidate_grid(ds, "val", 4.0)
    centres = ds.tile_centres_xy[ds.tile_ids("val")]
    chebyshev = np.abs(grid[:, None, :] - centres[None, :, :]).max(axis=-1).min(axis=1)
    assert len(grid) > 0 and chebyshev.max() <= 25.0


def test_oracle_localizes_most_crop_queries_within_ten_metres(crop_dataset_dir: Path) -> None:
    report = run_oracle(load_dataset(crop_dataset_dir), "val", grid_m=2.0, limit=40)
    assert report["queries"] == 40
    assert report["metrics"]["SR@10m"] >= 50.0
    assert report["metrics"]["R@10_eta25m"] >= report["metrics"]["R@1_eta25m"]
