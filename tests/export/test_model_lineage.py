"""The model card names every training run behind a checkpoint, following each run's --init-from."""

from __future__ import annotations

import json
from pathlib import Path

from export.model_card import lineage_sentence
from export.model_package import training_lineage


def _run(folder: Path, minutes: float, lr: float, init_from: Path | None) -> Path:
    folder.mkdir()
    options = {"minutes": minutes, "lr": lr, "seed": 0, "pr_share": 0.0, "init_from": init_from and str(init_from)}
    (folder / "run.json").write_text(json.dumps({"cities": ["helsinki"], "options": options}))
    return folder / "best.pt"


def test_lineage_follows_init_from_newest_first_and_stops_where_no_run_json_is(tmp_path: Path) -> None:
    first = _run(tmp_path / "main", 50.0, 5e-4, tmp_path / "nowhere" / "best.pt")
    second = _run(tmp_path / "cont", 14.0, 1.5e-4, first)
    third = _run(tmp_path / "cont2", 30.0, 1e-4, second)
    runs = training_lineage(third)
    assert [r["checkpoint"] for r in runs] == [str(third), str(second), str(first)]
    assert [r["minutes"] for r in runs] == [30.0, 14.0, 50.0]
    sentence = lineage_sentence({"lineage": runs})
    assert "3 runs" in sentence and sentence.index("cont2") < sentence.index("main")


def test_a_single_run_needs_no_lineage_sentence(tmp_path: Path) -> None:
    only = _run(tmp_path / "main", 50.0, 5e-4, None)
    assert len(training_lineage(only)) == 1 and lineage_sentence({"lineage": training_lineage(only)}) == ""


def test_a_run_started_from_a_model_package_continues_with_the_packages_own_lineage(tmp_path: Path) -> None:
    from export.package_reader import DEFAULT_PACKAGE_DIR, read_model_package

    recorded = read_model_package(DEFAULT_PACKAGE_DIR).config["training"]["lineage"]
    cont = _run(tmp_path / "cont3", 15.0, 5e-5, DEFAULT_PACKAGE_DIR)
    runs = training_lineage(cont)
    assert runs[0]["checkpoint"] == str(cont) and runs[1:] == recorded and len(recorded) >= 1
    assert runs[0]["init_from_package"] == str(DEFAULT_PACKAGE_DIR)
    assert "started from the package" in lineage_sentence({"lineage": runs})


def test_the_lineage_recorded_when_a_run_started_from_a_package_wins_over_the_package_today(tmp_path: Path) -> None:
    """`model package` may overwrite the very package a run started from: the run's record says what it was."""
    from export.package_reader import DEFAULT_PACKAGE_DIR

    cont = _run(tmp_path / "cont3", 15.0, 5e-5, DEFAULT_PACKAGE_DIR)
    run = json.loads((cont.parent / "run.json").read_text())
    earlier = [{"checkpoint": "runs/cont2/best.pt", "minutes": 30.0, "lr": 1e-4}]
    (cont.parent / "run.json").write_text(json.dumps({**run, "init_package_lineage": earlier}))
    assert training_lineage(cont)[1:] == earlier
