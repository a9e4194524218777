"""A description grid the runtime cannot use is refused with one line, before or while it is inflated."""

from __future__ import annotations

import zlib
from pathlib import Path

import numpy as np
import pytest

from export.bundle_writer import write_bundle
from toloc_edge.errors import BundleError
from toloc_edge.grid_payload import GRID_BLOB, MAX_GRID_BYTES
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


def _raw(spec: dict, edit: str) -> bytes:
    """A grid stream of the fixture's sizes with one part out of range."""
    d, n, entries = spec["descriptions"], spec["cells"], spec["entries"]
    firsts = np.zeros(n, dtype=bool)
    firsts[:d] = True
    steps = np.zeros(n, "<i4")
    ids = np.zeros((5, d), "<u2")
    full, rest = divmod(spec["codes"], spec["slots"])
    sizes = np.zeros(sum(entries), np.uint8)
    sizes[:full], sizes[full] = spec["slots"], rest
    codes = np.ones(spec["codes"], np.uint8)
    if edit == "ids":
        ids[2, -1] = entries[2]
    elif edit == "cells":
        steps[-1] = spec["rows"] * spec["cols"]
    elif edit == "codes":
        codes[-1] = 200
    if edit == "firsts":
        firsts[0] = False
    return b"".join(a.tobytes() for a in (np.packbits(firsts), steps, ids, sizes, codes))


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        ("ids", "outside its direction"),
        ("cells", "outside the grid"),
        ("codes", "class code"),
        ("firsts", "number of descriptions"),
    ],
)
def test_an_index_out_of_range_behind_an_honest_checksum_is_refused(tmp_path: Path, edit: str, match: str) -> None:
    spec = fixture_payloads(**GRID)[0]["description_grid"]  # type: ignore[arg-type]
    _refused(_written(tmp_path, zlib.compress(_raw(spec, edit)), {}), match)


def test_a_corrupt_stream_is_refused(tmp_path: Path) -> None:
    blob = bytearray(fixture_payloads(**GRID)[2][GRID_BLOB])  # type: ignore[arg-type]
    blob[len(blob) // 2 :] = bytes(len(blob) - len(blob) // 2)
    _refused(_written(tmp_path, bytes(blob), {}), "description grid")


def test_a_stream_inflating_past_its_manifest_stops_at_the_manifest_size(tmp_path: Path) -> None:
    _refused(_written(tmp_path, zlib.compress(bytes(64 << 20)), {}), "inflated, manifest says")


def test_a_grid_declared_larger_than_the_limit_is_refused_before_anything_is_inflated(tmp_path: Path) -> None:
    fields, arrays, blobs = fixture_payloads(**GRID)  # type: ignore[arg-type]
    big = MAX_GRID_BYTES // 8 + 1
    fields["description_grid"] = {**fields["description_grid"], "rows": big, "cols": 8, "cells": big * 8}
    with pytest.raises(BundleError, match="MiB inflated"):
        write_bundle(tmp_path / "x.tolb", fields, arrays, blobs)
    assert list(tmp_path.iterdir()) == []


def test_a_format_2_grid_asks_for_a_rebuild(tmp_path: Path) -> None:
    fields, arrays, blobs = fixture_payloads(**GRID)  # type: ignore[arg-type]
    fields["description_grid"] = {**fields["description_grid"], "format": 2}
    with pytest.raises(BundleError, match=r"format 2 .*rebuild the bundle"):
        write_bundle(tmp_path / "x.tolb", fields, arrays, blobs)
