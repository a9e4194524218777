"""`toloc-edge train` then `toloc-edge evaluate` end to end on a small real crop of Helsinki (1 torch thread)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from maps.build import BuildOptions, build_dataset
from maps.dataset import load_dataset
from toloc_edge.cli import app

CROP = Path(__file__).resolve().parents[1] / "data" / "helsinki_crop.osm.pbf"


@pytest.fixture(scope="module")
def crop_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("crop") / "ds"
    build_dataset(CROP, out, BuildOptions(stride_m=20.0, seed=0))
    return out


def test_train_then_evaluate_reports_every_metric_with_the_split_database(crop_dir: Path, tmp_path: Path) -> None:
    runner = CliRunner()
    run = tmp_path / "run"
    trained = runner.invoke(
        app,
        [
            "train",
            "--data",
            str(crop_dir),
            "--out",
            str(run),
            "--epochs-pr",
            "1",
            "--epochs-joint",
            "1",
            "--steps-per-epoch",
            "2",
            "--batch-size",
            "8",
            "--val-queries",
            "16",
            "--threads",
            "1",
        ],
    )
    assert trained.exit_code == 0, trained.output
    epochs = [json.loads(line) for line in trained.stdout.splitlines() if line.startswith('{"')]
    assert [e.get("stage") for e in epochs[:2]] == ["pr", "joint"]
    assert "peak_rss_mib" in epochs[-1] and (run / "last.pt").is_file()

    result_file = tmp_path / "eval.json"
    evaluated = runner.invoke(
        app,
        [
            "evaluate",
            str(run / "last.pt"),
            "--data",
            str(crop_dir),
            "--split",
            "val",
            "--json",
            "--with-pr-only",
            "--out",
            str(result_file),
        ],
    )
    assert evaluated.exit_code == 0, evaluated.output
    report = json.loads(evaluated.stdout)
    assert report == json.loads(result_file.read_text())
    ds = load_dataset(crop_dir)
    assert report["Z"] == len(ds.tile_ids("val")) and report["queries"] == len(ds.queries("val"))
    for row in (report, report["pr_only"]):
        for key in ("R@1_eta10m", "R@10_eta25m", "SR@5m", "SR@25m", "LE@5%", "LE@25%"):
            assert key in row
        assert row["R@1_eta25m"] <= row["R@5_eta25m"] <= row["R@10_eta25m"]
    assert report["method"] == "TOA"
