"""A city-wide grid of precomputed descriptions: what a bundle carries for the runtime's place search.

Cell (i, j) is centred at x = x_min_m + (j + 0.5) * grid_m, y = y_max_m - (i + 0.5) * grid_m (rows grow south,
like the raster) and holds the description the generator writes there, stored in list-table form (distinct
class lists, distinct five-list descriptions, one description index per cell) so that the grid stays small
whatever the listing. Cost follows what is mapped: cells inside a building (no query stands there) or outside
every tile window are not candidates, and cells with nothing mapped within the visibility radius see None
five times without casting a ray.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from maps.dataset import Dataset
from maps.oracle import describe_positions, slots_for, standable_positions
from maps.templates import DEFAULT_LISTING, Listing
from maps.tiles import TILE_SIZE_M
from maps.visibility import RADIUS_M
from toloc_edge.hint_match import list_keys
from toloc_edge.place_search import distinct_descriptions, grid_cell_centres_xy

DESCRIBE_CHUNK = 65536


@dataclass(frozen=True)
class DescriptionGrid:
    """Descriptions on a regular grid: lists [V, S] uint8, descriptions [D, 5] list indices, cells [rows, cols]
    description index (-1: not a candidate)."""

    lists: np.ndarray
    descriptions: np.ndarray
    cells: np.ndarray
    x_min_m: float
    y_max_m: float
    grid_m: float

    def cell_centres_xy(self) -> np.ndarray:
        """[rows, cols, 2] local metres of every cell centre."""
        rows, cols = self.cells.shape
        return grid_cell_centres_xy(rows, cols, self.x_min_m, self.y_max_m, self.grid_m).reshape(rows, cols, 2)


def _box_any(mask: np.ndarray, radius: int) -> np.ndarray:
    """[rows, cols] bool: some True within `radius` cells (Chebyshev), by 2-D prefix sums."""
    padded = np.pad(mask.astype(np.int64), radius)
    table = np.pad(padded.cumsum(0).cumsum(1), ((1, 0), (1, 0)))
    side = 2 * radius + 1
    rows, cols = mask.shape
    total = table[side : side + rows, side : side + cols] - table[:rows, side : side + cols]
    total = total - table[side : side + rows, :cols] + table[:rows, :cols]
    return total > 0


def _mapped_nearby(ds: Dataset, rows: int, cols: int, grid_m: float) -> np.ndarray:
    """[rows, cols] bool: cells with a mapped raster pixel within the visibility radius of their centre."""
    px = ds.grid.px_per_m * grid_m
    raster = ds.raster
    mapped = (raster[0] | raster[1] | raster[2]) != 0
    # each cell's raster rows (and columns) are contiguous: or-reduce them in runs, not pixel by pixel
    cell_rows = np.minimum((np.arange(mapped.shape[0]) / px).astype(np.int64), rows - 1)
    cell_cols = np.minimum((np.arange(mapped.shape[1]) / px).astype(np.int64), cols - 1)
    held_rows, row_starts = np.unique(cell_rows, return_index=True)
    held_cols, col_starts = np.unique(cell_cols, return_index=True)
    occupied = np.zeros((rows, cols), dtype=bool)
    if mapped.size:
        by_rows = np.logical_or.reduceat(mapped, row_starts, axis=0)
        occupied[np.ix_(held_rows, held_cols)] = np.logical_or.reduceat(by_rows, col_starts, axis=1)
    return _box_any(occupied, int(np.ceil(RADIUS_M / grid_m)) + 1)


def _inside_windows(shape: tuple[int, int], grid: DescriptionGrid, centres_xy: np.ndarray, half_m: float) -> np.ndarray:
    """[rows, cols] bool: cells whose centre lies in the square window of at least one tile (difference array)."""
    rows, cols = shape
    g = grid.grid_m
    j0 = np.clip(np.ceil((centres_xy[:, 0] - half_m - grid.x_min_m) / g - 0.5), 0, cols).astype(np.int64)
    j1 = np.clip(np.floor((centres_xy[:, 0] + half_m - grid.x_min_m) / g - 0.5) + 1, 0, cols).astype(np.int64)
    i0 = np.clip(np.ceil((grid.y_max_m - centres_xy[:, 1] - half_m) / g - 0.5), 0, rows).astype(np.int64)
    i1 = np.clip(np.floor((grid.y_max_m - centres_xy[:, 1] + half_m) / g - 0.5) + 1, 0, rows).astype(np.int64)
    ok = (j1 > j0) & (i1 > i0)
    diff = np.zeros((rows + 1, cols + 1), dtype=np.int64)
    np.add.at(diff, (i0[ok], j0[ok]), 1)
    np.add.at(diff, (i0[ok], j1[ok]), -1)
    np.add.at(diff, (i1[ok], j0[ok]), -1)
    np.add.at(diff, (i1[ok], j1[ok]), 1)
    return diff.cumsum(0).cumsum(1)[:rows, :cols] > 0


def build_description_grid(
    ds: Dataset,
    grid_m: float,
    tile_centres_xy: np.ndarray | None = None,
    listing: Listing | None = None,
    progress: Callable[[int, int], None] | None = None,
    keep: Callable[[int, int], np.ndarray] | None = None,
) -> DescriptionGrid:
    """Describe the candidate cells of a grid_m grid over the dataset's raster (see the module docstring).

    With tile_centres_xy only cells inside some tile's window are candidates (the runtime searches no
    farther); `listing` defaults to the full one: every visible class, nearest first, which the search's observer
    likelihood needs whatever listing a dataset's queries were written with. `keep(rows, cols)`: a [rows, cols]
    bool mask of the grid's cells that may be candidates (a band of a bundle build describes only its own strip,
    not the margins its rays read)."""
    listing = listing or DEFAULT_LISTING
    cols = int(np.ceil(ds.grid.cols / ds.grid.px_per_m / grid_m))
    rows = int(np.ceil(ds.grid.rows / ds.grid.px_per_m / grid_m))
    empty = DescriptionGrid(
        np.zeros((0, 0), np.uint8),
        np.zeros((0, 5), np.int64),
        np.zeros((rows, cols), np.int32),
        ds.grid.x_min_m,
        ds.grid.y_max_m,
        grid_m,
    )
    centres = empty.cell_centres_xy().reshape(-1, 2)
    candidate = standable_positions(ds, centres)
    if keep is not None:
        candidate &= keep(rows, cols).ravel()
    if tile_centres_xy is not None:
        candidate &= _inside_windows((rows, cols), empty, np.asarray(tile_centres_xy), TILE_SIZE_M / 2.0).ravel()
    to_describe = np.flatnonzero(candidate & _mapped_nearby(ds, rows, cols, grid_m).ravel())
    slots = slots_for(listing)
    none_codes = np.zeros((1, 5, slots), dtype=np.uint8)
    keys = np.zeros((len(centres), 5), dtype=np.uint64)  # the None list's key is 0
    found_lists = [none_codes[0]]
    for start in range(0, len(to_describe), DESCRIBE_CHUNK):
        chunk = to_describe[start : start + DESCRIBE_CHUNK]
        codes = describe_positions(ds, centres[chunk], listing)
        chunk_keys = list_keys(codes)
        keys[chunk] = chunk_keys
        _, first = np.unique(chunk_keys.ravel(), return_index=True)
        found_lists.append(codes.reshape(-1, slots)[first])
        if progress is not None:
            progress(start + len(chunk), len(to_describe))
    all_lists = np.concatenate(found_lists)
    unique_keys, first = np.unique(list_keys(all_lists), return_index=True)
    lists = all_lists[first]
    lists = lists[:, : max(int((lists > 0).sum(axis=1).max(initial=0)), 1)]  # no column that is always empty
    list_ids = np.searchsorted(unique_keys, keys[candidate])
    descriptions, cell_desc = distinct_descriptions(list_ids)
    cells = np.full(len(centres), -1, dtype=np.int32)
    cells[candidate] = cell_desc
    return DescriptionGrid(lists, descriptions, cells.reshape(rows, cols), ds.grid.x_min_m, ds.grid.y_max_m, grid_m)
