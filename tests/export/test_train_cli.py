"""`toloc-edge train` then `toloc-edge evaluate` end to end on a small real crop of Helsinki (1 torch thread)."""

from __future__ import annotations

import itertools
import json
from pathlib import Path
from types import SimpleNamespace

import pytest
from typer.testing import CliRunner

from export import train_generator
from export.checkpoint import read_checkpoint
from maps.build import BuildOptions, build_dataset
from maps.dataset import load_dataset
from toloc_edge.cli import build_app

CROP = Path(__file__).resolve().parents[1] / "data" / "helsinki_crop.osm.pbf"


@pytest.fixture(scope="module")
def crop_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("crop") / "ds"
    build_dataset(CROP, out, BuildOptions(stride_m=20.0, seed=0))
    return out


def test_train_from_queries_then_evaluate_reports_every_metric_with_the_split_database(
    crop_dir: Path, tmp_path: Path
) -> None:
    runner = CliRunner()
    run = tmp_path / "run"
    trained = runner.invoke(
        build_app(),
        [
            "train",
            "--data",
            str(crop_dir),
            "--out",
            str(run),
            "--from-queries",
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
        build_app(),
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


def test_generator_training_writes_the_curve_and_best_checkpoint_that_evaluate_reads(
    crop_dir: Path, tmp_path: Path
) -> None:
    runner = CliRunner()
    run = tmp_path / "gen"
    args = ["train", "--data", str(crop_dir), "--out", str(run), "--batch-size", "16", "--val-queries", "16",
            "--eval-every", "64", "--warmup-steps", "2", "--threads", "1"]  # fmt: skip
    trained = runner.invoke(build_app(), [*args, "--samples", "256"])
    assert trained.exit_code == 0, trained.output
    assert "estimated" in trained.stderr and "train: done in" in trained.stderr  # progress on stderr, then done
    records = [json.loads(line) for line in trained.stdout.splitlines() if line.startswith('{"')]
    curve = [json.loads(line) for line in (run / "curve.jsonl").read_text().splitlines()]
    assert curve == records[:-1]
    seen = [r["samples_seen"] for r in curve]
    assert seen == sorted(seen) and seen[-1] == 256
    assert {r["stage"] for r in curve} == {"pr", "joint"} and curve[-1]["stage"] == "joint"
    assert all(r["hints_at_context_limit"] == 0 for r in curve)
    assert records[-1]["checkpoint"] == str(run / "best.pt") and (run / "last.pt").is_file()
    run_info = json.loads((run / "run.json").read_text())
    assert run_info["context_length"] > run_info["tokens_per_hint"]["val_split"]["max"]

    evaluated = runner.invoke(build_app(), ["evaluate", str(run / "best.pt"), "--data", str(crop_dir), "--json"])
    assert evaluated.exit_code == 0, evaluated.output
    assert json.loads(evaluated.stdout)["method"] == "TOA"


def test_minutes_budget_stops_before_the_sample_count_with_a_checkpoint(
    crop_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The run's clock moves one second at every reading, so the 3 s budget ends after at most three steps on any
    # machine, however fast or slow it really is.
    ticks = itertools.count()
    monkeypatch.setattr(train_generator, "time", SimpleNamespace(perf_counter=lambda: float(next(ticks))))
    run = tmp_path / "budget"
    args = ["train", "--data", str(crop_dir), "--out", str(run), "--batch-size", "16", "--val-queries", "16",
            "--eval-every", "64", "--threads", "1", "--samples", "10000000", "--minutes", "0.05",
            "--text-layers", "1", "--observed-share", "0.5"]  # fmt: skip
    trained = CliRunner().invoke(build_app(), args)
    assert trained.exit_code == 0, trained.output
    curve = [json.loads(line) for line in (run / "curve.jsonl").read_text().splitlines()]
    assert 0 < curve[-1]["samples_seen"] <= 3 * 16 and (run / "last.pt").is_file()
    assert read_checkpoint(run / "last.pt")["config"]["text_layers"] == 1
    run_info = json.loads((run / "run.json").read_text())
    assert run_info["observed_share"] == 0.5 and ["casual"] in run_info["observer_family"]


def test_generator_refuses_an_observed_share_outside_zero_to_one(crop_dir: Path, tmp_path: Path) -> None:
    result = CliRunner().invoke(
        build_app(), ["train", "--data", str(crop_dir), "--out", str(tmp_path), "--observed-share", "1.5"]
    )
    assert result.exit_code != 0 and "--observed-share" in result.output + str(result.exception)


def test_train_refuses_a_text_tower_without_layers(crop_dir: Path, tmp_path: Path) -> None:
    result = CliRunner().invoke(
        build_app(), ["train", "--data", str(crop_dir), "--out", str(tmp_path), "--text-layers", "0"]
    )
    assert result.exit_code != 0 and "--text-layers" in result.output + str(result.exception)


def test_generator_refuses_a_batch_that_is_not_whole_groups(crop_dir: Path, tmp_path: Path) -> None:
    result = CliRunner().invoke(
        build_app(), ["train", "--data", str(crop_dir), "--out", str(tmp_path), "--batch-size", "6"]
    )
    assert result.exit_code != 0 and "multiple of 4" in str(result.exception)
