"""A written bundle reads back exactly: read-only zero-copy views, its frame, dequantized features."""

from __future__ import annotations

import mmap
import warnings
from pathlib import Path

import numpy as np
import pytest

from export.bundle_payload import descriptors_int8, narrowest
from export.bundle_writer import quantize_features, write_bundle
from toloc_edge import __version__
from toloc_edge.bundle import schema as s
from toloc_edge.bundle.reader import open_bundle
from toloc_edge.errors import BundleError
from toloc_edge.geo import LocalFrame
from toloc_edge.runtime import Localizer
from tools.bundle_fixture import fixture_payloads, write_fixture_bundle


@pytest.mark.parametrize("features", ["int8", "float16", "float32"])
def test_every_payload_reads_back_byte_for_byte(tmp_path: Path, features: str) -> None:
    fields, arrays, blobs = fixture_payloads(features=features)
    write_bundle(tmp_path / "b.tolb", fields, arrays, blobs)
    with open_bundle(tmp_path / "b.tolb") as bundle:
        for name, array in arrays.items():
            got = bundle.array(name)
            assert got.dtype == array.dtype and got.shape == array.shape
            np.testing.assert_array_equal(got, array)
        for name, blob in blobs.items():
            assert bundle.blob(name) == blob
        assert bundle.manifest["templates"] == fields["templates"]
        assert bundle.manifest["writer_version"] == __version__
        assert bundle.manifest["schema_version"] == [s.SCHEMA_MAJOR, s.SCHEMA_MINOR]


def test_arrays_are_read_only_views_into_the_mapped_file(bundle_path: Path) -> None:
    with open_bundle(bundle_path) as bundle:
        d_o = bundle.array("d_O")
        assert not d_o.flags.writeable
        owner: object = d_o
        while isinstance(owner, (np.ndarray, memoryview)):
            owner = owner.base if isinstance(owner, np.ndarray) else owner.obj
        assert isinstance(owner, mmap.mmap)
        with pytest.raises(ValueError):
            d_o[0, 0] = 1.0


def test_payloads_start_on_the_alignment_boundary(bundle_path: Path) -> None:
    with open_bundle(bundle_path) as bundle:
        assert all(bundle.payload(n).offset % s.ALIGN == 0 for n in bundle.names())


def test_int8_features_dequantize_within_half_a_step(tmp_path: Path) -> None:
    fields, arrays, blobs = fixture_payloads(features="float32", seed=3)
    exact = arrays["pe_memory"]
    arrays["pe_memory"], arrays["pe_memory_scale"] = quantize_features(exact)
    write_bundle(tmp_path / "q.tolb", fields, arrays, blobs)
    with open_bundle(tmp_path / "q.tolb") as bundle:
        got = bundle.memory_f32([4, 0, 4])
    assert got.dtype == np.float32 and got.shape == (3, *exact.shape[1:])
    step = arrays["pe_memory_scale"][[4, 0, 4], None, None]
    assert np.all(np.abs(got - exact[[4, 0, 4]]) <= step / 2 + 1e-7)


def test_frame_and_tile_count_come_from_the_manifest(bundle_path: Path) -> None:
    with open_bundle(bundle_path) as bundle:
        assert bundle.frame == LocalFrame(60.1699, 24.9384)
        assert bundle.num_tiles == 6


def test_out_of_range_tile_index_is_an_index_error(bundle_path: Path) -> None:
    with open_bundle(bundle_path) as bundle, pytest.raises(IndexError):
        bundle.memory_f32([6])


def test_closed_bundle_refuses_reads_but_views_stay_valid(bundle_path: Path) -> None:
    bundle = open_bundle(bundle_path)
    view = bundle.array("tile_centres_xy")
    bundle.close()
    assert view[0, 1] == 25.0
    with pytest.raises(BundleError, match="closed"):
        bundle.blob("text.onnx")


def test_newer_minor_version_reads_with_a_warning(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(s, "SCHEMA_MINOR", s.SCHEMA_MINOR + 1)
    path = write_fixture_bundle(tmp_path / "newer.tolb")
    monkeypatch.setattr(s, "SCHEMA_MINOR", s.SCHEMA_MINOR - 1)
    with pytest.warns(UserWarning, match="newer"):
        open_bundle(path).close()


def test_unknown_major_version_is_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(s, "SCHEMA_MAJOR", s.SCHEMA_MAJOR + 1)
    path = write_fixture_bundle(tmp_path / "future.tolb")
    monkeypatch.setattr(s, "SCHEMA_MAJOR", s.SCHEMA_MAJOR - 1)
    with warnings.catch_warnings(), pytest.raises(BundleError, match="not supported"):
        open_bundle(path)


def test_int8_descriptors_are_widened_to_the_unit_rows_they_round(tmp_path: Path) -> None:
    fields, arrays, blobs = fixture_payloads()
    rows = arrays["d_O"] / np.linalg.norm(arrays["d_O"], axis=1, keepdims=True)
    arrays["d_O"] = descriptors_int8(rows)
    write_bundle(tmp_path / "i8.tolb", fields, arrays, blobs)
    with open_bundle(tmp_path / "i8.tolb") as bundle:
        widened = Localizer(bundle).d_o
    np.testing.assert_allclose(np.linalg.norm(widened, axis=1), 1.0, atol=1e-6)
    np.testing.assert_allclose(widened, rows, atol=0.01)


def test_lattice_centres_and_ids_are_stored_narrow_only_where_that_is_exact() -> None:
    lattice = np.array([[-487.5, 1012.5], [12.5, 37.5]])
    assert narrowest(lattice, np.float32).dtype == np.float32
    assert narrowest(lattice + 1e-9, np.float32).dtype == np.float64
    assert narrowest(np.array([3, 2**40]), np.int32).dtype == np.int64
