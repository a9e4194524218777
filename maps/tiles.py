"""Tile layouts and crops: 50 m windows of the city raster, centred on pixel corners.

`trajectory` layout: centres every stride_m of arc length along road and path centrelines, like the paper's
vehicle trajectories. `grid` layout: centres every stride_m over the whole map, for deployment.
"""

from __future__ import annotations

import numpy as np

from toloc_edge.geo import RasterGrid

TILE_SIZE_M = 50.0
DEFAULT_TRAJECTORY_STRIDE_M = 3.0
DEFAULT_GRID_STRIDE_M = 25.0


def tile_size_px(grid: RasterGrid, tile_size_m: float = TILE_SIZE_M) -> int:
    """Side of a tile in pixels (200 at 0.25 m/px)."""
    return round(tile_size_m * grid.px_per_m)


def resample_line(line_xy: np.ndarray, stride_m: float) -> np.ndarray:
    """Points every stride_m of arc length along a polyline, starting at its first vertex; [m, 2]."""
    seg = np.diff(line_xy, axis=0)
    seg_len = np.hypot(seg[:, 0], seg[:, 1])
    cum = np.concatenate([[0.0], np.cumsum(seg_len)])
    if cum[-1] <= 0.0:
        return line_xy[:1].copy()
    s = np.arange(0.0, cum[-1] + 1e-9, stride_m)
    x = np.interp(s, cum, line_xy[:, 0])
    y = np.interp(s, cum, line_xy[:, 1])
    return np.stack([x, y], axis=1)


def snap_to_corner(grid: RasterGrid, xy: np.ndarray) -> np.ndarray:
    """Move centres to the nearest pixel corner, so a tile is an exact, symmetric pixel window."""
    col = np.round((xy[:, 0] - grid.x_min_m) * grid.px_per_m)
    row = np.round((grid.y_max_m - xy[:, 1]) * grid.px_per_m)
    return np.stack([grid.x_min_m + col / grid.px_per_m, grid.y_max_m - row / grid.px_per_m], axis=1)


def _inside(grid: RasterGrid, xy: np.ndarray) -> np.ndarray:
    x_max = grid.x_min_m + grid.cols / grid.px_per_m
    y_min = grid.y_max_m - grid.rows / grid.px_per_m
    return (xy[:, 0] >= grid.x_min_m) & (xy[:, 0] <= x_max) & (xy[:, 1] >= y_min) & (xy[:, 1] <= grid.y_max_m)


def trajectory_centres(lines: list[np.ndarray], grid: RasterGrid, stride_m: float) -> tuple[np.ndarray, float]:
    """Tile centres along the lines (inside the raster, snapped, first occurrence kept) and km of line used."""
    points = [resample_line(line, stride_m) for line in lines if len(line) >= 2]
    length_m = float(sum(np.hypot(*np.diff(line, axis=0).T).sum() for line in lines if len(line) >= 2))
    if not points:
        return np.zeros((0, 2)), 0.0
    xy = snap_to_corner(grid, np.concatenate(points))
    xy = xy[_inside(grid, xy)]
    _, first = np.unique(np.round(xy * grid.px_per_m).astype(np.int64), axis=0, return_index=True)
    return xy[np.sort(first)], length_m / 1000.0


def grid_first_centre_m(stride_m: float) -> float:
    """Metres from the raster's west (and north) edge to the first column (row) of a grid layout's centres."""
    return (DEFAULT_GRID_STRIDE_M / 2.0) % stride_m or stride_m


def grid_centres(grid: RasterGrid, stride_m: float) -> np.ndarray:
    """Tile centres every stride_m over the raster, on a lattice through the point half a default stride in
    from its north-west corner: a stride that divides the default one nests the default layout's centres."""
    width_m = grid.cols / grid.px_per_m
    height_m = grid.rows / grid.px_per_m
    first_m = grid_first_centre_m(stride_m)
    xs = grid.x_min_m + np.arange(first_m, width_m, stride_m)
    ys = grid.y_max_m - np.arange(first_m, height_m, stride_m)
    gx, gy = np.meshgrid(xs, ys)
    return snap_to_corner(grid, np.stack([gx.ravel(), gy.ravel()], axis=1))


def on_default_grid(grid: RasterGrid, centres_xy: np.ndarray) -> np.ndarray:
    """[n] bool: which centres lie on the default (25 m) grid layout.

    A grid bundle's description grid covers only these tiles' windows, so a denser layout adds tiles to the
    learned path without changing the cells the place search can answer with."""
    steps = (np.asarray(centres_xy) - [grid.x_min_m, grid.y_max_m]) * [1.0, -1.0] / DEFAULT_GRID_STRIDE_M - 0.5
    return (np.abs(steps - np.round(steps)) < 1e-6).all(axis=1)


def crop(raster: np.ndarray, grid: RasterGrid, centre_xy: tuple[float, float], size_px: int) -> np.ndarray:
    """The size_px window of the raster centred on centre_xy; zero-padded where it leaves the map."""
    row0, col0 = grid.window(centre_xy, size_px)
    out = np.zeros((raster.shape[0], size_px, size_px), dtype=raster.dtype)
    r0, c0 = max(row0, 0), max(col0, 0)
    r1, c1 = min(row0 + size_px, grid.rows), min(col0 + size_px, grid.cols)
    if r1 > r0 and c1 > c0:
        out[:, r0 - row0 : r1 - row0, c0 - col0 : c1 - col0] = raster[:, r0:r1, c0:c1]
    return out
