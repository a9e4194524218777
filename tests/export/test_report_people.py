"""RESULTS.md's table of every query: each observer's default-path row beside its oracle on the same queries, and
no oracle figure where none was measured for those queries."""

from __future__ import annotations

import json
from pathlib import Path

from export.report_people import every_query_table


def _row(observer: str, queries: int, sr10: float) -> dict:
    return {
        "observer": observer,
        "queries": queries,
        "SR@5m": sr10 - 10.0,
        "SR@10m": sr10,
        "SR@25m": sr10 + 2.0,
        "ece_10m": 0.02,
        "ece_if_calibrated": 0.01,
    }


def test_each_row_stands_beside_its_oracle_on_the_same_queries(tmp_path: Path) -> None:
    default = {"rows": [_row("mix", 4356, 81.84), _row("full", 4356, 92.49)]}
    oracle = {"rows": [_row("mix", 4356, 83.54), _row("full", 600, 92.2)]}  # the full oracle: other queries
    (tmp_path / "observers_all_helsinki.json").write_text(json.dumps(default))
    (tmp_path / "observers_all_helsinki_oracle.json").write_text(json.dumps(oracle))
    rows = {line.split(" | ")[1]: line for line in every_query_table(tmp_path) if line.startswith("| Helsinki")}
    assert rows["mix"].endswith("| 83.54 | 0.980 |")
    assert rows["full"].endswith("| - | - |")


def test_without_an_oracle_file_the_rows_say_so(tmp_path: Path) -> None:
    (tmp_path / "observers_all_monaco.json").write_text(json.dumps({"rows": [_row("casual", 4000, 47.0)]}))
    (line,) = [line for line in every_query_table(tmp_path) if line.startswith("| Monaco")]
    assert line.endswith("| - | - |")
