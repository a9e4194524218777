"""Areas cut by the extract boundary, closed along it: the part of each area that lies inside the extract.

An extract cut by a bounding box keeps a way's node references but drops the nodes outside the box, so a
building or park on the edge is a ring with gaps, which osmium's area assembler rejects. Each gap is closed
along the box: from the last node before it, straight to the nearest point of the boundary, along the boundary
the shorter way round, to the boundary point nearest the first node after it. The result is cut to the box, so
only what the extract shows is drawn.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import shapely

Box = tuple[float, float, float, float]  # x_min, y_min, x_max, y_max in metres
Ring = Sequence[np.ndarray | None]  # a closed ring's nodes in order, None where the extract lacks the node


def _perimeter_position(xy: np.ndarray, box: Box) -> float:
    """Distance counter-clockwise along the box boundary from its south-west corner to a point on it."""
    x0, y0, x1, y1 = box
    x, y = float(xy[0]), float(xy[1])
    w, h = x1 - x0, y1 - y0
    sides = (abs(y - y0), abs(x - x1), abs(y - y1), abs(x - x0))  # south, east, north, west
    side = int(np.argmin(sides))
    return ((x - x0), w + (y - y0), w + h + (x1 - x), 2 * w + h + (y1 - y))[side]


def _onto_boundary(xy: np.ndarray, box: Box) -> np.ndarray:
    """The point of the box boundary nearest to xy (xy clamped into the box first)."""
    x0, y0, x1, y1 = box
    x, y = min(max(float(xy[0]), x0), x1), min(max(float(xy[1]), y0), y1)
    gaps = (y - y0, x1 - x, y1 - y, x - x0)
    side = int(np.argmin(gaps))
    return np.array(((x, y0), (x1, y), (x, y1), (x0, y))[side], dtype=np.float64)


def _boundary_path(a: np.ndarray, b: np.ndarray, box: Box) -> list[np.ndarray]:
    """Box corners passed going the shorter way round the boundary from boundary point a to boundary point b."""
    x0, y0, x1, y1 = box
    w, h = x1 - x0, y1 - y0
    perimeter = 2 * (w + h)
    corners = ((0.0, (x0, y0)), (w, (x1, y0)), (w + h, (x1, y1)), (2 * w + h, (x0, y1)))
    s_a = _perimeter_position(a, box)
    ahead = (_perimeter_position(b, box) - s_a) % perimeter
    if ahead <= perimeter / 2:
        passed = [((s - s_a) % perimeter, c) for s, c in corners]
        passed = [(d, c) for d, c in passed if 0 < d < ahead]
    else:
        passed = [((s_a - s) % perimeter, c) for s, c in corners]
        passed = [(d, c) for d, c in passed if 0 < d < perimeter - ahead]
    return [np.array(c, dtype=np.float64) for _, c in sorted(passed)]


def _runs(ring: Ring) -> list[list[np.ndarray]]:
    """The ring's stretches of present nodes, in ring order, starting after a gap (first node = last dropped)."""
    nodes = list(ring[:-1]) if len(ring) > 1 else list(ring)
    first_gap = next((i for i, n in enumerate(nodes) if n is None), None)
    if first_gap is None:
        return [nodes]  # type: ignore[list-item]
    rotated = nodes[first_gap:] + nodes[:first_gap]
    runs: list[list[np.ndarray]] = []
    for node in rotated:
        if node is None:
            if not runs or runs[-1]:
                runs.append([])
        else:
            runs[-1].append(node)
    return [r for r in runs if r]


def close_ring(ring: Ring, box: Box) -> shapely.Geometry:
    """The ring as a polygon inside the box, its gaps closed along the boundary; empty when nothing is left."""
    runs = _runs(ring)
    if not runs:
        return shapely.Polygon()
    if len(runs) == 1 and all(n is not None for n in ring):
        points = runs[0]
    else:
        points = []
        for i, run in enumerate(runs):
            points.extend(run)
            exit_at, enter_at = _onto_boundary(run[-1], box), _onto_boundary(runs[(i + 1) % len(runs)][0], box)
            points.extend([exit_at, *_boundary_path(exit_at, enter_at, box), enter_at])
    if len(points) < 3:
        return shapely.Polygon()
    shape = shapely.make_valid(shapely.Polygon(np.array(points)))
    return _polygonal(shapely.intersection(shape, shapely.box(*box)))


def _polygonal(geometry: shapely.Geometry) -> shapely.Geometry:
    """The polygons of a geometry (make_valid and intersection may add stray lines and points)."""
    parts = [g for g in shapely.get_parts(geometry) if isinstance(g, (shapely.Polygon, shapely.MultiPolygon))]
    return shapely.union_all(parts) if parts else shapely.Polygon()


def area_inside(outers: list[Ring], inners: list[Ring], box: Box) -> list[tuple[np.ndarray, list[np.ndarray]]]:
    """(exterior, holes) rings of the area made of these outer and inner rings, each closed along the box."""
    outer = shapely.union_all([close_ring(r, box) for r in outers])
    if inners:
        outer = shapely.difference(outer, shapely.union_all([close_ring(r, box) for r in inners]))
    polygons = [g for g in shapely.get_parts(_polygonal(outer)) if g.area > 0]
    return [(np.asarray(p.exterior.coords)[:-1], [np.asarray(h.coords)[:-1] for h in p.interiors]) for p in polygons]
