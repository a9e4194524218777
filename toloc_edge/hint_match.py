"""Agreement between two five-hint descriptions, for the oracle (maps/) and the runtime's re-ranking alike.

A description is uint8 [5, S]: per direction (T, N, S, W, E), the classes its sentence names, in order, as
class index + 1 (0 = empty slot; all zeros = None); S is the templates' cap on classes per hint.
Score of a candidate for a query, higher is better:
    mean over the five directions of Jaccard(query classes, candidate classes)   (None vs None counts 1)
    + EXACT_BONUS x the number of directions whose ordered class list is identical (refines ties)
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

EXACT_BONUS = 0.01
_DENSE_KEYS_MAX = 1 << 22


def encode(per_direction: Sequence[Sequence[int]], slots: int) -> np.ndarray:
    """[5, slots] uint8 codes of five ordered lists of class indices (extra classes beyond `slots` dropped)."""
    out = np.zeros((len(per_direction), slots), dtype=np.uint8)
    for d, classes in enumerate(per_direction):
        for s, c in enumerate(list(classes)[:slots]):
            out[d, s] = c + 1
    return out


def class_masks(codes: np.ndarray) -> np.ndarray:
    """Set bitmasks of descriptions: [..., 5, S] uint8 codes -> [..., 5] uint64 (bit c = class c named)."""
    shifted = np.left_shift(np.uint64(1), np.maximum(codes.astype(np.uint64), np.uint64(1)) - np.uint64(1))
    bits = np.where(codes > 0, shifted, np.uint64(0))
    return np.bitwise_or.reduce(bits, axis=-1)


@dataclass(frozen=True)
class ListTable:
    """Descriptions as ids into their distinct ordered class lists, for scoring many cells against one query.

    `lists` [V] are the distinct lists packed a code per byte, with each one's class bitmask and class count.
    `ids` [..., 5] holds, per description and direction d, d * V + the index of its list there, so a query's
    per-direction table of V values, flattened, is indexed by them directly. A city's grid names a few thousand
    distinct lists, so a query scores 5 x V lists once and then only gathers per cell.
    """

    ids: np.ndarray
    lists: np.ndarray
    masks: np.ndarray
    sizes: np.ndarray

    @classmethod
    def of(cls, codes: np.ndarray) -> ListTable:
        """The table of [..., 5, S] uint8 codes (S <= 8)."""
        lists, inverse = _distinct_lists(codes)
        masks = class_masks(lists)
        offsets = np.arange(codes.shape[-2], dtype=np.int64) * len(lists)
        ids = inverse.reshape(codes.shape[:-1]) + offsets
        id_dtype = np.uint32 if ids.max(initial=0) <= np.iinfo(np.uint32).max else np.int64
        return cls(ids.astype(id_dtype), list_keys(lists), masks, np.bitwise_count(masks))

    def take(self, flat: np.ndarray) -> np.ndarray:
        """[n, 5] ids of the descriptions at flat indices of the leading axes."""
        return self.ids.reshape(-1, self.ids.shape[-1])[flat]


def _distinct_lists(codes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(distinct rows [V, S] of the [..., S] codes, each row's index into them, flat).

    Codes are digits of base max + 1; when that key space is small (49 classes, S = 3: 125K keys) a presence
    table replaces np.unique's sort of every row (a city grid has millions), which dominated loading.
    """
    rows = codes.reshape(-1, codes.shape[-1])
    base = int(rows.max(initial=0)) + 1
    if base ** rows.shape[1] > _DENSE_KEYS_MAX:
        unique, inverse = np.unique(rows, axis=0, return_inverse=True)
        return unique, inverse.ravel()
    powers = base ** np.arange(rows.shape[1], dtype=np.int64)
    keys = rows @ powers if rows.size else np.zeros(0, dtype=np.int64)
    present = np.zeros(base ** rows.shape[1], dtype=bool)
    present[keys] = True
    unique = np.flatnonzero(present)
    index = np.cumsum(present, dtype=np.int64) - 1
    digits = (unique[:, None] // powers[None, :]) % base
    return digits.astype(codes.dtype), index[keys]


def list_keys(codes: np.ndarray) -> np.ndarray:
    """One uint64 per ordered list of [..., S] codes: the S codes packed a byte each (S <= 8)."""
    weights = np.left_shift(np.uint64(1), np.uint64(8) * np.arange(codes.shape[-1], dtype=np.uint64))
    return (codes.astype(np.uint64) * weights).sum(axis=-1, dtype=np.uint64)


def score_ids(query_codes: np.ndarray, table: ListTable, ids: np.ndarray) -> np.ndarray:
    """score() of candidates given as ids [n, 5] of `table`: the same float32 values, each direction's Jaccard
    and list equality computed once per distinct list, then gathered per candidate."""
    q_mask = class_masks(query_codes)[:, None]
    inter = np.bitwise_count(table.masks[None, :] & q_mask)
    union = (table.sizes[None, :] + np.bitwise_count(q_mask) - inter).astype(np.float32)
    jaccard_of = np.where(union > 0, inter.astype(np.float32) / np.maximum(union, 1.0), 1.0).ravel()
    same_of = (table.lists[None, :] == list_keys(query_codes)[:, None]).ravel()
    # Direction-major gathers, reduced over the leading axis: a numpy reduction over a last axis of length 5
    # costs several times more. Row-by-row float32 sums / 5 equal score()'s mean (both add in order).
    by_direction = ids.T
    jaccard = np.take(jaccard_of, by_direction).sum(axis=0) / np.float32(by_direction.shape[0])
    return (jaccard + EXACT_BONUS * np.take(same_of, by_direction).sum(axis=0)).astype(np.float32)


def score(
    query_codes: np.ndarray, candidate_codes: np.ndarray, candidate_masks: np.ndarray | None = None
) -> np.ndarray:
    """Agreement of one query [5, S] with n candidates [n, 5, S]; [n] float32 (see the module docstring)."""
    q_mask = class_masks(query_codes)
    c_mask = class_masks(candidate_codes) if candidate_masks is None else candidate_masks
    inter = np.bitwise_count(c_mask & q_mask).astype(np.float32)
    union = np.bitwise_count(c_mask | q_mask).astype(np.float32)
    jaccard = np.where(union > 0, inter / np.maximum(union, 1.0), 1.0).mean(axis=-1)
    same_list = (candidate_codes == query_codes).all(axis=-1)
    return (jaccard + EXACT_BONUS * same_list.sum(axis=-1)).astype(np.float32)


def exact_matches(query_codes: np.ndarray, candidate_codes: np.ndarray) -> np.ndarray:
    """[n] bool: candidates whose five sentences would be identical to the query's."""
    return (candidate_codes == query_codes).all(axis=(-1, -2))
