"""Rasterizing typed elements into the city raster: uint8 [3, rows, cols] at px_per_m, channels area/way/node.

Overlap rule: inside one channel, the element drawn later wins. Draw order is `DRAW_ORDER` (then OSM id, for
determinism): broad areas first and buildings last; roads first and narrow ways and barriers over them, so a
footway crossing a road and a fence along it stay visible. Channels never overwrite each other.
"""

from __future__ import annotations

import math

import numpy as np
import shapely
from PIL import Image, ImageDraw

from maps.osm_reader import Element, OsmMap, Polygon
from maps.taxonomy import AREA, NODE_CLASSES, NODE_RADIUS_M
from toloc_edge.geo import RasterGrid

PX_PER_M = 4.0

DRAW_ORDER = (
    ("forest", "park", "grass", "water", "parking", "playground", "building"),
    ("road", "busway", "cycleway", "path", "tree row", "hedge", "kerb", "wall", "fence"),
    NODE_CLASSES,
)


def grid_for_bounds(bounds_xy: tuple[float, float, float, float], px_per_m: float = PX_PER_M) -> RasterGrid:
    """The raster grid covering bounds (x_min, y_min, x_max, y_max) metres, corners snapped to whole metres."""
    x_min, y_min, x_max, y_max = bounds_xy
    x0, y1 = math.floor(x_min), math.ceil(y_max)
    cols = math.ceil((x_max - x0) * px_per_m)
    rows = math.ceil((y1 - y_min) * px_per_m)
    return RasterGrid(float(x0), float(y1), px_per_m, rows, cols)


def _to_pil(grid: RasterGrid, xy: np.ndarray) -> list[tuple[float, float]]:
    """Local metres -> PIL drawing coordinates, in which integer values are pixel centres."""
    u = (xy[:, 0] - grid.x_min_m) * grid.px_per_m - 0.5
    v = (grid.y_max_m - xy[:, 1]) * grid.px_per_m - 0.5
    return list(zip(u.tolist(), v.tolist(), strict=True))


def _fill_polygon(canvas: np.ndarray, grid: RasterGrid, polygon: Polygon, value: int) -> None:
    """Set every pixel whose centre lies inside the polygon (holes excluded) to value; exact, unlike PIL's
    polygon fill, which also paints the rounded outline."""
    if len(polygon.exterior) < 3:
        return
    shape = shapely.Polygon(polygon.exterior, [h for h in polygon.holes if len(h) >= 3])
    if not shape.is_valid:
        shape = shapely.make_valid(shape)
    x0, y0, x1, y1 = shape.bounds
    (r0, c0), (r1, c1) = grid.xy_to_pixel(np.array([[x0, y1], [x1, y0]]))
    r0, c0 = max(int(r0), 0), max(int(c0), 0)
    r1, c1 = min(int(r1) + 1, grid.rows), min(int(c1) + 1, grid.cols)
    if r1 <= r0 or c1 <= c0:
        return
    rr, cc = np.mgrid[r0:r1, c0:c1]
    centres = grid.pixel_centre_xy(np.stack([rr, cc], axis=-1))
    shapely.prepare(shape)
    inside = shapely.contains_xy(shape, centres[..., 0], centres[..., 1])
    canvas[r0:r1, c0:c1][inside] = value


def _draw_element(canvas: Image.Image, grid: RasterGrid, element: Element) -> None:
    if element.line_xy is not None:
        width_px = max(1, round(element.width_m * grid.px_per_m))
        ImageDraw.Draw(canvas).line(_to_pil(grid, element.line_xy), fill=element.value, width=width_px, joint="curve")
    elif element.point_xy is not None:
        (u, v) = _to_pil(grid, np.array([element.point_xy]))[0]
        r = NODE_RADIUS_M * grid.px_per_m
        ImageDraw.Draw(canvas).ellipse([u - r + 0.5, v - r + 0.5, u + r - 0.5, v + r - 0.5], fill=element.value)


def rasterize(elements: list[Element], grid: RasterGrid) -> np.ndarray:
    """Draw every element into its channel, in the overlap rule's order; uint8 [3, rows, cols]."""
    raster = np.zeros((3, grid.rows, grid.cols), dtype=np.uint8)
    for channel in range(3):
        order = {cls: i for i, cls in enumerate(DRAW_ORDER[channel])}
        mine = sorted((e for e in elements if e.channel == channel), key=lambda e: (order[e.cls], e.osm_id))
        if channel == AREA:
            for element in mine:
                for polygon in element.polygons:
                    _fill_polygon(raster[channel], grid, polygon, element.value)
            continue
        canvas = Image.new("L", (grid.cols, grid.rows), 0)
        for element in mine:
            _draw_element(canvas, grid, element)
        raster[channel] = np.asarray(canvas, dtype=np.uint8)
    return raster


def rasterize_map(osm: OsmMap, px_per_m: float = PX_PER_M) -> tuple[np.ndarray, RasterGrid]:
    """The city raster of a whole extract and its grid."""
    grid = grid_for_bounds(osm.bounds_xy, px_per_m)
    return rasterize(osm.elements, grid), grid
