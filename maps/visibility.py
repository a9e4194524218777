"""What a query position sees: the paper's polar-grid ray casting with building occlusion (sec. 3.3).

The disc of radius H/2 = 25 m around the query is split into U = 25 radial bins (1 m) and V = 360 sectors
(1 degree). Each cell (u, v) is sampled along its sector's centre ray every raster pixel (4 samples a bin, at
r = 0.125, 0.375, ... m). In each sector, cells beyond the first cell holding a building are invisible; the
building cell itself is seen. A class is seen in a direction when any visible sample of a cell with that
direction (the cell's centre decides, Eq. direction) holds it. Rays start at the centre of the query's
pixel, so positions are resolved to 0.25 m. Batched over positions, for the dataset builder
and the oracle alike.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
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
    """Sample offsets of the polar grid, in raster pixels from the query's pixel, and each sample's direction."""

    pixel_offsets: np.ndarray  # [V, K, 2] int (d_row, d_col); K = U * SAMPLES_PER_BIN samples a ray
    sample_bin: np.ndarray  # [K] radial bin u of each sample
    sample_direction: np.ndarray  # [V, K] index into DIRECTIONS of each sample's cell

    @property
    def samples_per_ray(self) -> int:
        return int(self.sample_bin.shape[0])

    @property
    def reach_px(self) -> int:
        return int(np.abs(self.pixel_offsets).max())


def polar_grid(
    px_per_m: float = 4.0,
    radius_m: float = RADIUS_M,
    bins: int = RADIAL_BINS,
    sectors: int = SECTORS,
    samples_per_bin: int = SAMPLES_PER_BIN,
    sigma_m: float = SIGMA_M,
) -> PolarGrid:
    """The paper's grid: cell centres r = (u + 0.5) dr, phi = (v + 0.5) da; samples spread along each cell.

    Rays start at the centre of the pixel that holds the query, so every sample falls on a fixed pixel offset.
    """
    dr = radius_m / bins
    k = np.arange(bins * samples_per_bin)
    sample_r = (k + 0.5) * dr / samples_per_bin
    sample_bin = k // samples_per_bin
    phi_deg = (np.arange(sectors) + 0.5) * 360.0 / sectors
    phi = np.radians(phi_deg)
    dx = np.cos(phi)[:, None] * sample_r[None, :] * px_per_m
    dy = np.sin(phi)[:, None] * sample_r[None, :] * px_per_m
    offsets = np.stack([np.floor(0.5 - dy), np.floor(0.5 + dx)], axis=-1).astype(np.int64)
    cell_r = (sample_bin + 0.5) * dr
    sample_direction = direction_index(cell_r[None, :], phi_deg[:, None], sigma_m)
    return PolarGrid(offsets, sample_bin, sample_direction)


def pack_raster(raster: np.ndarray) -> np.ndarray:
    """One uint16 code a pixel (area | way << 3 | node << 7), so a sample is one gather, not three."""
    return raster[0].astype(np.uint16) | (raster[1].astype(np.uint16) << 3) | (raster[2].astype(np.uint16) << 7)


@dataclass(frozen=True)
class PackedRaster:
    """The packed city raster with an empty margin wide enough that no ray leaves the array."""

    codes: np.ndarray  # [rows + 2 m, cols + 2 m] uint16
    margin_px: int
    grid: RasterGrid

    @classmethod
    def from_raster(cls, raster: np.ndarray, grid: RasterGrid, polar: PolarGrid, extra_px: int = 200) -> PackedRaster:
        """Pad by the polar grid's reach plus extra_px, so positions up to extra_px outside the map still work."""
        margin = polar.reach_px + extra_px + 1
        return cls(np.pad(pack_raster(raster), margin), margin, grid)


def _pixel_bases(packed: PackedRaster, positions_xy: np.ndarray, polar: PolarGrid) -> np.ndarray:
    """Flat index into the padded codes of each position's pixel, [n]; positions beyond the margin are clamped."""
    grid = packed.grid
    rc = grid.xy_to_pixel(positions_xy)
    limit = packed.margin_px - polar.reach_px - 1
    rows = np.clip(rc[:, 0], -limit, grid.rows - 1 + limit) + packed.margin_px
    cols = np.clip(rc[:, 1], -limit, grid.cols - 1 + limit) + packed.margin_px
    return (rows * packed.codes.shape[1] + cols).astype(np.int64)


@numba.njit(parallel=True, cache=True, nogil=True)
def _nearest_kernel(
    codes: np.ndarray,
    bases: np.ndarray,
    flat_offsets: np.ndarray,
    sample_direction: np.ndarray,
    next_bin_start: np.ndarray,
    building: int,
    way_offset: int,
    node_offset: int,
    num_directions: int,
    num_classes: int,
    never: int,
) -> np.ndarray:
    """[n, directions, classes] nearest visible sample index of each class per direction (`never` where unseen).

    Each ray is walked outwards; once it meets a building, the rest of that radial bin is still seen and the
    ray stops after it (`next_bin_start[k]`: the first sample of the bin after sample k's). Samples are visited
    in increasing k, so the first hit of a class is its nearest, and a sample with the same code and direction as
    the last non-empty one is skipped."""
    n = bases.shape[0]
    sectors, k_count = flat_offsets.shape
    out = np.full((n, num_directions, num_classes), never, dtype=np.int64)
    for q in numba.prange(n):
        nearest = out[q]
        base = bases[q]
        for v in range(sectors):
            offsets = flat_offsets[v]
            directions = sample_direction[v]
            k_stop = k_count
            k = 0
            last_code = 0
            last_d = -1
            while k < k_stop:
                code = codes[base + offsets[k]]
                # a sample that repeats the last non-empty one in the same direction adds nothing: its classes
                # are already seen nearer (runs of one road or area along a ray: a quarter of the walk's time)
                if code != 0 and (code != last_code or directions[k] != last_d):
                    d = directions[k]
                    last_code = code
                    last_d = d
                    area = code & 7
                    if area > 0:
                        if area == building and k_stop == k_count:
                            k_stop = next_bin_start[k]
                        if nearest[d, area - 1] > k:
                            nearest[d, area - 1] = k
                    way = (code >> 3) & 15
                    if way > 0 and nearest[d, way_offset + way - 1] > k:
                        nearest[d, way_offset + way - 1] = k
                    node = (code >> 7) & 63
                    if node > 0 and nearest[d, node_offset + node - 1] > k:
                        nearest[d, node_offset + node - 1] = k
                k += 1
    return out


def seen_classes(packed: PackedRaster, positions_xy: np.ndarray, polar: PolarGrid) -> tuple[np.ndarray, np.ndarray]:
    """Which classes each position sees in each direction, and the nearest sample index where it does.

    Returns (seen [n, 5, 49] bool, nearest_sample [n, 5, 49] int: radial sample index, meaningful where seen).
    A compiled ray walk (numba, both cores): about 20x the vectorized numpy gathers it replaced, which a test
    keeps as the reference (and 1.2-1.5x the first compiled walk, which tested every sample against the stop);
    skipping repeated codes and 32-bit offsets took a one-process Helsinki build to 0.77x its CPU seconds
    (docs/results/build_pair_ray_skip_repeats.json).
    """
    never = polar.samples_per_ray
    width = packed.codes.shape[1]
    flat_offsets = (polar.pixel_offsets[..., 0] * width + polar.pixel_offsets[..., 1]).astype(np.int32)
    nearest = _nearest_kernel(
        packed.codes.ravel(),
        _pixel_bases(packed, np.asarray(positions_xy, dtype=np.float64).reshape(-1, 2), polar),
        flat_offsets,
        polar.sample_direction.astype(np.int8),
        np.searchsorted(polar.sample_bin, polar.sample_bin, side="right").astype(np.int64),
        BUILDING_VALUE,
        _WAY_OFFSET,
        _NODE_OFFSET,
        len(DIRECTIONS),
        NUM_CLASSES,
        never,
    )
    seen = nearest < never
    return seen, np.where(seen, nearest, 0)


def ordered_codes(seen: np.ndarray, nearest: np.ndarray, slots: int) -> np.ndarray:
    """uint8 [n, 5, slots] codes (class index + 1, 0 empty) of the seen classes, nearest first (ties in
    taxonomy order), the first `slots` of them: the one ordering rule of the listing."""
    # one key per seen class, distinct within a direction (nearest * classes + class), sorted as values: the class
    # is the key's remainder (half the time of an argsort and its gathers)
    unseen = np.iinfo(np.int32).max
    keys = np.where(seen, nearest * NUM_CLASSES + np.arange(seen.shape[-1], dtype=np.int32), unseen).astype(np.int32)
    keys.sort(axis=-1)
    keys = keys[..., :slots]
    return np.where(keys < unseen, keys % NUM_CLASSES + 1, 0).astype(np.uint8)


def ordered_classes(seen: np.ndarray, nearest: np.ndarray, cap: int | None = None) -> list[list[list[str]]]:
    """Per position and direction, the seen class names nearest first (ties in taxonomy order), at most `cap`
    of them (None: all)."""
    codes = ordered_codes(seen, nearest, NUM_CLASSES if cap is None else cap)
    return [[[ALL_CLASSES[c - 1] for c in row if c] for row in per_position] for per_position in codes.tolist()]
