"""Runtime shortcuts that must not change answers: lat/lon by tile expansion, trimming inert padding."""

from __future__ import annotations

import numpy as np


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


def test_padding_is_trimmed_only_for_causal_towers_pooled_before_it() -> None:
    from toloc_edge.runtime import _padding_is_inert

    assert _padding_is_inert({"text_causal": True, "text_pool": "eos"})
    assert _padding_is_inert({"text_causal": True, "text_pool": "argmax"})
    assert not _padding_is_inert({"text_causal": False, "text_pool": "last"})
    assert not _padding_is_inert({"text_causal": True, "text_pool": "last"})
    assert not _padding_is_inert({})
