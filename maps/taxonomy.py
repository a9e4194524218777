"""The class taxonomy of the paper's Tab. 1 and the one table of OSM tag rules that types every element.

Raster value of a class = its index in its channel's list + 1; 0 means empty.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

TAXONOMY_VERSION = 1

AREA, WAY, NODE = 0, 1, 2
CHANNEL_NAMES = ("area", "way", "node")

AREA_CLASSES = ("building", "parking", "playground", "grass", "park", "forest", "water")
WAY_CLASSES = ("fence", "wall", "hedge", "kerb", "cycleway", "path", "road", "busway", "tree row")
NODE_CLASSES = (
    "parking entrance",
    "street lamp",
    "junction",
    "traffic signal",
    "stop sign",
    "give way sign",
    "bus stop",
    "stop area",
    "crossing",
    "gate",
    "bollard",
    "gas station",
    "bicycle parking",
    "charging station",
    "shop",
    "restaurant",
    "bar",
    "vending machine",
    "pharmacy",
    "tree",
    "stone",
    "ATM",
    "toilets",
    "water fountain",
    "bench",
    "waste basket",
    "post box",
    "artwork",
    "recycling station",
    "clock",
    "fire hydrant",
    "pole",
    "street cabinet",
)
CLASSES_BY_CHANNEL = (AREA_CLASSES, WAY_CLASSES, NODE_CLASSES)
ALL_CLASSES = AREA_CLASSES + WAY_CLASSES + NODE_CLASSES

BUILDING_VALUE = AREA_CLASSES.index("building") + 1


@dataclass(frozen=True)
class TagRule:
    """One OSM tag rule: elements of `geometry` with tag `key` in `values` (or any value: None) are `cls`."""

    cls: str
    geometry: str  # "area", "way" or "node": the channel the element is drawn into
    key: str
    values: frozenset[str] | None


def _rule(cls: str, geometry: str, key: str, *values: str) -> TagRule:
    return TagRule(cls, geometry, key, frozenset(values) if values else None)


_ROADS = (
    "motorway",
    "trunk",
    "primary",
    "secondary",
    "tertiary",
    "unclassified",
    "residential",
    "service",
    "living_street",
    "pedestrian",
    "motorway_link",
    "trunk_link",
    "primary_link",
    "secondary_link",
    "tertiary_link",
    "road",
    "track",
)
_SHOPS_AMENITY = ("marketplace",)

# First matching rule wins, so specific rules come before generic ones. Areas are closed ways or multipolygon
# relations; "way" rules apply to (open or closed) linear ways; "node" rules to tagged nodes.
TAG_RULES: tuple[TagRule, ...] = (
    _rule("building", "area", "building"),
    _rule("parking", "area", "amenity", "parking"),
    _rule("playground", "area", "leisure", "playground"),
    _rule("grass", "area", "landuse", "grass", "meadow", "village_green", "recreation_ground", "flowerbed"),
    _rule("grass", "area", "natural", "grassland"),
    _rule("park", "area", "leisure", "park", "garden"),
    _rule("forest", "area", "landuse", "forest"),
    _rule("forest", "area", "natural", "wood", "scrub"),
    _rule("water", "area", "natural", "water"),
    _rule("water", "area", "water"),
    _rule("water", "area", "leisure", "swimming_pool"),
    _rule("water", "area", "landuse", "basin", "reservoir"),
    _rule("fence", "way", "barrier", "fence", "railing", "guard_rail"),
    _rule("wall", "way", "barrier", "wall", "retaining_wall", "city_wall"),
    _rule("hedge", "way", "barrier", "hedge"),
    _rule("kerb", "way", "barrier", "kerb"),
    _rule("busway", "way", "highway", "busway", "bus_guideway"),
    _rule("cycleway", "way", "highway", "cycleway"),
    _rule("path", "way", "highway", "footway", "path", "steps", "bridleway", "corridor", "trail", "platform"),
    _rule("road", "way", "highway", *_ROADS),
    _rule("tree row", "way", "natural", "tree_row"),
    _rule("parking entrance", "node", "amenity", "parking_entrance"),
    _rule("street lamp", "node", "highway", "street_lamp"),
    _rule("traffic signal", "node", "highway", "traffic_signals"),
    _rule("stop sign", "node", "highway", "stop"),
    _rule("give way sign", "node", "highway", "give_way"),
    _rule("bus stop", "node", "highway", "bus_stop"),
    _rule("crossing", "node", "highway", "crossing"),
    _rule("junction", "node", "highway", "motorway_junction", "mini_roundabout", "turning_circle"),
    _rule("junction", "node", "junction"),
    _rule("stop area", "node", "public_transport", "stop_position", "platform"),
    _rule("gate", "node", "barrier", "gate", "lift_gate", "swing_gate"),
    _rule("bollard", "node", "barrier", "bollard"),
    _rule("gas station", "node", "amenity", "fuel"),
    _rule("bicycle parking", "node", "amenity", "bicycle_parking"),
    _rule("charging station", "node", "amenity", "charging_station"),
    _rule("restaurant", "node", "amenity", "restaurant", "fast_food", "cafe", "food_court", "ice_cream"),
    _rule("bar", "node", "amenity", "bar", "pub", "biergarten", "nightclub"),
    _rule("vending machine", "node", "amenity", "vending_machine"),
    _rule("pharmacy", "node", "amenity", "pharmacy"),
    _rule("ATM", "node", "amenity", "atm"),
    _rule("toilets", "node", "amenity", "toilets"),
    _rule("water fountain", "node", "amenity", "drinking_water", "fountain", "water_point"),
    _rule("bench", "node", "amenity", "bench"),
    _rule("bench", "node", "leisure", "picnic_table"),
    _rule("waste basket", "node", "amenity", "waste_basket", "waste_disposal"),
    _rule("post box", "node", "amenity", "post_box"),
    _rule("recycling station", "node", "amenity", "recycling"),
    _rule("clock", "node", "amenity", "clock"),
    _rule("shop", "node", "amenity", *_SHOPS_AMENITY),
    _rule("shop", "node", "shop"),
    _rule("artwork", "node", "tourism", "artwork"),
    _rule("artwork", "node", "historic", "memorial", "monument"),
    _rule("tree", "node", "natural", "tree"),
    _rule("stone", "node", "natural", "stone", "rock"),
    _rule("fire hydrant", "node", "emergency", "fire_hydrant"),
    _rule("pole", "node", "power", "pole"),
    _rule("pole", "node", "man_made", "flagpole", "mast", "utility_pole"),
    _rule("pole", "node", "highway", "traffic_sign"),
    _rule("street cabinet", "node", "man_made", "street_cabinet"),
)


# Drawn width of linear ways, metres: a road is wider than a fence. Roads take their width from the highway type.
WAY_WIDTH_M = {
    "fence": 0.5,
    "wall": 0.75,
    "hedge": 1.0,
    "kerb": 0.25,
    "cycleway": 2.0,
    "path": 2.0,
    "road": 6.0,
    "busway": 4.0,
    "tree row": 3.0,
}
ROAD_WIDTH_M = {
    "motorway": 14.0,
    "trunk": 12.0,
    "primary": 10.0,
    "secondary": 9.0,
    "tertiary": 8.0,
    "motorway_link": 6.0,
    "trunk_link": 6.0,
    "primary_link": 6.0,
    "secondary_link": 6.0,
    "tertiary_link": 6.0,
    "residential": 6.0,
    "unclassified": 6.0,
    "living_street": 5.0,
    "pedestrian": 5.0,
    "road": 6.0,
    "service": 4.0,
    "track": 3.0,
}
NODE_RADIUS_M = 0.5


def way_width_m(cls: str, tags: Mapping[str, str]) -> float:
    """Drawn width of a way of class `cls`: roads by highway type, everything else by class."""
    if cls == "road":
        return ROAD_WIDTH_M.get(tags.get("highway", ""), WAY_WIDTH_M["road"])
    return WAY_WIDTH_M[cls]


def classify(tags: Mapping[str, str], geometry: str) -> str | None:
    """The class of an element with these OSM tags drawn as `geometry` (area|way|node), or None if untyped."""
    for rule in TAG_RULES:
        if rule.geometry != geometry:
            continue
        value = tags.get(rule.key)
        if value is None or value == "no":
            continue
        if rule.values is None or value in rule.values:
            return rule.cls
    return None


def raster_value(cls: str) -> tuple[int, int]:
    """(channel, value) a class is drawn with: value = index in its channel's list + 1."""
    for channel, names in enumerate(CLASSES_BY_CHANNEL):
        if cls in names:
            return channel, names.index(cls) + 1
    raise KeyError(cls)


def _check_table() -> None:
    """Every rule names a class of its own channel, and every class is reachable by some rule."""
    for rule in TAG_RULES:
        channel = CHANNEL_NAMES.index(rule.geometry)
        if rule.cls not in CLASSES_BY_CHANNEL[channel]:
            raise AssertionError(f"rule for {rule.cls!r} draws into the wrong channel {rule.geometry}")
    unreached = set(ALL_CLASSES) - {rule.cls for rule in TAG_RULES}
    if unreached:
        raise AssertionError(f"classes without a tag rule: {sorted(unreached)}")
    if len(set(ALL_CLASSES)) != len(ALL_CLASSES):
        raise AssertionError("class names must be unique across channels")


_check_table()
