"""Areas cut by the extract boundary are drawn: closed along the boundary, they cover what the uncut areas cover
inside the extract (a golden comparison on a real crop cut the way a bounding-box extract cuts it)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import shapely

from maps.build import BuildOptions, build_dataset
from maps.building_check import building_polygons, check_dataset, inside_any
from maps.edge_areas import close_ring
from maps.osm_reader import read_osm
from maps.raster import rasterize_map
from maps.taxonomy import AREA, raster_value
from tests.maps.conftest import CROP

BOX = (60.1705, 24.9420, 60.1727, 24.9466)  # lat_min, lon_min, lat_max, lon_max: inside the crop's own box


def _write_cut(path: Path, keep_outside_nodes: bool) -> Path:
    """The crop with BOX as its header box: every way and relation, and the nodes inside BOX only (as a
    bounding-box extract cuts a file) or all of them (the same areas, uncut)."""
    import osmium

    lat0, lon0, lat1, lon1 = BOX
    header = osmium.io.Header()
    header.add_box(osmium.osm.Box(osmium.osm.Location(lon0, lat0), osmium.osm.Location(lon1, lat1)))
    with osmium.SimpleWriter(str(path), header=header, overwrite=True) as writer:
        for obj in osmium.FileProcessor(str(CROP)):
            if obj.is_node() and not keep_outside_nodes:
                loc = obj.location
                if not (lat0 <= loc.lat <= lat1 and lon0 <= loc.lon <= lon1):
                    continue
            writer.add(obj)
    return path


@pytest.fixture(scope="module")
def cut_files(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """(the crop cut at BOX, the crop uncut with BOX as its header box: the same local frame and grid)."""
    folder = tmp_path_factory.mktemp("edge")
    return _write_cut(folder / "cut.osm.pbf", False), _write_cut(folder / "whole.osm.pbf", True)


@pytest.fixture(scope="module")
def cut_and_whole(cut_files: tuple[Path, Path]) -> tuple[np.ndarray, np.ndarray, dict[str, int]]:
    cut, whole = read_osm(cut_files[0]), read_osm(cut_files[1])
    return rasterize_map(cut)[0][AREA], rasterize_map(whole)[0][AREA], dict(cut.closed_at_edge)


def test_buildings_cut_by_the_extract_boundary_are_drawn_as_the_uncut_ones(cut_and_whole: tuple) -> None:
    cut, whole, closed = cut_and_whole
    building = raster_value("building")[1]
    a, b = cut == building, whole == building
    edge = np.zeros_like(b)  # the 5 m band along the boundary
    edge[:, :20] = edge[:, -20:] = True
    edge[:20, :] = edge[-20:, :] = True
    assert closed.get("building", 0) >= 10
    assert int((b & edge).sum()) > 30_000  # the uncut buildings reach the boundary...
    assert int((a & b).sum()) / int((a | b).sum()) > 0.9  # ...and the cut ones cover about the same pixels
    assert int((a & edge).sum()) / int((b & edge).sum()) > 0.8  # (0.35 and 0.03 when cut areas vanished)


def test_every_area_class_cut_by_the_boundary_is_drawn(cut_and_whole: tuple) -> None:
    cut, whole, closed = cut_and_whole
    assert int((cut == whole).sum()) / cut.size > 0.95  # 0.76 when cut areas vanished
    assert {"grass", "parking"} <= set(closed)
    for cls in ("grass", "parking"):
        value = raster_value(cls)[1]
        assert int((cut == value).sum()) > 0.8 * int((whole == value).sum())


def test_no_query_of_the_cut_crop_stands_inside_a_building_of_the_uncut_one(
    cut_files: tuple[Path, Path], tmp_path: Path
) -> None:
    build_dataset(cut_files[0], tmp_path / "ds", BuildOptions(stride_m=5.0))
    report = check_dataset(tmp_path / "ds", cut_files[1])
    assert report["buildings"] > 50
    assert sum(s["queries"] for s in report["splits"].values()) > 500
    assert [s["inside_building"] for s in report["splits"].values()] == [0, 0]  # 9 in train when cut areas vanished


def test_the_check_finds_a_query_inside_a_building() -> None:
    osm = read_osm(CROP)
    polygons = building_polygons(osm)
    inside = shapely.point_on_surface(polygons[0])
    assert inside_any(polygons, np.array([[inside.x, inside.y], [1e6, 1e6]])).tolist() == [True, False]


BOX_XY = (0.0, 0.0, 100.0, 100.0)


def _xy(x: float, y: float) -> np.ndarray:
    return np.array([x, y])


def test_a_ring_cut_by_one_side_is_closed_along_that_side() -> None:
    ring = [_xy(90, 40), None, None, _xy(90, 60), _xy(90, 40)]  # a square 90..110 x 40..60, its east half cut
    closed = close_ring(ring, BOX_XY)
    assert closed.equals(shapely.box(90, 40, 100, 60))


def test_a_ring_cut_at_a_corner_is_closed_round_the_corner() -> None:
    ring = [_xy(90, 95), _xy(90, 90), _xy(95, 90), None, _xy(90, 95)]  # a square 90..110 x 90..110
    closed = close_ring(ring, BOX_XY)
    assert closed.equals(shapely.box(90, 90, 100, 100))


def test_an_uncut_ring_is_its_own_polygon() -> None:
    ring = [_xy(10, 10), _xy(20, 10), _xy(20, 20), _xy(10, 20), _xy(10, 10)]
    assert close_ring(ring, BOX_XY).equals(shapely.box(10, 10, 20, 20))
