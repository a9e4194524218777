"""One bundle contract: `bundle verify` exits 0 exactly when `localize` answers, whatever the manifest says."""

from __future__ import annotations

import collections
import copy
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from export.bundle_writer import write_bundle
from toloc_edge.errors import BundleError
from tools.bundle_fixture import fixture_payloads, write_fixture_bundle
from tools.bundle_mutations import split_manifest
from tools.manifest_edits import OK, cli_outcome, judge, manifest_edits, query_text, reseal

SEED = 20261215
SAMPLE = 160
GRID = {"grid_m": 5.0, "listing": "nearest-3"}


@pytest.fixture(scope="module")
def seed_bundle(tmp_path_factory: pytest.TempPathFactory) -> tuple[bytes, dict]:
    path = write_fixture_bundle(tmp_path_factory.mktemp("contract") / "seed.tolb", **GRID)
    data = path.read_bytes()
    return data, split_manifest(data)[0]


def _edited(manifest: dict, path: tuple, value: object) -> dict:
    out = copy.deepcopy(manifest)
    parent = out
    for key in path[:-1]:
        parent = parent[key]
    parent[path[-1]] = value
    return out


def test_sampled_manifest_edits_pass_verify_exactly_when_localize_answers(tmp_path: Path, seed_bundle: tuple) -> None:
    data, manifest = seed_bundle
    edits = manifest_edits(manifest)
    picks = np.random.default_rng(SEED).choice(len(edits), size=SAMPLE, replace=False)
    seen: collections.Counter[str] = collections.Counter()
    faults = []
    for i in picks:
        label, edited = edits[int(i)]
        path = tmp_path / "edited.tolb"
        path.write_bytes(reseal(data, edited))
        verified, localized, fault = judge(path, edited)
        seen[verified] += 1
        if fault:
            faults.append((label, verified, localized))
    assert faults == []
    assert seen[OK] > 0 and seen["exit 3"] > 0


@pytest.mark.parametrize(
    ("path", "value"),
    [
        (("templates", "directions"), ["top", "north"]),
        (("templates", "max_classes_per_hint"), -1),
        (("templates", "direction_template"), "The pose is of {semantic}."),
        (("tokenizer", "pad_id"), 10**6),
        (("tokenizer", "fixed_prefix_ids"), [[3, 4]] * 5),
        (("description_grid", "rows"), 1),
        (("description_grid", "grid_m"), 0),
        (("description_grid", "slots"), 99),
    ],
)
def test_a_resealed_manifest_the_runtime_cannot_use_fails_verify_and_localize_with_exit_3(
    tmp_path: Path, seed_bundle: tuple, path: tuple, value: object
) -> None:
    data, manifest = seed_bundle
    edited = _edited(manifest, path, value)
    bundle = tmp_path / "edited.tolb"
    bundle.write_bytes(reseal(data, edited))
    assert cli_outcome("bundle", "verify", str(bundle)) == "exit 3"
    assert cli_outcome("localize", query_text(manifest), "--bundle", str(bundle)) == "exit 3"


def test_verify_of_a_cut_direction_list_is_one_line_and_exit_3(tmp_path: Path, seed_bundle: tuple) -> None:
    data, manifest = seed_bundle
    bundle = tmp_path / "edited.tolb"
    bundle.write_bytes(reseal(data, _edited(manifest, ("templates", "directions"), ["top", "north"])))
    code = "from toloc_edge.cli import main; main()"
    done = subprocess.run(
        [sys.executable, "-c", code, "bundle", "verify", str(bundle)], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 3
    assert done.stderr.count("\n") == 1 and "templates.directions" in done.stderr


def test_writer_refuses_templates_the_runtime_cannot_read(tmp_path: Path) -> None:
    fields, arrays, blobs = fixture_payloads()
    fields["templates"]["directions"] = fields["templates"]["directions"][:2]
    with pytest.raises(BundleError, match=r"templates\.directions"):
        write_bundle(tmp_path / "x.tolb", fields, arrays, blobs)
    assert list(tmp_path.iterdir()) == []
