"""`toloc-edge report`: docs/RESULTS.md from the evaluation JSON (needs the [train] extra for the figures)."""

from __future__ import annotations

from pathlib import Path

import typer

from toloc_edge.commands.heartbeat import Heartbeat
from toloc_edge.commands.lazy import import_build_module


def report(
    results: Path = typer.Option(Path("docs/results"), "--results", help="Folder of eval_/oracle_/bench_ JSON."),
    out: Path = typer.Option(
        ..., "--out", help="Markdown file to write, figures beside it (the repository's is docs/RESULTS.md)."
    ),
) -> None:
    """Write the paper's tables with our rows, the error CDF, example tiles and the runtime table."""
    report_mod = import_build_module("export.report", "train")
    with Heartbeat("report"):
        report_mod.write_results(results, out)
    typer.echo(str(out))
