"""`toloc-edge report`: docs/RESULTS.md from the evaluation JSON (needs the [train] extra for the figures)."""

from __future__ import annotations

from pathlib import Path

import click

from toloc_edge.commands.heartbeat import Heartbeat
from toloc_edge.commands.lazy import import_build_module
from toloc_edge.commands.params import PATH


@click.command("report")
@click.option("--results", type=PATH, default=Path("docs/results"), help="Folder of eval_/oracle_/bench_ JSON.")
@click.option("--out", type=PATH, default=Path("docs/RESULTS.md"), help="Markdown file to write (figures beside it).")
def report(results: Path, out: Path) -> None:
    """Write the paper's tables with our rows, the error CDF, example tiles and the runtime table."""
    report_mod = import_build_module("export.report", "train")
    with Heartbeat("report"):
        report_mod.write_results(results, out)
    click.echo(str(out))
