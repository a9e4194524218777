"""Text queries: a position in the central H/2 square of a tile and its five hint sentences (T, N, S, W, E)."""

from __future__ import annotations

from collections.abc import Callable, Iterator

import numpy as np

from maps.directions import DIRECTIONS
from maps.taxonomy import BUILDING_VALUE
from maps.templates import MAX_CLASSES_PER_HINT, sentence
from maps.tiles import TILE_SIZE_M
from maps.visibility import PackedRaster, PolarGrid, ordered_classes, polar_grid, seen_classes
from toloc_edge.geo import RasterGrid

QUERY_BATCH = 16


def semantic_mask(raster: np.ndarray) -> np.ndarray:
    """Pixels a query may be placed on by preference: any element there, and not inside a building."""
    return raster.any(axis=0) & (raster[0] != BUILDING_VALUE)


def sample_position(
    mask: np.ndarray,
    grid: RasterGrid,
    centre_xy: np.ndarray,
    rng: np.random.Generator,
    tile_size_m: float = TILE_SIZE_M,
) -> np.ndarray:
    """A query position in the tile's central (H/2 x H/2) square: the centre of a random pixel holding a
    semantic element when there is one (never inside a building, where nothing would be seen), else of any
    pixel of the square."""
    half_px = round(tile_size_m / 4.0 * grid.px_per_m)
    row0 = round((grid.y_max_m - centre_xy[1]) * grid.px_per_m) - half_px
    col0 = round((centre_xy[0] - grid.x_min_m) * grid.px_per_m) - half_px
    side = 2 * half_px
    window = np.zeros((side, side), dtype=bool)
    r0, c0 = max(row0, 0), max(col0, 0)
    r1, c1 = min(row0 + side, grid.rows), min(col0 + side, grid.cols)
    if r1 > r0 and c1 > c0:
        window[r0 - row0 : r1 - row0, c0 - col0 : c1 - col0] = mask[r0:r1, c0:c1]
    candidates = np.flatnonzero(window)
    pick = int(candidates[rng.integers(len(candidates))]) if len(candidates) else int(rng.integers(side * side))
    row, col = row0 + pick // side, col0 + pick % side
    return grid.pixel_centre_xy(np.array([row, col]))


def hints_for_positions(packed: PackedRaster, positions_xy: np.ndarray, polar: PolarGrid) -> list[list[str]]:
    """The five sentences (T, N, S, W, E) for each position."""
    seen, nearest = seen_classes(packed, positions_xy, polar)
    classes = ordered_classes(seen, nearest, MAX_CLASSES_PER_HINT)
    return [[sentence(DIRECTIONS[d], per_dir[d]) for d in range(len(DIRECTIONS))] for per_dir in classes]


def iter_hint_batches(
    raster: np.ndarray, grid: RasterGrid, positions_xy: np.ndarray, progress: Callable[[int], None] | None = None
) -> Iterator[list[str]]:
    """Hints for many positions, computed in batches that keep memory bounded."""
    polar = polar_grid(grid.px_per_m)
    packed = PackedRaster.from_raster(raster, grid, polar)
    for start in range(0, len(positions_xy), QUERY_BATCH):
        batch = positions_xy[start : start + QUERY_BATCH]
        yield from hints_for_positions(packed, batch, polar)
        if progress is not None:
            progress(len(batch))
