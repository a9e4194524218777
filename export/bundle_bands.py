"""One band of a `bundle build`: its raster block, its tiles through the map tower, its description cells.

A band's raster is a block of the extract's raster grid, drawn from the elements that reach it, so its pixels
are the whole raster's pixels there. Each tile is decided and encoded by the band that owns its row; each
description cell is described by the band that owns the row its centre lies in (maps.description_grid on the
band's block), and the bands' cells are merged into the one grid the whole map would have given.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from export.bundle_plan import Band, Plan, row_shift_m
from export.tower_input import histogram_batch
from maps.description_grid import build_description_grid
from maps.osm_reader import Element
from maps.queries import standable_mask
from maps.raster import rasterize
from maps.templates import DEFAULT_LISTING
from maps.tiles import TILE_SIZE_M, crop, tile_size_px
from toloc_edge.geo import LocalFrame, RasterGrid
from toloc_edge.grid_payload import pack_grid
from toloc_edge.hint_match import list_keys
from toloc_edge.place_search import distinct_descriptions

ENCODE_BATCH = 64
DRAW_PAD_M = 4.0


@dataclass
class TownMap:
    """A raster block in memory, shaped like maps.dataset.Dataset for the description grid and manifest."""

    raster: np.ndarray
    grid: RasterGrid
    frame: LocalFrame

    @cached_property
    def meta(self) -> dict[str, Any]:
        """The dataset meta keys the bundle needs."""
        return {"tile_size_m": TILE_SIZE_M, "px_per_m": self.grid.px_per_m, "listing": DEFAULT_LISTING.name}

    @property
    def tile_size_px(self) -> int:
        return tile_size_px(self.grid, TILE_SIZE_M)

    def crop_at(self, centre_xy: tuple[float, float]) -> np.ndarray:
        """The tile window at any centre, uint8 [3, S, S], zero-padded at the edge."""
        return crop(self.raster, self.grid, centre_xy, self.tile_size_px)

    def can_stand_in_centre(self, centre_xy: tuple[float, float]) -> bool:
        """Whether a query could stand in the tile's central square (maps.queries' rule: on the map, not inside
        a building); tiles where none can are left out, as `maps build` leaves them out."""
        half_px = self.tile_size_px // 4
        row = round((self.grid.y_max_m - centre_xy[1]) * self.grid.px_per_m)
        col = round((centre_xy[0] - self.grid.x_min_m) * self.grid.px_per_m)
        r0, r1 = max(row - half_px, 0), min(row + half_px, self.grid.rows)
        c0, c1 = max(col - half_px, 0), min(col + half_px, self.grid.cols)
        return bool(standable_mask(self.raster[:, r0:r1, c0:c1]).any())

    def keeps(self, centre_xy: tuple[float, float]) -> bool:
        """A tile is kept when a query could stand in its centre and its window holds a mapped pixel."""
        return self.can_stand_in_centre(centre_xy) and bool(self.crop_at(centre_xy).any())


def _padded(block: RasterGrid, whole: RasterGrid, pad_px: int) -> tuple[RasterGrid, int, int]:
    """The block grown by pad_px on every side that is not the whole grid's edge; (grid, top pad, left pad)."""
    row0 = round((whole.y_max_m - block.y_max_m) * whole.px_per_m)
    col0 = round((block.x_min_m - whole.x_min_m) * whole.px_per_m)
    top, left = min(pad_px, row0), min(pad_px, col0)
    bottom = min(pad_px, whole.rows - row0 - block.rows)
    right = min(pad_px, whole.cols - col0 - block.cols)
    grid = RasterGrid(
        block.x_min_m - left / whole.px_per_m,
        block.y_max_m + top / whole.px_per_m,
        whole.px_per_m,
        block.rows + top + bottom,
        block.cols + left + right,
    )
    return grid, top, left


def draw_band(
    band: Band, whole: RasterGrid, elements: list[Element], extents: np.ndarray, frame: LocalFrame
) -> TownMap:
    """The band's raster block, equal to that block of the whole raster: drawn from the elements that reach it
    on a canvas grown by the widest line, since PIL draws a line that leaves its canvas differently near the
    edge."""
    widest_m = max((e.width_m for e in elements), default=0.0)
    grid, top, left = _padded(band.grid, whole, int(np.ceil((widest_m / 2.0 + DRAW_PAD_M) * whole.px_per_m)))
    x1, y0 = grid.x_min_m + grid.cols / grid.px_per_m, grid.y_max_m - grid.rows / grid.px_per_m
    reach = (extents[:, 0] <= x1 + 1) & (extents[:, 2] >= grid.x_min_m - 1)
    reach &= (extents[:, 1] <= grid.y_max_m + 1) & (extents[:, 3] >= y0 - 1)
    raster = rasterize([e for e, r in zip(elements, reach, strict=True) if r], grid)
    block = np.ascontiguousarray(raster[:, top : top + band.grid.rows, left : left + band.grid.cols])
    return TownMap(block, band.grid, frame)


def kept_tiles(town: TownMap, plan: Plan, row0: int, row1: int) -> np.ndarray:
    """Ids of the candidate tiles of layout rows [row0, row1) that the band's raster keeps."""
    rows = plan.tile_rows()
    ids = np.flatnonzero(plan.candidates & (rows >= max(row0, 0)) & (rows < row1))
    return np.array([t for t in ids if town.keeps(tuple(plan.centres_xy[t]))], dtype=np.int64)


def covering_tiles(town: TownMap, plan: Plan, band: Band) -> np.ndarray:
    """Ids of the kept 25 m grid tiles whose windows reach the band's rows: the windows its description cells
    must lie in."""
    near = kept_tiles(town, plan, band.row0 - plan.reach_rows, band.row1 + plan.reach_rows)
    return near[plan.covering[near]]


def encode(town: TownMap, centres_xy: np.ndarray, session: Any, pool_px: int) -> tuple[np.ndarray, np.ndarray]:
    """(d_O [n, D], PE memory [n, M, C]) of the tiles at these centres, through the map tower graph."""
    d_os, memories = [], []
    for start in range(0, len(centres_xy), ENCODE_BATCH):
        tiles = [town.crop_at((float(x), float(y))) for x, y in centres_xy[start : start + ENCODE_BATCH]]
        d_o, memory = session.run(["d_O", "pe_memory"], {"tower_input": histogram_batch(tiles, pool_px)})
        d_os.append(d_o)
        memories.append(memory)
    return np.concatenate(d_os), np.concatenate(memories)


@dataclass
class GridMerger:
    """Collects each band's own description cells and merges them into the whole map's grid."""

    rows: int
    cols: int
    x_min_m: float
    y_max_m: float
    grid_m: float
    stride_m: float
    layout_rows: int
    flat: list[np.ndarray] = field(default_factory=list)
    keys: list[np.ndarray] = field(default_factory=list)
    lists: list[np.ndarray] = field(default_factory=list)

    @classmethod
    def over(cls, grid: RasterGrid, grid_m: float, plan: Plan) -> GridMerger:
        """An empty merger for the cells of the whole raster grid (as build_description_grid lays them), for the
        bands of the plan's layout."""
        cols = int(np.ceil(grid.cols / grid.px_per_m / grid_m))
        rows = int(np.ceil(grid.rows / grid.px_per_m / grid_m))
        layout_rows = len(plan.centres_xy) // plan.layout_cols
        return cls(rows, cols, grid.x_min_m, grid.y_max_m, grid_m, plan.stride_m, layout_rows)

    def add_band(self, town: TownMap, band: Band, window_centres_xy: np.ndarray) -> None:
        """Describe the band's block and keep its own cells (band_cells)."""
        self.add_cells(self.band_cells(town, band, window_centres_xy))

    def add_cells(self, cells: tuple[np.ndarray, np.ndarray, np.ndarray]) -> None:
        """Keep one band's own cells, as band_cells gives them; bands are added in order."""
        flat, keys, lists = cells
        self.flat.append(flat)
        self.keys.append(keys)
        self.lists.append(lists)

    def band_cells(
        self, town: TownMap, band: Band, window_centres_xy: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(flat cell index, list keys, the band's lists) of the cells of the band's block whose centre lies in the
        band's strip (the first band's reaches up to the map's edge, the last one's down to it); the merger is not
        changed, so a band may be described anywhere (export.bundle_dask)."""
        row_off = round((self.y_max_m - town.grid.y_max_m) / self.grid_m)
        col_off = round((town.grid.x_min_m - self.x_min_m) / self.grid_m)

        def owned(rows: int, cols: int) -> np.ndarray:
            """[rows, cols] the band's grid cells that are its own (only they are described)."""
            gi, gj = np.arange(rows) + row_off, np.arange(cols) + col_off
            centre_from_top_m = (gi + 0.5) * self.grid_m - row_shift_m(self.stride_m)
            own_row = gi < self.rows
            if band.row0 > 0:
                own_row &= centre_from_top_m >= band.row0 * self.stride_m
            if band.row1 < self.layout_rows:
                own_row &= centre_from_top_m < band.row1 * self.stride_m
            return own_row[:, None] & (gj < self.cols)[None, :]

        grid = build_description_grid(town, self.grid_m, window_centres_xy, keep=owned)
        i, j = np.nonzero(grid.cells >= 0)
        band_keys = list_keys(grid.lists)
        return (i + row_off) * self.cols + j + col_off, band_keys[grid.descriptions[grid.cells[i, j]]], grid.lists

    def payload(self) -> tuple[bytes, dict[str, Any]]:
        """The merged grid as the bundle stores it (grid_payload.pack_grid), ordered as one build would be."""
        width = max(lists.shape[1] for lists in self.lists)
        all_lists = np.concatenate([np.pad(lists, ((0, 0), (0, width - lists.shape[1]))) for lists in self.lists])
        all_keys = list_keys(all_lists)
        cell_keys = np.concatenate(self.keys)
        # Only lists the owned cells use, and the None list (key 0), as one build over the whole map keeps.
        used = np.isin(all_keys, cell_keys) | (all_keys == 0)
        unique_keys, first = np.unique(all_keys[used], return_index=True)
        flat = np.concatenate(self.flat)
        order = np.argsort(flat, kind="stable")
        list_ids = np.searchsorted(unique_keys, cell_keys[order])
        descriptions, cell_desc = distinct_descriptions(list_ids)
        cells = np.full(self.rows * self.cols, -1, dtype=np.int32)
        cells[flat[order]] = cell_desc
        grid = cells.reshape(self.rows, self.cols)
        lists = all_lists[used][first]
        lists = lists[:, : max(int((lists > 0).sum(axis=1).max(initial=0)), 1)]  # as one build trims them
        return pack_grid(lists, descriptions, grid, self.x_min_m, self.y_max_m, self.grid_m)
