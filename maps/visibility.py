"""What a query position sees: the paper's polar-grid ray casting with building occlusion (sec. 3.3).

The disc of radius H/2 = 25 m around the query is split into U = 25 radial bins (1 m) and V = 360 sectors
(1 degree). Each cell (u, v) is sampled along its sector's centre ray every raster pixel (4 samples a bin, at
r = 0.125, 0.375, ... m). In each sector, cells beyond the first cell holding a building are invisible; the
building cell itself is seen. A class is seen in a direction when any visible sample of a cell with that
direction (the cell's centre decides, Eq. direction) holds it. Batched over positions, for the dataset builder
and the oracle alike.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from maps.directions import DIRECTIONS, SIGMA_M, direction_index
from maps.taxonomy import ALL_CLASSES, AREA_CLASSES, BUILDING_VALUE, WAY_CLASSES
from toloc_edge.geo import RasterGrid

RADIUS_M = 25.0
RADIAL_BINS = 25
SECTORS = 360
SAMPLES_PER_BIN = 4
NUM_CLASSES = len(ALL_CLASSES)
_WAY_OFFSET = len(AREA_CLASSES)
_NODE_OFFSET = len(AREA_CLASSES) + len(WAY_CLASSES)


@dataclass(frozen=True)
class PolarGrid:
    """Sample offsets of the polar grid and the direction of each sample's cell."""

    offsets_xy: np.ndarray  # [V, K, 2] metres, K = U * SAMPLES_PER_BIN samples a ray
    sample_bin: np.ndarray  # [K] radial bin u of each sample
    sample_direction: np.ndarray  # [V, K] index into DIRECTIONS of each sample's cell

    @property
    def samples_per_ray(self) -> int:
        return int(self.sample_bin.shape[0])


def polar_grid(radius_m: float = RADIUS_M, bins: int = RADIAL_BINS, sectors: int = SECTORS,
               samples_per_bin: int = SAMPLES_PER_BIN, sigma_m: float = SIGMA_M) -> PolarGrid:  # fmt: skip
    """The paper's grid: cell centres r = (u + 0.5) dr, phi = (v + 0.5) da; samples spread along each cell."""
    dr = radius_m / bins
    k = np.arange(bins * samples_per_bin)
    sample_r = (k + 0.5) * dr / samples_per_bin
    sample_bin = k // samples_per_bin
    phi_deg = (np.arange(sectors) + 0.5) * 360.0 / sectors
    phi = np.radians(phi_deg)
    offsets = np.stack(
        [np.cos(phi)[:, None] * sample_r[None, :], np.sin(phi)[:, None] * sample_r[None, :]], axis=-1
    )
    cell_r = (sample_bin + 0.5) * dr
    sample_direction = direction_index(cell_r[None, :], phi_deg[:, None], sigma_m)
    return PolarGrid(offsets, sample_bin, sample_direction)


def pack_raster(raster: np.ndarray) -> np.ndarray:
    """One uint16 code a pixel (area | way << 3 | node << 7), so a sample is one gather, not three."""
    return (raster[0].astype(np.uint16) | (raster[1].astype(np.uint16) << 3) | (raster[2].astype(np.uint16) << 7))


def _sample_codes(packed: np.ndarray, grid: RasterGrid, positions_xy: np.ndarray, polar: PolarGrid) -> np.ndarray:
    """Packed codes at every polar sample of every position, [n, V, K]; outside the raster is empty."""
    pts = positions_xy[:, None, None, :] + polar.offsets_xy[None]
    col = np.floor((pts[..., 0] - grid.x_min_m) * grid.px_per_m).astype(np.int64)
    row = np.floor((grid.y_max_m - pts[..., 1]) * grid.px_per_m).astype(np.int64)
    inside = (row >= 0) & (row < grid.rows) & (col >= 0) & (col < grid.cols)
    codes = packed[np.clip(row, 0, grid.rows - 1), np.clip(col, 0, grid.cols - 1)]
    return np.where(inside, codes, 0).astype(np.uint16)


def _visible(codes: np.ndarray, polar: PolarGrid) -> np.ndarray:
    """Mask [n, V, K]: samples up to and including the first building cell of their sector."""
    is_building = (codes & 7) == BUILDING_VALUE
    has_building = is_building.any(axis=2)
    first_sample = np.argmax(is_building, axis=2)
    first_bin = np.where(has_building, polar.sample_bin[first_sample], RADIAL_BINS)
    return polar.sample_bin[None, None, :] <= first_bin[:, :, None]


def seen_classes(packed: np.ndarray, grid: RasterGrid, positions_xy: np.ndarray,
                 polar: PolarGrid) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Which classes each position sees in each direction, and the nearest sample index where it does.

    Returns (seen [n, 5, 49] bool, nearest_sample [n, 5, 49] int: radial sample index, meaningful where seen).
    """
    n = positions_xy.shape[0]
    k_count = polar.samples_per_ray
    codes = _sample_codes(packed, grid, np.asarray(positions_xy, dtype=np.float64), polar)
    visible = _visible(codes, polar)
    direction = np.broadcast_to(polar.sample_direction[None], codes.shape)
    k_index = np.broadcast_to(np.arange(k_count)[None, None, :], codes.shape)
    q_index = np.broadcast_to(np.arange(n)[:, None, None], codes.shape)
    hit = np.zeros((n, len(DIRECTIONS), NUM_CLASSES, k_count), dtype=bool)
    channel_values = ((codes & 7, 0), ((codes >> 3) & 15, _WAY_OFFSET), ((codes >> 7) & 63, _NODE_OFFSET))
    for values, offset in channel_values:
        keep = visible & (values > 0)
        cls = values[keep].astype(np.int64) - 1 + offset
        hit[q_index[keep], direction[keep], cls, k_index[keep]] = True
    seen = hit.any(axis=3)
    nearest = np.argmax(hit, axis=3)
    return seen, nearest


def ordered_classes(seen: np.ndarray, nearest: np.ndarray, cap: int) -> list[list[list[str]]]:
    """Per position and direction, the seen class names nearest first (ties in taxonomy order), capped."""
    out: list[list[list[str]]] = []
    for q in range(seen.shape[0]):
        per_direction = []
        for d in range(seen.shape[1]):
            idx = np.flatnonzero(seen[q, d])
            order = idx[np.lexsort((idx, nearest[q, d, idx]))]
            per_direction.append([ALL_CLASSES[i] for i in order[:cap]])
        out.append(per_direction)
    return out
