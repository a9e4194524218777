"""The oracle matcher: sentence parsing round trips, scoring, and recovering positions on a real crop."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from maps.dataset import QueryRecord, load_dataset
from maps.observer import preset
from maps.oracle import (
    candidate_grid,
    dataset_listing,
    describe_positions,
    describe_queries,
    match,
    run_oracle,
    standable_positions,
    statements_of,
)
from maps.taxonomy import ALL_CLASSES
from maps.templates import Listing, sentence
from toloc_edge.hint_match import encode


def test_reading_generated_sentences_gives_back_their_classes_in_order() -> None:
    lists = [[], ["road"], ["tree row", "bench"], ["building", "street lamp", "give way sign", "tree", "grass"]]
    five = [sentence(d, c) for d, c in zip(("top", "north", "south", "west", "east"), [["ATM"], *lists], strict=True)]
    record = QueryRecord(0, 0, (0.0, 0.0), (0.0, 0.0), tuple(five))  # type: ignore[arg-type]
    codes = describe_queries([record], Listing.parse("all"))[0]
    expected = [[ALL_CLASSES.index(c) for c in names] for names in [["ATM"], *lists]]
    assert codes.tolist() == encode(expected, len(ALL_CLASSES)).tolist()


def _codes(*lists: list[list[int]]) -> np.ndarray:
    return np.stack([encode(five, 3) for five in lists])


def test_ties_form_places_and_the_largest_place_predicts_its_centroid() -> None:
    five = [[0], [1], [2], [3], [4]]
    cands = _codes(five, five, five, [[5], [1], [2], [3], [4]])
    xy = np.array([[0.0, 0.0], [2.0, 0.0], [200.0, 300.0], [1.0, 1.0]])
    result = match(statements_of([tuple(sentence(d, [ALL_CLASSES[c] for c in cl]) for d, cl in zip(
        ("top", "north", "south", "west", "east"), five, strict=True))]), cands, xy, preset("full"), k=2)  # fmt: skip
    assert result.tie_counts[0] == 3 and result.exact_counts[0] == 3 and result.place_counts[0] == 2
    assert np.allclose(result.predicted_xy[0], [1.0, 0.0])


def test_a_sentence_left_out_says_nothing_about_its_direction() -> None:
    said = statements_of([("The pose is on top of road.", "", "The pose is south of None.", "", "")])[0]
    road = ALL_CLASSES.index("road")
    assert said.named == ((road,), None, (), None, None)


def test_the_oracle_of_an_observer_scores_that_observers_descriptions(crop_dataset_dir: Path) -> None:
    ds = load_dataset(crop_dataset_dir)
    report = run_oracle(ds, "val", grid_m=2.0, limit=30, observer="nearest-2")
    assert report["observer"] == "nearest-2" and report["queries"] == 30
    full = run_oracle(ds, "val", grid_m=2.0, limit=30)
    assert full["observer"] == "full" and full["metrics"]["SR@10m"] >= report["metrics"]["SR@10m"]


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
