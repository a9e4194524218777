"""Golden cases of the ray casting: occlusion by buildings, sigma's top region, direction sectors."""

from __future__ import annotations

import numpy as np

from maps.queries import hints_for_positions
from maps.taxonomy import AREA_CLASSES, NODE_CLASSES, WAY_CLASSES
from maps.templates import Listing
from maps.visibility import PackedRaster, polar_grid
from toloc_edge.geo import RasterGrid

GRID = RasterGrid(x_min_m=-40.0, y_max_m=40.0, px_per_m=4.0, rows=320, cols=320)
QUERY = np.array([[0.125, 0.125]])  # the centre of a pixel next to the origin


def _empty() -> np.ndarray:
    return np.zeros((3, GRID.rows, GRID.cols), dtype=np.uint8)


def _fill(raster: np.ndarray, channel: int, value: int, x0: float, y0: float, x1: float, y1: float) -> None:
    (r0, c0), (r1, c1) = GRID.xy_to_pixel(np.array([[x0, y1], [x1, y0]]))
    raster[channel, r0:r1, c0:c1] = value


def _node(raster: np.ndarray, name: str, x: float, y: float) -> None:
    _fill(raster, 2, NODE_CLASSES.index(name) + 1, x - 0.5, y - 0.5, x + 0.5, y + 0.5)


def _hints(raster: np.ndarray, position: np.ndarray = QUERY, listing: str = "all") -> list[str]:
    polar = polar_grid(GRID.px_per_m)
    packed = PackedRaster.from_raster(raster, GRID, polar)
    return hints_for_positions(packed, position, polar, Listing.parse(listing))[0]


def test_nothing_seen_says_none_five_times_in_tnswe_order() -> None:
    assert _hints(_empty()) == [
        "The pose is on top of None.",
        "The pose is north of None.",
        "The pose is south of None.",
        "The pose is west of None.",
        "The pose is east of None.",
    ]


def test_building_hides_what_lies_behind_it_and_not_what_lies_beside_it() -> None:
    raster = _empty()
    _fill(raster, 0, AREA_CLASSES.index("building") + 1, 8.0, -3.0, 12.0, 3.0)
    _node(raster, "tree", 18.0, 0.0)
    _node(raster, "bench", 15.0, 10.0)
    hints = _hints(raster)
    assert hints[4] == "The pose is east of building and bench."


def test_object_within_sigma_is_on_top_and_just_beyond_is_in_its_direction() -> None:
    raster = _empty()
    _node(raster, "street lamp", 0.125, 2.125)
    _node(raster, "bollard", 0.125, -4.5)
    hints = _hints(raster)
    assert hints[0] == "The pose is on top of street lamp."
    assert hints[2] == "The pose is south of bollard."


def test_objects_either_side_of_the_45_degree_line_go_to_east_and_north() -> None:
    raster = _empty()
    r = 15.0
    for name, phi in (("tree", 38.0), ("bench", 52.0)):
        _node(raster, name, 0.125 + r * np.cos(np.radians(phi)), 0.125 + r * np.sin(np.radians(phi)))
    hints = _hints(raster)
    assert hints[1] == "The pose is north of bench."
    assert hints[4] == "The pose is east of tree."


def test_classes_are_listed_nearest_first_all_of_them_or_the_nearest_n() -> None:
    raster = _empty()
    _fill(raster, 1, WAY_CLASSES.index("road") + 1, -1.0, 20.0, 1.0, 22.0)
    for name, y in (("tree", 6.0), ("bench", 9.0), ("bollard", 12.0), ("pole", 15.0)):
        _node(raster, name, 0.125, y)
    assert _hints(raster)[1] == "The pose is north of tree, bench, bollard, pole and road."
    assert _hints(raster, listing="nearest-3")[1] == "The pose is north of tree, bench and bollard."


def test_objects_beyond_the_radius_are_not_seen() -> None:
    raster = _empty()
    _node(raster, "tree", 0.125, 26.0)
    assert _hints(raster)[1] == "The pose is north of None."
