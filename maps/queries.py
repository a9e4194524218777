"""Text queries: a position in the central H/2 square of a tile and its five hint sentences (T, N, S, W, E)."""

from __future__ import annotations

from collections.abc import Callable, Iterator

import numpy as np

from maps.directions import DIRECTIONS
from maps.taxonomy import BUILDING_VALUE
from maps.templates import DEFAULT_LISTING, Listing, sentence
from maps.tiles import TILE_SIZE_M
from maps.visibility import PackedRaster, PolarGrid, ordered_classes, polar_grid, seen_classes
from toloc_edge.geo import RasterGrid

QUERY_BATCH = 1024


def standable_mask(raster: np.ndarray) -> np.ndarray:
    """Pixels a query may stand on: anywhere but inside a building (a person there would see only walls)."""
    return raster[0] != BUILDING_VALUE


def semantic_mask(raster: np.ndarray) -> np.ndarray:
    """Pixels a query is placed on by preference: standable, with some element there."""
    return raster.any(axis=0) & standable_mask(raster)


def _central_window(mask: np.ndarray, grid: RasterGrid, centre_xy: np.ndarray, tile_size_m: float) -> tuple:
    """(window of `mask` over the tile's central square, zero outside the map; its top-left row and col)."""
    half_px = round(tile_size_m / 4.0 * grid.px_per_m)
    row0 = round((grid.y_max_m - centre_xy[1]) * grid.px_per_m) - half_px
    col0 = round((centre_xy[0] - grid.x_min_m) * grid.px_per_m) - half_px
    side = 2 * half_px
    window = np.zeros((side, side), dtype=bool)
    r0, c0 = max(row0, 0), max(col0, 0)
    r1, c1 = min(row0 + side, grid.rows), min(col0 + side, grid.cols)
    if r1 > r0 and c1 > c0:
        window[r0 - row0 : r1 - row0, c0 - col0 : c1 - col0] = mask[r0:r1, c0:c1]
    return window, row0, col0


def sample_position(
    preferred: np.ndarray,
    standable: np.ndarray,
    grid: RasterGrid,
    centre_xy: np.ndarray,
    rng: np.random.Generator,
    tile_size_m: float = TILE_SIZE_M,
) -> np.ndarray | None:
    """A query position in the tile's central (H/2 x H/2) square: the centre of a random `preferred` pixel
    there when there is one, else of a random `standable` pixel; None when the square offers neither
    (all building, or off the map), so no query ever stands inside a building."""
    for mask in (preferred, standable):
        window, row0, col0 = _central_window(mask, grid, centre_xy, tile_size_m)
        candidates = np.flatnonzero(window)
        if len(candidates):
            pick = int(candidates[rng.integers(len(candidates))])
            side = window.shape[1]
            return grid.pixel_centre_xy(np.array([row0 + pick // side, col0 + pick % side]))
    return None


def hints_for_positions(
    packed: PackedRaster, positions_xy: np.ndarray, polar: PolarGrid, listing: Listing = DEFAULT_LISTING
) -> list[list[str]]:
    """The five sentences (T, N, S, W, E) for each position, classes listed by `listing`."""
    seen, nearest = seen_classes(packed, positions_xy, polar)
    classes = ordered_classes(seen, nearest, listing.cap)
    return [[sentence(DIRECTIONS[d], per_dir[d]) for d in range(len(DIRECTIONS))] for per_dir in classes]


def iter_hint_batches(
    raster: np.ndarray,
    grid: RasterGrid,
    positions_xy: np.ndarray,
    progress: Callable[[int], None] | None = None,
    listing: Listing = DEFAULT_LISTING,
) -> Iterator[list[str]]:
    """Hints for many positions, computed in batches that keep memory bounded."""
    polar = polar_grid(grid.px_per_m)
    packed = PackedRaster.from_raster(raster, grid, polar)
    for start in range(0, len(positions_xy), QUERY_BATCH):
        batch = positions_xy[start : start + QUERY_BATCH]
        yield from hints_for_positions(packed, batch, polar, listing)
        if progress is not None:
            progress(len(batch))
