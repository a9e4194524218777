"""Agreement between two five-hint descriptions, for the oracle (maps/) and the runtime's re-ranking alike.

A description is uint8 [5, S]: per direction (T, N, S, W, E), the classes its sentence names, in order, as
class index + 1 (0 = empty slot; all zeros = None); S is the templates' cap on classes per hint.
Score of a candidate for a query, higher is better:
    mean over the five directions of Jaccard(query classes, candidate classes)   (None vs None counts 1)
    + EXACT_BONUS x the number of directions whose ordered class list is identical (refines ties)
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

EXACT_BONUS = 0.01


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
