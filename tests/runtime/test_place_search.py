"""The place search over a description grid: places of equally likely cells, the prior, exact lookups, the payload."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from toloc_edge.grid_payload import index_of_grid, pack_grid
from toloc_edge.hint_match import distinct_lists, encode, list_keys
from toloc_edge.likelihood import ObserverLikelihood, Statement
from toloc_edge.likelihood_search import CONFIDENCE_RADIUS_M, DescriptionScorer, search_likelihood
from toloc_edge.observer import default_search_styles
from toloc_edge.place_search import DescriptionIndex, NearestTile, SearchResult, distinct_descriptions

S = 49


def _grid() -> tuple[np.ndarray, np.ndarray]:
    """Codes [20, 20, 5, S] of a 40 m square at 2 m: None everywhere, two cells match the query exactly, one
    nearly, and a block of 3 x 3 cells far away also matches exactly."""
    codes = np.zeros((20, 20, 5, S), dtype=np.uint8)
    exact = encode([[6], [0], [], [], [19, 24]], S)
    codes[2, 2] = codes[2, 3] = exact
    codes[10, 10] = encode([[6], [0], [], [], [19]], S)
    codes[15:18, 15:18] = exact
    ii, jj = np.mgrid[0:20, 0:20]
    xy = np.stack([(jj + 0.5) * 2.0, 40.0 - (ii + 0.5) * 2.0], axis=-1)
    return codes, xy


def _index() -> DescriptionIndex:
    codes, xy = _grid()
    return DescriptionIndex.of_codes(codes.reshape(-1, 5, S), xy.reshape(-1, 2))


def search(index: DescriptionIndex, codes: np.ndarray, prior: object = None) -> SearchResult | None:
    """The likelihood search of a full five-sentence description given as codes [5, S]."""
    names = [f"class {c}" for c in range(S)]
    likelihood = ObserverLikelihood(
        index.table, names, ("top", "north", "south", "west", "east"), default_search_styles()
    )
    statement = Statement(tuple(tuple(int(c) - 1 for c in row if c) for row in codes), ((),) * 5)
    return search_likelihood(DescriptionScorer(index, likelihood), statement, prior)  # type: ignore[arg-type]


def test_exact_cells_form_places_and_the_largest_wins_without_a_prior() -> None:
    found = search(_index(), encode([[6], [0], [], [], [19, 24]], S))
    assert found is not None
    assert found.tied_cells == 11 and found.place_count == 2
    assert (found.places[0].cells, found.places[1].cells) == (9, 2)
    assert np.allclose(found.position_xy, (33.0, 7.0))
    assert np.isclose(sum(p.share for p in found.places), 1.0)
    assert found.spread_m == pytest.approx(np.hypot(30.0, 30.0))


def test_the_prior_decides_between_equally_good_places() -> None:
    prefer_north_west = lambda centroids: -centroids[:, 0] + centroids[:, 1]  # noqa: E731
    found = search(_index(), encode([[6], [0], [], [], [19, 24]], S), prefer_north_west)
    assert found is not None and np.allclose(found.position_xy, (6.0, 35.0)) and found.places[0].share > 0.99


def test_one_place_when_the_best_agreement_is_unique_and_the_answer_follows_the_mass() -> None:
    found = search(_index(), encode([[6], [0], [], [], [19]], S))
    assert found is not None and found.place_count == 1 and found.tied_cells == 1
    # nine cells that also see class 24 in the east are each nearly as likely as the one exact cell: together
    # they hold more of the posterior, so the answer is the block's centre and the exact cell the alternative
    assert found.position_xy == pytest.approx((33.0, 7.0)) and found.picked_by == "posterior mass"
    assert [(p.x_m, p.y_m) for p in found.places[1:]] == [(21.0, 19.0)] + [(p.x_m, p.y_m) for p in found.places[2:]]
    assert 0.5 < found.mass_near < 0.9


def test_the_answer_shows_everything_named_when_the_cells_at_it_do_though_the_likeliest_lone_cell_does_not() -> None:
    named = [[6], [0], [1], [2], [19, 24]]
    codes = np.zeros((20, 20, 5, S), dtype=np.uint8)
    codes[15:18, 15:18] = encode([named[d] + [30 + 4 * d, 31 + 4 * d] for d in range(5)], S)  # all of it, and more
    codes[2, 2] = encode([[6], [0], [1], [2], [19]], S)  # a closer listing everywhere, but no class 24 in the east
    ii, jj = np.mgrid[0:20, 0:20]
    xy = np.stack([(jj + 0.5) * 2.0, 40.0 - (ii + 0.5) * 2.0], axis=-1)
    found = search(DescriptionIndex.of_codes(codes.reshape(-1, 5, S), xy.reshape(-1, 2)), encode(named, S))
    assert found is not None and found.tied_cells == 1  # the lone cell is the single likeliest
    assert found.position_xy == pytest.approx((33.0, 7.0)) and found.explains_all


def test_grid_payload_round_trips_and_refuses_what_does_not_add_up() -> None:
    codes, _ = _grid()
    lists, list_ids = distinct_lists(codes.reshape(-1, 5, S))
    descriptions, cell_desc = distinct_descriptions(list_ids)
    cells = cell_desc.reshape(20, 20).astype(np.int32)
    cells[0, 0] = -1  # not a candidate (inside a building)
    blob, spec = pack_grid(lists, descriptions, cells, 0.0, 40.0, 2.0)
    index = index_of_grid(blob, spec)
    assert len(index.cells) == 399 and index.grid is not None
    described = np.full((400, 5, S), 255, dtype=np.uint8)  # each cell's stored lists, read back from the index
    for k in range(index.descriptions):
        described[index.cells[index.starts[k] : index.starts[k + 1]]] = index.description_codes(np.array([k]))
    keys = list_keys(described[cells.ravel() >= 0])
    assert np.array_equal(keys, list_keys(codes.reshape(400, 5, S)[cells.ravel() >= 0]))
    np.testing.assert_array_equal(index.cells_of(np.arange(index.descriptions))[:1], [[3.0, 39.0]])
    shrunk = [{**spec, key: spec[key] - 1} for key in ("cells", "descriptions", "codes", "cols")]
    for bad in (*shrunk, {**spec, "format": 2}, {**spec, "grid_m": 0.0}, {**spec, "slots": "3"}):
        with pytest.raises(ValueError):
            index_of_grid(blob, bad)
    with pytest.raises(ValueError):
        index_of_grid(b"not zlib at all", spec)
    spec_missing = dict(spec)
    del spec_missing["entries"]
    with pytest.raises(ValueError):
        index_of_grid(blob, spec_missing)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000))
def test_nearest_tile_equals_brute_force(seed: int) -> None:
    rng = np.random.default_rng(seed)
    centres = rng.uniform(0.0, 500.0, size=(int(rng.integers(1, 300)), 2))
    points = rng.uniform(-200.0, 700.0, size=(200, 2))
    got = NearestTile(centres)(points)
    d_got = np.hypot(*(centres[got] - points).T)
    d_ref = np.sqrt(((centres[None] - points[:, None]) ** 2).sum(-1)).min(axis=1)
    np.testing.assert_allclose(d_got, d_ref)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000))
def test_nearest_tile_on_a_tile_grid_with_gaps_equals_brute_force(seed: int) -> None:
    """A bundle's tiles sit on a lattice: rounding answers there, the buckets where the node is empty or a point
    is half-way between two nodes; both must give a nearest centre."""
    rng = np.random.default_rng(seed)
    step_m = (12.5, float(rng.choice([12.5, 25.0])))
    nodes = np.stack(np.meshgrid(np.arange(20), np.arange(15)), axis=-1).reshape(-1, 2)
    kept = nodes[rng.random(len(nodes)) < 0.6]
    centres = np.array([-400.0, 300.0]) + kept * np.array(step_m)
    points = np.concatenate(
        [
            rng.uniform(centres.min(axis=0) - 40, centres.max(axis=0) + 40, size=(300, 2)),
            centres[:50] + np.array(step_m) / 2,  # half-way between nodes: ties
        ]
    )
    nearest = NearestTile(centres)
    assert nearest._lattice is not None
    got = nearest(points)
    d_got = np.hypot(*(centres[got] - points).T)
    d_ref = np.sqrt(((centres[None] - points[:, None]) ** 2).sum(-1)).min(axis=1)
    np.testing.assert_allclose(d_got, d_ref)
    few = np.concatenate([nearest(points[i : i + 3]) for i in range(0, len(points), 3)])  # a query's few places
    np.testing.assert_array_equal(few, got)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000))
def test_the_exact_lookup_finds_the_one_description_whose_codes_equal_the_query(seed: int) -> None:
    rng = np.random.default_rng(seed)
    codes = rng.integers(1, 8, size=(300, 5, 4)).astype(np.uint8)
    codes[rng.random((300, 5, 4)) < 0.5] = 0
    codes = np.sort(codes, axis=-1)[..., ::-1].copy()
    codes[::7] = codes[3]
    xy = rng.uniform(0.0, 200.0, size=(300, 2))
    index = DescriptionIndex.of_codes(codes, xy)
    query = codes[rng.integers(300)]
    exact = index.exact(query)
    assert exact is not None
    described = index.description_codes(np.arange(index.descriptions))  # [D, 5, S] codes of each description
    assert np.flatnonzero((described == query).all(axis=(1, 2))).tolist() == [exact]
    missing = query.copy()
    missing[0, 0] = 60  # a class no cell names
    assert index.exact(missing) is None


def test_a_direction_with_more_than_65536_lists_round_trips_with_wide_entry_ids() -> None:
    side = 260  # 67,600 cells, each with its own ordered list of three classes to the north
    digits = np.stack(np.divmod(np.arange(side * side), 49 * 49), axis=1)
    codes = np.zeros((side * side, 5, 3), dtype=np.uint8)
    codes[:, 1] = np.stack([digits[:, 0], *np.divmod(digits[:, 1], 49)], axis=1) + 1
    lists, list_ids = distinct_lists(codes)
    descriptions, cell_desc = distinct_descriptions(list_ids)
    blob, spec = pack_grid(lists, descriptions, cell_desc.reshape(side, side), 0.0, 2.0 * side, 2.0)
    index = index_of_grid(blob, spec)
    assert max(spec["entries"]) > 1 << 16 and index.local_ids.dtype == np.uint32
    found = search(index, codes[12_345])
    cell = 12_345
    want = (2.0 * (cell % side) + 1.0, 2.0 * side - 2.0 * (cell // side) - 1.0)
    assert found is not None and found.tied_cells == 1 and found.explains_all
    assert np.hypot(*(np.array(found.position_xy) - want)) <= CONFIDENCE_RADIUS_M
