"""What a person on the ground can see: the one table of rules that leaves out hidden elements.

A typed element is left out of the raster when a rule below that applies to its geometry says it lies
underground, indoors, in a tunnel or under cover; bridges stay. Rules and their reasons:
- `tunnel=*`, `location=underground|indoor`, `indoor=*`, `level` or `layer` below 0 (bridges excepted): every
  geometry (a shop, ATM or toilet tagged indoors, on level -1 or on layer -1 is inside a building, a station or
  an underpass, not on the street);
- `covered=yes`: ways and areas. A covered way passes under a building or structure, as openstreetmap-carto reads
  it (drawn like `tunnel=building_passage`); a covered area is buried or roofed over (a covered reservoir, an
  underground car park). `covered=arcade|colonnade` runs along an open side and stays visible;
- `parking=underground`: areas (the car park is below; its entrance node stays).
An explicit surface tag (`location=surface|overground`) overrides `layer` and `level`: a surface building
tagged layer=-1 (Monaco way 850169345) is seen. An entrance (`amenity=parking_entrance`, `entrance=*`) is where
the street meets what lies below, so it stays whatever its level. Multi-valued tags ("-1;0", "-1-1") count as
below ground only when every level they name is below 0, since an element that reaches ground level is visible
there.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass

_RANGE = re.compile(r"^\s*(-?\d+(?:\.\d+)?)(?:\s*-\s*(-?\d+(?:\.\d+)?))?\s*$")


def highest_level(value: str) -> float | None:
    """The highest number a `level`/`layer` value names ("-1", "-1;0", "-2--1"), or None if none parses."""
    highest: float | None = None
    for part in value.split(";"):
        match = _RANGE.match(part)
        if match is None:
            continue
        top = max(float(g) for g in match.groups() if g is not None)
        highest = top if highest is None else max(highest, top)
    return highest


def _listed(tags: Mapping[str, str], key: str, values: frozenset[str]) -> bool:
    return any(v.strip() in values for v in tags.get(key, "").split(";"))


def _set(tags: Mapping[str, str], key: str) -> bool:
    return tags.get(key, "no") != "no"


def _below_ground(tags: Mapping[str, str], key: str) -> bool:
    level = highest_level(tags.get(key, ""))
    return level is not None and level < 0


def _is_bridge(tags: Mapping[str, str]) -> bool:
    return _set(tags, "bridge") or tags.get("man_made") == "bridge"


def _on_surface(tags: Mapping[str, str]) -> bool:
    return _listed(tags, "location", frozenset({"surface", "overground"}))


def _is_entrance(tags: Mapping[str, str]) -> bool:
    return tags.get("amenity") == "parking_entrance" or _set(tags, "entrance")


ALL_GEOMETRIES = frozenset({"area", "way", "node"})
WAYS_AND_AREAS = frozenset({"area", "way"})


@dataclass(frozen=True)
class SurfaceRule:
    """One reason an element is not visible from the ground: `hides(tags)` is True for such elements of the
    geometries ("area", "way", "node") the rule applies to."""

    name: str
    geometries: frozenset[str]
    hides: Callable[[Mapping[str, str]], bool]


SURFACE_RULES: tuple[SurfaceRule, ...] = (
    SurfaceRule("tunnel", ALL_GEOMETRIES, lambda t: _set(t, "tunnel")),
    SurfaceRule("location", ALL_GEOMETRIES, lambda t: _listed(t, "location", frozenset({"underground", "indoor"}))),
    SurfaceRule("indoor", ALL_GEOMETRIES, lambda t: _set(t, "indoor")),
    SurfaceRule("layer", ALL_GEOMETRIES, lambda t: _below_ground(t, "layer") and not (_is_bridge(t) or _on_surface(t))),
    SurfaceRule("level", ALL_GEOMETRIES, lambda t: _below_ground(t, "level") and not _on_surface(t)),
    SurfaceRule("covered", WAYS_AND_AREAS, lambda t: _listed(t, "covered", frozenset({"yes"}))),
    SurfaceRule("parking", frozenset({"area"}), lambda t: _listed(t, "parking", frozenset({"underground"}))),
)


def hidden_by(tags: Mapping[str, str], geometry: str) -> str | None:
    """The name of the first surface rule that hides an element of `geometry` (area|way|node) with these tags,
    or None if it is visible."""
    if geometry == "node" and _is_entrance(tags):
        return None
    for rule in SURFACE_RULES:
        if geometry in rule.geometries and rule.hides(tags):
            return rule.name
    return None
