"""log P(a description | a cell) under the observer model (toloc_edge.observer), for every cell of an index at once.

A description states, per direction, the classes it names (in its order), or "nothing there", or nothing at all:
a direction the text does not mention contributes no term. Under one observer style s, the term of a stated
direction d against a cell whose visible list there is L (nearest first) is
    sum over c in L, not named:     log(1 - keep_s(c, rank_L(c)))
    sum over c in L, named:         log keep_s(c, rank_L(c))
    sum over named c not in L:      log spurious_s (far, or near when c is seen in a neighbouring direction, or a
                                    related ground class of c is underfoot)
    per consecutive named pair seen in L: log(2 P(in order)) or log(2 (1 - P(in order)))
    "nothing there":                log(1 - keep) over L, + log say_none
    a denied class seen in L:       log DENY_ERROR
and a cell's log-likelihood is logsumexp over the styles s of (log weight_s + the sum of its directions' terms): the
style (a careful full listing, a short casual one, ...) is one latent choice per description, not per sentence.

Terms are computed once per distinct list of each direction (a few thousand to some tens of thousands), then
gathered per distinct description (DescriptionIndex's list-table form), so a query costs O(lists + descriptions).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from toloc_edge.hint_match import ListTable
from toloc_edge.observer import NEIGHBOURS, PROB_EPS, RELATED_GROUND, ObserverParams, Style, clipped_log

# P(a class is said to be absent where it is in fact seen): a stated absence is strong but not certain evidence
DENY_ERROR = 0.05
# a typical number of classes seen in the two neighbouring directions together (spurious_near's denominator)
TYPICAL_NEIGHBOUR_CLASSES = 6.0
# per-list terms are float32 (half the memory traffic of a query); a description's sum is taken in float64, so
# descriptions made of the same lists tie exactly
TERM_DTYPE = np.float32
# a named class held by more than 1 / this of a direction's lists is added as a dense row (made once per class and
# direction, then kept: about 13 bytes a list) instead of scattered hit by hit
_DENSE_SHARE = 4


@dataclass(frozen=True)
class Statement:
    """What a description states, per direction in index order: `named[d]` the class indices it names in its
    order (empty: "nothing there"), None when the direction is not mentioned; `denied[d]` classes said absent."""

    named: tuple[tuple[int, ...] | None, ...]
    denied: tuple[tuple[int, ...], ...]

    @property
    def stated(self) -> tuple[int, ...]:
        """The directions the description says something about."""
        return tuple(d for d, n in enumerate(self.named) if n is not None or self.denied[d])


class _StyleTables:
    """One style's per-class, per-rank log tables over the classes of an index."""

    def __init__(self, params: ObserverParams, class_names: Sequence[str], ranks: int) -> None:
        keep = params.keep_table(class_names, ranks)
        self.log_keep = clipped_log(keep)
        self.log_omit = clipped_log(1.0 - keep)
        self.gain = self.log_keep - self.log_omit  # what naming a seen class adds to the all-omitted baseline
        n = len(class_names)
        self.log_far = float(clipped_log(params.spurious_far(n)))
        self.log_near = float(clipped_log(params.spurious_near(TYPICAL_NEIGHBOUR_CLASSES)))
        self.near_gain = max(self.log_near - self.log_far, 0.0)
        p_order = params.in_order()
        self.log_ordered = float(np.log(2.0 * p_order))  # P(in order) lies in [0.5, 1]
        self.log_misordered = float(np.log(max(2.0 * (1.0 - p_order), PROB_EPS)))
        self.log_say_none = float(clipped_log(params.say_none))
        self.related_ground = params.related_ground


class ObserverLikelihood:
    """The observer model's log-likelihood of descriptions against every description of one index's list table.

    Built once per index (a few array passes over the table's codes); `direction_terms` then costs one pass over a
    direction's lists plus the positions where the query's classes occur (an inverted list per class).
    """

    def __init__(
        self, table: ListTable, class_names: Sequence[str], directions: Sequence[str], styles: Sequence[Style]
    ) -> None:
        if not styles:
            raise ValueError("an observer likelihood needs at least one style")
        self.table = table
        self.class_names = tuple(class_names)
        self.directions = tuple(directions)
        self.styles = tuple(styles)
        weights = np.array([s.weight for s in styles], dtype=np.float64)
        if not np.all(weights > 0):
            raise ValueError("observer style weights must be positive")
        self.log_weights = np.log(weights / weights.sum())
        ranks = max(int(np.max(np.diff(table.starts), initial=0)), 1)
        self._tables = [_StyleTables(s.params, self.class_names, ranks) for s in styles]
        name_index = {c: i for i, c in enumerate(self.class_names)}
        self._related = {
            name_index[c]: np.uint64(sum(1 << name_index[r] for r in rel if r in name_index))
            for c, rel in RELATED_GROUND.items()
            if c in name_index
        }
        self._related_count = {
            name_index[c]: sum(r in name_index for r in rel) for c, rel in RELATED_GROUND.items() if c in name_index
        }
        self._dense_rows: dict[tuple[int, int], tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._hit_bounds: dict[int, np.ndarray] = {}
        self.neighbours = tuple(
            tuple(self.directions.index(n) for n in NEIGHBOURS.get(d, ()) if n in self.directions)
            for d in self.directions
        )

    @cached_property
    def _positions(self) -> tuple[np.ndarray, np.ndarray]:
        """(entry of every code position [C] int32, its rank within the entry's list [C] int8: at most 64)."""
        lengths = np.diff(self.table.starts).astype(np.int64)
        entry = np.repeat(np.arange(len(lengths), dtype=np.int32), lengths)
        rank = (np.arange(len(self.table.codes), dtype=np.int64) - self.table.starts[entry]).astype(np.int8)
        return entry, rank

    @cached_property
    def _by_class(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Code positions sorted by class code then position, with their entries, ranks and per-style gains
        ([styles, C]) in that order, and where each code's run starts [258]: one class's hits are slices, no
        gather."""
        order = np.argsort(self.table.codes, kind="stable")  # uint8 codes: a radix sort
        counts = np.bincount(self.table.codes, minlength=257)
        bounds = np.concatenate([[0], np.cumsum(counts)])
        codes = np.repeat(np.arange(257), counts)  # the sorted codes, without gathering them
        entry, rank = self._positions
        rank = rank[order]
        flat = (np.maximum(codes - 1, 0) * self._gains.shape[2] + rank).astype(np.intp)
        gains = np.stack([style.ravel()[flat] for style in self._gains])
        return order, entry[order].astype(np.int64), rank.astype(np.int64), gains, bounds

    @cached_property
    def _baselines(self) -> np.ndarray:
        """[styles, E] float32: each entry's log-probability that none of its classes is named, per style."""
        rank = self._positions[1]
        starts = self.table.starts
        out = np.zeros((len(self._tables), len(self.table.masks)), dtype=TERM_DTYPE)
        filled = np.flatnonzero(np.diff(starts) > 0)
        if len(filled):
            flat = ((self.table.codes.astype(np.intp) - 1) * self._gains.shape[2] + rank).astype(np.intp)
            for s, t in enumerate(self._tables):
                per_code = t.log_omit.astype(TERM_DTYPE).ravel()[flat]
                out[s, filled] = np.add.reduceat(per_code, starts[:-1][filled])
        return out

    @cached_property
    def _gains(self) -> np.ndarray:
        """[styles, classes, ranks]: what naming a seen class adds, less the far spurious term it replaces."""
        return np.stack([t.gain - t.log_far for t in self._tables]).astype(TERM_DTYPE)

    @cached_property
    def _style_constants(self) -> dict[str, np.ndarray]:
        """Per style [styles]: the far spurious, say-none, ordered and misordered terms."""
        tables = self._tables
        return {
            key: np.array([getattr(t, key) for t in tables], dtype=TERM_DTYPE)
            for key in ("log_far", "log_say_none", "log_ordered", "log_misordered", "related_ground")
        }

    def _zeros(self, entries: slice | np.ndarray) -> np.ndarray:
        """[styles, entries] zeros: the terms of a direction whose text only denies classes, before the denials."""
        count = entries.stop - entries.start if isinstance(entries, slice) else len(entries)
        return np.zeros((len(self._tables), count), dtype=TERM_DTYPE)

    def _hit_slice(self, cls: int, d: int) -> slice:
        """Where class `cls`'s positions among direction d's lists lie in _by_class's arrays."""
        bounds = self._direction_hit_bounds(d)
        return slice(int(bounds[cls, 0]), int(bounds[cls, 1]))

    def _direction_hit_bounds(self, d: int) -> np.ndarray:
        """[classes, 2] each class's run of positions among direction d's lists in _by_class's arrays, found on
        first use of the direction (a binary search per class, not per query)."""
        cached = self._hit_bounds.get(d)
        if cached is None:
            order, _, _, _, bounds = self._by_class
            entries = self.table.direction_entries(d)
            first, end = self.table.starts[entries.start], self.table.starts[entries.stop]
            cached = np.empty((len(bounds) - 2, 2), dtype=np.int64)
            for cls in range(len(bounds) - 2):
                lo, hi = int(bounds[cls + 1]), int(bounds[cls + 2])
                cached[cls] = lo + np.searchsorted(order[lo:hi], [first, end])
            cached = self._hit_bounds.setdefault(d, cached)
        return cached

    def _hits(self, cls: int, d: int) -> tuple[np.ndarray, np.ndarray]:
        """(entries relative to direction d's first, ranks) where class `cls` is listed among its lists, by entry."""
        _, entry, rank, _, _ = self._by_class
        at = self._hit_slice(cls, d)
        return entry[at] - self.table.direction_entries(d).start, rank[at]

    def direction_terms(
        self, d: int, named: tuple[int, ...] | None, denied: tuple[int, ...]
    ) -> tuple[np.ndarray, np.ndarray]:
        """([styles, E_d] float32 terms of every list of direction d, [E_d] int8 how many named classes each list
        lacks: where a neighbouring direction may still explain them). O(E_d + hits): one pass over the lists,
        then the positions of the named classes (an inverted list per class)."""
        entries = self.table.direction_entries(d)
        size = entries.stop - entries.start
        const = self._style_constants
        terms = self._baselines[:, entries].copy() if named is not None else self._zeros(entries)
        unique = list(dict.fromkeys(named or ()))
        if named is not None and not named:
            terms += const["log_say_none"][:, None]
        _, entry, rank, gains, _ = self._by_class
        # the named classes' ranks in every list at once (-1 where a list lacks one; a list holds at most 64)
        ranks = np.full((len(unique), size), -1, dtype=np.int8)
        present = np.zeros(size, dtype=np.int8)  # how many of the named classes each list holds
        held: list[np.ndarray] = []  # per named class, the lists (relative) that hold it, or a mask of them
        for i, cls in enumerate(unique):
            at = self._hit_slice(cls, d)
            if (at.stop - at.start) * _DENSE_SHARE > size:  # a class most lists hold: its rows, made once, added whole
                dense_gains, dense_ranks, dense_held = self._dense(d, cls, entries, at)
                terms += dense_gains
                ranks[i] = dense_ranks
                present += dense_held
                held.append(dense_held.view(bool))
                continue
            rel, listed_at = entry[at] - entries.start, rank[at]
            ranks[i, rel] = listed_at
            present[rel] += 1
            held.append(rel)
            for s, row in enumerate(terms):  # a class is listed once per list: no repeated index
                row[rel] += gains[s, at]
        missing = np.subtract(len(unique), present, dtype=np.int8)  # at most 64 classes a list
        if unique:
            terms += len(unique) * const["log_far"][:, None]
        if d == 0:
            self._add_related(terms, unique, held, entries)
        if len(unique) > 1:
            self._add_order(terms, ranks)
        for cls in denied:
            rel, _ = self._hits(cls, d)
            terms[:, rel] += np.log(DENY_ERROR)
        return terms, missing

    def _dense(self, d: int, cls: int, entries: slice, at: slice) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """([styles, E_d] gains, [E_d] int8 ranks, -1 where absent, [E_d] int8 1 where listed) of one class over
        every list of direction d, made on first use and kept (a class most lists hold: adding its row costs less
        than scattering its hits)."""
        key = (d, cls)
        cached = self._dense_rows.get(key)
        if cached is None:
            _, entry, rank, by_class_gains, _ = self._by_class
            rel = entry[at] - entries.start
            size = entries.stop - entries.start
            gains = np.zeros((len(self._tables), size), dtype=TERM_DTYPE)
            gains[:, rel] = by_class_gains[:, at]
            ranks = np.full(size, -1, dtype=np.int8)
            ranks[rel] = rank[at]
            cached = self._dense_rows.setdefault(key, (gains, ranks, (ranks >= 0).astype(np.int8)))
        return cached

    def _add_order(self, terms: np.ndarray, ranks: np.ndarray) -> None:
        """The order evidence ([styles, E_d] terms): each consecutive pair of named classes that a list holds, in
        its order or not (`ranks` [k, E_d]: each named class's rank in each list, -1 where a list lacks it),
        counted for all pairs at once in int8 (a list holds at most 64 classes)."""
        const = self._style_constants
        before, after = ranks[:-1], ranks[1:]
        both = (before | after) >= 0  # -1 (absent) is the only rank with the sign bit set
        pairs = np.add.reduce(both.view(np.int8), axis=0, dtype=np.int8)
        in_order = np.add.reduce((both & (before < after)).view(np.int8), axis=0, dtype=np.int8)
        ordered = in_order.astype(TERM_DTYPE)
        misordered = pairs.astype(TERM_DTYPE) - ordered  # two classes never share a rank
        terms += const["log_ordered"][:, None] * ordered + const["log_misordered"][:, None] * misordered

    def _add_related(self, terms: np.ndarray, unique: list[int], held: list[np.ndarray], entries: slice) -> None:
        """What is underfoot named as a related ground class: lists that lack the class but hold a related one
        (`held`: per named class, the lists that hold it, as relative numbers or a mask)."""
        const = self._style_constants
        masks = self.table.masks[entries]
        for cls, listed in zip(unique, held, strict=True):
            related = self._related.get(cls)
            if not related:
                continue
            near_ground = (masks & related) != 0
            if listed.dtype == bool:
                near_ground &= ~listed
            else:
                near_ground[listed] = False
            share = const["related_ground"] / max(self._related_count[cls], 1)
            bonus = np.maximum(clipped_log(share) - const["log_far"], 0.0)
            terms[:, near_ground] += bonus[:, None]

    def entry_terms(
        self, d: int, named: tuple[int, ...] | None, denied: tuple[int, ...], entries: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """direction_terms for some lists of direction d only (`entries`: absolute entry numbers): ([styles, m]
        terms, [m] named classes each lacks), from the lists' own codes, every named class at once."""
        const = self._style_constants
        terms = self._baselines[:, entries].copy() if named is not None else self._zeros(entries)
        unique = np.array(list(dict.fromkeys(named or ())), dtype=np.int64)
        if named is not None and not named:
            terms += const["log_say_none"][:, None]
        lengths = self.table.starts[entries + 1] - self.table.starts[entries]
        codes = self.table.padded(entries)[:, : max(int(lengths.max(initial=0)), 1)]
        lacking = np.zeros(len(entries), dtype=np.int64)
        if len(unique):
            hit = codes[:, :, None] == (unique + 1).astype(np.uint8)[None, None, :]  # [m, S, k]
            has = hit.any(axis=1)  # [m, k]
            rank = np.where(has, hit.argmax(axis=1), 0)
            gain = self._gains[:, unique[None, :], rank]  # [styles, m, k]
            terms += (gain * has[None]).sum(axis=2) + len(unique) * const["log_far"][:, None]
            lacking = len(unique) - has.sum(axis=1)
            if d == 0:
                self._add_related_subset(terms, unique, has, self.table.masks[entries])
            both = has[:, :-1] & has[:, 1:]
            ordered = (both & (rank[:, :-1] < rank[:, 1:])).sum(axis=1)
            misordered = (both & (rank[:, :-1] > rank[:, 1:])).sum(axis=1)
            terms += const["log_ordered"][:, None] * ordered + const["log_misordered"][:, None] * misordered
        for cls in denied:
            terms[:, (codes == cls + 1).any(axis=1)] += np.log(DENY_ERROR)
        return terms, lacking

    def _add_related_subset(self, terms: np.ndarray, unique: np.ndarray, has: np.ndarray, masks: np.ndarray) -> None:
        """entry_terms' related-ground term: lists that lack a named class but hold a related one underfoot."""
        const = self._style_constants
        for i, cls in enumerate(unique.tolist()):
            related = self._related.get(cls)
            if not related:
                continue
            near_ground = ((masks & related) != 0) & ~has[:, i]
            share = const["related_ground"] / max(self._related_count[cls], 1)
            bonus = np.maximum(clipped_log(share) - const["log_far"], 0.0)
            terms[:, near_ground] += bonus[:, None]

    def near_gains(self) -> np.ndarray:
        """[styles] what a named class gains where a neighbouring direction sees it (instead of the far term)."""
        return self._near_gains

    @cached_property
    def _near_gains(self) -> np.ndarray:
        gains = np.array([t.near_gain for t in self._tables])
        gains.flags.writeable = False
        return gains
