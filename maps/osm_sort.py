"""Sorting an OSM file whose elements are in any order (as JOSM and iD save them) with pyosmium.

pyosmium's location and area handlers need nodes, then ways, then relations, each by ascending positive id. A
file in another order, or with the negative ids editors give new objects, is read into memory once and written
back sorted as .osm.pbf with its header's bounding box; ids <= 0 become fresh ids above the file's largest.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

_KINDS = ("n", "w", "r")


def is_sorted(path: Path) -> bool:
    """Whether the file lists nodes, then ways, then relations, each by strictly ascending positive id."""
    import osmium

    last = (-1, 0)
    for obj in osmium.FileProcessor(str(path)):
        key = (_KINDS.index(obj.type_str()), obj.id)
        if key <= last or obj.id <= 0:
            return False
        last = key
    return True


@dataclass
class _Record:
    """One element copied out of the reader's buffer: kind, id, metadata and tags, and its location, node refs
    or members."""

    kind: str
    id: int
    attrs: dict[str, Any]
    body: Any  # (lon, lat) or None for nodes, [node id] for ways, [(type, id, role)] for relations


def _record(obj: Any) -> _Record:
    kind = obj.type_str()
    attrs = {
        "version": obj.version,
        "visible": obj.visible,
        "changeset": obj.changeset,
        "timestamp": obj.timestamp,
        "uid": obj.uid,
        "user": obj.user,
        "tags": [(t.k, t.v) for t in obj.tags],
    }
    body: Any
    if kind == "n":
        body = (obj.location.lon, obj.location.lat) if obj.location.valid() else None
    elif kind == "w":
        body = [n.ref for n in obj.nodes]
    else:
        body = [(m.type, m.ref, m.role) for m in obj.members]
    return _Record(kind, obj.id, attrs, body)


def _renumber_non_positive(records: list[_Record]) -> None:
    """Give records with ids <= 0 fresh ids above their kind's largest, and follow them in refs and members."""
    largest = dict.fromkeys(_KINDS, 0)
    for r in records:
        largest[r.kind] = max(largest[r.kind], r.id)
    fresh: dict[tuple[str, int], int] = {}
    for r in records:
        if r.id <= 0:
            largest[r.kind] += 1
            fresh[(r.kind, r.id)] = largest[r.kind]
            r.id = largest[r.kind]
    if not fresh:
        return
    for r in records:
        if r.kind == "w":
            r.body = [fresh.get(("n", ref), ref) for ref in r.body]
        elif r.kind == "r":
            r.body = [(t, fresh.get((t, ref), ref), role) for t, ref, role in r.body]


def _write(writer: Any, r: _Record) -> None:
    from osmium.osm import Location, mutable

    if r.kind == "n":
        location = Location(*r.body) if r.body is not None else Location()
        writer.add_node(mutable.Node(id=r.id, location=location, **r.attrs))
    elif r.kind == "w":
        writer.add_way(mutable.Way(id=r.id, nodes=r.body, **r.attrs))
    else:
        writer.add_relation(mutable.Relation(id=r.id, members=r.body, **r.attrs))


def write_sorted(src: Path, dst: Path) -> None:
    """Write every element of `src` (any OSM format, any order) to `dst` sorted by type then positive id."""
    import osmium

    reader = osmium.io.Reader(str(src), osmium.osm.osm_entity_bits.NOTHING)
    try:
        box = reader.header().box()
    finally:
        reader.close()
    records = [_record(obj) for obj in osmium.FileProcessor(str(src))]
    _renumber_non_positive(records)
    records.sort(key=lambda r: (_KINDS.index(r.kind), r.id))
    header = osmium.io.Header()
    if box.valid():
        header.add_box(box)
    header.set("sorting", "Type_then_ID")
    with osmium.SimpleWriter(str(dst), header=header, overwrite=True) as writer:
        for r in records:
            _write(writer, r)
