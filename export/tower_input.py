"""What the map tower reads, computed with numpy alone: per-cell class counts of uint8 class-raster tiles.

Torch-free, so that the training data, `toloc-edge export` and the torch-free `bundle build` feed the map tower
the very same input. `class_counts(t) / pool_px**2` equals export.model.map_input.class_histogram exactly.
"""

from __future__ import annotations

import numpy as np

from export.configs import CHANNEL_CLASS_COUNTS

_CLASS_OFFSETS = np.cumsum((0, *CHANNEL_CLASS_COUNTS[:-1]))


def class_counts(tile_uint8: np.ndarray, pool_px: int) -> np.ndarray:
    """[3, S, S] class raster -> uint8 [sum(classes), S/pool_px, S/pool_px]: pixels of each value per cell."""
    _, side, _ = tile_uint8.shape
    cells = side // pool_px
    values = tile_uint8.astype(np.int64) + _CLASS_OFFSETS[:, None, None]
    cell_ids = (np.arange(side) // pool_px)[:, None] * cells + (np.arange(side) // pool_px)[None, :]
    flat = values * (cells * cells) + cell_ids[None]
    n_classes = sum(CHANNEL_CLASS_COUNTS)
    counts = np.bincount(flat.ravel(), minlength=n_classes * cells * cells)
    return counts.reshape(n_classes, cells, cells).astype(np.uint8)


def histogram_batch(tiles_uint8: list[np.ndarray] | np.ndarray, pool_px: int) -> np.ndarray:
    """float32 [B, sum(classes), S/pool_px, S/pool_px] class shares: the histogram tower's input."""
    counts = np.stack([class_counts(t, pool_px) for t in tiles_uint8])
    return counts.astype(np.float32) / np.float32(pool_px**2)
