"""The one line that shows what was understood of a description, so that a person can see a misreading.

"read as: on top of path; north: road, crossing; west: nothing; south: no building; east: not said". Directions
that read the same are named together ("south and east: not said"); what was not said comes last.
"""

from __future__ import annotations

from collections.abc import Sequence


def read_as_line(
    directions: Sequence[str],
    classes: Sequence[Sequence[str]],
    missing: Sequence[str],
    denied: Sequence[Sequence[str]],
) -> str:
    """The read-as line for hints in manifest direction order (the first direction is underfoot)."""
    parts: dict[str, list[str]] = {}
    not_said: list[str] = []
    for k, direction in enumerate(directions):
        named = list(classes[k]) if k < len(classes) else []
        absent = [f"no {c}" for c in (denied[k] if k < len(denied) else ())]
        if direction in missing and not absent:
            not_said.append("underfoot" if k == 0 else direction)
            continue
        what = ", ".join(named + absent) if (named or absent) else "nothing"
        if k == 0:
            parts.setdefault(f"on top of {what}" if named or not absent else f"underfoot: {what}", [])
            continue
        parts.setdefault(what, []).append(direction)
    pieces = [what if not names else f"{_names(names)}: {what}" for what, names in parts.items()]
    if not_said:
        pieces.append(f"{_names(not_said)}: not said")
    return "read as: " + "; ".join(pieces)


def _names(names: Sequence[str]) -> str:
    """ "north", "north and west", "north, south and west"."""
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]
