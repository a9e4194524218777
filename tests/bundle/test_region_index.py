"""Region index: bundles built earlier joined into one index; `bundle verify INDEX` checks every shard, and a
missing, corrupt or foreign shard is refused with one line naming it (exit 3)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from export.bundle_writer import write_bundle
from toloc_edge.bundle.region import is_index, open_shard, read_index, verify_index, write_index
from toloc_edge.errors import BundleError
from tools.bundle_fixture import fixture_payloads
from tools.bundle_mutations import split_manifest


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    code = "from toloc_edge.cli import main; main()"
    return subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, timeout=120)


def _shard(path: Path, origin_lat_deg: float, seed: int = 0) -> Path:
    fields, arrays, blobs = fixture_payloads(seed=seed)
    fields["geo"] = {**fields["geo"], "origin_lat_deg": origin_lat_deg}
    write_bundle(path, fields, arrays, blobs)
    return path


@pytest.fixture
def region(tmp_path: Path) -> Path:
    shards = [_shard(tmp_path / "north.tolb", 60.2), _shard(tmp_path / "south.tolb", 43.7)]
    write_index(shards, tmp_path / "region.json")
    return tmp_path / "region.json"


def _refused_by_verify(index: Path, match: str) -> None:
    with pytest.raises(BundleError, match=match):
        verify_index(index)
    done = _cli("bundle", "verify", str(index))
    assert done.returncode == 3 and done.stderr.strip().count("\n") == 0, done.stderr
    assert "Traceback" not in done.stderr


def test_an_index_names_each_shard_with_its_bounds_and_checksums(region: Path) -> None:
    index = read_index(region)
    assert [s.id for s in index.shards] == ["north", "south"] and is_index(region)
    north, south = index.shards
    assert south.bounds_deg["lat_max_deg"] < 44.0 < 60.0 < north.bounds_deg["lat_min_deg"]
    assert north.tiles == 6 and north.bytes == (region.parent / "north.tolb").stat().st_size
    assert not is_index(region.parent / "north.tolb")


def test_verify_passes_an_index_whose_shards_are_intact(region: Path) -> None:
    assert [shard for shard, _ in verify_index(region)] == ["north", "south"]
    done = _cli("bundle", "verify", str(region))
    assert done.returncode == 0 and "2 shards" in done.stdout, done.stderr


def test_a_missing_shard_is_refused_by_name(region: Path) -> None:
    (region.parent / "south.tolb").unlink()
    _refused_by_verify(region, "shard 'south' \\(south.tolb\\) is missing")


def test_a_corrupt_shard_is_refused_by_name(region: Path) -> None:
    path = region.parent / "south.tolb"
    data = bytearray(path.read_bytes())
    manifest, _ = split_manifest(bytes(data))
    entry = next(e for e in manifest["payloads"] if e["name"] == "d_O")
    data[entry["offset"] + 3] ^= 0x01
    path.write_bytes(bytes(data))
    _refused_by_verify(region, "shard 'south' \\(south.tolb\\) fails its sha256")


def test_a_shard_swapped_for_another_bundle_is_refused_on_open(region: Path) -> None:
    _shard(region.parent / "south.tolb", 43.8)
    index = read_index(region)
    with pytest.raises(BundleError, match=r"shard 'south' .* is not the file indexed"):
        open_shard(index, index.shards[1])
    open_shard(index, index.shards[0]).close()


def test_an_index_that_lies_about_the_shared_model_is_refused(region: Path) -> None:
    doc = json.loads(region.read_text())
    doc["shared"]["text.onnx"] = "0" * 64
    region.write_text(json.dumps(doc))
    _refused_by_verify(region, "shard 'north' does not share the region's model")


def test_bundles_of_another_model_do_not_join_one_region(tmp_path: Path) -> None:
    shards = [_shard(tmp_path / "a.tolb", 60.2), _shard(tmp_path / "b.tolb", 43.7, seed=3)]
    with pytest.raises(BundleError, match=r"b\.tolb was built with another model"):
        write_index(shards, tmp_path / "region.json")
    assert not (tmp_path / "region.json").exists() and not (tmp_path / "region.json.part").exists()


@pytest.mark.parametrize("file", ["../elsewhere.tolb", "/abs/x.tolb"])
def test_an_index_naming_a_file_outside_its_folder_is_refused(region: Path, file: str) -> None:
    doc = json.loads(region.read_text())
    doc["shards"][0]["file"] = file
    region.write_text(json.dumps(doc))
    _refused_by_verify(region, "must name a file beside the index")
