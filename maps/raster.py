"""Rasterizing typed elements into the city raster: uint8 [3, rows, cols] at px_per_m, channels area/way/node.

Pixel-exact coverage, one rule for every geometry: a pixel belongs to an element when its centre lies inside the
element's shape. An area's shape is its polygon (holes excluded); a way's is every point within half its width of
its centreline (round joins and ends, at least half a pixel); a node's is the disc of NODE_RADIUS_M around it.
So a drawn disc or way is centred on its node or centreline, with no half-pixel shift whatever its width.

Overlap rule: inside one channel, the element drawn later wins. Draw order is `DRAW_ORDER` (then OSM id, for
determinism): broad areas first and buildings last; roads first and narrow ways and barriers over them, so a
footway crossing a road and a fence along it stay visible. Channels never overwrite each other.
"""

from __future__ import annotations

import math

import numba
import numpy as np
import shapely

from maps.osm_reader import Element, OsmMap, Polygon
from maps.taxonomy import AREA, NODE_CLASSES, NODE_RADIUS_M
from toloc_edge.geo import RasterGrid

PX_PER_M = 4.0
# a pixel centre this close (pixels) to a polygon's edge crossing, or a vertex this close to its row, is decided by
# shapely (_fill_polygon); the scanline decides the rest, as shapely would
_NEAR_PX = 1e-6
_UNSURE = 2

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


def _to_pixels(grid: RasterGrid, xy: np.ndarray) -> np.ndarray:
    """Local metres -> continuous (col, row) pixel coordinates in which integer values are pixel centres."""
    u = (xy[:, 0] - grid.x_min_m) * grid.px_per_m - 0.5
    v = (grid.y_max_m - xy[:, 1]) * grid.px_per_m - 0.5
    return np.stack([u, v], axis=-1)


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
    # the centres of the box's columns and rows, broadcast against each other (no [rows, cols, 2] grid of them)
    cols = np.arange(c0, c1)
    rows = np.arange(r0, r1)
    xs = grid.pixel_centre_xy(np.stack([np.full_like(cols, r0), cols], axis=-1))[:, 0]
    ys = grid.pixel_centre_xy(np.stack([rows, np.full_like(rows, c0)], axis=-1))[:, 1]
    shapely.prepare(shape)
    if shape.geom_type != "Polygon":  # made valid: a collection, whose insides shapely decides
        inside = shapely.contains_xy(shape, xs[None, :], ys[:, None])
        canvas[r0:r1, c0:c1][inside] = value
        return
    rings = [shape.exterior.coords, *(h.coords for h in shape.interiors)]
    edges = np.concatenate([_ring_edges(grid, np.asarray(ring)) for ring in rings])
    state = _scanline(edges, r0, r1, c0, c1)
    # a centre next to a crossing or on a vertex's row is decided by shapely, in metres, as every centre once was
    unsure_r, unsure_c = np.nonzero(state == _UNSURE)
    state[unsure_r, unsure_c] = shapely.contains_xy(shape, xs[unsure_c], ys[unsure_r])
    canvas[r0:r1, c0:c1][state == 1] = value


def _ring_edges(grid: RasterGrid, ring_xy: np.ndarray) -> np.ndarray:
    """[n - 1, 4] the edges (u0, v0, u1, v1) of a closed ring in pixel coordinates (integer = pixel centre)."""
    uv = _to_pixels(grid, ring_xy[:, :2])
    return np.concatenate([uv[:-1], uv[1:]], axis=1)


@numba.njit(cache=True, nogil=True)
def _scanline(edges: np.ndarray, r0: int, r1: int, c0: int, c1: int) -> np.ndarray:
    """uint8 [r1 - r0, c1 - c0]: 1 where a pixel centre lies inside the rings' edges (even-odd: a valid polygon's
    interior), 0 outside, _UNSURE within _NEAR_PX of a crossing or on the row of a vertex (there the rounding
    of pixel coordinates could decide otherwise than the exact test)."""
    out = np.zeros((r1 - r0, c1 - c0), dtype=np.uint8)
    crossings = np.empty(edges.shape[0])
    for r in range(r0, r1):
        row = out[r - r0]
        count = 0
        on_vertex = False
        for e in range(edges.shape[0]):
            u0, v0, u1, v1 = edges[e, 0], edges[e, 1], edges[e, 2], edges[e, 3]
            if abs(v0 - r) < _NEAR_PX:
                on_vertex = True
                break
            if (v0 <= r < v1) or (v1 <= r < v0):
                crossings[count] = u0 + (r - v0) * (u1 - u0) / (v1 - v0)
                count += 1
        if on_vertex:
            row[:] = _UNSURE
            continue
        xs = np.sort(crossings[:count])
        for k in range(0, count - 1, 2):
            lo = max(math.ceil(xs[k]), c0)
            hi = min(math.floor(xs[k + 1]), c1 - 1)
            for c in range(lo, hi + 1):
                row[c - c0] = 1
        for k in range(count):
            c = round(xs[k])
            if c0 <= c < c1 and abs(c - xs[k]) < _NEAR_PX:
                row[c - c0] = _UNSURE
    return out


@numba.njit(cache=True, nogil=True)
def _draw_capsules(canvas: np.ndarray, segments: np.ndarray, half_px: np.ndarray, values: np.ndarray) -> None:
    """Set every pixel whose centre lies within half_px[i] of segment i ((u0, v0, u1, v1), pixel coordinates,
    integer = pixel centre; a point when both ends agree) to values[i], in order, so later segments win."""
    rows, cols = canvas.shape
    for i in range(segments.shape[0]):
        u0, v0, u1, v1 = segments[i, 0], segments[i, 1], segments[i, 2], segments[i, 3]
        h = half_px[i]
        du, dv = u1 - u0, v1 - v0
        length2 = du * du + dv * dv
        c0, c1 = max(math.ceil(min(u0, u1) - h), 0), min(math.floor(max(u0, u1) + h), cols - 1)
        r0, r1 = max(math.ceil(min(v0, v1) - h), 0), min(math.floor(max(v0, v1) + h), rows - 1)
        for r in range(r0, r1 + 1):
            for c in range(c0, c1 + 1):
                t = 0.0
                if length2 > 0.0:
                    t = min(max(((c - u0) * du + (r - v0) * dv) / length2, 0.0), 1.0)
                eu, ev = c - (u0 + t * du), r - (v0 + t * dv)
                if eu * eu + ev * ev <= h * h:
                    canvas[r, c] = values[i]


def _capsules(grid: RasterGrid, elements: list[Element]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(segments [n, 4] in pixel coordinates, half widths [n] in pixels, values [n]) of ways and nodes, in order."""
    segments, half_px, values = [], [], []
    for element in elements:
        if element.line_xy is not None:
            uv = _to_pixels(grid, element.line_xy)
            pieces = np.concatenate([uv[:-1], uv[1:]], axis=1)
            half = max(0.5, element.width_m * grid.px_per_m / 2.0)
        elif element.point_xy is not None:
            uv = _to_pixels(grid, np.array([element.point_xy]))
            pieces = np.concatenate([uv, uv], axis=1)
            half = NODE_RADIUS_M * grid.px_per_m
        else:
            continue
        segments.append(pieces)
        half_px.append(np.full(len(pieces), half))
        values.append(np.full(len(pieces), element.value, dtype=np.uint8))
    if not segments:
        return np.zeros((0, 4)), np.zeros(0), np.zeros(0, dtype=np.uint8)
    return np.concatenate(segments), np.concatenate(half_px), np.concatenate(values)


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
        _draw_capsules(raster[channel], *_capsules(grid, mine))
    return raster


def rasterize_map(osm: OsmMap, px_per_m: float = PX_PER_M) -> tuple[np.ndarray, RasterGrid]:
    """The city raster of a whole extract and its grid."""
    grid = grid_for_bounds(osm.bounds_xy, px_per_m)
    return rasterize(osm.elements, grid), grid
