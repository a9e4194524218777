"""Areas cut by the extract boundary, closed along it: the part of each area that lies inside the extract.

An extract cut by a bounding box keeps a way's node references but drops the nodes outside the box, so a
building or park on the edge is a ring with gaps, which osmium's area assembler rejects. Each gap is closed
along the box: from the last node before it, straight to the nearest point of the boundary, along the boundary
the shorter way round, to the boundary point nearest the first node after it. The result is cut to the box, so
only what the extract shows is drawn. `EdgeAreas` gathers, during the reader's one pass, the typed closed ways and
multipolygon relations the assembler may reject and the rings they need.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import shapely

from maps.taxonomy import classify
from toloc_edge.geo import LocalFrame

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


def ring_nodes(ring: Any, frame: LocalFrame) -> list[np.ndarray | None]:
    """Local (x, y) of each node of a node list, None where the extract lacks the node's location."""
    out: list[np.ndarray | None] = []
    for n in ring:
        out.append(frame.to_xy(n.location.lat, n.location.lon) if n.location.valid() else None)
    return out


def multipolygon_members(path: Path) -> set[int]:
    """Ids of the member ways of the typed multipolygon relations: the rings an edge area may need."""
    import osmium

    members: set[int] = set()
    for rel in osmium.FileProcessor(str(path), osmium.osm.RELATION):
        if _is_typed_multipolygon({t.k: t.v for t in rel.tags}):
            members.update(m.ref for m in rel.members if m.type == "w")
    return members


def _is_typed_multipolygon(tags: dict[str, str]) -> bool:
    return tags.get("type") in {"multipolygon", "boundary"} and classify(tags, "area") is not None


@dataclass
class EdgeAreas:
    """What osmium's area assembler may reject because the extract boundary cuts it: typed closed ways with
    nodes missing, typed multipolygon relations, and the rings of those relations' member ways."""

    member_ids: set[int]
    rings: dict[int, Ring] = field(default_factory=dict)
    cut_ways: dict[int, dict[str, str]] = field(default_factory=dict)
    relations: dict[int, tuple[dict[str, str], list[tuple[int, str]]]] = field(default_factory=dict)
    assembled_relation_ids: set[int] = field(default_factory=set)

    def add(self, obj: Any, tags: dict[str, str], frame: LocalFrame) -> None:
        """Remember what a later close may need from this object."""
        if obj.is_area() and not obj.from_way():
            self.assembled_relation_ids.add(obj.orig_id())
        elif obj.is_relation() and _is_typed_multipolygon(tags):
            self.relations[obj.id] = (tags, [(m.ref, m.role) for m in obj.members if m.type == "w"])
        elif obj.is_way() and obj.is_closed():
            cut = classify(tags, "area") is not None and not all(n.location.valid() for n in obj.nodes)
            if cut or obj.id in self.member_ids:
                self.rings[obj.id] = ring_nodes(obj.nodes, frame)
            if cut:
                self.cut_ways[obj.id] = tags

    def unassembled(self, assembled_way_ids: set[int]) -> Iterator[CutArea]:
        """Every typed area the assembler did not build, with the rings the extract has of it."""
        for way_id, tags in self.cut_ways.items():
            if way_id not in assembled_way_ids:
                yield CutArea(f"a{2 * way_id}", way_id, tags, [self.rings[way_id]], [])
        for rel_id, (tags, members) in self.relations.items():
            if rel_id in self.assembled_relation_ids:
                continue
            outers = [self.rings[w] for w, role in members if role != "inner" and w in self.rings]
            inners = [self.rings[w] for w, role in members if role == "inner" and w in self.rings]
            if outers:
                yield CutArea(f"a{2 * rel_id + 1}", None, tags, outers, inners)


class CutArea(NamedTuple):
    """A typed area osmium did not assemble: its element id (osmium's area id), the way it is (None for a
    relation), its tags and its rings (None where a node is missing)."""

    osm_id: str
    way_id: int | None
    tags: dict[str, str]
    outers: list[Ring]
    inners: list[Ring]

    @property
    def cls(self) -> str:
        cls = classify(self.tags, "area")
        assert cls is not None, "only typed areas are kept"
        return cls
