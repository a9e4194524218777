"""The plan of a `bundle build`, made from the elements' extents before any raster is drawn.

Tiles lie on the deployment grid (every 25 m, or a stride of GRID_STRIDES_M, whose lattice holds the 25 m one)
over the extract's raster grid; a tile is a candidate when some element's extent reaches its 50 m window. The
description grid covers the windows of the 25 m grid's tiles whatever the stride, so the place search answers
the same on every layout. The map is built in bands of tile
rows, each band's raster covering only its candidates' columns (plus margins), so neither time nor memory follows
the extract's empty bounding box.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from maps.osm_reader import Element, OsmMap
from maps.raster import PX_PER_M, grid_for_bounds
from maps.taxonomy import NODE_RADIUS_M
from maps.tiles import DEFAULT_GRID_STRIDE_M, TILE_SIZE_M, grid_centres, grid_first_centre_m, on_default_grid
from maps.visibility import RADIUS_M
from toloc_edge.errors import InputFileError
from toloc_edge.geo import RasterGrid

# Deployment grid strides a build may use: each puts a whole number of strides in half a window, so the windows
# tile the quarter-window blocks the cost model counts, and lies on the raster's quarter-metre pixels. Below 5 m the
# tile count (16x the default's at 6.25 m) outgrows what the learned path gains.
GRID_STRIDES_M = (25.0, 12.5, 6.25, 5.0)
# ...and this far beside its candidates' centres: half a window, then the visibility radius.
X_MARGIN_M = TILE_SIZE_M / 2.0 + RADIUS_M + 1.0
BAND_BUDGET_BYTES = 512 * 1024 * 1024
# Cost model, measured on the 2-core build machine (docs/results/bundle_build_*.json): bytes of memory per
# band raster pixel at the peak (raster, packed visibility raster, drawing canvas and their temporaries),
# seconds per band megapixel, per encoded tile and per described cell, and each tile's stored float32 arrays.
# The seconds assume the machine's two cores idle (the ray casting uses both): re-measured this round on an idle
# host, Helsinki 55 s and Monaco 95 s against the earlier constants' 122 and 241 s (taken on a loaded host).
PEAK_BYTES_PER_PX = 36.0  # Helsinki in one band: 1.23 GB peak RSS for 27 Mpx
SECONDS_PER_MPX = 0.026
SECONDS_PER_TILE = 0.0022
SECONDS_PER_CELL = 0.000065
FIXED_BYTES = 300 * 1024 * 1024
CELL_BYTES = 64  # a described cell's list keys, flat index and description index while bands are merged


@dataclass(frozen=True)
class Band:
    """Tile rows [row0, row1) of the layout and the block of the extract's raster grid drawn for them."""

    row0: int
    row1: int
    grid: RasterGrid


@dataclass(frozen=True)
class Plan:
    """The tile layout, its candidates, the bands and the estimated cost."""

    grid: RasterGrid
    stride_m: float
    centres_xy: np.ndarray  # every tile centre of the layout, row-major; tile ids index it
    layout_cols: int
    candidates: np.ndarray  # bool per tile: some element's extent reaches its window
    covering: np.ndarray  # bool per tile: on the 25 m grid, whose windows the description grid covers
    bands: tuple[Band, ...]
    cells: int
    peak_bytes: int
    seconds: float

    @property
    def box_km2(self) -> float:
        return self.grid.rows * self.grid.cols / self.grid.px_per_m**2 / 1e6

    def tile_rows(self) -> np.ndarray:
        """Layout row of every tile."""
        return np.arange(len(self.centres_xy)) // self.layout_cols

    @property
    def reach_rows(self) -> int:
        """Tile rows beside a band whose windows reach into it."""
        return reach_rows(self.stride_m)

    def describe(self) -> str:
        """One line for stderr."""
        return (
            f"estimate: {int(self.candidates.sum()):,} of {len(self.centres_xy):,} tiles hold mapped elements "
            f"({self.box_km2:.2f} km2 box, raster {self.grid.cols:,} x {self.grid.rows:,} px, {len(self.bands)} "
            f"bands), {self.cells:,} description cells, about {self.seconds:.0f} s on two idle cores and "
            f"{self.peak_bytes / 2**30:.1f} GiB"
        )


def element_extents(elements: list[Element]) -> np.ndarray:
    """[n, 4] (x_min, y_min, x_max, y_max) metres of each element as drawn (line widths and node discs included)."""
    boxes = np.full((len(elements), 4), np.nan)
    for i, e in enumerate(elements):
        if e.point_xy is not None:
            xy, pad = np.array([e.point_xy]), NODE_RADIUS_M
        elif e.line_xy is not None:
            xy, pad = e.line_xy, e.width_m / 2.0
        else:
            rings = [p.exterior for p in e.polygons if len(p.exterior)]
            xy, pad = (np.concatenate(rings) if rings else np.zeros((0, 2))), 0.0
        if len(xy):
            boxes[i, :2], boxes[i, 2:] = xy.min(axis=0) - pad, xy.max(axis=0) + pad
    return boxes


def windows_touched(xs: np.ndarray, ys: np.ndarray, boxes: np.ndarray) -> np.ndarray:
    """[len(ys), len(xs)] bool over a layout (xs ascending, ys descending): some box overlaps the window."""
    half = TILE_SIZE_M / 2.0
    boxes = boxes[np.isfinite(boxes).all(axis=1)]
    j0 = np.searchsorted(xs, boxes[:, 0] - half, side="left")
    j1 = np.searchsorted(xs, boxes[:, 2] + half, side="right")
    i0 = np.searchsorted(-ys, -(boxes[:, 3] + half), side="left")
    i1 = np.searchsorted(-ys, -(boxes[:, 1] - half), side="right")
    marks = np.zeros((len(ys) + 1, len(xs) + 1), dtype=np.int64)
    np.add.at(marks, (i0, j0), 1)
    np.add.at(marks, (i0, j1), -1)
    np.add.at(marks, (i1, j0), -1)
    np.add.at(marks, (i1, j1), 1)
    return marks.cumsum(axis=0).cumsum(axis=1)[: len(ys), : len(xs)] > 0


def row_shift_m(stride_m: float) -> float:
    """How far below `row * stride_m` from the top the strip of layout row `row` starts (0 at 25 m): each row
    owns the strip one stride tall around its centres."""
    return grid_first_centre_m(stride_m) - stride_m / 2.0


def reach_rows(stride_m: float) -> int:
    """Tile rows, stride_m apart, on each side of a row that a tile's window reaches into."""
    return math.ceil(TILE_SIZE_M / 2.0 / stride_m - 1e-9)


def covered_cells(touched: np.ndarray, grid_m: float) -> int:
    """Description cells inside the union of the touched windows of a 25 m layout (counted on half-stride
    blocks)."""
    rows, cols = touched.shape
    stride_m = DEFAULT_GRID_STRIDE_M
    span = round(2 * TILE_SIZE_M / stride_m)  # half-stride blocks across one window
    blocks = np.zeros((2 * rows + span - 2, 2 * cols + span - 2), dtype=bool)
    for di in range(span):
        for dj in range(span):
            blocks[di : di + 2 * rows : 2, dj : dj + 2 * cols : 2] |= touched
    block_m = stride_m / 2.0
    return int(blocks.sum() * (block_m / grid_m) ** 2)


def alignment_m(grid_m: float, stride_m: float = DEFAULT_GRID_STRIDE_M) -> tuple[float, int] | None:
    """(metres every band edge is a multiple of, tile rows a band height is a multiple of), or None when the
    description grid cannot be cut into bands that line up with it (its spacing is not a quarter metre)."""
    if grid_m <= 0:
        return 1.0 / PX_PER_M, 1
    if abs(grid_m * PX_PER_M - round(grid_m * PX_PER_M)) > 1e-9:
        return None
    for rows in range(1, 401):
        if abs(rows * stride_m / grid_m - round(rows * stride_m / grid_m)) < 1e-9:
            return grid_m, rows
    return None


def _band_grid(grid: RasterGrid, row0: int, row1: int, xs: np.ndarray, align_m: float, stride: float) -> RasterGrid:
    """The block of `grid` a band draws: its rows plus the Y margin, the given centres' columns plus X margin.

    The Y margin reaches past the band's strip (row_shift_m below its rows) across the windows of the tile rows
    whose windows reach the strip (reach_rows, the farthest centred that many rows less half a stride outside
    it) and the visibility radius of the strip's description cells."""
    reach_m = max((reach_rows(stride) - 0.5) * stride + TILE_SIZE_M / 2.0, RADIUS_M)
    y_margin_m = row_shift_m(stride) + reach_m + 1.0
    margin = math.ceil(y_margin_m / align_m) * align_m
    y_min = grid.y_max_m - grid.rows / grid.px_per_m
    x_max = grid.x_min_m + grid.cols / grid.px_per_m
    y1 = min(grid.y_max_m, grid.y_max_m - row0 * stride + margin)
    y0 = max(y_min, grid.y_max_m - row1 * stride - margin)
    x0 = grid.x_min_m + math.floor((xs.min() - X_MARGIN_M - grid.x_min_m) / align_m) * align_m
    x1 = grid.x_min_m + math.ceil((xs.max() + X_MARGIN_M - grid.x_min_m) / align_m) * align_m
    x0, x1 = max(x0, grid.x_min_m), min(x1, x_max)
    rows = round((y1 - y0) * grid.px_per_m)
    cols = round((x1 - x0) * grid.px_per_m)
    return RasterGrid(x0, y1, grid.px_per_m, rows, cols)


def plan_bands(
    grid: RasterGrid,
    centres: np.ndarray,
    touched: np.ndarray,
    grid_m: float,
    budget_bytes: int,
    stride_m: float = DEFAULT_GRID_STRIDE_M,
) -> tuple[Band, ...]:
    """Bands of tile rows, each as tall as the budget allows for its width; rows with no candidate near are
    never drawn. One band (the whole map) when the description grid cannot be cut."""
    n_rows, n_cols = touched.shape
    align = alignment_m(grid_m, stride_m)
    if align is None:
        return (Band(0, n_rows, grid),)
    align_m, multiple = align
    xs = centres.reshape(n_rows, n_cols, 2)[0, :, 0]
    row_px = stride_m * grid.px_per_m
    bands: list[Band] = []
    row0 = 0
    while row0 < n_rows:
        height = max(multiple, int(budget_bytes / PEAK_BYTES_PER_PX / grid.cols / row_px) // multiple * multiple)
        row1 = min(row0 + height, n_rows)
        reach = reach_rows(stride_m)
        cols = np.flatnonzero(touched[max(row0 - reach, 0) : min(row1 + reach, n_rows)].any(axis=0))
        if len(cols):
            bands.append(Band(row0, row1, _band_grid(grid, row0, row1, xs[cols], align_m, stride_m)))
        row0 = row1
    return tuple(bands)


def check_stride(stride_m: float) -> None:
    """ValueError naming the strides a build may use, unless stride_m is one of GRID_STRIDES_M."""
    if not any(abs(stride_m - allowed) < 1e-9 for allowed in GRID_STRIDES_M):
        raise ValueError(f"the grid stride must be one of {', '.join(f'{v:g}' for v in GRID_STRIDES_M)} m")


def plan_build(
    osm: OsmMap,
    rerank_grid_m: float,
    tile_bytes: int,
    budget_bytes: int = BAND_BUDGET_BYTES,
    stride_m: float = DEFAULT_GRID_STRIDE_M,
) -> Plan:
    """The tile layout every stride_m over the extract, its candidates, bands and estimated cost; `tile_bytes` is
    what one encoded tile keeps in memory until the bundle is written."""
    check_stride(stride_m)
    grid = grid_for_bounds(osm.bounds_xy, PX_PER_M)
    centres = grid_centres(grid, stride_m)
    xs, ys = np.unique(centres[:, 0]), np.unique(centres[:, 1])[::-1]
    touched = windows_touched(xs, ys, element_extents(osm.elements))
    bands = plan_bands(grid, centres, touched, rerank_grid_m, budget_bytes, stride_m)
    covering = on_default_grid(grid, centres)
    on_rows, on_cols = covering.reshape(touched.shape).any(axis=1), covering.reshape(touched.shape).any(axis=0)
    cells = covered_cells(touched[np.ix_(on_rows, on_cols)], rerank_grid_m) if rerank_grid_m > 0 else 0
    pixels = [b.grid.rows * b.grid.cols for b in bands]
    kept = int(touched.sum())
    seconds = sum(pixels) / 1e6 * SECONDS_PER_MPX + kept * SECONDS_PER_TILE + cells * SECONDS_PER_CELL
    peak = int(max(pixels, default=0) * PEAK_BYTES_PER_PX + kept * tile_bytes + cells * CELL_BYTES + FIXED_BYTES)
    return Plan(grid, stride_m, centres, len(xs), touched.ravel(), covering, bands, cells, peak, seconds)


def check_fits(plan: Plan, limit_bytes: int) -> None:
    """One-line InputFileError when the build would need more memory than it may use."""
    if plan.peak_bytes <= limit_bytes:
        return
    width_km = plan.grid.cols / plan.grid.px_per_m / 1000.0
    height_km = plan.grid.rows / plan.grid.px_per_m / 1000.0
    raise InputFileError(
        f"this extract's box is {width_km:.1f} x {height_km:.1f} km: building it needs about "
        f"{plan.peak_bytes / 2**30:.1f} GiB of memory, more than the {limit_bytes / 2**30:.1f} GiB available; "
        "cut it into smaller extracts (osmium extract --bbox ...) or run where more memory is free"
    )


def available_memory_bytes() -> int:
    """MemAvailable of /proc/meminfo (the kernel's estimate of what can be allocated without swapping)."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 1 << 62
