"""A large int8 d_O stays int8 in the Localizer: the mapped rows themselves are scanned, with the same top-K."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from export.bundle_payload import descriptors_int8
from export.bundle_writer import write_bundle
from toloc_edge import retrieval
from toloc_edge.retrieval import UnitRows
from toloc_edge.runtime import Localizer
from tools.bundle_fixture import fixture_payloads

QUERIES = [
    "The pose is on top of road. The pose is north of building.",
    "The pose is on top of grass. The pose is east of tree and bench.",
]


@pytest.fixture
def int8_bundle(tmp_path: Path) -> Path:
    fields, arrays, blobs = fixture_payloads()
    arrays["d_O"] = descriptors_int8(arrays["d_O"])
    write_bundle(tmp_path / "i8.tolb", fields, arrays, blobs)
    return tmp_path / "i8.tolb"


def test_a_large_int8_d_o_is_scanned_as_mapped_with_the_widened_top_k(
    int8_bundle: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    widened = Localizer.open(int8_bundle)
    want = [widened.localize(q, top_k_tiles=4, method="toa").to_dict() for q in QUERIES]
    assert isinstance(widened.d_o, np.ndarray)
    monkeypatch.setattr(retrieval, "INT8_MIN_ROWS", 1)  # the fixture's 6 tiles count as a large database
    kept = Localizer.open(int8_bundle)
    got = [kept.localize(q, top_k_tiles=4, method="toa").to_dict() for q in QUERIES]
    assert isinstance(kept.d_o, UnitRows) and kept.scan.uses_int8
    assert np.shares_memory(kept.d_o.stored, kept.bundle.array("d_O"))
    assert [a["candidates"] for a in got] == [a["candidates"] for a in want]
    np.testing.assert_array_equal(kept.d_o[np.arange(6)], widened.d_o)
