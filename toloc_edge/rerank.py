"""Description-verified re-ranking: inside the learned top-K tiles, find the positions whose precomputed hints
agree best with the query's, using the bundle's description grid (no torch, no shapely, no ray casting here).

The best agreement (toloc_edge.hint_match.score) over every grid cell of every top-K tile wins; among cells tied
at the best score, those of the highest-ranked tile are kept and their centroid is the answer. At load every
cell's five class lists become ids into the grid's few thousand distinct lists (hint_match.ListTable); a query
scores those lists once, finds the K windows' cells in one vectorized step and gathers their scores.
"""

from __future__ import annotations

import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from toloc_edge.errors import BundleError
from toloc_edge.hint_match import ListTable, encode, score_ids

DESCRIPTION_BLOB = "description_grid.zlib"
MAX_GRID_BYTES = 512 * 1024 * 1024


@dataclass(frozen=True)
class Verified:
    """The re-ranked answer: position, its agreement score, the tile rank it came from, cells tied there."""

    position_xy: tuple[float, float]
    score: float
    tile_rank: int
    tied_cells: int


def grid_window_cells(
    rows: int, cols: int, x_min_m: float, y_max_m: float, grid_m: float, centre_xy: Sequence[float], half_m: float
) -> np.ndarray:
    """Flat indices of the cells of a north-up grid (cell (i, j) centred at x_min + (j + 0.5) g,
    y_max - (i + 0.5) g) whose centres lie in the square window of half side half_m around centre_xy."""
    centre = np.asarray(centre_xy, dtype=np.float64).reshape(1, 2)
    return grid_windows_cells(rows, cols, x_min_m, y_max_m, grid_m, centre, half_m)[0]


def grid_windows_cells(
    rows: int, cols: int, x_min_m: float, y_max_m: float, grid_m: float, centres_xy: np.ndarray, half_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """grid_window_cells for K centres at once: (flat cell indices, window index of each), window by window
    in the order of `centres_xy`, each window's cells row-major."""
    centres = np.asarray(centres_xy, dtype=np.float64).reshape(-1, 2)
    j0 = np.maximum(np.ceil((centres[:, 0] - half_m - x_min_m) / grid_m - 0.5), 0).astype(np.int64)
    j1 = np.minimum(np.floor((centres[:, 0] + half_m - x_min_m) / grid_m - 0.5) + 1, cols).astype(np.int64)
    i0 = np.maximum(np.ceil((y_max_m - centres[:, 1] - half_m) / grid_m - 0.5), 0).astype(np.int64)
    i1 = np.minimum(np.floor((y_max_m - centres[:, 1] + half_m) / grid_m - 0.5) + 1, rows).astype(np.int64)
    height, width = int((i1 - i0).max(initial=0)), int((j1 - j0).max(initial=0))
    ii = i0[:, None] + np.arange(max(height, 0))[None, :]
    jj = j0[:, None] + np.arange(max(width, 0))[None, :]
    inside = (ii < i1[:, None])[:, :, None] & (jj < j1[:, None])[:, None, :]
    flat = ii[:, :, None] * cols + jj[:, None, :]
    windows = np.broadcast_to(np.arange(len(centres))[:, None, None], flat.shape)
    return flat[inside], windows[inside]


@dataclass(frozen=True)
class DescriptionLookup:
    """The bundle's description grid: codes uint8 [rows, cols, 5, S] with cell (i, j) centred at
    x = x_min_m + (j + 0.5) grid_m, y = y_max_m - (i + 0.5) grid_m; class masks precomputed per cell."""

    codes: np.ndarray
    x_min_m: float
    y_max_m: float
    grid_m: float
    lists: ListTable = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "lists", ListTable.of(self.codes))

    @classmethod
    def from_blob(cls, blob: bytes, spec: Mapping[str, Any]) -> DescriptionLookup:
        """Decompress the grid, refusing a header that lies about its size (bounded before allocating)."""
        try:
            rows, cols, dirs, slots = (int(spec[k]) for k in ("rows", "cols", "directions", "slots"))
            x_min_m, y_max_m, grid_m = float(spec["x_min_m"]), float(spec["y_max_m"]), float(spec["grid_m"])
        except (KeyError, TypeError, ValueError) as exc:
            raise BundleError(f"description grid: bad manifest entry ({exc})") from exc
        expected = rows * cols * dirs * slots
        if min(rows, cols, dirs, slots) <= 0 or expected > MAX_GRID_BYTES or not grid_m > 0:
            raise BundleError(f"description grid: implausible shape {rows}x{cols}x{dirs}x{slots} or grid {grid_m}")
        inflater = zlib.decompressobj()
        try:
            raw = inflater.decompress(blob, expected + 1)
        except zlib.error as exc:
            raise BundleError(f"description grid: corrupt zlib stream ({exc})") from exc
        if len(raw) != expected or inflater.unconsumed_tail or not inflater.eof:
            raise BundleError(f"description grid: {len(raw)} bytes inflated, manifest says {expected}")
        codes = np.frombuffer(raw, dtype=np.uint8).reshape(rows, cols, dirs, slots)
        return cls(codes, x_min_m, y_max_m, grid_m)

    def window_cells(self, centre_xy: Sequence[float], half_m: float) -> np.ndarray:
        """Flat indices (row * cols + col) of the cells whose centres lie in the square window."""
        rows, cols = self.codes.shape[:2]
        return grid_window_cells(rows, cols, self.x_min_m, self.y_max_m, self.grid_m, centre_xy, half_m)

    def windows_cells(self, centres_xy: np.ndarray, half_m: float) -> tuple[np.ndarray, np.ndarray]:
        """(flat indices, window index) of the cells in each of the square windows around centres_xy [K, 2]."""
        rows, cols = self.codes.shape[:2]
        return grid_windows_cells(rows, cols, self.x_min_m, self.y_max_m, self.grid_m, centres_xy, half_m)

    def cell_xy(self, flat: np.ndarray) -> np.ndarray:
        """[n, 2] local metres of the centres of cells given by flat index."""
        i, j = np.divmod(flat, self.codes.shape[1])
        return np.stack([self.x_min_m + (j + 0.5) * self.grid_m, self.y_max_m - (i + 0.5) * self.grid_m], axis=-1)


def query_codes(classes: Sequence[Sequence[str]], class_names: Sequence[str], slots: int) -> np.ndarray:
    """Codes [5, S] of a parsed query (class names per direction, in T, N, S, W, E order)."""
    index = {name: i for i, name in enumerate(class_names)}
    return encode([[index[c] for c in per_dir if c in index] for per_dir in classes], slots)


def rerank(
    lookup: DescriptionLookup, query: np.ndarray, tile_centres_xy: np.ndarray, tile_half_m: float
) -> Verified | None:
    """Best-agreeing grid position inside the ranked tiles (best first), or None when they hold no cell.

    All windows are scored in one pass; the best score's lowest tile rank wins, and its tied cells' centroid.
    """
    flat, ranks = lookup.windows_cells(tile_centres_xy, tile_half_m)
    if len(flat) == 0:
        return None
    s = score_ids(query, lookup.lists, lookup.lists.take(flat))
    best = float(s.max())
    tied = s >= best - 1e-6
    rank = int(ranks[tied].min())
    chosen = flat[tied & (ranks == rank)]
    centroid = lookup.cell_xy(chosen).mean(axis=0)
    return Verified((float(centroid[0]), float(centroid[1])), best, rank, len(chosen))
