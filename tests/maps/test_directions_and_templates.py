"""The direction rule and the exact template sentences."""

from __future__ import annotations

import numpy as np
import pytest

from maps.directions import DIRECTIONS, direction_index, direction_of_offset
from maps.templates import join_classes, sentence, template_manifest


@pytest.mark.parametrize(
    ("phi_deg", "expected"),
    [
        (44.9, "east"),
        (45.1, "north"),
        (134.9, "north"),
        (135.1, "west"),
        (224.9, "west"),
        (225.1, "south"),
        (314.9, "south"),
        (315.1, "east"),
        (0.0, "east"),
        (359.9, "east"),
        (-10.0, "east"),
    ],
)
def test_sector_boundaries(phi_deg: float, expected: str) -> None:
    assert DIRECTIONS[int(direction_index(10.0, phi_deg))] == expected


def test_within_sigma_is_top_and_just_beyond_is_not() -> None:
    assert DIRECTIONS[int(direction_index(3.0, 90.0))] == "top"
    assert DIRECTIONS[int(direction_index(3.01, 90.0))] == "north"
    assert DIRECTIONS[int(direction_of_offset(0.0, -2.9))] == "top"
    assert DIRECTIONS[int(direction_of_offset(0.0, -3.1))] == "south"


def test_offsets_point_the_compass_way() -> None:
    got = direction_of_offset(np.array([0.0, 0.0, -10.0, 10.0]), np.array([10.0, -10.0, 0.0, 0.0]))
    assert [DIRECTIONS[i] for i in got] == ["north", "south", "west", "east"]


def test_exact_template_strings() -> None:
    assert sentence("top", ["road"]) == "The pose is on top of road."
    assert sentence("north", ["building"]) == "The pose is north of building."
    assert sentence("west", []) == "The pose is west of None."
    assert sentence("east", ["road", "tree"]) == "The pose is east of road and tree."
    assert sentence("south", ["building", "bench", "tree row"]) == "The pose is south of building, bench and tree row."


def test_unknown_direction_is_refused() -> None:
    with pytest.raises(ValueError):
        sentence("up", ["road"])


def test_template_manifest_lets_a_runtime_rebuild_every_sentence() -> None:
    m = template_manifest()
    assert m["directions"] == ["top", "north", "south", "west", "east"]
    assert len(m["classes"]) == 49 and len(set(m["classes"])) == 49
    assert m["direction_template"].format(direction="north", semantic=join_classes(["a", "b"])) == (
        "The pose is north of a and b."
    )
