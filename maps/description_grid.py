"""A city-wide grid of precomputed descriptions, the data a bundle carries for the runtime's re-ranking.

Cell (i, j) holds the hint codes (toloc_edge.hint_match) the generator writes at the cell's centre:
x = x_min_m + (j + 0.5) * grid_m, y = y_max_m - (i + 0.5) * grid_m (rows grow south, like the raster).
Precomputing them once per map costs about 0.5 ms a cell here; looking them up at run time costs microseconds,
where describing positions on the device would cost a second a query.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from maps.dataset import Dataset
from maps.oracle import describe_positions
from maps.tiles import TILE_SIZE_M
from toloc_edge.rerank import grid_window_cells


@dataclass(frozen=True)
class DescriptionGrid:
    """Hint codes on a regular grid over the map: codes uint8 [rows, cols, 5, S]."""

    codes: np.ndarray
    x_min_m: float
    y_max_m: float
    grid_m: float

    def cell_centres_xy(self) -> np.ndarray:
        """[rows, cols, 2] local metres of every cell centre."""
        rows, cols = self.codes.shape[:2]
        xs = self.x_min_m + (np.arange(cols) + 0.5) * self.grid_m
        ys = self.y_max_m - (np.arange(rows) + 0.5) * self.grid_m
        gx, gy = np.meshgrid(xs, ys)
        return np.stack([gx, gy], axis=-1)


def build_description_grid(
    ds: Dataset,
    grid_m: float,
    tile_centres_xy: np.ndarray | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> DescriptionGrid:
    """Describe the centre of every grid_m cell over the dataset's raster extent.

    With tile_centres_xy, only cells inside some tile's window are described (re-ranking never looks
    elsewhere); the others stay empty (all zeros), which costs nothing once compressed.
    """
    width_m = ds.grid.cols / ds.grid.px_per_m
    height_m = ds.grid.rows / ds.grid.px_per_m
    cols = int(np.ceil(width_m / grid_m))
    rows = int(np.ceil(height_m / grid_m))
    shape = DescriptionGrid(np.zeros((rows, cols, 5, 0), dtype=np.uint8), ds.grid.x_min_m, ds.grid.y_max_m, grid_m)
    centres = shape.cell_centres_xy().reshape(-1, 2)
    wanted = np.ones(len(centres), dtype=bool)
    if tile_centres_xy is not None:
        wanted = _inside_some_window(shape, np.asarray(tile_centres_xy), TILE_SIZE_M / 2.0)
    described = describe_positions(ds, centres[wanted], progress)
    codes = np.zeros((len(centres), *described.shape[1:]), dtype=np.uint8)
    codes[wanted] = described
    return DescriptionGrid(codes.reshape(rows, cols, *codes.shape[1:]), ds.grid.x_min_m, ds.grid.y_max_m, grid_m)


def _inside_some_window(grid: DescriptionGrid, centres_xy: np.ndarray, half_m: float) -> np.ndarray:
    """[rows * cols] bool: cells whose centre lies in the square window of at least one tile."""
    rows, cols = grid.codes.shape[:2]
    covered = np.zeros(rows * cols, dtype=bool)
    for centre in centres_xy:
        covered[grid_window_cells(rows, cols, grid.x_min_m, grid.y_max_m, grid.grid_m, centre, half_m)] = True
    return covered
