"""What a person on the ground can see: the one table of rules that leaves out hidden ways and areas.

A typed way or area is left out of the raster when any rule below says it lies underground, indoors or in a
tunnel; bridges stay. Nodes are kept: a point feature tagged below ground (an entrance, a sign, a hydrant) is
marked where one can see it. Multi-valued tags ("-1;0", "-1-1") count as below ground only when every level
they name is below 0, since an element that reaches ground level is visible there.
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


@dataclass(frozen=True)
class SurfaceRule:
    """One reason a way or area is not visible from the ground: `hides(tags)` is True for such elements."""

    name: str
    hides: Callable[[Mapping[str, str]], bool]


SURFACE_RULES: tuple[SurfaceRule, ...] = (
    SurfaceRule("tunnel", lambda t: _set(t, "tunnel")),
    SurfaceRule("location", lambda t: _listed(t, "location", frozenset({"underground", "indoor"}))),
    SurfaceRule("indoor", lambda t: _set(t, "indoor")),
    SurfaceRule("layer", lambda t: _below_ground(t, "layer") and not _is_bridge(t)),
    SurfaceRule("level", lambda t: _below_ground(t, "level")),
)


def hidden_by(tags: Mapping[str, str]) -> str | None:
    """The name of the first surface rule that hides a way or area with these tags, or None if it is visible."""
    for rule in SURFACE_RULES:
        if rule.hides(tags):
            return rule.name
    return None
