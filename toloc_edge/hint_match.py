"""Class lists of five-hint descriptions, as the search index stores them, and exact lookups among them.

A description is uint8 [5, S]: per direction (T, N, S, W, E), the classes its sentence names, in order, as
class index + 1 (0 = empty slot; all zeros = None); S is at least the listing's cap (49 for the full listing).
A class list is summarised by its class bitmask (49 classes fit a uint64) and an order key (a polynomial hash of
the codes, independent of S); the list table keeps each direction's distinct lists end to end, as the bundle
stores them, for the observer likelihood (toloc_edge.likelihood) and the exact lookup of a description.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

_ORDER_PRIME = np.uint64(0x100000001B3)
# up to this many candidate entries are checked for order one by one (cheaper than the gather below it)
_FEW_CANDIDATES = 8
_CODE_BITS = np.array([0] + [1 << (c - 1) if c <= 64 else 0 for c in range(1, 256)], dtype=np.uint64)


def encode(per_direction: Sequence[Sequence[int]], slots: int) -> np.ndarray:
    """[5, slots] uint8 codes of five ordered lists of class indices (extra classes beyond `slots` dropped)."""
    out = np.zeros((len(per_direction), slots), dtype=np.uint8)
    for d, classes in enumerate(per_direction):
        for s, c in enumerate(list(classes)[:slots]):
            out[d, s] = c + 1
    return out


def class_masks(codes: np.ndarray) -> np.ndarray:
    """Set bitmasks of descriptions: [..., S] uint8 codes -> [...] uint64 (bit c = class c named).

    A table of the 256 possible codes' bits, OR-ed slot by slot: no [..., S] uint64 temporaries."""
    if codes.ndim == 1:  # one list (a query's direction): one reduction, no per-slot loop
        return np.asarray(np.bitwise_or.reduce(_CODE_BITS[codes]), dtype=np.uint64)
    out = np.zeros(codes.shape[:-1], dtype=np.uint64)
    for s in range(_used_width(codes)):
        out |= _CODE_BITS[codes[..., s]]
    return out


def _used_width(codes: np.ndarray) -> int:
    """Slots up to the last one any list fills (lists fill their slots from the first)."""
    if codes.size == 0:
        return 0
    filled = np.flatnonzero(codes.reshape(-1, codes.shape[-1]).any(axis=0))
    return int(filled[-1]) + 1 if len(filled) else 0


def list_keys(codes: np.ndarray) -> np.ndarray:
    """One uint64 order key per ordered list of [..., S] codes; trailing empty slots do not change it."""
    out = np.zeros(codes.shape[:-1], dtype=np.uint64)
    power = np.uint64(1)
    with np.errstate(over="ignore"):
        for s in range(_used_width(codes)):
            out += codes[..., s].astype(np.uint64) * power
            power = power * _ORDER_PRIME
    return out


def distinct_lists(codes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(distinct ordered lists [V, S] of [..., S] codes, found by their order keys; each entry's index [...])."""
    keys = list_keys(codes)
    _, first, inverse = np.unique(keys.ravel(), return_index=True, return_inverse=True)
    return codes.reshape(-1, codes.shape[-1])[first], inverse.reshape(keys.shape)


@dataclass(frozen=True, eq=False, repr=False)  # holds arrays: == would be elementwise, repr megabytes
class ListTable:
    """The class lists each direction uses, with their masks, sizes and order keys, for scoring many at once.

    Entries are grouped by direction (`entry_direction` is sorted; direction_entries(d) is d's slice), so a query
    scores each direction only against the lists seen in that direction. The entries' codes are kept end to end
    (entry e: codes[starts[e]:starts[e + 1]]), as the bundle stores them; padded() widens the few that are needed.
    """

    codes: np.ndarray  # [C] uint8 class codes of every entry, concatenated
    starts: np.ndarray  # [E + 1] int32 or int64
    slots: int  # S, the width padded() gives
    masks: np.ndarray  # [E] class bitmasks
    sizes: np.ndarray  # [E] classes named
    entry_direction: np.ndarray  # [E] the direction of each entry

    @classmethod
    def of_codes(cls, codes: np.ndarray, lengths: np.ndarray, slots: int, entry_direction: np.ndarray) -> ListTable:
        """From the entries' codes end to end [C], how many each has [E], S, and their directions [E] (sorted).

        Masks are OR-ed segment by segment over the codes (class_masks' formula)."""
        lengths = np.asarray(lengths, dtype=np.int64)
        starts = np.concatenate([[0], np.cumsum(lengths)])
        # reduced over the non-empty entries only: each then runs exactly to the next one's first code
        filled = lengths > 0
        masks = np.zeros(len(lengths), np.uint64)
        if filled.any():
            masks[filled] = np.bitwise_or.reduceat(_CODE_BITS[codes], starts[:-1][filled])
        return cls(codes, starts, slots, masks, np.bitwise_count(masks), entry_direction)

    @classmethod
    def of_lists(cls, lists: np.ndarray, entry_direction: np.ndarray) -> ListTable:
        """From the entries' codes [E, S] (filled from the first slot, as encode() writes them) and directions."""
        named = lists > 0
        return cls.of_codes(lists[named], named.sum(axis=1), lists.shape[1], entry_direction)

    def padded(self, entries: np.ndarray) -> np.ndarray:
        """[..., S] codes of the given entries [...], 0-padded."""
        flat = np.asarray(entries, dtype=np.int64).ravel()
        lo, lengths = self.starts[flat], self.starts[flat + 1] - self.starts[flat]
        out = np.zeros((len(flat), self.slots), dtype=np.uint8)
        rows = np.repeat(np.arange(len(flat)), lengths)
        slot = np.arange(int(lengths.sum())) - np.repeat(np.cumsum(lengths) - lengths, lengths)
        out[rows, slot] = self.codes[np.repeat(lo, lengths) + slot]
        return out.reshape(*np.shape(entries), self.slots)

    def entry_of(self, codes: np.ndarray, direction: int) -> int | None:
        """The entry of `direction` that lists exactly the classes of `codes` [S], in their order, or None."""
        entries = self.direction_entries(direction)
        return self._identical(codes, entries, self.masks[entries] == class_masks(codes))

    def matching(self, codes: np.ndarray, entries: np.ndarray) -> np.ndarray:
        """[m] bool: which of the entries [m] list exactly the classes of `codes` [S], in their order."""
        entries = np.asarray(entries, dtype=np.int64)
        ok = self.masks[entries] == class_masks(codes)
        cand = np.flatnonzero(ok)
        ok[cand] = self._in_order(codes[codes > 0], entries[cand])
        return ok

    def _identical(self, codes: np.ndarray, entries: slice, same_set: np.ndarray) -> int | None:
        """Among the entries whose class set is the query's (`same_set` over `entries`: a handful, the orders of
        one set), the one listing them in the order of `codes` [S], or None."""
        cand = np.flatnonzero(same_set) + entries.start
        hit = cand[self._in_order(codes[codes > 0], cand)]
        return int(hit[0]) if len(hit) else None

    def _in_order(self, named: np.ndarray, cand: np.ndarray) -> np.ndarray:
        """[k] bool: which candidate entries (each naming the query's class set) list `named` in its order."""
        if len(cand) <= _FEW_CANDIDATES:  # a handful (the orders of one set): compared as bytes, no array temporaries
            want, bounds = named.tobytes(), self.starts
            ends = [(int(bounds[e]), int(bounds[e + 1])) for e in cand.tolist()]
            return np.array([self.codes[a:b].tobytes() == want for a, b in ends], dtype=bool)
        same_length = self.starts[cand + 1] - self.starts[cand] == len(named)
        out = np.zeros(len(cand), dtype=bool)
        kept = cand[same_length]
        if len(kept):  # every candidate of the query's length, compared in one gather
            listed = self.codes[self.starts[kept][:, None] + np.arange(len(named))]
            out[same_length] = (listed == named).all(axis=1)
        return out

    def direction_entries(self, direction: int) -> slice:
        """The entries of one direction (they are contiguous, in direction order)."""
        bounds = self._direction_bounds
        if direction + 1 >= len(bounds):
            return slice(len(self.entry_direction), len(self.entry_direction))
        return slice(int(bounds[direction]), int(bounds[direction + 1]))

    @cached_property
    def _direction_bounds(self) -> np.ndarray:
        """[directions + 1] the first entry of each direction, then the end (entry_direction is sorted)."""
        last = int(self.entry_direction[-1]) if len(self.entry_direction) else -1
        return np.searchsorted(self.entry_direction, np.arange(last + 2))
