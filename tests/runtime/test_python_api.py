"""`from toloc_edge import Localizer`: the README's example runs as written; answers are the CLI's, in any thread."""

from __future__ import annotations

import dataclasses
import json
import re
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from tests.runtime.conftest import QUERY, REPO, run_cli

TEXTS = [QUERY, "The pose is on top of road.", "The pose is on top of grass. The pose is west of tree."]


def _readme_example() -> str:
    readme = (REPO / "README.md").read_text(encoding="utf-8")
    section = readme.split("## Using it", 1)[1]
    match = re.search(r"```python\n(.*?)```", section, re.DOTALL)
    assert match is not None, "README has no python block under '## Using it'"
    return match.group(1)


def test_readme_python_example_runs_as_written(tmp_path: Path) -> None:
    done = subprocess.run(
        [sys.executable, "-c", _readme_example()], capture_output=True, text=True, cwd=tmp_path, timeout=120
    )
    assert done.returncode == 0, done.stderr
    first, *steps = done.stdout.splitlines()
    lat, lon, confidence, read_as = first.split(" ", 3)
    assert abs(float(lat) - 60.17) < 0.02 and abs(float(lon) - 24.94) < 0.04  # inside the shipped Helsinki map
    assert 0.0 < float(confidence) < 1.0
    assert read_as.startswith("read as: on top of road; north: building; west: nothing")
    assert len(steps) == 2  # one line per step of the walk


def test_the_public_names_come_from_the_package_root() -> None:
    import toloc_edge
    from toloc_edge.runtime import Answer, Localizer

    assert toloc_edge.Localizer is Localizer and toloc_edge.Answer is Answer
    with pytest.raises(AttributeError):
        _ = toloc_edge.Nowhere  # type: ignore[attr-defined]


def test_an_answer_is_frozen_and_its_dict_is_the_cli_json(bundle_path: Path) -> None:
    from toloc_edge import Localizer

    answer = Localizer.open(bundle_path).localize(QUERY)
    with pytest.raises(dataclasses.FrozenInstanceError):
        answer.lat_deg = 0.0  # type: ignore[misc]
    done = run_cli("localize", QUERY, "--bundle", str(bundle_path), "--json")
    assert answer.to_dict() == json.loads(done.stdout)


def test_a_batch_answers_as_one_by_one_and_threads_change_nothing(bundle_path: Path) -> None:
    from toloc_edge import Localizer

    localizer = Localizer.open(bundle_path)
    one_by_one = [localizer.localize(t).to_dict() for t in TEXTS]
    assert [a.to_dict() for a in localizer.localize_batch(TEXTS)] == one_by_one
    with ThreadPoolExecutor(max_workers=4) as pool:
        threaded = list(pool.map(lambda t: localizer.localize(t).to_dict(), TEXTS * 8))
    assert threaded == one_by_one * 8


def test_open_without_a_shipped_bundle_names_the_fix(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    from toloc_edge import Localizer, shipped
    from toloc_edge.errors import BundleError

    monkeypatch.setattr(shipped, "DEFAULT_BUNDLE", tmp_path / "absent.tolb")
    with pytest.raises(BundleError, match="--bundle"):
        Localizer.open()
