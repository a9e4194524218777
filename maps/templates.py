"""The hint templates of the paper (sec. 3.3) and how several classes in one region are listed.

Listing rule (the paper leaves it open): the classes seen in a region are named nearest first (distance of
their nearest visible sample; ties in taxonomy order), at most MAX_CLASSES_PER_HINT of them, joined as
"a", "a and b", "a, b and c". No class seen: the word None.
"""

from __future__ import annotations

from collections.abc import Sequence

from maps.directions import DIRECTIONS
from maps.taxonomy import ALL_CLASSES, TAXONOMY_VERSION

TEMPLATES_VERSION = 1
TOP_TEMPLATE = "The pose is on top of {semantic}."
DIRECTION_TEMPLATE = "The pose is {direction} of {semantic}."
NONE_WORD = "None"
LIST_SEPARATOR = ", "
LIST_LAST_SEPARATOR = " and "
MAX_CLASSES_PER_HINT = 3


def join_classes(classes: Sequence[str]) -> str:
    """The <semantic> phrase for an ordered list of class names."""
    if not classes:
        return NONE_WORD
    if len(classes) == 1:
        return classes[0]
    return LIST_SEPARATOR.join(classes[:-1]) + LIST_LAST_SEPARATOR + classes[-1]


def sentence(direction: str, classes: Sequence[str]) -> str:
    """One hint sentence for a direction of DIRECTIONS and the (already ordered, capped) classes seen there."""
    semantic = join_classes(classes)
    if direction == "top":
        return TOP_TEMPLATE.format(semantic=semantic)
    if direction not in DIRECTIONS:
        raise ValueError(f"unknown direction {direction!r}")
    return DIRECTION_TEMPLATE.format(direction=direction, semantic=semantic)


def template_manifest() -> dict[str, object]:
    """Everything a runtime needs to read and rewrite hints, without importing maps/."""
    return {
        "version": TEMPLATES_VERSION,
        "taxonomy_version": TAXONOMY_VERSION,
        "directions": list(DIRECTIONS),
        "top_template": TOP_TEMPLATE,
        "direction_template": DIRECTION_TEMPLATE,
        "none_word": NONE_WORD,
        "list_separator": LIST_SEPARATOR,
        "list_last_separator": LIST_LAST_SEPARATOR,
        "max_classes_per_hint": MAX_CLASSES_PER_HINT,
        "classes": list(ALL_CLASSES),
    }
