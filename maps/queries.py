"""Text queries: a position in the central H/2 square of a tile and its five hint sentences (T, N, S, W, E)."""

from __future__ import annotations

from collections.abc import Callable, Iterator

import numpy as np

from maps.directions import DIRECTIONS
from maps.taxonomy import BUILDING_VALUE
from maps.templates import MAX_CLASSES_PER_HINT, sentence
from maps.tiles import TILE_SIZE_M
from maps.visibility import PolarGrid, ordered_classes, polar_grid, seen_classes
from toloc_edge.geo import RasterGrid

QUERY_BATCH = 96


def sample_position(raster: np.ndarray, grid: RasterGrid, centre_xy: np.ndarray, rng: np.random.Generator,
                    tile_size_m: float = TILE_SIZE_M) -> np.ndarray:  # fmt: skip
    """A query position in the tile's central (H/2 x H/2) square, on a pixel holding a semantic element when
    there is one (never inside a building, where nothing would be seen), else anywhere in the square."""
    half_px = int(round(tile_size_m / 4.0 * grid.px_per_m))
    row_c = int(round((grid.y_max_m - centre_xy[1]) * grid.px_per_m))
    col_c = int(round((centre_xy[0] - grid.x_min_m) * grid.px_per_m))
    rows = np.arange(row_c - half_px, row_c + half_px)
    cols = np.arange(col_c - half_px, col_c + half_px)
    rr, cc = np.meshgrid(rows, cols, indexing="ij")
    inside = (rr >= 0) & (rr < grid.rows) & (cc >= 0) & (cc < grid.cols)
    r_in, c_in = np.clip(rr, 0, grid.rows - 1), np.clip(cc, 0, grid.cols - 1)
    px = raster[:, r_in, c_in]
    semantic = inside & (px.any(axis=0)) & (px[0] != BUILDING_VALUE)
    candidates = np.flatnonzero(semantic.ravel())
    pick = candidates[rng.integers(len(candidates))] if len(candidates) else rng.integers(rr.size)
    row, col = rr.ravel()[pick], cc.ravel()[pick]
    jitter = rng.uniform(-0.5, 0.5, size=2) / grid.px_per_m
    return np.array([grid.x_min_m + (col + 0.5) / grid.px_per_m + jitter[0],
                     grid.y_max_m - (row + 0.5) / grid.px_per_m + jitter[1]])  # fmt: skip


def hints_for_positions(packed: np.ndarray, grid: RasterGrid, positions_xy: np.ndarray,
                        polar: PolarGrid | None = None) -> list[list[str]]:  # fmt: skip
    """The five sentences (T, N, S, W, E) for each position."""
    polar = polar or polar_grid()
    seen, nearest = seen_classes(packed, grid, positions_xy, polar)
    classes = ordered_classes(seen, nearest, MAX_CLASSES_PER_HINT)
    return [[sentence(DIRECTIONS[d], per_dir[d]) for d in range(len(DIRECTIONS))] for per_dir in classes]


def iter_hint_batches(packed: np.ndarray, grid: RasterGrid, positions_xy: np.ndarray,
                      progress: Callable[[int], None] | None = None) -> Iterator[list[str]]:  # fmt: skip
    """Hints for many positions, computed in batches that keep memory bounded."""
    polar = polar_grid()
    for start in range(0, len(positions_xy), QUERY_BATCH):
        batch = positions_xy[start : start + QUERY_BATCH]
        yield from hints_for_positions(packed, grid, batch, polar)
        if progress is not None:
            progress(len(batch))
