"""Places are clusters at the stated link distance, however many cells tie: never merged silently."""

from __future__ import annotations

from collections import deque

import numpy as np

from toloc_edge.place_search import CLUSTER_LINK_M, place_labels


def _reference_labels(xy: np.ndarray, link_m: float) -> np.ndarray:
    """Breadth-first search over 8-neighbouring buckets (the rule place_labels states), numbered by first cell."""
    buckets = [tuple(b) for b in np.floor(xy / link_m).astype(np.int64).tolist()]
    members: dict[tuple[int, int], list[int]] = {}
    for i, b in enumerate(buckets):
        members.setdefault(b, []).append(i)
    labels = np.full(len(xy), -1, dtype=np.int64)
    next_label = 0
    for i in range(len(xy)):
        if labels[i] >= 0:
            continue
        queue = deque([buckets[i]])
        seen = {buckets[i]}
        while queue:
            bx, by = queue.popleft()
            for j in members[(bx, by)]:
                labels[j] = next_label
            for dx in (-1, 0, 1):
                for dy in (-1, 0, 1):
                    nb = (bx + dx, by + dy)
                    if nb in members and nb not in seen:
                        seen.add(nb)
                        queue.append(nb)
        next_label += 1
    return labels


def test_twenty_thousand_tied_cells_over_two_km_keep_their_places() -> None:
    rng = np.random.default_rng(0)
    # 40 separate streets 50 m apart, 2 km long, a cell every 4 m along each: 40 places, 20,000 cells
    streets = np.repeat(np.arange(40) * 50.0, 500)
    along = np.tile(np.arange(500) * 4.0, 40)
    xy = np.stack([along, streets], axis=1)[rng.permutation(20_000)]
    labels = place_labels(xy, CLUSTER_LINK_M)
    assert len(np.unique(labels)) == 40
    for label in np.unique(labels):
        assert len(np.unique(xy[labels == label, 1])) == 1  # one street each
    np.testing.assert_array_equal(labels, _reference_labels(xy, CLUSTER_LINK_M))


def test_place_labels_match_a_breadth_first_search_on_random_cells() -> None:
    rng = np.random.default_rng(1)
    for n in (1, 2, 50, 500, 3000):
        xy = rng.uniform(-300, 300, size=(n, 2))
        np.testing.assert_array_equal(place_labels(xy, CLUSTER_LINK_M), _reference_labels(xy, CLUSTER_LINK_M))
