"""A bundle exported with a description grid: the grid is the generator's output, and re-ranking uses it."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from export.export_bundle import build_bundle
from maps.oracle import describe_positions
from tests.export.crop_model import crop_dataset_and_checkpoint
from toloc_edge.bundle.reader import open_bundle
from toloc_edge.runtime import Localizer

GRID_M = 4.0


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory) -> dict:
    root = tmp_path_factory.mktemp("rerank")
    dataset, checkpoint = crop_dataset_and_checkpoint(root)
    build_bundle(checkpoint, root / "ds", root / "tiny.tolb", split="all", rerank_grid_m=GRID_M)
    return {"dataset": dataset, "bundle": root / "tiny.tolb"}


def test_bundle_grid_holds_the_generators_descriptions_inside_its_tiles(exported: dict) -> None:
    with open_bundle(exported["bundle"]) as bundle:
        lookup = Localizer(bundle, threads=1).lookup()
        centres = bundle.array("tile_centres_xy")
    rng = np.random.default_rng(0)
    rows = rng.integers(0, lookup.codes.shape[0], 200)
    cols = rng.integers(0, lookup.codes.shape[1], 200)
    xy = np.stack([lookup.x_min_m + (cols + 0.5) * GRID_M, lookup.y_max_m - (rows + 0.5) * GRID_M], axis=1)
    inside = (np.abs(xy[:, None, :] - centres[None, :, :]).max(axis=-1) <= 25.0).any(axis=1)
    assert 10 < inside.sum() < len(xy)
    expected = describe_positions(exported["dataset"], xy[inside])
    assert np.array_equal(lookup.codes[rows[inside], cols[inside]], expected)
    assert not lookup.codes[rows[~inside], cols[~inside]].any()


def test_reranking_over_every_tile_finds_most_queries_within_ten_metres(exported: dict) -> None:
    queries = exported["dataset"].queries("val")
    with open_bundle(exported["bundle"]) as bundle:
        localizer = Localizer(bundle, threads=1)
        every_tile = np.arange(bundle.num_tiles)
        errors = []
        for q in queries:
            verified = localizer.verify(localizer.reader.read(" ".join(q.hints)), every_tile)
            assert verified is not None
            errors.append(np.hypot(*np.subtract(verified.position_xy, q.position_xy)))
    assert np.mean(np.asarray(errors) <= 10.0) >= 0.5


def test_cli_says_which_answered_and_the_flag_turns_reranking_off(exported: dict) -> None:
    text = " ".join(exported["dataset"].queries("val")[0].hints)
    base = [sys.executable, "-m", "toloc_edge", "localize", text, "--bundle", str(exported["bundle"]), "--json"]
    on = json.loads(subprocess.run(base, capture_output=True, text=True, check=True, timeout=60).stdout)
    off = json.loads(
        subprocess.run([*base, "--no-rerank"], capture_output=True, text=True, check=True, timeout=60).stdout
    )
    assert on["answered_by"] == "rerank" and "verified" in on
    assert off["answered_by"] == "toa" and "verified" not in off
