"""GeoJSON of answers and walks: valid geometries in WGS84 (read back by shapely) on the bundle's map."""

from __future__ import annotations

import json

import numpy as np
import pytest
from shapely.geometry import shape

from toloc_edge.geojson import walk_geojson
from toloc_edge.runtime import Localizer

TEXT = "The pose is on top of road. The pose is north of building and tree. The pose is west of None."


@pytest.fixture(scope="module")
def shipped() -> Localizer:
    return Localizer.open()


def read_back(collection: dict) -> list:
    """Every feature's geometry through shapely, after a JSON round trip (what a map viewer gets)."""
    loaded = json.loads(json.dumps(collection))
    assert loaded["type"] == "FeatureCollection"
    geometries = [shape(f["geometry"]) for f in loaded["features"]]
    assert all(g.is_valid and not g.is_empty for g in geometries)
    return geometries


def test_an_answer_is_a_point_at_its_lat_lon_and_its_places_carry_their_shares(shipped: Localizer) -> None:
    answer = shipped.localize(TEXT)
    collection = answer.to_geojson()
    geometries = read_back(collection)
    assert (geometries[0].x, geometries[0].y) == pytest.approx((answer.lon_deg, answer.lat_deg), abs=1e-7)
    places = [f for f in collection["features"] if f["properties"]["kind"] == "place"]
    assert answer.search is not None and len(places) == len(answer.search.places)
    assert sum(f["properties"]["share"] for f in places) <= 1.0 + 1e-3
    lat0, lon0 = shipped.frame.origin_lat_deg, shipped.frame.origin_lon_deg
    for g in geometries:  # longitude first (RFC 7946), within a few km of the bundle's origin
        assert abs(g.x - lon0) < 0.1 and abs(g.y - lat0) < 0.1


def test_a_walk_is_a_line_through_its_answers_with_each_step_and_the_final_places(shipped: Localizer) -> None:
    steps = list(
        shipped.track([{"text": TEXT}, {"text": TEXT, "moved": "20 m east"}, {"text": TEXT, "moved_m": [0, 15]}])
    )
    collection = walk_geojson(steps)
    geometries = read_back(collection)
    line = geometries[0]
    assert line.geom_type == "LineString"
    assert np.allclose(np.array(line.coords), [(s.lon_deg, s.lat_deg) for s in steps], atol=1e-7)
    kinds = [f["properties"]["kind"] for f in collection["features"]]
    assert kinds.count("step") == 3 and kinds.count("place") == len(steps[-1].places)
