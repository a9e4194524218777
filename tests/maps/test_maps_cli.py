"""`toloc-edge maps` on bad input: one clear line on stderr, a non-zero exit, never a traceback."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from maps.build import BuildOptions, build_dataset
from maps.dataset import load_dataset
from tests.maps.conftest import CROP
from toloc_edge.errors import UsageError

UNTYPED_OSM = """<?xml version='1.0' encoding='UTF-8'?>
<osm version="0.6" generator="test">
  <bounds minlat="60.17" minlon="24.94" maxlat="60.171" maxlon="24.942"/>
  <node id="1" lat="60.1705" lon="24.941" version="1"><tag k="name" v="nothing typed"/></node>
  <node id="2" lat="60.1706" lon="24.9412" version="1"/>
</osm>
"""


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "toloc_edge", *args], capture_output=True, text=True, timeout=120)


def _assert_one_line_error(result: subprocess.CompletedProcess[str], needle: str) -> None:
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and needle in lines[0], result.stderr


def test_missing_osm_file(tmp_path: Path) -> None:
    _assert_one_line_error(
        _cli("maps", "build", str(tmp_path / "nope.osm.pbf"), "--out", str(tmp_path / "o")), "not found"
    )


def test_file_that_is_not_osm(tmp_path: Path) -> None:
    bogus = tmp_path / "bogus.osm.pbf"
    bogus.write_bytes(b"this is not a protobuf " * 50)
    _assert_one_line_error(_cli("maps", "build", str(bogus), "--out", str(tmp_path / "o")), "not a readable OSM file")


def test_extract_with_no_typed_elements(tmp_path: Path) -> None:
    empty = tmp_path / "untyped.osm"
    empty.write_text(UNTYPED_OSM)
    _assert_one_line_error(_cli("maps", "build", str(empty), "--out", str(tmp_path / "o")), "matches the taxonomy")


def test_render_of_a_tile_that_does_not_exist(crop_dataset_dir: Path, tmp_path: Path) -> None:
    _assert_one_line_error(
        _cli("maps", "render", str(crop_dataset_dir), "99999", "--out", str(tmp_path / "t.png")),
        "tile 99999 does not exist",
    )


@pytest.mark.parametrize("bad", [["--stride-m", "0"], ["--layout", "spiral"]])
def test_bad_options(bad: list[str], tmp_path: Path) -> None:
    result = _cli("maps", "build", str(CROP), "--out", str(tmp_path / "o"), *bad)
    assert result.returncode == 2 and "Traceback" not in result.stderr


@pytest.mark.parametrize(("bad", "value"), [(["--layout", "spiral"], "spiral"), (["--split", "test"], "test")])
def test_bad_options_are_refused_before_the_extract_is_read(bad: list[str], value: str, tmp_path: Path) -> None:
    result = _cli("maps", "build", str(tmp_path / "nope.osm.pbf"), "--out", str(tmp_path), *bad)
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert f"'{value}'" in result.stderr and "not found" not in result.stderr


@pytest.mark.parametrize(
    ("options", "needle"),
    [
        (BuildOptions(layout="spiral"), "unknown layout 'spiral'"),
        (BuildOptions(split="test"), "unknown split mode 'test'"),
        (BuildOptions(val_share=0.6, select_share=0.5), "sum below 1"),
    ],
)
def test_build_options_are_checked_before_reading(options: BuildOptions, needle: str, tmp_path: Path) -> None:
    with pytest.raises(UsageError, match=needle):
        build_dataset(tmp_path / "nope.osm.pbf", tmp_path / "o", options)


def test_an_extract_named_osm_xml_is_read(tmp_path: Path) -> None:
    import osmium

    xml = tmp_path / "town.osm.xml"
    with osmium.SimpleWriter(str(xml)) as writer:
        for obj in osmium.FileProcessor(str(CROP)):
            writer.add(obj)
    assert xml.read_text().startswith("<?xml")
    out = tmp_path / "o"
    build_dataset(xml, out, BuildOptions(stride_m=25.0, split="whole"))
    assert len(load_dataset(out).queries("test")) > 10


def test_render_writes_a_png(crop_dataset_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "tile.png"
    result = _cli("maps", "render", str(crop_dataset_dir), "3", "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
