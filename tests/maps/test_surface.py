"""Surface visibility: each rule hides its own example, bridges and ground-level elements stay, and a road in a
tunnel under a park leaves only the park in the raster."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from maps.osm_reader import read_osm
from maps.raster import rasterize_map
from maps.surface import SURFACE_RULES, hidden_by, highest_level
from maps.taxonomy import AREA, WAY, raster_value

RULE_EXAMPLES = {
    "tunnel": [{"tunnel": "yes"}, {"tunnel": "building_passage"}, {"tunnel": "culvert"}],
    "location": [{"location": "underground"}, {"location": "indoor"}],
    "indoor": [{"indoor": "yes"}, {"indoor": "corridor"}],
    "layer": [{"layer": "-1"}, {"layer": "-3"}],
    "level": [{"level": "-1"}, {"level": "-2;-1"}, {"level": "-2--1"}],
    "covered": [{"covered": "yes"}],
    "parking": [{"parking": "underground"}],
}
RULE_GEOMETRY = {rule: ("area" if rule == "parking" else "way") for rule in RULE_EXAMPLES}


def test_every_rule_has_examples() -> None:
    assert set(RULE_EXAMPLES) == {rule.name for rule in SURFACE_RULES}


@pytest.mark.parametrize("rule", [r.name for r in SURFACE_RULES])
def test_each_surface_rule_hides_its_own_examples(rule: str) -> None:
    for tags in RULE_EXAMPLES[rule]:
        assert hidden_by({"highway": "footway", **tags}, RULE_GEOMETRY[rule]) == rule, tags


@pytest.mark.parametrize(
    "tags",
    [
        {},
        {"tunnel": "no"},
        {"indoor": "no"},
        {"location": "overground"},
        {"layer": "0"},
        {"layer": "1"},
        {"layer": "-1", "bridge": "yes"},
        {"layer": "-1", "man_made": "bridge"},
        {"bridge": "viaduct", "layer": "-2"},
        {"level": "0"},
        {"level": "-1;0"},
        {"level": "-1-1"},
        {"level": "basement"},
        {"covered": "no"},
        {"covered": "arcade"},
        {"covered": "colonnade"},
    ],
)
def test_ground_level_and_bridged_elements_stay_visible(tags: dict[str, str]) -> None:
    assert hidden_by({"highway": "primary", **tags}, "way") is None


def test_a_bridge_in_a_tunnel_is_still_hidden() -> None:
    assert hidden_by({"bridge": "yes", "tunnel": "yes", "layer": "-1"}, "way") == "tunnel"


@pytest.mark.parametrize("geometry", ["area", "way"])
@pytest.mark.parametrize("surface", [{"location": "surface"}, {"location": "overground"}])
def test_an_explicit_surface_tag_overrides_a_negative_layer_or_level(geometry: str, surface: dict) -> None:
    assert hidden_by({"building": "retail", "layer": "-1", **surface}, geometry) is None
    assert hidden_by({"building": "retail", "level": "-1", **surface}, geometry) is None
    assert hidden_by({"building": "retail", "layer": "-1"}, geometry) == "layer"


@pytest.mark.parametrize(
    ("tags", "rule"),
    [
        ({"shop": "kiosk", "location": "underground"}, "location"),
        ({"amenity": "toilets", "location": "indoor"}, "location"),
        ({"amenity": "atm", "indoor": "yes"}, "indoor"),
        ({"shop": "bakery", "level": "-1"}, "level"),
        ({"amenity": "atm", "tunnel": "yes"}, "tunnel"),
        ({"shop": "kiosk", "layer": "-1"}, "layer"),
    ],
)
def test_nodes_underground_or_indoors_are_hidden(tags: dict[str, str], rule: str) -> None:
    assert hidden_by(tags, "node") == rule


@pytest.mark.parametrize(
    "tags",
    [
        {"amenity": "parking_entrance", "level": "-1"},
        {"amenity": "parking_entrance", "location": "underground"},
        {"highway": "street_lamp", "layer": "-1", "bridge": "yes"},
        {"amenity": "bicycle_parking", "covered": "yes"},
        {"shop": "bakery", "level": "-1", "location": "surface"},
    ],
)
def test_entrances_and_street_level_nodes_stay_visible(tags: dict[str, str]) -> None:
    assert hidden_by(tags, "node") is None


def test_a_covered_way_is_hidden_as_a_building_passage_is() -> None:
    assert hidden_by({"highway": "footway", "covered": "yes"}, "way") == "covered"
    assert hidden_by({"highway": "footway", "tunnel": "building_passage"}, "way") == "tunnel"


def test_a_covered_or_underground_car_park_is_hidden() -> None:
    assert hidden_by({"amenity": "parking", "covered": "yes"}, "area") == "covered"
    assert hidden_by({"amenity": "parking", "parking": "underground"}, "area") == "parking"
    assert hidden_by({"amenity": "parking", "parking": "surface"}, "area") is None


@pytest.mark.parametrize(
    ("value", "highest"),
    [("-1", -1.0), ("-1;0", 0.0), ("-2--1", -1.0), ("-1-1", 1.0), ("0.5", 0.5), ("roof", None), ("", None)],
)
def test_highest_level_reads_lists_and_ranges(value: str, highest: float | None) -> None:
    assert highest_level(value) == highest


LAT0, LON0 = 60.17, 24.94
DLAT, DLON = 1e-4, 2e-4  # about 11 m north, 11 m east


def _park_and_road_osm(path: Path, road_tags: dict[str, str]) -> Path:
    """A 10 x 10 cell park (about 110 m square) crossed west-east at its middle by a primary road."""
    corners = [(0, 0), (0, 10), (10, 10), (10, 0)]
    nodes = [(i + 1, LAT0 + r * DLAT, LON0 + c * DLON) for i, (r, c) in enumerate(corners)]
    nodes += [(5, LAT0 + 5 * DLAT, LON0 - 2 * DLON), (6, LAT0 + 5 * DLAT, LON0 + 12 * DLON)]
    tags = "".join(f'<tag k="{k}" v="{v}"/>' for k, v in {"highway": "primary", **road_tags}.items())
    xml = (
        "<?xml version='1.0' encoding='UTF-8'?>\n<osm version=\"0.6\" generator=\"test\">\n"
        f'<bounds minlat="{LAT0 - DLAT}" minlon="{LON0 - 3 * DLON}" maxlat="{LAT0 + 11 * DLAT}" '
        f'maxlon="{LON0 + 13 * DLON}"/>\n'
        + "".join(f'<node id="{i}" version="1" lat="{lat:.7f}" lon="{lon:.7f}"/>\n' for i, lat, lon in nodes)
        + '<way id="10" version="1"><nd ref="1"/><nd ref="2"/><nd ref="3"/><nd ref="4"/><nd ref="1"/>'
        '<tag k="leisure" v="park"/></way>\n'
        f'<way id="11" version="1"><nd ref="5"/><nd ref="6"/>{tags}</way>\n'
        "</osm>\n"
    )
    path.write_text(xml)
    return path


def _road_and_park_pixels(osm_path: Path) -> tuple[int, int, int, int]:
    """Road pixels (way channel) and park pixels (area channel): in the whole raster, then on 50 points of the
    road's centreline inside the park."""
    osm = read_osm(osm_path)
    raster, grid = rasterize_map(osm)
    road, park = raster_value("road")[1], raster_value("park")[1]
    xy = osm.frame.to_xy(np.full(50, LAT0 + 5 * DLAT), np.linspace(LON0 + DLON, LON0 + 9 * DLON, 50))
    rows, cols = grid.xy_to_pixel(xy).T
    road_on_line, park_on_line = (
        int((raster[WAY, rows, cols] == road).sum()),
        int((raster[AREA, rows, cols] == park).sum()),
    )
    return int((raster[WAY] == road).sum()), int((raster[AREA] == park).sum()), road_on_line, park_on_line


def test_road_in_a_tunnel_under_a_park_is_not_drawn_but_the_park_is(tmp_path: Path) -> None:
    surface = _park_and_road_osm(tmp_path / "surface.osm", {})
    tunnel = _park_and_road_osm(tmp_path / "tunnel.osm", {"tunnel": "yes", "layer": "-1"})
    road_px, park_px, road_on_line, park_on_line = _road_and_park_pixels(surface)
    assert road_px > 1000 and park_px > 100_000 and road_on_line == park_on_line == 50
    assert _road_and_park_pixels(tunnel) == (0, park_px, 0, 50)


def test_what_the_surface_rules_leave_out_is_counted(tmp_path: Path) -> None:
    osm = read_osm(_park_and_road_osm(tmp_path / "tunnel.osm", {"tunnel": "yes"}))
    assert dict(osm.hidden_by_rule) == {"tunnel": 1}
    assert [e.cls for e in osm.elements] == ["park"]
    assert osm.hidden_way_m_by_class["road"] == pytest.approx(14 * DLON * 111_320 * np.cos(np.radians(LAT0)), rel=0.01)


def _surface_building_and_shops_osm(path: Path) -> Path:
    """A layer=-1 building tagged location=surface, a shop on the street and a shop indoors."""
    corners = [(0, 0), (0, 2), (2, 2), (2, 0)]
    nodes = "".join(
        f'<node id="{i + 1}" version="1" lat="{LAT0 + r * DLAT:.7f}" lon="{LON0 + c * DLON:.7f}"/>\n'
        for i, (r, c) in enumerate(corners)
    )
    nodes += f'<node id="5" version="1" lat="{LAT0 + 3 * DLAT:.7f}" lon="{LON0:.7f}"><tag k="shop" v="kiosk"/></node>\n'
    nodes += (
        f'<node id="6" version="1" lat="{LAT0 + DLAT:.7f}" lon="{LON0 + DLON:.7f}"><tag k="shop" v="kiosk"/>'
        '<tag k="indoor" v="yes"/></node>\n'
    )
    xml = (
        "<?xml version='1.0' encoding='UTF-8'?>\n<osm version=\"0.6\" generator=\"test\">\n"
        f'<bounds minlat="{LAT0 - DLAT}" minlon="{LON0 - DLON}" '
        f'maxlat="{LAT0 + 4 * DLAT}" maxlon="{LON0 + 3 * DLON}"/>\n'
        + nodes
        + '<way id="10" version="1"><nd ref="1"/><nd ref="2"/><nd ref="3"/><nd ref="4"/><nd ref="1"/>'
        '<tag k="building" v="retail"/><tag k="layer" v="-1"/><tag k="location" v="surface"/></way>\n</osm>\n'
    )
    path.write_text(xml)
    return path


def test_a_surface_building_with_a_negative_layer_is_drawn_and_an_indoor_shop_is_not(tmp_path: Path) -> None:
    osm = read_osm(_surface_building_and_shops_osm(tmp_path / "m.osm"))
    assert sorted((e.cls, e.osm_id) for e in osm.elements) == [("building", "a20"), ("shop", "n5")]
    assert dict(osm.hidden_by_rule) == {"indoor": 1}
    raster, _ = rasterize_map(osm)
    assert int((raster[AREA] == raster_value("building")[1]).sum()) > 1000
