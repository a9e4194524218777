"""Likelihood place search: every distinct description of an index scored by the observer model, the posterior
over cells (uniform prior over cells, the observer's likelihood) searched for the places holding the most of it
within CONFIDENCE_RADIUS_M (toloc_edge.posterior), and that mass as the raw material of the confidence.

The answer maximises P(the true cell lies within CONFIDENCE_RADIUS_M of it), times exp(prior / T) where the
learned prior is asked; the bundle's calibration maps that probability to the stated confidence. The cells that
tie for the best likelihood, clustered into places, say how many places fit the description equally well.
"""

from __future__ import annotations

import itertools
import math
import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable, Iterable, Iterator
from dataclasses import dataclass
from functools import cached_property, lru_cache
from typing import Any

import numpy as np

from toloc_edge.likelihood import ObserverLikelihood, Statement
from toloc_edge.place_search import CLUSTER_LINK_M, DescriptionIndex, Place, SearchResult, place_count
from toloc_edge.posterior import posterior_modes, within_radius

# cells whose log-likelihood lies within this many nats of the best carry the posterior (e^-12: negligible)
POSTERIOR_CUTOFF_NATS = 12.0
# descriptions within this of the best count as equally good (float64 sums of the same terms)
TIE_NATS = 1e-6
# descriptions scored exactly, by their bound, to find a first lower bound of the best
_LEADERS = 8
# ... among the descriptions whose partial bound lies within this of the best one's
_LEAD_NATS = 2.0
# while more descriptions than this are left, the leaders by the bound so far are scored after each direction
# added, to raise the lower bound of the best (a text that many descriptions nearly fit: 90,000 left, 4 kept)
_RAISE_FLOOR_ABOVE = 1 << 11
# where more than 1 / this of the descriptions pass the first two directions' bound, the other directions' bounds
# are gathered for every description at once (a loose text: 70 % pass two directions, 1 % all five), not per
# direction over the survivors
_LOOSE_SHARE = 8
# the per-list terms are float32: bounds are widened by this much so that rounding never drops a description
_FLOAT32_SLACK_NATS = 1e-3
CONFIDENCE_RADIUS_M = 10.0
# a posterior's modes are sought among at most this many of its likeliest cells (toloc_edge.posterior): a text
# that many more cells fit nearly equally (one sentence: "on top of road") has no place worth 10 m among them,
# and its confidence says so; its mass beyond them still counts in the total, its ties in the places that fit
MAX_MODE_CELLS = 1 << 15
# likelihood bins below the best by which _heaviest finds the likeliest MAX_MODE_CELLS cells without a sort
_SELECTION_BINS = 1 << 12
# the terms of the directional sentences scored lately are kept within this many bytes in all, whatever the number
# of indexes (a region's shards share it; some 610 KB a sentence on the default bundle: its 29,000 lists a
# direction, three styles, each list's best style and bound): a repeated sentence is not scored again
TERMS_CACHE_BYTES = 30 << 20


@dataclass(frozen=True, eq=False)
class DirectionTerms:
    """One stated direction's sentence over an index's lists (read-only arrays): `terms` [styles, E_d] float32
    each list's term per style, `lacking` [E_d] how many named classes each list lacks, `best_style` [E_d] each
    list's best style, `bound` [E_d] each list's bound (DescriptionScorer.list_bound), `most` the largest bound,
    `lacks` whether any list lacks a named class."""

    terms: np.ndarray
    lacking: np.ndarray
    best_style: np.ndarray
    bound: np.ndarray
    most: float
    lacks: bool

    @property
    def nbytes(self) -> int:
        """The bytes its arrays hold (a bound that is the best style itself counts once)."""
        extra = self.bound.nbytes if self.bound is not self.best_style else 0
        return self.terms.nbytes + self.lacking.nbytes + self.best_style.nbytes + extra


@dataclass(frozen=True, eq=False)
class StatementTerms:
    """A statement's per-list terms over one index (DescriptionScorer.terms), per stated direction."""

    statement: Statement
    directions: dict[int, DirectionTerms]

    @property
    def best_bound(self) -> float:
        """An upper bound of the best log-likelihood of any description of the index: each stated direction at
        its best list, each at its best style (the styles' weights sum to one), widened for float32 rounding;
        +inf when nothing is stated (every description then scores the same)."""
        if not self.directions:
            return math.inf
        return sum(t.most for t in self.directions.values()) + _FLOAT32_SLACK_NATS * len(self.directions)


@dataclass(frozen=True, eq=False)
class Selection:
    """What the search keeps of a statement's candidates (the descriptions within POSTERIOR_CUTOFF_NATS of the
    best): the best log-likelihood, the posterior's total weight (exp(loglik - best) over every candidate's cells),
    the likeliest descriptions whose cells stay within MAX_MODE_CELLS (_heaviest's indices and order) with their
    log-likelihoods, and how many descriptions tie for the best (`tied()`: which, made only when asked)."""

    best: float
    total: float
    kept: np.ndarray
    kept_loglik: np.ndarray
    tied_count: int
    _tied: Callable[[], np.ndarray]

    def tied(self) -> np.ndarray:
        """The descriptions within TIE_NATS of the best, in index order."""
        return self._tied()


class DescriptionScorer:
    """An index and the observer likelihood over its list table, with the per-description masks the
    neighbouring-direction term needs (built on first use). `cache`: where its directional terms are kept (by
    default the process's one budget, TERMS_CACHE_BYTES, shared by every scorer)."""

    def __init__(
        self, index: DescriptionIndex, likelihood: ObserverLikelihood, cache: DirectionTermsCache | None = None
    ) -> None:
        self.index = index
        self.likelihood = likelihood
        self._cache = _SHARED_TERMS if cache is None else cache
        self._token = next(_SCORERS)  # this scorer's part of a shared cache's keys (never reused, unlike id())
        self._used: dict[int, np.ndarray] = {}
        self._counts: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    @cached_property
    def _own_masks(self) -> np.ndarray:
        """[5, D] uint64: each description's class mask in each direction."""
        table, ids = self.index.table, self.index.local_ids
        out = np.empty(ids.shape, dtype=np.uint64)
        for d in range(ids.shape[0]):
            out[d] = table.masks[table.direction_entries(d).start + ids[d].astype(np.int64)]
        return out

    @cached_property
    def _near_only(self) -> np.ndarray:
        """[5, D] uint64: classes seen in a neighbouring direction of each description but not in its own."""
        own = self._own_masks
        out = np.zeros_like(own)
        for d, near in enumerate(self.likelihood.neighbours):
            for n in near:
                out[d] |= own[n]
            out[d] &= ~own[d]
        return out

    @cached_property
    def _wide_ids(self) -> np.ndarray:
        """[5, D] intp: each description's list per direction, widened once (np.take widens uint16 ids on every
        call otherwise)."""
        return self.index.local_ids.astype(np.intp)

    def terms(self, statement: Statement) -> StatementTerms:
        """Every list's exact terms per style in each stated direction (likelihood.direction_terms), with each
        direction's best list: one pass over the lists, O(lists), before any description is gathered; a
        direction's sentence seen lately is not scored again (DirectionTermsCache)."""
        directions = {d: self._direction(d, statement.named[d], statement.denied[d]) for d in statement.stated}
        return StatementTerms(statement, directions)

    def _direction(self, d: int, named: tuple[int, ...] | None, denied: tuple[int, ...]) -> DirectionTerms:
        """One stated direction's DirectionTerms, from the cache or made and kept."""
        key = (self._token, d, named, denied)
        kept = self._cache.get(key)
        if kept is not None:
            return kept
        terms, lacking = self.likelihood.direction_terms(d, named, denied)
        best_style = terms.max(axis=0)
        bound = self.list_bound(d, best_style, lacking)
        for array in (terms, lacking, best_style, bound):
            array.flags.writeable = False
        made = DirectionTerms(terms, lacking, best_style, bound, float(bound.max()), bool(lacking.any()))
        return self._cache.put(key, made, made.nbytes)

    def list_bound(self, d: int, best_style: np.ndarray, lacking: np.ndarray) -> np.ndarray:
        """[E_d] float32 each list's bound in direction d, the one home of it: its best style with every class it
        lacks explained by a neighbouring direction (lacking is 0 where nothing is named, the gain 0 where nothing
        can be gained: the same as the best style there)."""
        if not self.likelihood.neighbours[d]:
            return best_style
        return best_style + np.float32(self.likelihood.near_gains().max()) * lacking.astype(np.float32)

    def description_bound(self, terms: StatementTerms) -> float:
        """An upper bound of the best log-likelihood of any description of the index, tighter than
        terms.best_bound: each description's list bounds (list_bound), summed per description, the largest (one
        gather per stated direction); +inf when nothing is stated."""
        stated = terms.statement.stated
        if not stated:
            return math.inf
        total = np.zeros(self.index.descriptions, dtype=np.float32)
        for d in stated:
            total += gather(terms.directions[d].bound, self._wide_ids[d])
        return min(float(total.max()) + _FLOAT32_SLACK_NATS * len(stated), terms.best_bound)

    def log_likelihoods(
        self, statement: Statement, cutoff_nats: float = POSTERIOR_CUTOFF_NATS, terms: StatementTerms | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """(descriptions [m], their log P(statement | description) [m] float64): exactly those within `cutoff_nats`
        of the best (every other one is less likely by more than that). `terms`: the statement's terms, made
        already (`terms(statement)`).

        A description's bound in a direction is its list's best style plus the neighbouring-direction term of the
        classes its neighbours really see (a bitmask per description). The two directions with the most lists are
        gathered for every description; the best few by that partial bound are scored exactly (a lower
        bound of the best); then the rest of the directions are added only for the descriptions whose bound,
        every direction not yet added at its best, still reaches that lower bound minus the cutoff (raised, while
        many are left, by scoring the best few by the bound so far); the survivors are scored exactly (logsumexp
        over the styles)."""
        if terms is None:
            terms = self.terms(statement)
        elif terms.statement != statement:
            raise ValueError("the terms were made for another statement")
        lik = self.likelihood
        stated = statement.stated
        dirs = terms.directions
        if not stated:
            everything = np.arange(self.index.descriptions)
            return everything, self._mixture(statement, dirs, everything)
        if len(stated) == 1 and not self._near_applies(statement, stated[0]):
            return self._of_one_list(stated[0], dirs[stated[0]].terms, cutoff_nats)
        near = np.float32(lik.near_gains().max())
        order = sorted(stated, key=lambda d: -len(dirs[d].best_style))
        ids = self._wide_ids

        def added(d: int, desc: np.ndarray | None) -> np.ndarray:
            """One direction's exact best-style term plus the most its neighbouring-direction term gives, for the
            descriptions `desc`; for every description (`desc` None) that term is bounded by the list's lacking
            classes instead (a gather from the lists, not a pass over every description's neighbours)."""
            if desc is None:
                return gather(dirs[d].bound, ids[d])
            value = gather(dirs[d].best_style, gather(ids[d], desc))
            near_count = self._near_count(statement, d, desc)
            return value if near_count is None else value + near * near_count

        def floor_of(desc: np.ndarray) -> float:
            """What no description within the cutoff of the best falls below: the best exact score among `desc`
            (a lower bound of the best), less the cutoff."""
            return float(self._mixture(statement, dirs, desc).max()) - cutoff_nats - _FLOAT32_SLACK_NATS

        part = added(order[0], None)
        if len(order) > 1:
            part += added(order[1], None)
        floor = floor_of(_leaders(part))
        rest = sum(dirs[d].most for d in order[2:])
        cand = np.flatnonzero(part >= floor - rest)
        if len(cand) * _LOOSE_SHARE > len(part):  # a loose text (a wrong class, a silent direction): every bound now
            for d in order[2:]:
                part += added(d, None)
            floor = max(floor, floor_of(_leaders(part)))
            cand = np.flatnonzero(part >= floor)
        else:
            part = part[cand]
            for d in order[2:]:
                part += added(d, cand)
                rest -= dirs[d].most
                if len(cand) > _RAISE_FLOOR_ABOVE:  # the first leaders, ranked by two directions, may lie far below
                    floor = max(floor, floor_of(cand[_leaders(part)]))
                keep = part >= floor - rest
                cand, part = cand[keep], part[keep]
        loglik = self._mixture(statement, dirs, cand)
        within = loglik >= loglik.max() - cutoff_nats
        return cand[within], loglik[within]

    def _of_one_list(self, d: int, terms: np.ndarray, cutoff_nats: float) -> tuple[np.ndarray, np.ndarray]:
        """log_likelihoods of a statement about one direction only, without the neighbouring-direction term: a
        description's score is its list's (each list mixed once, as _mixture does), so the lists within the
        cutoff of the best used one pick the descriptions, with no bound to gather."""
        per_list = self._per_list(terms)
        best = float(per_list[self._used_lists(d)].max())
        ids = self._wide_ids[d]
        cand = np.flatnonzero(gather(per_list >= best - cutoff_nats, ids))
        return cand, gather(per_list, gather(ids, cand))

    def select(self, statement: Statement, terms: StatementTerms | None = None) -> Selection:
        """The statement's Selection. A statement about one direction only, without the neighbouring-direction
        term, scores each description by its list: its candidates are chosen, weighed and ranked list by list, and
        only the kept ones are gathered (a vague text: "on top of road" makes nearly every description a
        candidate); any other is scored by log_likelihoods. The same descriptions, order and log-likelihoods."""
        if terms is None:
            terms = self.terms(statement)
        elif terms.statement != statement:
            raise ValueError("the terms were made for another statement")
        stated = statement.stated
        if len(stated) == 1 and not self._near_applies(statement, stated[0]):
            return self._select_by_list(stated[0], terms.directions[stated[0]].terms)
        cand, loglik = self.log_likelihoods(statement, terms=terms)
        return _select_among(cand, loglik, self.index.cell_counts[cand])

    def _select_by_list(self, d: int, terms: np.ndarray) -> Selection:
        """select for a statement scored by its direction-d list alone: the lists within the cutoff, their
        cells and likelihood bins counted per list (_heaviest's rule), the kept descriptions gathered once and
        ordered by their list's likelihood, ties in index order."""
        per_list = self._per_list(terms)
        used = self._used_lists(d)
        best = float(per_list[used].max())
        ids = self._wide_ids[d]
        cells, descriptions = self._list_counts(d)
        within = used & (per_list >= best - POSTERIOR_CUTOFF_NATS)
        lists = np.flatnonzero(within)
        values = per_list[lists]
        total = float(np.exp(values - best) @ cells[lists])
        tie = np.zeros_like(within)
        tie[lists[values >= best - TIE_NATS]] = True
        tied_count = int(descriptions[tie].sum())

        def tied() -> np.ndarray:
            return np.flatnonzero(gather(tie, ids))

        if int(cells[lists].sum()) <= MAX_MODE_CELLS:
            kept = np.flatnonzero(gather(within, ids))
            return Selection(best, total, kept, gather(per_list, gather(ids, kept)), tied_count, tied)
        bins, last, room = _selection_bins(values, best, cells[lists])
        # each candidate list's rank among the distinct likelihoods, best first: equal likelihoods share a rank
        distinct, rank = np.unique(-values, return_inverse=True)
        list_rank = np.zeros(len(per_list), dtype=np.uint16 if len(distinct) <= 1 << 16 else np.int64)
        list_rank[lists] = rank.ravel()
        # per list: 0 not kept, 1 kept whole (an earlier bin), 2 in the bin where the cells pass MAX_MODE_CELLS
        part = np.zeros(len(per_list), dtype=np.uint8)
        part[lists[bins < last]] = 1
        part[lists[bins == last]] = 2
        of_desc = gather(part, ids)
        kept_mask = of_desc == 1
        in_last = np.flatnonzero(of_desc == 2)
        in_last = in_last[np.argsort(list_rank[ids[in_last]], kind="stable")]
        fits = np.cumsum(self.index.cell_counts[in_last]) <= room
        if last == 0:
            fits[0] = True  # the likeliest description alone holds more: it is kept whole
        kept_mask[in_last[fits]] = True
        kept_at = np.flatnonzero(kept_mask)
        kept = kept_at[np.argsort(list_rank[ids[kept_at]], kind="stable")]
        return Selection(best, total, kept, gather(per_list, gather(ids, kept)), tied_count, tied)

    def _list_counts(self, d: int) -> tuple[np.ndarray, np.ndarray]:
        """([E_d] cells, [E_d] descriptions) that use each list of direction d (made once per direction)."""
        counts = self._counts.get(d)
        if counts is None:
            entries = self.index.table.direction_entries(d)
            size = entries.stop - entries.start
            ids = self._wide_ids[d]
            cells = np.bincount(ids, weights=self.index.cell_counts, minlength=size).astype(np.int64)
            counts = self._counts.setdefault(d, (cells, np.bincount(ids, minlength=size)))
        return counts

    def _per_list(self, terms: np.ndarray) -> np.ndarray:
        """[E_d] float64 each list's mixture over the styles (`terms` [styles, E_d]): a description's score where
        its statement is about that direction alone, without the neighbouring-direction term."""
        total = np.repeat(self.likelihood.log_weights[:, None], terms.shape[1], axis=1)
        total += terms
        return _logsumexp(total)

    def _used_lists(self, d: int) -> np.ndarray:
        """[E_d] bool: the lists of direction d that some description uses (all of them in a built index)."""
        used = self._used.get(d)
        if used is None:
            entries = self.index.table.direction_entries(d)
            used = np.zeros(entries.stop - entries.start, dtype=bool)
            used[self._wide_ids[d]] = True
            used = self._used.setdefault(d, used)
        return used

    def score(self, statement: Statement, desc: np.ndarray) -> np.ndarray:
        """[m] float64 log P(statement | description) of the descriptions `desc`, as log_likelihoods scores them,
        from the terms of only the lists they use, held compactly (a walk's belief: the cost and the memory follow
        the cells in play, not the index's lists)."""
        desc = np.asarray(desc, dtype=np.int64)

        def compact() -> Iterator[tuple[int, np.ndarray, bool, np.ndarray]]:
            for d in statement.stated:
                entries = self.index.table.direction_entries(d)
                used, inverse = np.unique(self.index.local_ids[d][desc], return_inverse=True)
                named, denied = statement.named[d], statement.denied[d]
                terms, lacking = self.likelihood.entry_terms(d, named, denied, entries.start + used.astype(np.int64))
                yield d, terms, bool(lacking.any()), inverse.ravel()

        return self._styles_mixed(statement, desc, compact())

    def _near_count(self, statement: Statement, d: int, desc: np.ndarray | None) -> np.ndarray | None:
        """[m] float32 how many of the classes named in direction d each description lacks there but sees in a
        neighbouring direction (None when the term cannot apply); `desc` None: every description."""
        if not self._near_applies(statement, d):
            return None
        q_mask = _class_mask(statement.named[d] or ())
        near_only = self._near_only[d] if desc is None else gather(self._near_only[d], desc)
        return np.bitwise_count(near_only & q_mask).astype(np.float32)

    def _near_applies(self, statement: Statement, d: int) -> bool:
        """Whether the neighbouring-direction term can apply to direction d: it names classes, has neighbours,
        and the term gains something."""
        return bool(statement.named[d]) and bool(self.likelihood.neighbours[d]) and self._near_gains_anything

    @cached_property
    def _near_gains_anything(self) -> bool:
        return bool(np.any(self.likelihood.near_gains() > 0))

    def _mixture(self, statement: Statement, dirs: dict[int, DirectionTerms], desc: np.ndarray) -> np.ndarray:
        """[m] float64 log P(statement | description) of the descriptions `desc`: each style's sum of its
        directions' terms (and the neighbouring-direction term), logsumexp over the styles with their weights.
        One stated direction without that term depends on the list only: where the descriptions outnumber the
        lists, each list is mixed once and gathered (the same arithmetic per column)."""
        ids = self._wide_ids
        if len(dirs) == 1:
            ((d, one),) = dirs.items()
            if one.terms.shape[1] < len(desc) and not (one.lacks and self._near_applies(statement, d)):
                return gather(self._per_list(one.terms), gather(ids[d], desc))
        columns = ((d, t.terms, t.lacks, gather(ids[d], desc)) for d, t in dirs.items())
        return self._styles_mixed(statement, desc, columns)

    def _styles_mixed(
        self,
        statement: Statement,
        desc: np.ndarray,
        columns: Iterable[tuple[int, np.ndarray, bool, np.ndarray]],
    ) -> np.ndarray:
        """[m] logsumexp over the styles of each style's log weight plus, per stated direction d, its terms
        [styles, E] at the descriptions' columns [m] (with the neighbouring-direction term where lists lack a
        named class): `columns` yields (d, terms, whether any of its lists lacks a named class, columns)."""
        lik = self.likelihood
        near_gain = lik.near_gains()
        total = np.repeat(lik.log_weights[:, None], len(desc), axis=1)
        for d, terms, lacks, at in columns:
            total += gather(terms, at, axis=1)
            near = self._near_count(statement, d, desc) if lacks else None
            if near is not None:
                total += near_gain[:, None] * near[None, :]
        return _logsumexp(total)


class DirectionTermsCache:
    """The terms of the directional sentences scored lately, least recently used dropped first, within a byte
    budget (thread-safe): people repeat "north of building", and a walk repeats most of its sentences."""

    def __init__(self, max_bytes: int) -> None:
        self.max_bytes = max_bytes
        self._entries: OrderedDict[Hashable, tuple[Any, int]] = OrderedDict()
        self._bytes = 0
        self._lock = threading.Lock()

    def get(self, key: Hashable) -> Any | None:
        """The value kept under `key` (now the most recently used), None when none is."""
        with self._lock:
            entry = self._entries.get(key)
            if entry is None:
                return None
            self._entries.move_to_end(key)
            return entry[0]

    def put(self, key: Hashable, value: Any, nbytes: int) -> Any:
        """Keep `value` (of `nbytes`) unless it alone exceeds the budget, dropping the least recently used to make
        room; returns the value kept under `key` (another thread's, where it came first)."""
        with self._lock:
            if key in self._entries:
                return self._entries[key][0]
            if nbytes > self.max_bytes:
                return value
            while self._bytes + nbytes > self.max_bytes:
                _, (_, dropped) = self._entries.popitem(last=False)
                self._bytes -= dropped
            self._entries[key] = (value, nbytes)
            self._bytes += nbytes
            return value


_SHARED_TERMS = DirectionTermsCache(TERMS_CACHE_BYTES)
_SCORERS = itertools.count()


@lru_cache(maxsize=256)
def _class_mask(named: tuple[int, ...]) -> np.uint64:
    """The bitmask of the named classes (those below 64), made once per distinct named tuple."""
    return np.uint64(sum(1 << c for c in set(named) if c < 64))


def _leaders(part: np.ndarray) -> np.ndarray:
    """Up to _LEADERS descriptions with the best partial bounds, among those within _LEAD_NATS of the best (a
    threshold and a partition of the few near the top, not of every description)."""
    near_top = np.flatnonzero(part >= part.max() - _LEAD_NATS)
    if len(near_top) <= _LEADERS:
        return near_top
    return near_top[np.argpartition(-part[near_top], _LEADERS - 1)[:_LEADERS]]


def gather(values: np.ndarray, at: np.ndarray, axis: int | None = None) -> np.ndarray:
    """np.take(values, at, axis) of indices that lie within `values` (a loaded index's ids are checked against its
    table: toloc_edge.grid_payload): numpy's "wrap" mode then takes the same elements without the per-index check
    of the default mode, some 1.6x faster over a description per element (and 5x faster than `values[:, at]`)."""
    return np.take(values, at, axis=axis, mode="wrap")


def _logsumexp(total: np.ndarray) -> np.ndarray:
    """[m] logsumexp over the first axis of `total` [styles, m]."""
    top = total.max(axis=0)
    return top + np.log(np.exp(total - top).sum(axis=0))


def search_likelihood(
    scorer: DescriptionScorer,
    statement: Statement,
    prior: Callable[[np.ndarray], np.ndarray] | None = None,
    max_places: int = 5,
    temperature: float = 0.05,
    terms: StatementTerms | None = None,
) -> SearchResult | None:
    """The place most likely to hold the truth within CONFIDENCE_RADIUS_M, with the posterior around it, or None
    when the index holds no cell.

    The places are the posterior's modes (toloc_edge.posterior: the cells with the most posterior mass within
    the radius, 1.5 radii apart), each weighed by that mass; where several places fit the description equally,
    `prior(points [P, 2]) -> [P]` (higher is better; asked only then) multiplies the weights by
    exp(prior / temperature). The heaviest place is the answer. How many places fit
    the description equally, and their spread, are those of the best cells' clusters at CLUSTER_LINK_M.
    `terms`: the statement's terms, made already (DescriptionScorer.terms).
    """
    index = scorer.index
    if index.descriptions == 0:
        return None
    selection = scorer.select(statement, terms)
    best = selection.best
    sizes = index.cell_counts[selection.kept]
    kept_xy = index.cells_of(selection.kept)
    kept_tied = selection.kept_loglik >= best - TIE_NATS
    # the tied cells: those of the kept ones (expanded once), and where the tie alone passes MAX_MODE_CELLS those of
    # the others too (in another order: only their count, clusters and spread are read)
    tied_xy = np.compress(np.repeat(kept_tied, sizes), kept_xy, axis=0)
    if np.count_nonzero(kept_tied) < selection.tied_count:
        is_kept = np.zeros(index.descriptions, dtype=bool)
        is_kept[selection.kept] = True
        tied = selection.tied()
        tied_xy = np.concatenate([tied_xy, index.cells_of(np.compress(~is_kept[tied], tied))])
    places_fitting = place_count(tied_xy, CLUSTER_LINK_M)
    span = np.array([np.ptp(tied_xy[:, 0]), np.ptp(tied_xy[:, 1])])  # per column: axis 0 of [n, 2] is slow
    lattice_m = index.grid.grid_m if index.grid is not None else None
    weights = np.exp(selection.kept_loglik - best)
    modes = posterior_modes(kept_xy, np.repeat(weights, sizes), CONFIDENCE_RADIUS_M, max_places, lattice_m)
    logits = np.log(modes.mass)
    if prior is not None and places_fitting > 1 and len(logits) > 1:
        p = np.asarray(prior(modes.xy), dtype=np.float64)
        logits = logits + (p - p.max()) / temperature
    order = np.argsort(-logits, kind="stable")
    shares = np.exp(logits - logits.max())
    shares /= shares.sum()
    places = tuple(
        Place(float(modes.xy[i, 0]), float(modes.xy[i, 1]), int(modes.cells[i]), float(shares[i])) for i in order
    )
    picked_by = (
        "only place"
        if len(places) == 1
        else ("learned prior" if prior is not None and places_fitting > 1 else "posterior mass")
    )
    return SearchResult(
        (places[0].x_m, places[0].y_m),
        best,
        len(tied_xy),
        places,
        places_fitting,
        float(np.hypot(span[0], span[1])),
        picked_by,
        mass_near=float(modes.mass[order[0]]) / selection.total,
        explains_all=explains(
            index, statement, _likeliest_near(selection.kept, selection.kept_loglik, sizes, kept_xy, places[0])
        ),
        named_classes=sum(len(set(named)) for named in statement.named if named),
    )


def _select_among(cand: np.ndarray, loglik: np.ndarray, sizes: np.ndarray) -> Selection:
    """The Selection of scored candidates (descriptions `cand`, their log-likelihoods and cells)."""
    best = float(loglik.max())
    tied = cand[loglik >= best - TIE_NATS]
    kept = _heaviest(loglik, sizes)
    return Selection(best, float(np.exp(loglik - best) @ sizes), cand[kept], loglik[kept], len(tied), lambda: tied)


def _likeliest_near(desc: np.ndarray, loglik: np.ndarray, sizes: np.ndarray, xy: np.ndarray, answer: Place) -> int:
    """The most likely of the descriptions `desc` (their cells `xy`, `sizes` each, in order) with a cell within
    CONFIDENCE_RADIUS_M of the answer (the likeliest of all when none has): what the answer is said to show."""
    near_cells = np.flatnonzero(within_radius(xy[:, 0] - answer.x_m, xy[:, 1] - answer.y_m, CONFIDENCE_RADIUS_M))
    near = np.searchsorted(np.cumsum(sizes), near_cells, side="right")  # each near cell's description
    pool = near if len(near) else np.arange(len(desc))
    return int(desc[pool[np.argmax(loglik[pool])]])


def _heaviest(loglik: np.ndarray, sizes: np.ndarray) -> np.ndarray:
    """Indices of the most likely descriptions whose cells, together, stay within MAX_MODE_CELLS (all of them
    when they fit), in the stable order of decreasing likelihood: a vague text's posterior covers much of the map,
    and its modes are sought among its likeliest cells only (its mass beyond them still counts in the total).

    The descriptions are put in _SELECTION_BINS equal bins of likelihood below the best (each bin's members less
    likely than any earlier bin's); the bins before the one where the cells pass MAX_MODE_CELLS are kept whole,
    that bin's members by their stable order, so only the kept ones are sorted (the same indices and order as the
    stable sort of every description)."""
    total = int(sizes.sum())
    if total <= MAX_MODE_CELLS:
        return np.arange(len(loglik))
    bins, last, room = _selection_bins(loglik, float(loglik.max()), sizes)
    kept = bins < last
    in_last = np.flatnonzero(bins == last)
    in_last = in_last[np.argsort(-loglik[in_last], kind="stable")]
    fits = np.cumsum(sizes[in_last]) <= room
    if last == 0:
        fits[0] = True  # the likeliest description alone holds more: it is kept whole
    kept[in_last[fits]] = True
    kept_at = np.flatnonzero(kept)
    return kept_at[np.argsort(-loglik[kept_at], kind="stable")]


def _selection_bins(loglik: np.ndarray, best: float, cells: np.ndarray) -> tuple[np.ndarray, int, int]:
    """The likelihood bins of _heaviest's rule, one home for descriptions and for lists: each value's bin below
    `best` (_SELECTION_BINS equal bins, each bin's members less likely than any earlier bin's), the bin where the
    values' `cells`, bin after bin, pass MAX_MODE_CELLS, and how many cells that bin's likeliest members may still
    hold."""
    span = best - float(loglik.min())
    scale = (_SELECTION_BINS - 1) / span if span > 0 else 0.0
    bins = np.minimum(((best - loglik) * scale).astype(np.intp), _SELECTION_BINS - 1)
    cells_before = np.concatenate([[0], np.cumsum(np.bincount(bins, weights=cells, minlength=_SELECTION_BINS))])
    last = int(np.searchsorted(cells_before, MAX_MODE_CELLS, side="right")) - 1
    return bins, last, MAX_MODE_CELLS - int(cells_before[last])


def explains(index: DescriptionIndex, statement: Statement, description: int) -> bool:
    """Whether a description sees everything the statement names, in the direction it names it, sees nothing
    where it says "nothing there", and none of the classes it denies."""
    codes = index.description_codes(np.array([description]))[0]
    for d in statement.stated:
        seen = {int(c) - 1 for c in codes[d] if c}
        named = statement.named[d]
        if named is not None and (not set(named) <= seen or (not named and seen)):
            return False
        if seen & set(statement.denied[d]):
            return False
    return True
