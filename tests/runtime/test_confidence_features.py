"""The confidence's features tell a terse text (one or two things a direction) from a full listing."""

from __future__ import annotations

import pytest

from toloc_edge.bundle import schema
from toloc_edge.place_search import Place, SearchResult
from toloc_edge.search_path import TERSE_NAMED_CLASSES, confidence_features


def _found(named: int) -> SearchResult:
    return SearchResult((0.0, 0.0), -6.0, 3, (Place(0.0, 0.0, 3, 0.8),), 1, 4.0, mass_near=0.7, named_classes=named)


@pytest.mark.parametrize("named", [0, 3, 5, TERSE_NAMED_CLASSES, 20])
def test_the_terse_feature_counts_how_far_a_text_falls_short(named: int) -> None:
    features = confidence_features(_found(named))
    assert len(features) == len(schema.CONFIDENCE_FEATURES)
    assert features[-1] == max(0, TERSE_NAMED_CLASSES - named)


def test_older_fits_read_a_prefix_of_the_features() -> None:
    for names in schema.USABLE_CONFIDENCE_FEATURES:
        assert tuple(schema.CONFIDENCE_FEATURES[: len(names)]) == tuple(names)
