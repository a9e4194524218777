"""Opening a bundle reads no payload byte; a corrupt payload is still refused, on first use and by `bundle verify`."""

from __future__ import annotations

import hashlib
import subprocess
import sys
from pathlib import Path

import pytest

from toloc_edge.bundle import reader
from toloc_edge.bundle.reader import open_bundle
from toloc_edge.errors import BundleError
from toloc_edge.runtime import Localizer
from toloc_edge.verify import verify_bundle
from tools.bundle_mutations import split_manifest

QUERY = "The pose is on top of road. The pose is north of building."


def _corrupt(bundle_path: Path, name: str, out: Path) -> Path:
    """A copy of the bundle with one bit flipped inside payload `name` (its sha256 left as it was)."""
    data = bytearray(bundle_path.read_bytes())
    manifest, _ = split_manifest(bytes(data))
    entry = next(e for e in manifest["payloads"] if e["name"] == name)
    data[entry["offset"] + entry["length"] // 2] ^= 0x01
    out.write_bytes(bytes(data))
    return out


class _CountingSha256:
    """hashlib.sha256 that counts the bytes it is given."""

    def __init__(self) -> None:
        self._sha256 = hashlib.sha256
        self.calls = 0
        self.bytes_hashed = 0

    def __call__(self, data: bytes | memoryview = b"") -> hashlib._Hash:
        self.calls += 1
        self.bytes_hashed += len(data)
        return self._sha256(data)


def test_open_hashes_the_manifest_only(bundle_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    counter = _CountingSha256()
    monkeypatch.setattr(reader.hashlib, "sha256", counter)
    with open_bundle(bundle_path) as bundle:
        assert counter.calls == 1
        manifest_bytes = counter.bytes_hashed
        assert manifest_bytes < bundle.payload(bundle.names()[0]).offset
        bundle.array("d_O")
        bundle.array("d_O")
        assert counter.calls == 2 and counter.bytes_hashed == manifest_bytes + bundle.payload("d_O").length


def test_a_corrupt_payload_opens_but_is_refused_on_first_use(tmp_path: Path, bundle_path: Path) -> None:
    path = _corrupt(bundle_path, "d_O", tmp_path / "bad.tolb")
    with open_bundle(path) as bundle:
        bundle.array("tile_centres_xy")
        with pytest.raises(BundleError, match="payload 'd_O' fails its sha256") as caught:
            bundle.array("d_O")
        assert "\n" not in str(caught.value)
        with pytest.raises(BundleError, match="'d_O' fails its sha256"):
            bundle.array("d_O")


def test_a_corrupt_descriptor_is_refused_before_the_learned_scan(tmp_path: Path, bundle_path: Path) -> None:
    localizer = Localizer.open(_corrupt(bundle_path, "d_O", tmp_path / "bad.tolb"))
    with pytest.raises(BundleError, match="'d_O' fails its sha256"):
        localizer.localize(QUERY, top_k_tiles=3, method="toa")


def test_verify_refuses_a_corrupt_payload_that_open_lets_through(tmp_path: Path, bundle_path: Path) -> None:
    path = _corrupt(bundle_path, "pe_memory", tmp_path / "bad.tolb")
    open_bundle(path).close()
    with pytest.raises(BundleError, match="'pe_memory' fails its sha256"):
        verify_bundle(path)
    code = "from toloc_edge.cli import main; main()"
    result = subprocess.run(
        [sys.executable, "-c", code, "bundle", "verify", str(path)], capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 3
    assert result.stderr.strip().count("\n") == 0 and "'pe_memory' fails its sha256" in result.stderr
