"""Answers and walks as GeoJSON (RFC 7946: WGS84 longitude, latitude), to drop on any map rather than read.

An answer is a FeatureCollection: the answer point and each place that fits, with their probabilities. A walk is
one too: a line through every step's answer, each step's answer as a point (its confidence, whether it was lost)
and the final belief's places with their shares.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from toloc_edge.answer import Answer
    from toloc_edge.place_search import Place
    from toloc_edge.walk_path import WalkStep

# 7 decimals of a degree: about 1 cm, below any answer's precision
_DIGITS = 7


def _point(lat_deg: float, lon_deg: float) -> dict[str, Any]:
    return {"type": "Point", "coordinates": [round(lon_deg, _DIGITS), round(lat_deg, _DIGITS)]}


def _feature(geometry: dict[str, Any], properties: dict[str, Any]) -> dict[str, Any]:
    return {"type": "Feature", "geometry": geometry, "properties": properties}


def answer_geojson(answer: Answer) -> dict[str, Any]:
    """One answer: its point (what answered it, the confidence) and, for the search, every place reported with
    its share of the probability and the grid positions it covers."""
    found = answer.search
    features = [
        _feature(
            _point(answer.lat_deg, answer.lon_deg),
            {
                "kind": "answer",
                "answered_by": answer.answered_by,
                "confidence_10m": answer.confidence_10m,
                "places_fitting_equally": None if found is None else found.place_count,
                "spread_m": None if found is None else round(found.spread_m, 1),
            },
        )
    ]
    if found is not None:
        features += _place_features(found.places, answer.place_latlon)
    return {"type": "FeatureCollection", "features": features}


def walk_geojson(steps: Sequence[WalkStep]) -> dict[str, Any]:
    """A walk: the line through its answers, each step's answer, and the last step's places with their shares."""
    if not steps:
        return {"type": "FeatureCollection", "features": []}
    features = []
    if len(steps) > 1:
        line = [[round(s.lon_deg, _DIGITS), round(s.lat_deg, _DIGITS)] for s in steps]
        features.append(_feature({"type": "LineString", "coordinates": line}, {"kind": "walk", "steps": len(steps)}))
    for s in steps:
        features.append(
            _feature(
                _point(s.lat_deg, s.lon_deg),
                {
                    "kind": "step",
                    "step": s.step,
                    "confidence_10m": round(s.confidence_10m, 4),
                    "lost": s.lost,
                    "places_fitting": s.place_count,
                },
            )
        )
    features += _place_features(steps[-1].places, steps[-1].place_latlon)
    return {"type": "FeatureCollection", "features": features}


def _place_features(places: Sequence[Place], latlon: Sequence[tuple[float, float]]) -> list[dict[str, Any]]:
    """Point features of places that still fit (an answer's, or a walk's last belief), best first."""
    return [
        _feature(_point(lat, lon), {"kind": "place", "rank": rank, "share": round(p.share, 4), "positions": p.cells})
        for rank, (p, (lat, lon)) in enumerate(zip(places, latlon, strict=True), start=1)
    ]
