"""The shipped model package as the runtime wheel carries it: without model.safetensors, still all `bundle build`
needs; only loading the weights (torch) refuses it, in one line."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from export.package_reader import DEFAULT_PACKAGE_DIR, MAP_TOWER_GRAPH, TEXT_GRAPH, WEIGHTS, read_model_package
from toloc_edge.errors import InputFileError


@pytest.fixture()
def without_weights(tmp_path: Path) -> Path:
    copy = tmp_path / "package"
    shutil.copytree(DEFAULT_PACKAGE_DIR, copy)
    (copy / WEIGHTS).unlink()
    return copy


def test_a_package_without_its_weights_still_gives_bundle_build_its_graphs(without_weights: Path) -> None:
    package = read_model_package(without_weights)
    for name in (MAP_TOWER_GRAPH, TEXT_GRAPH):
        assert package.graph(name) == (DEFAULT_PACKAGE_DIR / name).read_bytes()


def test_weights_that_are_present_are_still_checked(without_weights: Path) -> None:
    (without_weights / WEIGHTS).write_bytes((DEFAULT_PACKAGE_DIR / WEIGHTS).read_bytes()[:-1])
    with pytest.raises(InputFileError, match="sha256"):
        read_model_package(without_weights)


def test_loading_the_model_from_a_package_without_weights_is_one_line(without_weights: Path) -> None:
    pytest.importorskip("torch")
    from export.model_package import load_package_model

    with pytest.raises(InputFileError, match=f"has no {WEIGHTS}.*pip install -e") as refused:
        load_package_model(without_weights)
    assert "\n" not in str(refused.value)
