"""What the verbs print: one compact JSON object (`--json`), per-query detail only with `--per-query`."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import typer

# Report keys holding one value per query: kept in --out files (the report reads them), on stdout only if asked.
PER_QUERY_KEYS = frozenset({"errors_m", "confidence_features", "within_10m", "walk_answers", "walk_positions"})
PER_QUERY_OPT = typer.Option(False, "--per-query", help="With --json: keep each query's detail (errors, features).")


def json_line(record: dict[str, Any]) -> str:
    """One compact JSON object on one line, keys sorted, so output is stable and one `json.loads` reads it."""
    return json.dumps(record, sort_keys=True)


def without_per_query(report: dict[str, Any]) -> dict[str, Any]:
    """The report without its per-query lists."""
    return {k: v for k, v in report.items() if k not in PER_QUERY_KEYS}


def emit_report(
    report: dict[str, Any],
    as_json: bool,
    out: Path | None,
    fmt: Callable[[dict[str, Any]], str],
    per_query: bool = False,
) -> None:
    """Save the whole report to `out` (indented JSON), then print one compact JSON line or the words of `fmt`."""
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(report, sort_keys=True, indent=2) + "\n", encoding="utf-8")
    if as_json:
        typer.echo(json_line(report if per_query else without_per_query(report)))
    else:
        typer.echo(fmt(report))
