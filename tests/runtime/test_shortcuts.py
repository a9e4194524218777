"""Runtime shortcuts that must not change answers: lat/lon by tile expansion, trimming inert padding."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from export.bundle_writer import write_bundle
from tests.runtime.conftest import QUERY
from toloc_edge.bundle.reader import open_bundle
from toloc_edge.errors import BundleError
from toloc_edge.runtime import Localizer
from tools.bundle_fixture import fixture_payloads, write_fixture_bundle


def test_tile_expansion_of_lat_lon_stays_within_a_millimetre_of_the_exact_projection() -> None:
    from toloc_edge.geo import LocalFrame
    from toloc_edge.tile_geo import TileGeo

    frame = LocalFrame(60.17, 24.94)
    rng = np.random.default_rng(0)
    centres = rng.uniform(-3000, 3000, size=(50, 2))
    geo = TileGeo(frame, centres)
    for tile in range(50):
        offset = rng.uniform(-30, 30, size=2)
        lat, lon = geo.latlon(tile, offset)
        exact_xy = centres[tile] + offset
        assert np.allclose(frame.to_xy(lat, lon), exact_xy, atol=1e-3)
    tiles, offsets = list(range(20)), rng.uniform(-30, 30, size=(20, 2))
    many = geo.latlon_many(tiles, offsets)  # one array step
    few = [p for i in range(0, 20, 4) for p in geo.latlon_many(tiles[i : i + 4], offsets[i : i + 4])]  # Python floats
    assert few == many and many[3] == geo.latlon(3, offsets[3])


def test_padding_is_trimmed_only_for_causal_towers_pooled_before_it() -> None:
    from toloc_edge.learned_path import _padding_is_inert

    assert _padding_is_inert({"text_causal": True, "text_pool": "eos"})
    assert _padding_is_inert({"text_causal": True, "text_pool": "argmax"})
    assert not _padding_is_inert({"text_causal": False, "text_pool": "last"})
    assert not _padding_is_inert({"text_causal": True, "text_pool": "last"})
    assert not _padding_is_inert({})


def test_ids_without_the_exported_fixed_prefix_are_refused(localizer: Localizer) -> None:
    ids = localizer.tokenizer.encode([localizer.reader.read(QUERY).sentences])
    assert localizer.tokenizer.fixed_prefix is not None
    localizer.encode(ids)
    wrong = ids.copy()
    wrong[0, 2, 0] = wrong[0, 2, 1]
    with pytest.raises(ValueError, match="prefix"):
        localizer.encode(wrong)


def test_a_bundle_whose_tokenizer_misses_its_fixed_prefix_is_refused(tmp_path: Path) -> None:
    fields, arrays, blobs = fixture_payloads()
    loaded = Localizer(open_bundle(write_fixture_bundle(tmp_path / "plain.tolb")))
    empty = [loaded.reader.sentence(d, ()) for d in loaded.reader.directions]
    prefix = loaded.tokenizer.encode([empty])[0, :, :3]
    fields["tokenizer"] = {**fields["tokenizer"], "fixed_prefix_ids": (prefix[:, ::-1]).tolist()}
    with pytest.raises(BundleError, match="prefix"):
        write_bundle(tmp_path / "refused.tolb", fields, arrays, blobs)
    write_bundle(tmp_path / "mismatch.tolb", fields, arrays, blobs, load_check=False)
    with pytest.raises(BundleError, match="prefix"):
        Localizer.open(tmp_path / "mismatch.tolb")
    fields["tokenizer"]["fixed_prefix_ids"] = prefix.tolist()
    write_bundle(tmp_path / "match.tolb", fields, arrays, blobs)
    assert Localizer.open(tmp_path / "match.tolb").tokenizer.fixed_prefix is not None
