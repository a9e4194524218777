"""Shared fixtures for the map side: a small real crop of Helsinki built once per session."""

from __future__ import annotations

from pathlib import Path

import pytest

from maps.build import BuildOptions, build_dataset

CROP = Path(__file__).resolve().parents[1] / "data" / "helsinki_crop.osm.pbf"


@pytest.fixture(scope="session")
def crop_dataset_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The Helsinki crop built with a 10 m stride and seed 0."""
    out = tmp_path_factory.mktemp("crop") / "ds"
    build_dataset(CROP, out, BuildOptions(stride_m=10.0, seed=0))
    return out
