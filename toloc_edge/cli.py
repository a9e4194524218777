"""The `toloc-edge` command line: runtime verbs and lazily imported build verbs."""

from __future__ import annotations

import sys

import typer

from toloc_edge import __version__
from toloc_edge.commands import (
    bundle_build_cmd,
    bundle_cmd,
    calibrate_cmd,
    export_cmd,
    maps_cmd,
    model_cmd,
    oracle_cmd,
    report_cmd,
    runtime_cmd,
    train_cmd,
)
from toloc_edge.commands.defaults import show_every_default
from toloc_edge.errors import UserError

app = typer.Typer(
    name="toloc-edge",
    help="Offline text-to-OpenStreetMap localization on CPU.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    context_settings={"help_option_names": ["-h", "--help"]},  # inherited by every subcommand
)
app.add_typer(maps_cmd.app, name="maps")
app.command("oracle")(oracle_cmd.oracle)
app.command("report")(report_cmd.report)
bundle_cmd.app.command("build")(bundle_build_cmd.build)
bundle_cmd.app.command("calibrate")(calibrate_cmd.calibrate)
app.add_typer(bundle_cmd.app, name="bundle")
app.command("export")(export_cmd.export)
app.add_typer(model_cmd.app, name="model")
runtime_cmd.register(app)
app.command("train")(train_cmd.train)
app.command("evaluate")(train_cmd.evaluate)


def _version_callback(value: bool) -> None:
    if value:
        typer.echo(f"toloc-edge {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", callback=_version_callback, is_eager=True, help="Show version."),
) -> None:
    """Offline text-to-OpenStreetMap localization on CPU."""


def main() -> None:
    """Entry point: click reports usage errors (exit 2); user errors become one line on stderr and their code."""
    command = typer.main.get_command(app)
    show_every_default(command)
    try:
        command(prog_name="toloc-edge")
    except UserError as exc:
        typer.echo(f"error: {exc}", err=True)
        sys.exit(exc.exit_code)
