"""Every OSM tag rule types its own example, and untyped or mismatched tags stay untyped."""

from __future__ import annotations

import pytest

from maps.taxonomy import ALL_CLASSES, AREA_CLASSES, NODE_CLASSES, TAG_RULES, WAY_CLASSES, TagRule, classify


def test_taxonomy_has_the_papers_49_classes() -> None:
    assert (len(AREA_CLASSES), len(WAY_CLASSES), len(NODE_CLASSES)) == (7, 9, 33)
    assert len(set(ALL_CLASSES)) == 49


@pytest.mark.parametrize("rule", TAG_RULES, ids=lambda r: f"{r.geometry}:{r.key}->{r.cls}")
def test_each_tag_rule_types_its_own_example(rule: TagRule) -> None:
    for value in sorted(rule.values) if rule.values else ["yes"]:
        assert classify({rule.key: value}, rule.geometry) == rule.cls


@pytest.mark.parametrize(
    ("tags", "geometry"),
    [
        ({"highway": "road"}, "node"),
        ({"building": "yes"}, "way"),
        ({"building": "no"}, "area"),
        ({"natural": "tree"}, "area"),
        ({"amenity": "embassy"}, "node"),
        ({"name": "Esplanadi"}, "way"),
        ({}, "node"),
    ],
)
def test_untyped_or_mismatched_tags_are_dropped(tags: dict[str, str], geometry: str) -> None:
    assert classify(tags, geometry) is None


def test_specific_rules_win_over_generic_ones() -> None:
    assert classify({"highway": "cycleway"}, "way") == "cycleway"
    assert classify({"highway": "busway"}, "way") == "busway"
    assert classify({"amenity": "bench", "shop": "kiosk"}, "node") == "bench"
