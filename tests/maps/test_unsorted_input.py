"""OSM files as editors save them (elements in any order, new objects with negative ids) read like sorted ones."""

from __future__ import annotations

import json
import random
from pathlib import Path

import numpy as np
import osmium
import pytest

from maps.build import BuildOptions, build_dataset
from maps.osm_reader import read_osm
from maps.osm_sort import is_sorted
from maps.raster import rasterize_map
from tests.maps.conftest import CROP
from toloc_edge.errors import InputFileError


def _shuffled_copy(src: Path, dst: Path, seed: int = 0) -> Path:
    """Every element of `src` written to `dst` in a random order, with the header's bounding box."""
    copies = []
    for obj in osmium.FileProcessor(str(src)):
        attrs = {"id": obj.id, "version": obj.version, "tags": [(t.k, t.v) for t in obj.tags]}
        if obj.is_node():
            copies.append(osmium.osm.mutable.Node(location=(obj.location.lon, obj.location.lat), **attrs))
        elif obj.is_way():
            copies.append(osmium.osm.mutable.Way(nodes=[n.ref for n in obj.nodes], **attrs))
        else:
            copies.append(osmium.osm.mutable.Relation(members=[(m.type, m.ref, m.role) for m in obj.members], **attrs))
    random.Random(seed).shuffle(copies)
    reader = osmium.io.Reader(str(src), osmium.osm.osm_entity_bits.NOTHING)
    header = osmium.io.Header()
    header.add_box(reader.header().box())
    reader.close()
    with osmium.SimpleWriter(str(dst), header=header) as writer:
        for obj in copies:
            if isinstance(obj, osmium.osm.mutable.Node):
                writer.add_node(obj)
            elif isinstance(obj, osmium.osm.mutable.Way):
                writer.add_way(obj)
            else:
                writer.add_relation(obj)
    return dst


@pytest.mark.parametrize("name", ["shuffled.osm", "shuffled.osm.pbf"])
def test_shuffled_extract_gives_the_same_raster_byte_for_byte(tmp_path: Path, name: str) -> None:
    shuffled = _shuffled_copy(CROP, tmp_path / name)
    assert is_sorted(CROP) and not is_sorted(shuffled)
    sorted_map, shuffled_map = read_osm(CROP), read_osm(shuffled)
    sorted_raster, grid = rasterize_map(sorted_map)
    shuffled_raster, shuffled_grid = rasterize_map(shuffled_map)
    assert shuffled_grid == grid
    assert shuffled_raster.tobytes() == sorted_raster.tobytes()
    assert shuffled_map.untyped_count == sorted_map.untyped_count
    assert shuffled_map.class_counts == sorted_map.class_counts


def test_shuffled_osm_builds_the_same_dataset(tmp_path: Path) -> None:
    shuffled = _shuffled_copy(CROP, tmp_path / "shuffled.osm", seed=1)
    options = BuildOptions(stride_m=40.0, seed=0)
    build_dataset(CROP, tmp_path / "a", options)
    build_dataset(shuffled, tmp_path / "b", options)
    names = sorted(p.name for p in (tmp_path / "a").iterdir())
    assert names == sorted(p.name for p in (tmp_path / "b").iterdir())
    for name in names:
        if name == "meta.json":
            meta_a, meta_b = (json.loads((tmp_path / d / name).read_text()) for d in "ab")
            assert meta_a.pop("source") != meta_b.pop("source")
            assert meta_a == meta_b
        elif name != "stats.json":  # holds timings
            assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name


def test_new_objects_with_negative_ids_are_read(tmp_path: Path) -> None:
    lat, lon = 60.17, 24.94
    corners = [(-1, lat, lon), (-2, lat + 1e-3, lon), (-3, lat + 1e-3, lon + 2e-3), (-4, lat, lon + 2e-3)]
    osm = tmp_path / "josm.osm"
    osm.write_text(
        "<?xml version='1.0' encoding='UTF-8'?>\n<osm version='0.6' generator='JOSM'>\n"
        '<way id="-10" action="modify"><nd ref="-1"/><nd ref="-2"/><nd ref="-3"/><nd ref="-4"/><nd ref="-1"/>'
        '<tag k="leisure" v="park"/></way>\n'
        + "".join(f'<node id="{i}" action="modify" lat="{a}" lon="{o}"/>\n' for i, a, o in corners)
        + "</osm>\n"
    )
    osm_map = read_osm(osm)
    assert [e.cls for e in osm_map.elements] == ["park"]
    raster, _ = rasterize_map(osm_map)
    assert int(np.count_nonzero(raster[0])) > 100_000  # about 111 x 111 m at 4 px/m


@pytest.mark.parametrize(
    ("name", "text"),
    [
        ("broken.osm", "<osm version='0.6'><node id='1' lat='60.1' lon='24.9'>"),
        ("noise.osm", "this is not xml at all\n"),
        ("noise.osm.pbf", "\x00\x01 not a pbf"),
    ],
)
def test_unreadable_osm_files_are_one_line_errors(tmp_path: Path, name: str, text: str) -> None:
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(InputFileError) as info:
        read_osm(path)
    assert "\n" not in str(info.value)
