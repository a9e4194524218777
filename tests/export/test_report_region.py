"""RESULTS.md's region sections: the projection's figures follow from the build records and region benches it
reads (linear in mapped km2), and a section is left out while its files do not exist."""

from __future__ import annotations

import json
from pathlib import Path

from export.report_region import TOWNS, four_towns_table, projection_table, region_walks_table


def _bench(shards: list[str], alone_p50: float, exhaustive_p50: float, bounded_p50: float) -> dict:
    summary = {"sr10": 90.0, "ece_10m": 0.02, "mean_confidence_10m": 0.9, "p99_ms": 2 * alone_p50}
    region = {
        **summary,
        "answering_shards": {"default": 9, "monaco": 1},
        "queries_with_several_shards_fitting": 1,
        "searched_shards_mean": 1.2,
    }
    return {
        "command": "python -m tools.region_bench",
        "helsinki": {**summary, "p50_ms": alone_p50},
        "region": {
            **region,
            "p50_ms": bounded_p50,
            "p99_ms": 2 * bounded_p50,
            "open_index_ms": 0.3,
            "answers_other_than_exhaustive": 0,
        },
        "region_exhaustive": {**region, "p50_ms": exhaustive_p50, "p99_ms": 2 * exhaustive_p50},
        "ratios": {
            "sr10_region_over_helsinki": 1.0,
            "p50_region_over_helsinki": 1.1,
            "p99_region_over_helsinki": 1.1,
            "p50_exhaustive_over_helsinki": 1.6,
            "p99_exhaustive_over_helsinki": 1.6,
            "sr10_points_bound_minus_exhaustive": 0.0,
        },
        "shards": [{"file": f"runs/{name}.tolb", "bytes": 50_000_000} for name in shards],
        "queries": {"count": 10, "hints": "the five joined"},
        "machine": {"cpu": "test cpu", "cores": "2", "uptime_before": "up, load average: 1.50, 1.00, 0.50"},
    }


def _results(folder: Path) -> Path:
    """Four towns of 1 km2 each, each built in 900 CPU-s into 250 MB (50 MB as region shards); the region of all
    four (3 km2 more than Helsinki alone) answers in 10 + 3 * 2 ms searching every shard, 10 + 3 * 1 / 3 ms with the
    bound first, kept --near Helsinki in 11 ms."""
    for town in TOWNS:
        record = {
            "command": f"toloc-edge bundle build maps/data/{town}.osm.pbf --out town.tolb",
            "user_s": 800.0,
            "system_s": 100.0,
            "report": {"mapped_km2": 1.0, "bundle_bytes": 250_000_000},
        }
        (folder / f"bundle_build_{town}.json").write_text(json.dumps(record))
    bench = _bench(["default", "monaco", "kotka", "boras"], 10.0, 16.0, 11.0)
    (folder / "region_four_towns.json").write_text(json.dumps(bench))
    near = {
        "command": "python -m tools.region_near_bench",
        "radius_km": 5.0,
        "answering_shards": {"default": 10},
        "queries": {"count": 10},
        "machine": bench["machine"],
        "helsinki": {"p50_ms": 10.0, "p99_ms": 20.0},
        "near": {"p50_ms": 11.0, "p99_ms": 21.0},
    }
    (folder / "region_four_towns_near.json").write_text(json.dumps(near))
    return folder


def test_the_projection_is_linear_in_mapped_area_from_the_measured_figures(tmp_path: Path) -> None:
    rows = [line for line in projection_table(_results(tmp_path)) if line.startswith("| 1")]
    assert rows == [
        "| 100 | 25.0 | 25.0 | 5.0 | 208 / 416 | 43 / 86 | 11.0 / 21.0 |",
        "| 1,000 | 250.0 | 250.0 | 50.0 | 2,008 / 4,016 | 343 / 686 | 11.0 / 21.0 |",
        "| 10,000 | 2,500.0 | 2,500.0 | 500.0 | 20,008 / 40,016 | 3,343 / 6,686 | 11.0 / 21.0 |",
    ]


def test_region_sections_are_left_out_without_their_files(tmp_path: Path) -> None:
    assert four_towns_table(tmp_path) == [] and projection_table(tmp_path) == []
    (_results(tmp_path) / "bundle_build_boras.json").unlink()
    assert projection_table(tmp_path) == [] and four_towns_table(tmp_path)[0] == "## Four towns as one region"


def test_the_four_town_table_shows_the_exhaustive_scan_beside_the_bound(tmp_path: Path) -> None:
    lines = four_towns_table(_results(tmp_path))
    assert any(line.startswith("| four-town region, `--exhaustive` | 90.00") for line in lines)
    assert any("1.20 of 4 with the bound" in line and "0 of 10" in line for line in lines)


def _walk_row(sr10: float, elsewhere: float, shards: float) -> dict:
    return {
        "sr10": sr10,
        "ece_10m": 0.03,
        "mean_confidence_10m": sr10 / 100,
        "answered_elsewhere_share": elsewhere,
        "shards_in_play_mean": shards,
        "step_ms_p50": 5.0,
    }


def test_the_region_walk_table_puts_each_step_count_alone_and_over_the_region(tmp_path: Path) -> None:
    assert region_walks_table(tmp_path) == []
    bench = {
        "command": "python -m tools.region_walk_bench",
        "walks": 20,
        "observer": "casual",
        "helsinki_alone": {"1": _walk_row(60.0, 0.0, 1.0), "3": _walk_row(95.0, 0.0, 1.0)},
        "region": {"1": _walk_row(50.0, 0.25, 3.5), "3": _walk_row(95.0, 0.0, 1.2)},
        "region_single_query_sr10": 50.0,
        "machine": {"cpu": "test cpu", "cores": "2", "uptime_before": "up, load average: 1.50, 1.00, 0.50"},
    }
    (tmp_path / "region_walks_four_towns.json").write_text(json.dumps(bench))
    rows = [line for line in region_walks_table(tmp_path) if line.startswith("| 1 ") or line.startswith("| 3 ")]
    assert rows == [
        "| 1 | Helsinki alone | 60.0 | 0.0300 | 0.600 | 0.0 % | 1.00 | 5.0 |",
        "| 1 | four-town region | 50.0 | 0.0300 | 0.500 | 25.0 % | 3.50 | 5.0 |",
        "| 3 | Helsinki alone | 95.0 | 0.0300 | 0.950 | 0.0 % | 1.00 | 5.0 |",
        "| 3 | four-town region | 95.0 | 0.0300 | 0.950 | 0.0 % | 1.20 | 5.0 |",
    ]
