"""The compiled ray walk equals the paper's visibility rule written as plain numpy gathers, on a real map crop."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from maps.dataset import load_dataset
from maps.taxonomy import AREA_CLASSES, BUILDING_VALUE, WAY_CLASSES
from maps.visibility import NUM_CLASSES, RADIAL_BINS, PackedRaster, PolarGrid, polar_grid, seen_classes


def _reference(packed: PackedRaster, positions_xy: np.ndarray, polar: PolarGrid) -> tuple[np.ndarray, np.ndarray]:
    """Every sample gathered at once; visible up to and including the first building bin of each sector."""
    grid = packed.grid
    rc = grid.xy_to_pixel(positions_xy)
    width = packed.codes.shape[1]
    flat = ((rc[:, 0] + packed.margin_px) * width + rc[:, 1] + packed.margin_px)[:, None, None] + (
        polar.pixel_offsets[..., 0] * width + polar.pixel_offsets[..., 1]
    )[None]
    codes = packed.codes.ravel()[flat]
    is_building = (codes & 7) == BUILDING_VALUE
    first_bin = np.where(is_building.any(axis=2), polar.sample_bin[np.argmax(is_building, axis=2)], RADIAL_BINS)
    visible = polar.sample_bin[None, None, :] <= first_bin[:, :, None]
    k_count = polar.samples_per_ray
    hit = np.zeros((len(positions_xy), 5, NUM_CLASSES, k_count), dtype=bool)
    offsets = (0, len(AREA_CLASSES), len(AREA_CLASSES) + len(WAY_CLASSES))
    for values, offset in zip((codes & 7, (codes >> 3) & 15, (codes >> 7) & 63), offsets, strict=True):
        q, v, k = np.nonzero(visible & (values > 0))
        hit[q, polar.sample_direction[v, k], values[q, v, k].astype(np.int64) - 1 + offset, k] = True
    return hit.any(axis=3), np.argmax(hit, axis=3)


def test_compiled_ray_walk_equals_the_numpy_reference(crop_dataset_dir: Path) -> None:
    ds = load_dataset(crop_dataset_dir)
    polar = polar_grid(ds.grid.px_per_m)
    packed = PackedRaster.from_raster(ds.raster, ds.grid, polar)
    rng = np.random.default_rng(3)
    x0, y1 = ds.grid.x_min_m, ds.grid.y_max_m
    width_m, height_m = ds.grid.cols / ds.grid.px_per_m, ds.grid.rows / ds.grid.px_per_m
    xy = np.stack([x0 + rng.uniform(0, width_m, 300), y1 - rng.uniform(0, height_m, 300)], axis=1)
    seen, nearest = seen_classes(packed, xy, polar)
    ref_seen, ref_nearest = _reference(packed, xy, polar)
    assert seen.any() and np.array_equal(seen, ref_seen)
    assert np.array_equal(np.where(seen, nearest, 0), np.where(ref_seen, ref_nearest, 0))
