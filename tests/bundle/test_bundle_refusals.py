"""The writer refuses what the reader would refuse, and the reader refuses hostile files with one line."""

from __future__ import annotations

import hashlib
import struct
from pathlib import Path

import msgpack
import numpy as np
import pytest

from export.bundle_writer import write_bundle
from toloc_edge.bundle import schema as s
from toloc_edge.bundle.reader import open_bundle
from toloc_edge.errors import BundleError
from tools.bundle_mutations import rewrite_manifest, split_manifest

Payloads = tuple[dict, dict, dict]


def _write_refused(tmp_path: Path, payloads: Payloads, match: str) -> None:
    fields, arrays, blobs = payloads
    with pytest.raises(BundleError, match=match):
        write_bundle(tmp_path / "x.tolb", fields, arrays, blobs)
    assert list(tmp_path.iterdir()) == []


def test_writer_refuses_nan_in_a_descriptor(tmp_path: Path, payloads: Payloads) -> None:
    payloads[1]["d_O"][2, 3] = np.nan
    _write_refused(tmp_path, payloads, "NaN")


def test_writer_refuses_a_missing_payload(tmp_path: Path, payloads: Payloads) -> None:
    del payloads[2]["toa.onnx"]
    _write_refused(tmp_path, payloads, "toa.onnx")


def test_writer_refuses_tile_counts_that_disagree(tmp_path: Path, payloads: Payloads) -> None:
    payloads[1]["tile_centres_xy"] = payloads[1]["tile_centres_xy"][:-1]
    _write_refused(tmp_path, payloads, "tiles but d_O has")


@pytest.mark.parametrize("dtype", [">f4", "complex64", "object", "<U3"])
def test_writer_refuses_a_dtype_off_the_whitelist(tmp_path: Path, payloads: Payloads, dtype: str) -> None:
    payloads[1]["d_O"] = payloads[1]["d_O"].astype(dtype)
    _write_refused(tmp_path, payloads, "dtype")


def test_writer_refuses_int8_features_without_scales(tmp_path: Path, payloads: Payloads) -> None:
    del payloads[1]["pe_memory_scale"]
    _write_refused(tmp_path, payloads, "pe_memory_scale")


def test_writer_refuses_to_be_told_the_schema_version(tmp_path: Path, payloads: Payloads) -> None:
    payloads[0]["schema_version"] = [9, 9]
    _write_refused(tmp_path, payloads, "filled by the writer")


def test_writer_refuses_a_bad_geo_reference(tmp_path: Path, payloads: Payloads) -> None:
    payloads[0]["geo"] = {"origin_lat_deg": 95.0, "origin_lon_deg": 0.0, "projection": "enu-wgs84"}
    _write_refused(tmp_path, payloads, "geo-reference")


def _refused(tmp_path: Path, data: bytes, match: str) -> None:
    path = tmp_path / "bad.tolb"
    path.write_bytes(data)
    with pytest.raises(BundleError, match=match) as caught, open_bundle(path) as bundle:
        bundle.verify_payloads()
    assert "\n" not in str(caught.value)


def test_reader_refuses_a_file_that_is_not_a_bundle(tmp_path: Path) -> None:
    _refused(tmp_path, b"PK\x03\x04" + bytes(100), "bad magic")


def test_reader_refuses_an_empty_file(tmp_path: Path) -> None:
    _refused(tmp_path, b"", "only 0 bytes")


def test_reader_refuses_a_missing_file(tmp_path: Path) -> None:
    with pytest.raises(BundleError, match="cannot read"):
        open_bundle(tmp_path / "nowhere.tolb")


def test_reader_refuses_a_manifest_length_beyond_the_limit(tmp_path: Path, bundle_path: Path) -> None:
    data = bundle_path.read_bytes()
    huge = struct.pack("<Q", s.MAX_MANIFEST_BYTES + 1)
    _refused(tmp_path, data[: len(s.MAGIC)] + huge + data[s.PREFIX_BYTES - s.DIGEST_BYTES :], "exceeds the limit")


def test_reader_refuses_a_flipped_manifest_bit(tmp_path: Path, bundle_path: Path) -> None:
    data = bytearray(bundle_path.read_bytes())
    data[s.PREFIX_BYTES + 40] ^= 0x04
    _refused(tmp_path, bytes(data), "manifest fails its sha256")


def test_reader_refuses_a_flipped_payload_bit(tmp_path: Path, bundle_path: Path) -> None:
    data = bytearray(bundle_path.read_bytes())
    data[-1] ^= 0x01
    _refused(tmp_path, bytes(data), "fails its sha256")


def test_reader_refuses_msgpack_ext_types(tmp_path: Path, bundle_path: Path) -> None:
    data = bundle_path.read_bytes()
    manifest, _ = split_manifest(data)
    manifest["metrics"] = msgpack.ExtType(1, b"\x80\x04N.")
    _refused(tmp_path, rewrite_manifest(data, manifest), "ext type")


def test_reader_refuses_bin_values_in_the_manifest(tmp_path: Path, bundle_path: Path) -> None:
    data = bundle_path.read_bytes()
    manifest, _ = split_manifest(data)
    manifest["metrics"] = {"pickled": b"\x80\x04N."}
    _refused(tmp_path, rewrite_manifest(data, manifest), "not valid msgpack")


def test_reader_refuses_a_shape_that_lies_about_its_length(tmp_path: Path, bundle_path: Path) -> None:
    data = bundle_path.read_bytes()
    manifest, _ = split_manifest(data)
    entry = next(e for e in manifest["payloads"] if e["name"] == "d_O")
    entry["shape"] = [1 << 27, 1 << 27]
    _refused(tmp_path, rewrite_manifest(data, manifest), "needs")


def test_reader_refuses_an_offset_past_the_end_of_the_file(tmp_path: Path, bundle_path: Path) -> None:
    data = bundle_path.read_bytes()
    manifest, _ = split_manifest(data)
    manifest["payloads"][0]["offset"] = len(data) // s.ALIGN * s.ALIGN
    _refused(tmp_path, rewrite_manifest(data, manifest), "outside the file")


def test_reader_refuses_overlapping_payloads(tmp_path: Path, bundle_path: Path) -> None:
    data = bundle_path.read_bytes()
    manifest, _ = split_manifest(data)
    entries = {e["name"]: e for e in manifest["payloads"]}
    entries["d_O"]["offset"] = entries["text.onnx"]["offset"]
    _refused(tmp_path, rewrite_manifest(data, manifest), "overlap")


def test_reader_refuses_a_big_endian_array(tmp_path: Path, bundle_path: Path) -> None:
    data = bundle_path.read_bytes()
    manifest, _ = split_manifest(data)
    next(e for e in manifest["payloads"] if e["name"] == "d_O")["dtype"] = ">f4"
    _refused(tmp_path, rewrite_manifest(data, manifest), "whitelist")


def test_reader_refuses_infinity_behind_an_honest_checksum(tmp_path: Path, bundle_path: Path) -> None:
    data = bytearray(bundle_path.read_bytes())
    manifest, _ = split_manifest(bytes(data))
    entry = next(e for e in manifest["payloads"] if e["name"] == "tile_centres_xy")
    data[entry["offset"] : entry["offset"] + 8] = np.array([np.inf]).tobytes()
    entry["sha256"] = hashlib.sha256(data[entry["offset"] : entry["offset"] + entry["length"]]).hexdigest()
    _refused(tmp_path, rewrite_manifest(bytes(data), manifest), "NaN or infinity")
