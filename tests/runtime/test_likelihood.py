"""The observer likelihood and its search: silence says nothing, the exact listing wins, pruning loses nothing."""

from __future__ import annotations

import numpy as np
import pytest

from toloc_edge import likelihood_search
from toloc_edge.errors import BundleError
from toloc_edge.hint_match import encode
from toloc_edge.likelihood import ObserverLikelihood, Statement
from toloc_edge.likelihood_search import (
    CONFIDENCE_RADIUS_M,
    DescriptionScorer,
    DirectionTermsCache,
    search_likelihood,
)
from toloc_edge.observer import (
    ObserverParams,
    Style,
    default_search_styles,
    styles_from_manifest,
    styles_to_manifest,
)
from toloc_edge.place_search import DescriptionIndex

CLASSES = ("building", "road", "path", "tree", "bench", "grass", "park", "street lamp")
DIRECTIONS = ("top", "north", "south", "west", "east")
SLOTS = len(CLASSES)


def _random_index(rng: np.random.Generator, cells: int = 400) -> tuple[DescriptionIndex, np.ndarray]:
    """A small index over random visible lists (a few distinct lists per direction, so descriptions repeat)."""
    pool = [[list(rng.permutation(len(CLASSES))[: rng.integers(0, 5)]) for _ in range(6)] for _ in DIRECTIONS]
    codes = np.stack(
        [encode([pool[d][rng.integers(len(pool[d]))] for d in range(len(DIRECTIONS))], SLOTS) for _ in range(cells)]
    )
    xy = np.stack([np.arange(cells) % 20 * 2.0, np.arange(cells) // 20 * 2.0], axis=1)
    return DescriptionIndex.of_codes(codes, xy), codes


def _scorer(index: DescriptionIndex, styles: list[Style] | None = None) -> DescriptionScorer:
    likelihood = ObserverLikelihood(index.table, CLASSES, DIRECTIONS, styles or default_search_styles())
    return DescriptionScorer(index, likelihood)


def _statement(named: list[list[int] | None], denied: list[list[int]] | None = None) -> Statement:
    return Statement(
        tuple(None if n is None else tuple(n) for n in named),
        tuple(tuple(d) for d in (denied or [[]] * len(named))),
    )


def _all_descriptions(scorer: DescriptionScorer, statement: Statement) -> np.ndarray:
    """Brute force: every description scored exactly (what pruning must agree with)."""
    return scorer._mixture(statement, scorer.terms(statement).directions, np.arange(scorer.index.descriptions))


def test_a_direction_not_mentioned_adds_nothing_while_nothing_there_is_evidence() -> None:
    index, _ = _random_index(np.random.default_rng(0))
    scorer = _scorer(index)
    silent = _all_descriptions(scorer, _statement([[1], None, None, None, None]))
    # the same statement scored with the other directions left out of the sum by hand
    lik = scorer.likelihood
    terms, _ = lik.direction_terms(0, (1,), ())
    by_hand = np.log(np.exp(terms[:, index.local_ids[0]] + lik.log_weights[:, None]).sum(axis=0))
    np.testing.assert_allclose(silent, by_hand, atol=1e-9)
    empty_north = _all_descriptions(scorer, _statement([[1], [], None, None, None]))
    assert not np.allclose(empty_north - silent, (empty_north - silent)[0])


@pytest.mark.parametrize("path", ["per direction", "raise floor", "every bound at once"])
def test_pruned_search_returns_exactly_the_descriptions_within_the_cutoff(
    path: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    if path == "raise floor":  # the lower bound raised after every direction, as for a text many descriptions fit
        monkeypatch.setattr(likelihood_search, "_RAISE_FLOOR_ABOVE", 0)
    # every direction's bound gathered for every description (a loose text), or never
    monkeypatch.setattr(likelihood_search, "_LOOSE_SHARE", 1 << 40 if path == "every bound at once" else 0)
    rng = np.random.default_rng(1)
    index, codes = _random_index(rng)
    scorer = _scorer(index)
    for q in range(30):
        truth = codes[rng.integers(len(codes))]
        named: list[list[int] | None] = []
        for d in range(len(DIRECTIONS)):
            listed = [int(c) - 1 for c in truth[d] if c]
            kept = [c for c in listed if rng.random() < 0.7]
            if rng.random() < 0.3:
                kept.append(int(rng.integers(len(CLASSES))))
            named.append(None if rng.random() < 0.2 else list(dict.fromkeys(kept)))
        statement = _statement(named)
        full = _all_descriptions(scorer, statement)
        cand, loglik = scorer.log_likelihoods(statement, cutoff_nats=8.0)
        want = np.flatnonzero(full >= full.max() - 8.0)
        assert sorted(cand.tolist()) == want.tolist(), q
        np.testing.assert_allclose(loglik[np.argsort(cand)], full[want], atol=1e-9)
        # the bounds a region compares shards by never lie below the best description; the descriptions' own
        # bound is the tighter
        terms = scorer.terms(statement)
        assert terms.best_bound >= scorer.description_bound(terms) >= full.max(), q
        # one direction alone (what is underfoot, or a direction said to be empty): its lists pick the descriptions
        d = q % len(DIRECTIONS)
        alone = _statement([named[d] if i == d else None for i in range(len(DIRECTIONS))])
        if alone.stated:
            full = _all_descriptions(scorer, alone)
            cand, loglik = scorer.log_likelihoods(alone, cutoff_nats=8.0)
            want = np.flatnonzero(full >= full.max() - 8.0)
            assert cand.tolist() == want.tolist(), q
            np.testing.assert_allclose(loglik, full[want], atol=1e-9)


@pytest.mark.parametrize("cache_bytes", [0, 200, 1 << 20])  # nothing kept, about two directions, all of them
def test_a_sentence_scored_again_equals_its_first_scoring_whatever_the_cache_keeps(cache_bytes: int) -> None:
    rng = np.random.default_rng(3)
    index, _ = _random_index(rng)
    likelihood = _scorer(index).likelihood
    cached = DescriptionScorer(index, likelihood, DirectionTermsCache(cache_bytes))
    texts = [
        _statement([[1], [0, 2], None, [3], []]),
        _statement([[1], [2], [4, 0], None, [0]], [[], [], [1], [5], []]),
        _statement([[2], [0, 2], [4, 0], [3], None]),
    ]
    for statement in texts + texts[::-1] + texts:  # sentences shared between texts, texts repeated
        fresh = DescriptionScorer(index, likelihood, DirectionTermsCache(0))
        want, got = fresh.log_likelihoods(statement), cached.log_likelihoods(statement)
        np.testing.assert_array_equal(got[0], want[0])
        np.testing.assert_array_equal(got[1], want[1])
        terms, fresh_terms = cached.terms(statement), fresh.terms(statement)
        assert terms.best_bound == fresh_terms.best_bound
        for d, kept in terms.directions.items():
            fresh_kept = fresh_terms.directions[d]
            for name in ("terms", "lacking", "best_style", "bound"):
                np.testing.assert_array_equal(getattr(kept, name), getattr(fresh_kept, name))
            assert (kept.most, kept.lacks) == (fresh_kept.most, fresh_kept.lacks)
            with pytest.raises(ValueError):  # what the cache hands out cannot be changed by its users
                kept.terms[0, 0] = 0.0
            with pytest.raises(ValueError):
                kept.bound[0] = 0.0


def test_scorers_sharing_one_cache_each_get_their_own_index_terms() -> None:
    """A region's shards share one cache budget: the same sentence over two indexes is two entries."""
    shared = DirectionTermsCache(1 << 20)
    statement = _statement([[1], [0, 2], None, [3], []])
    for seed in (4, 5, 4):
        index, _ = _random_index(np.random.default_rng(seed))
        likelihood = _scorer(index).likelihood
        got = DescriptionScorer(index, likelihood, shared).log_likelihoods(statement)
        want = DescriptionScorer(index, likelihood, DirectionTermsCache(0)).log_likelihoods(statement)
        np.testing.assert_array_equal(got[0], want[0])
        np.testing.assert_array_equal(got[1], want[1])


def test_terms_of_a_few_lists_equal_the_terms_of_all_lists() -> None:
    rng = np.random.default_rng(2)
    index, _ = _random_index(rng)
    lik = _scorer(index).likelihood
    for d in range(len(DIRECTIONS)):
        entries = index.table.direction_entries(d)
        for named in [(), (1,), (0, 3, 1), (4, 2), (7, 6, 5, 1)]:
            full, lacking = lik.direction_terms(d, named, (3,))
            some = np.arange(entries.start, entries.stop)
            part, part_lacking = lik.entry_terms(d, named, (3,), some)
            np.testing.assert_allclose(part, full, atol=1e-5)  # float32 terms, summed in another order
            np.testing.assert_array_equal(part_lacking, lacking)


def test_the_exact_full_listing_is_the_most_likely_description_and_the_answer_lies_by_it() -> None:
    rng = np.random.default_rng(3)
    index, codes = _random_index(rng)
    scorer = _scorer(index)
    for _ in range(20):
        truth = codes[rng.integers(len(codes))]
        statement = _statement([[int(c) - 1 for c in row if c] for row in truth])
        found = search_likelihood(scorer, statement)
        assert found is not None
        exact = index.exact(truth)
        assert exact is not None
        cells = index.cells_of(np.array([exact]))
        assert found.tied_cells == len(cells)
        best = np.array(found.position_xy)
        # the answer holds the most posterior mass within the radius: the exact match, or a cell beside it
        assert np.min(np.hypot(*(cells - best).T)) <= CONFIDENCE_RADIUS_M or found.place_count > 1


def test_a_class_said_to_be_absent_lowers_the_cells_that_see_it() -> None:
    index, _ = _random_index(np.random.default_rng(4))
    scorer = _scorer(index)
    plain = _all_descriptions(scorer, _statement([[1], None, None, None, None]))
    denied = _all_descriptions(scorer, _statement([[1], None, None, None, None], [[], [0], [], [], []]))
    sees = np.array([bool((index.description_codes(np.array([k]))[0, 1] == 1).any()) for k in range(len(plain))])
    assert np.all(denied[sees] < plain[sees]) and np.allclose(denied[~sees], plain[~sees])


def test_observer_styles_round_trip_and_malformed_entries_are_refused() -> None:
    styles = default_search_styles()
    back = styles_from_manifest(styles_to_manifest(styles))
    assert [s.params for s in back] == [s.params for s in styles]
    for bad in [
        {},
        {"styles": []},
        {"styles": [{"weight": 0.0, "name": "x"}]},
        {"styles": [{"weight": 1.0, "name": "x", "keep_first": 1.5}]},
        {"styles": [{"weight": 1.0, "name": "x", "surprise": 1}]},
        {"styles": [{"weight": 1.0, "name": "x"}] * 9},
    ]:
        with pytest.raises(ValueError):
            styles_from_manifest(bad)


def test_a_bundle_with_a_malformed_observer_entry_is_refused() -> None:
    from toloc_edge.bundle.contract import _check_observer

    with pytest.raises(BundleError, match="observer"):
        _check_observer({"styles": [{"weight": 1.0, "name": "x", "spurious": -1}]})
    _check_observer(styles_to_manifest([Style(1.0, ObserverParams("only"))]))


def test_the_likeliest_descriptions_of_a_vague_text_are_those_a_full_stable_sort_keeps() -> None:
    """_heaviest sorts only the descriptions its likelihood bins keep; the kept ones, and their order, are those of
    the stable sort of every description, ties (a vague text's many equal likelihoods) included."""
    from toloc_edge.likelihood_search import MAX_MODE_CELLS, _heaviest

    rng = np.random.default_rng(11)
    for trial in range(9):
        count = 40_000 + 20_000 * (trial % 6)
        loglik = -rng.integers(0, 3 + trial * 20, size=count).astype(np.float64)  # few distinct values: ties
        if trial >= 6:  # a continuum, ties within a bin, and the likeliest alone holding more than the budget
            loglik = -rng.exponential(2.0, size=count) if trial < 8 else np.round(-rng.exponential(2.0, count), 6)
        sizes = rng.integers(1, 12, size=count)
        if trial == 7:
            sizes[np.argmax(loglik)] = MAX_MODE_CELLS + 5
        order = np.argsort(-loglik, kind="stable")
        fits = np.cumsum(sizes[order]) <= MAX_MODE_CELLS
        fits[0] = True
        assert np.array_equal(_heaviest(loglik, sizes), order[fits])


@pytest.mark.parametrize("max_mode_cells", [10_000, 300, 40, 3])  # all kept, cut in a bin, the best alone passes
def test_a_one_direction_text_selected_list_by_list_equals_its_descriptions_scored_one_by_one(
    max_mode_cells: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A statement about one direction alone is selected by its lists (DescriptionScorer.select); the kept
    descriptions, their order and log-likelihoods, the tie and the total weight are those of scoring every
    candidate description and ranking them (_select_among), whatever MAX_MODE_CELLS cuts."""
    monkeypatch.setattr(likelihood_search, "MAX_MODE_CELLS", max_mode_cells)
    rng = np.random.default_rng(17)
    index, codes = _random_index(rng, cells=1200)
    scorer = _scorer(index)
    tried = 0
    for q in range(40):
        d = q % len(DIRECTIONS)
        listed = [int(c) - 1 for c in codes[rng.integers(len(codes))][d] if c]
        named = [c for c in listed if rng.random() < 0.6] if q % 7 else []
        statement = _statement([named if i == d else None for i in range(len(DIRECTIONS))])
        if scorer._near_applies(statement, d):
            continue  # a named direction with neighbours: scored description by description anyway
        tried += 1
        got = scorer.select(statement)
        cand, loglik = scorer.log_likelihoods(statement)
        want = likelihood_search._select_among(cand, loglik, index.cell_counts[cand])
        np.testing.assert_array_equal(got.kept, want.kept)
        np.testing.assert_array_equal(got.kept_loglik, want.kept_loglik)
        assert (got.best, got.tied_count) == (want.best, want.tied_count), q
        np.testing.assert_array_equal(got.tied(), want.tied())
        assert got.total == pytest.approx(want.total, rel=1e-12)
    assert tried >= 10
