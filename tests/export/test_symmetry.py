"""The eight symmetries: the generator on a transformed real map crop says exactly the transformed hints."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from export.symmetry import IDENTITY, SYMMETRIES, Symmetry
from maps.osm_reader import read_osm
from maps.queries import hints_for_positions, semantic_mask
from maps.raster import PX_PER_M, rasterize_map
from maps.templates import Listing
from maps.visibility import PackedRaster, polar_grid
from toloc_edge.geo import RasterGrid

CROP = Path(__file__).resolve().parents[1] / "data" / "helsinki_crop.osm.pbf"
WINDOW_M = 120.0  # positions stay 35 m from the window's edge, so their 25 m view lies inside it


@pytest.fixture(scope="module")
def city_raster() -> tuple[np.ndarray, RasterGrid]:
    return rasterize_map(read_osm(CROP), PX_PER_M)


def _windows(raster: np.ndarray, grid: RasterGrid, count: int) -> list[np.ndarray]:
    """Square windows (even side, so rotation maps pixels onto pixels) with many classes in them."""
    side = round(WINDOW_M * grid.px_per_m)
    rng = np.random.default_rng(0)
    out = []
    while len(out) < count:
        r, c = rng.integers(0, grid.rows - side), rng.integers(0, grid.cols - side)
        window = raster[:, r : r + side, c : c + side]
        if len(np.unique(window[2])) >= 4 and len(np.unique(window[1])) >= 3:
            out.append(window)
    return out


def _hints(window: np.ndarray, positions_xy: np.ndarray, listing: Listing) -> list[list[str]]:
    side = window.shape[1]
    half_m = side / PX_PER_M / 2.0
    grid = RasterGrid(-half_m, half_m, PX_PER_M, side, side)
    polar = polar_grid(PX_PER_M)
    return hints_for_positions(PackedRaster.from_raster(window, grid, polar), positions_xy, polar, listing)


def _positions(window: np.ndarray, n: int, seed: int) -> np.ndarray:
    """Pixel centres (window frame, metres about its centre) on element pixels of the central part."""
    side = window.shape[1]
    margin = round(35.0 * PX_PER_M)
    mask = np.zeros(side * side, dtype=bool).reshape(side, side)
    mask[margin:-margin, margin:-margin] = semantic_mask(window)[margin:-margin, margin:-margin]
    rows, cols = np.nonzero(mask)
    pick = np.random.default_rng(seed).choice(len(rows), n, replace=False)
    x = (cols[pick] + 0.5) / PX_PER_M - side / PX_PER_M / 2.0
    y = side / PX_PER_M / 2.0 - (rows[pick] + 0.5) / PX_PER_M
    return np.stack([x, y], axis=1)


@pytest.mark.parametrize("listing", ["all", "nearest-3"])
def test_generator_on_a_transformed_map_says_the_transformed_hints(city_raster: tuple, listing: str) -> None:
    raster, grid = city_raster
    protocol = Listing.parse(listing)
    for w, window in enumerate(_windows(raster, grid, 3)):
        positions = _positions(window, 40, seed=w)
        original = _hints(window, positions, protocol)
        assert len({tuple(h) for h in original}) > 20  # the crop says many different things
        for symmetry in SYMMETRIES:
            moved = _hints(symmetry.raster(window), symmetry.offsets(positions), protocol)
            assert moved == [symmetry.hints(five) for five in original], symmetry


def test_a_quarter_turn_sends_east_to_north_and_the_mirror_swaps_east_and_west() -> None:
    turn, mirror = Symmetry(1, False), Symmetry(0, True)
    assert [turn.direction(d) for d in ("north", "west", "south", "east", "top")] == [
        "west",
        "south",
        "east",
        "north",
        "top",
    ]
    assert [mirror.direction(d) for d in ("north", "west", "south", "east")] == ["north", "east", "south", "west"]
    window = np.arange(4).reshape(1, 2, 2)  # [[NW, NE], [SW, SE]]
    assert turn.raster(window)[0].tolist() == [[1, 3], [0, 2]]  # the north-east corner is now north-west
    assert mirror.raster(window)[0].tolist() == [[1, 0], [3, 2]]
    assert turn.offsets(np.array([3.0, 1.0])).tolist() == [-1.0, 3.0]
    hints = ["The pose is on top of grass.", "The pose is north of road.", "The pose is south of None.",
             "The pose is west of tree.", "The pose is east of bench and wall."]  # fmt: skip
    assert turn.hints(hints) == [
        "The pose is on top of grass.",
        "The pose is north of bench and wall.",
        "The pose is south of tree.",
        "The pose is west of road.",
        "The pose is east of None.",
    ]


def test_the_eight_symmetries_are_distinct_and_closed_under_composition() -> None:
    probe = np.random.default_rng(0).integers(0, 255, (1, 6, 6))
    images = {s.raster(probe).tobytes() for s in SYMMETRIES}
    assert len(images) == 8
    for a in SYMMETRIES:
        for b in SYMMETRIES:
            assert b.raster(a.raster(probe)).tobytes() in images
    assert IDENTITY.raster(probe).tolist() == probe.tolist()
