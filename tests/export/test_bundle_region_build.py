"""`bundle build A B --out REGION/`: one shard per extract in its own local frame and a region index that
localize answers from, naming the shard; what a user can get wrong is refused in one line before any build."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import osmium
import pytest

from toloc_edge.bundle import schema as s
from toloc_edge.bundle.reader import open_bundle
from toloc_edge.bundle.region import read_index
from toloc_edge.runtime import Localizer

REPO = Path(__file__).resolve().parents[2]
CROP = REPO / "tests" / "data" / "helsinki_crop.osm.pbf"
QUERY = "I'm on a road. To my north there's a building; to the south a road and trees, a path to the west."


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    cmd = [sys.executable, "-c", "from toloc_edge.cli import main; main()", *args]
    return subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, check=False, timeout=900)


def _west_half(src: Path, dst: Path) -> Path:
    """The nodes of `src` west of its box's middle, the ways made only of them, and that half box as header: a
    second real extract whose centre (its local frame's origin) lies elsewhere."""
    reader = osmium.io.Reader(str(src), osmium.osm.osm_entity_bits.NOTHING)
    box = reader.header().box()
    reader.close()
    west, south = box.bottom_left.lon, box.bottom_left.lat
    middle, north = (west + box.top_right.lon) / 2.0, box.top_right.lat
    header = osmium.io.Header()
    header.add_box(osmium.osm.Box(osmium.osm.Location(west, south), osmium.osm.Location(middle, north)))
    kept: set[int] = set()
    with osmium.SimpleWriter(str(dst), header=header) as writer:
        for obj in osmium.FileProcessor(str(src)):
            attrs = {"id": obj.id, "version": obj.version, "tags": [(t.k, t.v) for t in obj.tags]}
            if obj.is_node() and obj.location.lon < middle:
                kept.add(obj.id)
                writer.add_node(osmium.osm.mutable.Node(location=(obj.location.lon, obj.location.lat), **attrs))
            elif obj.is_way() and all(n.ref in kept for n in obj.nodes):
                writer.add_way(osmium.osm.mutable.Way(nodes=[n.ref for n in obj.nodes], **attrs))
    return dst


@pytest.fixture(scope="module")
def region(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, subprocess.CompletedProcess[str]]:
    root = tmp_path_factory.mktemp("region_build")
    west = _west_half(CROP, root / "west.osm.pbf")
    done = _cli("bundle", "build", str(CROP), str(west), "--out", str(root / "region"), "--grid-stride-m", "12.5")
    return root / "region", done


def test_the_folder_holds_one_shard_per_extract_and_their_index(
    region: tuple[Path, subprocess.CompletedProcess],
) -> None:
    folder, done = region
    assert done.returncode == 0, done.stderr
    assert sorted(p.name for p in folder.iterdir()) == ["helsinki_crop.tolb", "region.json", "west.tolb"]
    index = read_index(folder / "region.json")
    assert [shard.id for shard in index.shards] == ["helsinki_crop", "west"]
    report = json.loads(done.stdout)
    assert report["index"] == str(folder / "region.json")
    assert [(r["id"], Path(r["extract"]).name) for r in report["shards"]] == [
        ("helsinki_crop", CROP.name),
        ("west", "west.osm.pbf"),
    ]
    assert "shard 1/2 'helsinki_crop'" in done.stderr and "shard 2/2 'west'" in done.stderr
    assert not [p for p in folder.parent.iterdir() if p.name.endswith(".part")]


def test_a_region_on_dask_workers_is_the_one_process_region_from_one_cluster(
    region: tuple[Path, subprocess.CompletedProcess], tmp_path: Path
) -> None:
    pytest.importorskip("dask.distributed")
    folder, _ = region
    west = folder.parent / "west.osm.pbf"
    out = tmp_path / "region"
    done = _cli("bundle", "build", str(CROP), str(west), "--out", str(out), "--grid-stride-m", "12.5", "--workers", "2")
    assert done.returncode == 0, done.stderr
    for name in ("helsinki_crop.tolb", "west.tolb", "region.json"):
        assert (out / name).read_bytes() == (folder / name).read_bytes(), name
    announced = [line for line in done.stderr.splitlines() if "distributed: " in line]
    assert len(announced) == 2  # each shard's bands, both on the one cluster's scheduler
    assert len({line.rsplit("(", 1)[1].split(")")[0] for line in announced}) == 1
    assert all(r["distributed"]["local_cluster"] for r in json.loads(done.stdout)["shards"])


def test_each_shard_keeps_its_own_frame_and_the_same_options(region: tuple[Path, subprocess.CompletedProcess]) -> None:
    folder, _ = region
    with open_bundle(folder / "helsinki_crop.tolb") as crop, open_bundle(folder / "west.tolb") as west:
        assert crop.manifest["geo"]["origin_lon_deg"] > west.manifest["geo"]["origin_lon_deg"]
        assert crop.manifest["export"]["source"] == {"file": CROP.name}
        assert west.manifest["export"]["source"] == {"file": "west.osm.pbf"}
        assert 0 < west.num_tiles < crop.num_tiles
        assert crop.manifest["export"]["features"] == west.manifest["export"]["features"] == "int8"
        strides = [b.manifest["export"]["tile_layout"]["stride_m"] for b in (crop, west)]
        assert strides == [12.5, 12.5]
        assert crop.payload(s.TEXT_GRAPH).sha256 == west.payload(s.TEXT_GRAPH).sha256


def test_localizer_open_answers_from_the_index_naming_the_shard(
    region: tuple[Path, subprocess.CompletedProcess],
) -> None:
    folder, _ = region
    answer = Localizer.open(folder / "region.json").localize(QUERY)
    assert answer.region is not None and answer.region.shard in {"helsinki_crop", "west"}
    done = _cli("localize", QUERY, "--bundle", str(folder / "region.json"), "--json")
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["shard"] == answer.region.shard
    assert _cli("bundle", "verify", str(folder / "region.json")).returncode == 0


@pytest.mark.parametrize("fault", ["tolb", "not_empty", "missing_extract", "same_id"])
def test_a_region_build_a_user_got_wrong_ends_in_one_line_before_any_build(tmp_path: Path, fault: str) -> None:
    extracts, out = [str(CROP), str(tmp_path / "b" / CROP.name)], tmp_path / "region"
    os.symlink(CROP, tmp_path / "west.osm.pbf")
    if fault != "same_id":
        extracts[1] = str(tmp_path / ("absent.osm.pbf" if fault == "missing_extract" else "west.osm.pbf"))
    if fault == "tolb":
        out = tmp_path / "region.tolb"
    if fault == "not_empty":
        out.mkdir()
        (out / "notes.txt").write_text("mine\n")
    (tmp_path / "b").mkdir()
    os.symlink(CROP, tmp_path / "b" / CROP.name)
    done = _cli("bundle", "build", *extracts, "--out", str(out))
    assert done.returncode == 2 and done.stdout == "" and "Traceback" not in done.stderr
    assert done.stderr.strip().count("\n") == 0, done.stderr
    expected = {"tolb": "names one bundle", "not_empty": "not empty", "missing_extract": "does not exist"}
    assert expected.get(fault, "would both be shard 'helsinki_crop'") in done.stderr
    assert "estimate" not in done.stderr and not list(tmp_path.glob("*.tolb"))
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []


def test_a_shard_that_fails_leaves_no_region_and_no_partial_folder(tmp_path: Path) -> None:
    bad = tmp_path / "bad.osm.pbf"
    bad.write_bytes(b"not an OSM file")
    done = _cli("bundle", "build", str(CROP), str(bad), "--out", str(tmp_path / "region"))
    assert done.returncode == 2 and "not a readable OSM file" in done.stderr and "Traceback" not in done.stderr
    assert "shard 1/2 'helsinki_crop'" in done.stderr and "shard 2/2 'bad'" in done.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.osm.pbf"]
