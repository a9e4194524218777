"""Rasterization: pixel areas of known polygons, holes, way widths and the overlap rule."""

from __future__ import annotations

import numpy as np
import pytest
import shapely

from maps.osm_reader import Element, Polygon
from maps.raster import rasterize
from maps.taxonomy import raster_value
from toloc_edge.geo import RasterGrid

GRID = RasterGrid(x_min_m=-50.0, y_max_m=50.0, px_per_m=4.0, rows=400, cols=400)


def _area(cls: str, exterior: list[tuple[float, float]], holes: tuple = (), osm_id: str = "a1") -> Element:
    channel, value = raster_value(cls)
    poly = Polygon(np.array(exterior, dtype=float), tuple(np.array(h, dtype=float) for h in holes))
    return Element(osm_id, cls, channel, value, polygons=(poly,))


def _way(cls: str, line: list[tuple[float, float]], width_m: float, osm_id: str = "w1") -> Element:
    channel, value = raster_value(cls)
    return Element(osm_id, cls, channel, value, line_xy=np.array(line, dtype=float), width_m=width_m)


SQUARE_10M = [(0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0)]


def test_axis_aligned_10m_square_covers_exactly_1600_pixels() -> None:
    raster = rasterize([_area("building", SQUARE_10M)], GRID)
    assert int((raster[0] == raster_value("building")[1]).sum()) == 1600
    rows, cols = np.nonzero(raster[0])
    assert (rows.min(), rows.max(), cols.min(), cols.max()) == (160, 199, 200, 239)


def test_rotated_square_area_is_within_two_percent() -> None:
    r, d = 10.0, 0.05  # shifted off the pixel-centre lattice, so no centre lies on an edge
    diamond = [(r + d, d), (d, r + d), (-r + d, d), (d, -r + d)]  # area 2 r^2 = 200 m^2 = 3200 px
    raster = rasterize([_area("grass", diamond)], GRID)
    assert abs(int((raster[0] > 0).sum()) - 3200) < 64


def test_hole_keeps_what_lies_beneath_it() -> None:
    park = _area("park", [(-20.0, -20.0), (20.0, -20.0), (20.0, 20.0), (-20.0, 20.0)], osm_id="a0")
    grass = _area(
        "grass",
        [(-10.0, -10.0), (10.0, -10.0), (10.0, 10.0), (-10.0, 10.0)],
        holes=([(-2.0, -2.0), (2.0, -2.0), (2.0, 2.0), (-2.0, 2.0)],),
        osm_id="a9",
    )
    raster = rasterize([park, grass], GRID)
    assert raster[0, 200, 200] == raster_value("park")[1]
    assert raster[0, 200, 170] == raster_value("grass")[1]
    assert int((raster[0] == raster_value("grass")[1]).sum()) == 80 * 80 - 16 * 16


@pytest.mark.parametrize(
    "exterior, holes",
    [
        # vertices and edges exactly on pixel centres and their rows: the cases the scanline leaves to shapely
        ([(0.125, 0.125), (10.125, 0.125), (10.125, 10.125), (0.125, 10.125)], ()),
        (
            [(-9.875, -3.0), (0.125, -13.0), (10.125, -3.0), (0.125, 7.0)],
            ([(-2.0, -3.0), (2.125, -3.0), (0.0, 0.125)],),
        ),
        # a concave, jagged ring off the lattice, with a hole touching nothing
        (
            [(-20.3, -7.1), (15.7, -19.9), (3.3, -2.2), (18.1, 16.4), (-4.4, 3.3), (-17.7, 21.2)],
            ([(1.1, -9.9), (4.4, -8.8), (2.0, -6.1)],),
        ),
    ],
)
def test_an_area_covers_exactly_the_pixels_whose_centre_shapely_puts_inside(exterior: list, holes: tuple) -> None:
    raster = rasterize([_area("grass", exterior, holes)], GRID)
    rows, cols = np.mgrid[0 : GRID.rows, 0 : GRID.cols]
    centres = GRID.pixel_centre_xy(np.stack([rows.ravel(), cols.ravel()], axis=-1))
    shape = shapely.Polygon(exterior, list(holes))
    inside = shapely.contains_xy(shape, centres[:, 0], centres[:, 1]).reshape(GRID.rows, GRID.cols)
    assert inside.any() and np.array_equal(raster[0] > 0, inside)


def test_road_is_drawn_wider_than_fence() -> None:
    road = _way("road", [(-20.0, 10.0), (20.0, 10.0)], width_m=6.0)
    fence = _way("fence", [(-20.0, -10.0), (20.0, -10.0)], width_m=0.5)
    raster = rasterize([road, fence], GRID)
    column = raster[1, :, 200]
    assert int((column == raster_value("road")[1]).sum()) == 24
    assert int((column == raster_value("fence")[1]).sum()) == 2


def test_building_wins_over_grass_and_fence_wins_over_road_whatever_the_input_order() -> None:
    building = _area("building", SQUARE_10M, osm_id="a2")
    grass = _area("grass", [(-5.0, -5.0), (15.0, -5.0), (15.0, 15.0), (-5.0, 15.0)], osm_id="a3")
    road = _way("road", [(-20.0, 30.0), (20.0, 30.0)], width_m=6.0, osm_id="w2")
    fence = _way("fence", [(0.0, 20.0), (0.0, 40.0)], width_m=0.5, osm_id="w3")
    for elements in ([building, grass, road, fence], [fence, road, grass, building]):
        raster = rasterize(elements, GRID)
        assert raster[0, 180, 220] == raster_value("building")[1]
        assert raster[0, 210, 190] == raster_value("grass")[1]
        assert raster[1, 80, 199] == raster_value("fence")[1]
        assert raster[1, 80, 190] == raster_value("road")[1]


def _node(cls: str, xy: tuple[float, float], osm_id: str = "n1") -> Element:
    channel, value = raster_value(cls)
    return Element(osm_id, cls, channel, value, point_xy=xy)


def _centroid_px(mask: np.ndarray) -> tuple[float, float]:
    """(col, row) centroid of the set pixels, integer = pixel centre."""
    rows, cols = np.nonzero(mask)
    return float(cols.mean()), float(rows.mean())


def _in_px(xy: tuple[float, float]) -> tuple[float, float]:
    """Local metres -> (col, row) in pixels, integer = pixel centre (RasterGrid.pixel_centre_xy inverted)."""
    return (xy[0] - GRID.x_min_m) * GRID.px_per_m - 0.5, (GRID.y_max_m - xy[1]) * GRID.px_per_m - 0.5


@pytest.mark.parametrize("xy", [(0.125, 0.125), (0.0, 0.0), (3.375, -7.0), (-12.25, 5.125)])
def test_a_node_disc_is_centred_on_its_node(xy: tuple[float, float]) -> None:
    raster = rasterize([_node("tree", xy)], GRID)  # on pixel centres, corners and edge midpoints
    assert _centroid_px(raster[2] > 0) == pytest.approx(_in_px(xy), abs=1e-6)
    assert 9 <= int((raster[2] > 0).sum()) <= 16  # a disc of 0.5 m radius: about 12.6 px


def test_node_discs_have_no_sub_pixel_bias() -> None:
    rng = np.random.default_rng(0)
    offsets = []
    for xy in rng.uniform(-40.0, 40.0, size=(400, 2)):
        raster = rasterize([_node("bench", (float(xy[0]), float(xy[1])))], GRID)
        offsets.append(np.subtract(_centroid_px(raster[2] > 0), _in_px((xy[0], xy[1]))))
    assert np.abs(np.mean(offsets, axis=0)).max() < 0.02  # was (-0.5, -0.5): half a pixel north-west


@pytest.mark.parametrize("width_m", [0.25, 0.5, 0.75, 2.0, 6.0])
@pytest.mark.parametrize(
    "line",
    [
        [(-20.0, 10.0), (20.0, 10.0)],  # along pixel edges
        [(-20.0, 10.125), (20.0, 10.125)],  # along pixel centres
        [(5.125, -30.0), (5.125, 30.0)],
        [(-20.0, -20.0), (20.0, 17.5)],  # diagonal, midpoint on a pixel corner
        [(-20.0, 0.0), (0.0, 12.5), (20.0, 0.0)],  # a bend, symmetric about x = 0
    ],
)
def test_a_way_is_centred_on_its_centreline_whatever_its_width(width_m: float, line: list) -> None:
    raster = rasterize([_way("road", line, width_m=width_m)], GRID)
    mask = raster[1] > 0
    centroid = _centroid_px(mask)
    if len(line) == 2:
        assert centroid == pytest.approx(_in_px(tuple(np.mean(line, axis=0))), abs=1e-6)
    else:
        assert centroid[0] == pytest.approx(_in_px((0.0, 0.0))[0], abs=1e-6)


def test_a_way_covers_exactly_the_pixels_within_half_its_width_of_its_centreline() -> None:
    line = [(-30.3, -10.7), (5.2, 22.9), (31.7, 3.1)]
    raster = rasterize([_way("road", line, width_m=6.0)], GRID)
    rows, cols = np.mgrid[0 : GRID.rows, 0 : GRID.cols]
    centres = GRID.pixel_centre_xy(np.stack([rows, cols], axis=-1))
    distance = shapely.distance(shapely.LineString(line), shapely.points(centres.reshape(-1, 2)))
    assert np.array_equal(raster[1].ravel() > 0, distance <= 3.0)


def test_an_even_width_way_on_pixel_edges_is_drawn_evenly_on_both_sides() -> None:
    raster = rasterize([_way("path", [(-20.0, 10.0), (20.0, 10.0)], width_m=2.0)], GRID)
    column = np.flatnonzero(raster[1, :, 200])
    assert column.tolist() == list(range(156, 164))  # rows 156..159 north of y = 10 m, 160..163 south
