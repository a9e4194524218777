"""`bench` reports carry every figure with the machine beside it (shape only: timings are never asserted)."""

from __future__ import annotations

import json
from pathlib import Path

from export.bench_scaling import scaling_report
from tests.runtime.conftest import run_cli
from toloc_edge.bench import bench_report, synthetic_queries
from toloc_edge.runtime import Localizer


def test_bench_report_has_load_first_query_stage_percentiles_and_machine(bundle_path: Path) -> None:
    report = bench_report(bundle_path, *synthetic_queries(bundle_path, 12), [1])
    run = report["runs"][0]
    assert run["threads"] == 1 and run["queries_timed"] == 12
    assert set(run["warm_ms"]) == {
        "hints",
        "tokenize",
        "text_graph",
        "retrieval",
        "search",
        "toa",
        "joined_graph",
        "learned",
        "total",
    }
    assert set(run["warm_ms"]["total"]) == {"p50", "p95", "p99", "mean"}
    assert {"cpu", "onnxruntime", "numpy", "cores_available"} <= set(report["machine"])
    assert "median_s" in report["cold_cli_first_answer"] and report["peak_rss_mib"] > 0


def test_scaling_report_says_its_descriptors_are_synthetic(localizer: Localizer) -> None:
    report = scaling_report(localizer, sizes=(500,))
    assert "synthetic" in report["data"]
    row = report["rows"][0]
    assert row["Z"] == 500 and row["int8_bytes"] < row["fp32_bytes"]
    sizes = report["bundle_bytes_per_tile"]
    assert sizes["int8"] < sizes["fp16"] < sizes["fp32"]


def test_bench_cli_saves_the_json_it_prints(bundle_path: Path, tmp_path: Path) -> None:
    out = tmp_path / "bench.json"
    done = run_cli(
        "bench",
        "--bundle",
        str(bundle_path),
        "--queries",
        "10",
        "--threads",
        "1",
        "--json",
        "--out",
        str(out),
    )
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout) == json.loads(out.read_text())
