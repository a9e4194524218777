"""Reading an OSM extract with pyosmium into typed elements in the map's local metric frame."""

from __future__ import annotations

import tempfile
from collections import Counter
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from maps.edge_areas import EdgeAreas, area_inside, multipolygon_members
from maps.osm_sort import is_sorted, write_sorted
from maps.surface import hidden_by
from maps.taxonomy import classify, raster_value, way_width_m
from toloc_edge.errors import InputFileError
from toloc_edge.geo import LocalFrame

TRAJECTORY_CLASSES = frozenset({"road", "busway", "cycleway", "path"})
OSM_SUFFIXES = frozenset({".pbf", ".osm", ".xml", ".bz2", ".gz", ".o5m"})  # osmium tells the format by suffix


@dataclass(frozen=True)
class Polygon:
    """An area: exterior ring and holes, each an [n, 2] array of local (x, y) metres."""

    exterior: np.ndarray
    holes: tuple[np.ndarray, ...]


@dataclass(frozen=True)
class Element:
    """One typed map element: its class, channel, raster value and geometry in the local frame."""

    osm_id: str
    cls: str
    channel: int
    value: int
    polygons: tuple[Polygon, ...] = ()
    line_xy: np.ndarray | None = None
    point_xy: tuple[float, float] | None = None
    width_m: float = 0.0


@dataclass
class OsmMap:
    """All typed elements of an extract, the frame they are in, the extract's bounds and what was dropped."""

    frame: LocalFrame
    bounds_xy: tuple[float, float, float, float]  # x_min, y_min, x_max, y_max in metres
    elements: list[Element]
    untyped_count: int
    class_counts: Counter[str] = field(default_factory=Counter)
    hidden_by_rule: Counter[str] = field(default_factory=Counter)  # typed elements not visible from the ground
    hidden_way_m_by_class: dict[str, float] = field(default_factory=dict)  # their linear ways' length, metres
    closed_at_edge: Counter[str] = field(default_factory=Counter)  # areas cut by the boundary, closed along it

    def trajectory_lines(self) -> list[np.ndarray]:
        """Centrelines of the ways a vehicle or pedestrian travels along (roads, busways, cycleways, paths)."""
        return [e.line_xy for e in self.elements if e.cls in TRAJECTORY_CLASSES and e.line_xy is not None]


def _ring_xy(ring: Any, frame: LocalFrame) -> np.ndarray:
    """Local (x, y) of a node list; nodes whose location the extract lacks (clipped ways) are skipped."""
    lat_lon = np.array([(n.location.lat, n.location.lon) for n in ring if n.location.valid()], dtype=np.float64)
    if len(lat_lon) == 0:
        return np.zeros((0, 2))
    return frame.to_xy(lat_lon[:, 0], lat_lon[:, 1])


def _header_bounds(path: Path) -> tuple[float, float, float, float] | None:
    """The extract's declared (lat_min, lon_min, lat_max, lon_max), or None when the header has none."""
    import osmium

    reader = osmium.io.Reader(str(path), osmium.osm.osm_entity_bits.NOTHING)
    try:
        box = reader.header().box()
    finally:
        reader.close()
    if not box.valid():
        return None
    return box.bottom_left.lat, box.bottom_left.lon, box.top_right.lat, box.top_right.lon


def _node_bounds(path: Path) -> tuple[float, float, float, float] | None:
    import osmium

    lats: list[float] = []
    lons: list[float] = []
    for obj in osmium.FileProcessor(str(path), osmium.osm.NODE):
        if obj.location.valid():
            lats.append(obj.location.lat)
            lons.append(obj.location.lon)
    if not lats:
        return None
    return min(lats), min(lons), max(lats), max(lons)


def _open_checked(path: Path) -> tuple[float, float, float, float]:
    """Check that `path` is a readable OSM file and return its lat/lon bounds; one clear error otherwise."""
    if not path.is_file():
        raise InputFileError(f"OSM file not found: {path}")
    if path.suffix not in OSM_SUFFIXES:
        raise InputFileError(f"not an OSM file (expected .osm.pbf, .osm or .osm.xml): {path}")
    try:
        bounds = _header_bounds(path) or _node_bounds(path)
    except RuntimeError as exc:
        raise InputFileError(f"not a readable OSM file: {path} ({exc})") from exc
    if bounds is None:
        raise InputFileError(f"OSM file holds no nodes: {path}")
    return bounds


@contextmanager
def _in_order(path: Path) -> Iterator[Path]:
    """`path` itself when its elements are sorted, else a sorted temporary copy of it (maps/osm_sort.py)."""
    if is_sorted(path):
        yield path
        return
    with tempfile.TemporaryDirectory(prefix="toloc-osm-") as tmp:
        sorted_path = Path(tmp) / "sorted.osm.pbf"
        write_sorted(path, sorted_path)
        yield sorted_path


def read_osm(path: Path) -> OsmMap:
    """Read and type every element of an extract, in any element order; the frame's origin is its centre."""
    import osmium

    lat_min, lon_min, lat_max, lon_max = _open_checked(path)
    frame = LocalFrame((lat_min + lat_max) / 2.0, (lon_min + lon_max) / 2.0)
    corners = frame.to_xy(np.array([lat_min, lat_max]), np.array([lon_min, lon_max]))
    bounds_xy = (float(corners[0, 0]), float(corners[0, 1]), float(corners[1, 0]), float(corners[1, 1]))

    try:
        with _in_order(path) as readable:
            tally = _Tally(edges=EdgeAreas(multipolygon_members(readable)))
            for obj in osmium.FileProcessor(str(readable)).with_areas().with_locations():
                tally.add(obj, frame)
    except RuntimeError as exc:
        raise InputFileError(f"not a readable OSM file: {path} ({exc})") from exc
    tally.close_edge_areas(bounds_xy)
    untyped = tally.untyped + len(tally.untyped_closed_way_ids - tally.area_typed_way_ids)
    return OsmMap(
        frame,
        bounds_xy,
        tally.elements,
        untyped,
        tally.counts,
        tally.hidden_by_rule,
        tally.hidden_way_m,
        tally.closed_at_edge,
    )


@dataclass
class _Tally:
    """What one pass over an extract finds: visible elements by class, what the surface rules hid, and the
    untyped tagged objects (closed ways count as untyped only if no area typed them)."""

    elements: list[Element] = field(default_factory=list)
    counts: Counter[str] = field(default_factory=Counter)
    hidden_by_rule: Counter[str] = field(default_factory=Counter)
    hidden_way_m: dict[str, float] = field(default_factory=dict)
    untyped: int = 0
    area_typed_way_ids: set[int] = field(default_factory=set)
    untyped_closed_way_ids: set[int] = field(default_factory=set)
    edges: EdgeAreas = field(default_factory=lambda: EdgeAreas(set()))
    closed_at_edge: Counter[str] = field(default_factory=Counter)

    def add(self, obj: Any, frame: LocalFrame) -> None:
        """Type one pyosmium object and count it."""
        tags = {t.k: t.v for t in obj.tags}
        self.edges.add(obj, tags, frame)
        reading = _element_of(obj, tags, frame)
        self._keep(reading)
        if obj.is_area() and obj.from_way():
            if reading.typed:
                self.area_typed_way_ids.add(obj.orig_id())
        elif obj.is_way() and not reading.typed and len(obj.tags) > 0:
            if obj.is_closed():
                self.untyped_closed_way_ids.add(obj.id)
            else:
                self.untyped += 1
        elif not reading.typed and len(obj.tags) > 0 and not obj.is_relation() and not obj.is_area():
            self.untyped += 1

    def _keep(self, reading: _Reading) -> None:
        element = reading.element
        if element is not None and reading.hidden is not None:
            self.hidden_by_rule[reading.hidden] += 1
            if element.line_xy is not None:
                self.hidden_way_m[element.cls] = self.hidden_way_m.get(element.cls, 0.0) + _length_m(element.line_xy)
        elif element is not None:
            self.elements.append(element)
            self.counts[element.cls] += 1

    def close_edge_areas(self, box: tuple[float, float, float, float]) -> None:
        """Add the typed areas the assembler rejected, each closed along the extract boundary (maps.edge_areas)."""
        for area in self.edges.unassembled(self.area_typed_way_ids):
            polygons = tuple(Polygon(ext, tuple(holes)) for ext, holes in area_inside(area.outers, area.inners, box))
            if not polygons:
                continue
            channel, value = raster_value(area.cls)
            element = Element(area.osm_id, area.cls, channel, value, polygons=polygons)
            self._keep(_Reading(element, True, hidden_by(area.tags, "area")))
            self.closed_at_edge[area.cls] += 1
            if area.way_id is not None:
                self.area_typed_way_ids.add(area.way_id)


def _length_m(line_xy: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(line_xy, axis=0), axis=1).sum())


class _Reading(NamedTuple):
    """One pyosmium object read: its element (None if untyped or geometry-less), whether it typed, and the
    surface rule that hides it (None when visible from the ground)."""

    element: Element | None
    typed: bool
    hidden: str | None = None


def _element_of(obj: Any, tags: dict[str, str], frame: LocalFrame) -> _Reading:
    """Type one pyosmium object (its tags read once, `tags`), with the surface rule that hides it, if any."""
    if not tags:
        return _Reading(None, False)
    if obj.is_node():
        cls = classify(tags, "node")
        if cls is None or not obj.location.valid():
            return _Reading(None, cls is not None)
        channel, value = raster_value(cls)
        xy = frame.to_xy(obj.location.lat, obj.location.lon)
        element = Element(f"n{obj.id}", cls, channel, value, point_xy=(float(xy[0]), float(xy[1])))
        return _Reading(element, True, hidden_by(tags, "node"))
    if obj.is_area():
        cls = classify(tags, "area")
        if cls is None:
            return _Reading(None, False)
        polygons = []
        for outer in obj.outer_rings():
            holes = tuple(_ring_xy(inner, frame) for inner in obj.inner_rings(outer))
            polygons.append(Polygon(_ring_xy(outer, frame), holes))
        channel, value = raster_value(cls)
        return _Reading(
            Element(f"a{obj.id}", cls, channel, value, polygons=tuple(polygons)), True, hidden_by(tags, "area")
        )
    if obj.is_way():
        cls = classify(tags, "way")
        if cls is None:
            return _Reading(None, False)
        line = _ring_xy(obj.nodes, frame)
        if len(line) < 2:
            return _Reading(None, True)
        channel, value = raster_value(cls)
        element = Element(f"w{obj.id}", cls, channel, value, line_xy=line, width_m=way_width_m(cls, tags))
        return _Reading(element, True, hidden_by(tags, "way"))
    return _Reading(None, False)
