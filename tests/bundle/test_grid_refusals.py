"""A description grid the runtime cannot use is refused with one line, before any of it is read as an index."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from export.bundle_writer import write_bundle
from toloc_edge.errors import BundleError
from toloc_edge.grid_payload import GRID_BLOB, MAX_GRID_BYTES, index_of_grid
from toloc_edge.runtime import Localizer
from toloc_edge.verify import verify_bundle
from tools.bundle_fixture import fixture_payloads

GRID = {"grid_m": 5.0, "listing": "nearest-3"}


def _written(tmp_path: Path, blob: bytes, spec_edits: dict) -> Path:
    """The fixture bundle with its grid blob and manifest entry replaced, written without the load check."""
    fields, arrays, blobs = fixture_payloads(**GRID)  # type: ignore[arg-type]
    blobs[GRID_BLOB] = blob
    fields["description_grid"] = {**fields["description_grid"], **spec_edits}
    path = tmp_path / "grid.tolb"
    write_bundle(path, fields, arrays, blobs, load_check=False)
    return path


def _refused(path: Path, match: str) -> None:
    with pytest.raises(BundleError, match=match):
        verify_bundle(path)
    localizer = Localizer.open(path)
    with pytest.raises(BundleError, match=match):
        localizer.index()


def _edited(edit: str) -> bytes:
    """The fixture's grid payload with one stored part out of range (the checksum is then written honestly)."""
    fields, _, blobs = fixture_payloads(**GRID)  # type: ignore[arg-type]
    index = index_of_grid(blobs[GRID_BLOB], fields["description_grid"])
    spec = fields["description_grid"]
    raw = bytearray(blobs[GRID_BLOB])
    table = index.table

    def put(array: np.ndarray, position: int, value: int) -> None:
        """Write `value` at element `position` of a stored part, found by its offset inside the payload."""
        base = np.frombuffer(blobs[GRID_BLOB], np.uint8).__array_interface__["data"][0]
        offset = array.__array_interface__["data"][0] - base
        raw[offset + position * array.itemsize : offset + (position + 1) * array.itemsize] = np.array(
            [value], dtype=array.dtype
        ).tobytes()

    if edit == "ids":
        put(index.local_ids.ravel(), 2 * spec["descriptions"] + spec["descriptions"] - 1, spec["entries"][2])
    elif edit == "cells":
        put(index.cells, len(index.cells) - 1, spec["rows"] * spec["cols"])
    elif edit == "codes":
        put(table.codes, len(table.codes) - 1, 200)
    elif edit == "starts":
        put(index.starts, 1, 0)
    elif edit == "masks":
        put(table.masks, 0, (1 << 64) - 1)  # every class, more than any list of the fixture names
    return bytes(raw)


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        ("ids", "outside its direction"),
        ("cells", "outside the grid"),
        ("codes", "class code"),
        ("starts", "number of descriptions"),
        ("masks", "mask names more classes"),
    ],
)
def test_an_index_out_of_range_behind_an_honest_checksum_is_refused(tmp_path: Path, edit: str, match: str) -> None:
    _refused(_written(tmp_path, _edited(edit), {}), match)


def test_a_payload_of_another_size_than_its_manifest_is_refused(tmp_path: Path) -> None:
    blob = fixture_payloads(**GRID)[2][GRID_BLOB]  # type: ignore[arg-type]
    _refused(_written(tmp_path, blob[:-8], {}), "bytes, manifest says")
    _refused(_written(tmp_path, blob + bytes(8), {}), "bytes, manifest says")


def test_a_grid_declared_larger_than_the_limit_is_refused_before_anything_is_inflated(tmp_path: Path) -> None:
    fields, arrays, blobs = fixture_payloads(**GRID)  # type: ignore[arg-type]
    big = MAX_GRID_BYTES // 8 + 1
    fields["description_grid"] = {**fields["description_grid"], "rows": big, "cols": 8, "cells": big * 8}
    with pytest.raises(BundleError, match="over 512 MiB"):
        write_bundle(tmp_path / "x.tolb", fields, arrays, blobs)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("old_format", [2, 3])
def test_an_older_grid_format_asks_for_a_rebuild(tmp_path: Path, old_format: int) -> None:
    fields, arrays, blobs = fixture_payloads(**GRID)  # type: ignore[arg-type]
    fields["description_grid"] = {**fields["description_grid"], "format": old_format}
    with pytest.raises(BundleError, match=rf"format {old_format} .*rebuild the bundle"):
        write_bundle(tmp_path / "x.tolb", fields, arrays, blobs)
