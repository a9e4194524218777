"""The tokens every hint sentence of a slot starts with, whatever classes fill its template.

The exported text graph computes those rows once (export.model.text_inference.PrefixCachedTower); the bundle
records them so that the runtime can check, at load and per batch, that its ids really start with them.
"""

from __future__ import annotations

import numpy as np

from export.tokenizer import HintTokenizer
from maps.directions import DIRECTIONS
from maps.taxonomy import ALL_CLASSES
from maps.templates import sentence


def fixed_prefix_ids(tokenizer: HintTokenizer) -> np.ndarray:
    """int64 [5, P]: slot p's sentences all start with row p; P is the shortest such prefix over the slots.

    Every class alone and the None sentence fill each template; a token belongs to the prefix only where all
    of them agree, so no class word is ever taken for part of the template.
    """
    fillers: list[list[str]] = [[], *([name] for name in ALL_CLASSES)]
    ids = tokenizer.encode([[sentence(direction, filler) for direction in DIRECTIONS] for filler in fillers])
    agree = np.all(ids == ids[:1], axis=0)  # [5, L]
    lengths = [int(np.argmin(row)) if not row.all() else row.size for row in agree]
    return np.ascontiguousarray(ids[0, :, : min(lengths)])
