"""The oracle matcher: sentence parsing round trips, scoring, and recovering positions on a real crop."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from maps.dataset import load_dataset
from maps.oracle import (
    Descriptions,
    candidate_grid,
    describe_positions,
    describe_queries,
    match,
    parse_sentence_classes,
    run_oracle,
    score,
)
from maps.taxonomy import ALL_CLASSES
from maps.templates import sentence


def test_parsing_a_sentence_gives_back_its_classes_in_order() -> None:
    for classes in ([], ["road"], ["tree row", "bench"], ["building", "street lamp", "give way sign"]):
        assert parse_sentence_classes(sentence("north", classes)) == [ALL_CLASSES.index(c) for c in classes]
    assert parse_sentence_classes(sentence("top", ["ATM"])) == [ALL_CLASSES.index("ATM")]


def test_identical_description_scores_highest_and_none_matches_none() -> None:
    query = Descriptions(np.array([[1, 2, 0, 0, 4]], dtype=np.uint64), np.array([[1, 2, 0, 0, 3]]))
    cands = Descriptions(
        np.array([[1, 2, 0, 0, 4], [1, 2, 0, 0, 6], [8, 8, 8, 8, 8]], dtype=np.uint64),
        np.array([[1, 2, 0, 0, 3], [1, 2, 0, 0, 9], [5, 5, 5, 5, 5]]),
    )
    s = score(query, cands, 0)
    assert np.isclose(s[0], 1.05)
    assert s[0] > s[1] > s[2]
    assert np.isclose(s[1], (4 + 0.5) / 5 + 0.04)
    assert np.isclose(s[2], 0.0)


def test_ties_predict_their_centroid_and_are_counted() -> None:
    query = Descriptions(np.array([[1, 1, 1, 1, 1]], dtype=np.uint64), np.array([[1, 1, 1, 1, 1]]))
    cands = Descriptions(np.ones((3, 5), dtype=np.uint64), np.ones((3, 5), dtype=np.int64))
    xy = np.array([[0.0, 0.0], [10.0, 0.0], [20.0, 30.0]])
    result = match(query, cands, xy, k=2)
    assert result.tie_counts[0] == 3 and result.exact_counts[0] == 3
    assert np.allclose(result.predicted_xy[0], [10.0, 10.0])


def test_a_querys_own_position_matches_it_exactly(crop_dataset_dir: Path) -> None:
    ds = load_dataset(crop_dataset_dir)
    queries = ds.queries("val")[:20]
    own = describe_positions(ds, np.array([q.position_xy for q in queries]))
    parsed = describe_queries(queries)
    assert np.array_equal(own.masks, parsed.masks)
    assert np.array_equal(own.codes, parsed.codes)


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
