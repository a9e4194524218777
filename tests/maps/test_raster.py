"""Rasterization: pixel areas of known polygons, holes, way widths and the overlap rule."""

from __future__ import annotations

import numpy as np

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
