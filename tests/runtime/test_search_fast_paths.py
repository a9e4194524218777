"""The search's fast paths answer exactly what their plain forms answer: dense bucket arrays against binary search
and sorting, radix passes against a full stable sort, a list's mixture gathered against a per-description one."""

from __future__ import annotations

import numpy as np
import pytest

from toloc_edge import place_search, posterior
from toloc_edge.hint_match import encode
from toloc_edge.likelihood import ObserverLikelihood, Statement
from toloc_edge.likelihood_search import DescriptionScorer
from toloc_edge.observer import default_search_styles
from toloc_edge.place_search import CLUSTER_LINK_M, DescriptionIndex, place_count, place_labels
from toloc_edge.posterior import posterior_modes

CLASSES = ("building", "road", "path", "tree", "bench", "grass", "park", "street lamp")
DIRECTIONS = ("top", "north", "south", "west", "east")


def _posterior(rng: np.random.Generator, spread_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Cells on a 2 m lattice in blobs over `spread_m`, with tied and untied weights."""
    centres = rng.uniform(0.0, spread_m, size=(30, 2))
    xy = np.concatenate([np.round(c / 2.0) * 2.0 + rng.integers(-6, 7, size=(40, 2)) * 2.0 for c in centres])
    weight = np.where(rng.random(len(xy)) < 0.5, 1.0, rng.uniform(0.0, 1.0, len(xy)))
    return xy, weight


def _same_modes(a: posterior.Modes, b: posterior.Modes) -> None:
    np.testing.assert_array_equal(a.xy, b.xy)
    np.testing.assert_array_equal(a.mass, b.mass)
    np.testing.assert_array_equal(a.cells, b.cells)


@pytest.mark.parametrize("spread_m", [150.0, 3_000.0, 2_000_000.0])  # keys within 16 bits, 32 bits, wider
def test_posterior_modes_are_the_same_through_dense_buckets_or_binary_search(
    spread_m: float, monkeypatch: pytest.MonkeyPatch
) -> None:
    xy, weight = _posterior(np.random.default_rng(int(spread_m)), spread_m)
    fast = posterior_modes(xy, weight, 10.0, 6)
    monkeypatch.setattr(posterior, "_DENSE_BUCKETS_PER_BUCKET", 0)
    monkeypatch.setattr(posterior, "_DENSE_BUCKETS_ANYWAY", 0)
    _same_modes(fast, posterior_modes(xy, weight, 10.0, 6))


@pytest.mark.parametrize("size", [1 << 10, 1 << 16, (1 << 16) + 1, 1 << 32, (1 << 32) + 1, 1 << 40])
def test_radix_passes_order_keys_as_a_stable_sort_does(size: int) -> None:
    rng = np.random.default_rng(size % 1000)
    keys = rng.integers(0, min(size, 50), size=3000) * (size // 50) + rng.integers(0, 2, size=3000)
    keys = np.minimum(keys, size - 1)
    np.testing.assert_array_equal(posterior._stable_order(keys, size), np.argsort(keys, kind="stable"))


def test_the_heaviest_buckets_come_first_in_index_order_among_ties() -> None:
    rng = np.random.default_rng(3)
    values = rng.integers(0, 20, size=5000).astype(np.float64)  # many ties at every value
    for count in (1, 7, 4096, 5000, 6000):
        want = np.argsort(-values, kind="stable")[:count]
        np.testing.assert_array_equal(posterior._heaviest_first(values, count), want)


def test_place_labels_are_the_same_through_a_dense_array_or_a_sort(monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(5)
    xy = np.concatenate([rng.uniform(0.0, 400.0, size=(2000, 2)), rng.uniform(0.0, 40.0, size=(500, 2)) + 900.0])
    dense = place_labels(xy, CLUSTER_LINK_M)
    monkeypatch.setattr(place_search, "_DENSE_KEYS_PER_KEY", 0)
    monkeypatch.setattr(place_search, "_DENSE_KEYS_ANYWAY", 0)
    np.testing.assert_array_equal(dense, place_labels(xy, CLUSTER_LINK_M))
    assert dense.max() >= 1


@pytest.mark.parametrize("seed", range(6))
def test_the_count_of_places_is_that_of_their_labels_in_any_cell_order(seed: int) -> None:
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0.0, 60.0 + 200.0 * seed, size=(300 + 500 * seed, 2))
    count = place_count(xy, CLUSTER_LINK_M)
    assert (
        count == place_labels(xy, CLUSTER_LINK_M).max() + 1 == place_count(xy[rng.permutation(len(xy))], CLUSTER_LINK_M)
    )
    assert place_count(xy[:1], CLUSTER_LINK_M) == 1 and place_count(xy[:0], CLUSTER_LINK_M) == 0


def test_one_named_direction_is_mixed_per_list_exactly_as_per_description() -> None:
    rng = np.random.default_rng(11)
    pool = [[list(rng.permutation(len(CLASSES))[: rng.integers(0, 5)]) for _ in range(5)] for _ in DIRECTIONS]
    cells = [[pool[d][rng.integers(len(pool[d]))] for d in range(len(DIRECTIONS))] for _ in range(600)]
    codes = np.stack([encode(lists, len(CLASSES)) for lists in cells])
    xy = np.stack([np.arange(600) % 30 * 2.0, np.arange(600) // 30 * 2.0], axis=1)
    index = DescriptionIndex.of_codes(codes, xy)
    lik = ObserverLikelihood(index.table, CLASSES, DIRECTIONS, default_search_styles())
    scorer = DescriptionScorer(index, lik)
    every = np.arange(index.descriptions)
    for d in range(len(DIRECTIONS)):
        for named in [(), (1,), (0, 3)]:
            statement = Statement(
                tuple(named if e == d else None for e in range(len(DIRECTIONS))), ((),) * len(DIRECTIONS)
            )
            terms, lacking = lik.direction_terms(d, named, ())
            assert terms.shape[1] < len(every)  # the per-list form applies where the term needs no neighbours
            total = np.repeat(lik.log_weights[:, None], len(every), axis=1)
            total += terms[:, index.local_ids[d][every]]
            near = scorer._near_count(statement, d, every) if lacking.any() else None
            if near is not None:
                total += lik.near_gains()[:, None] * near[None, :]
            top = total.max(axis=0)
            by_description = top + np.log(np.exp(total - top).sum(axis=0))
            np.testing.assert_array_equal(
                scorer._mixture(statement, scorer.terms(statement).directions, every), by_description
            )


@pytest.mark.parametrize("seed", range(4))
def test_posterior_modes_on_a_grid_are_those_of_every_pair(seed: int) -> None:
    """A candidate's discs gathered at the grid offsets within them hold what the distance of every pair says."""
    xy, weight = _posterior(np.random.default_rng(seed), 300.0)
    xy, first = np.unique(xy + 1.0, axis=0, return_index=True)  # cell centres of a 2 m grid, each cell once
    weight = weight[first]
    on_grid, by_pairs = posterior_modes(xy, weight, 10.0, 6, lattice_m=2.0), posterior_modes(xy, weight, 10.0, 6)
    np.testing.assert_array_equal(on_grid.xy, by_pairs.xy)
    np.testing.assert_array_equal(on_grid.cells, by_pairs.cells)
    np.testing.assert_allclose(on_grid.mass, by_pairs.mass, rtol=1e-12)  # the same cells, summed in another order
