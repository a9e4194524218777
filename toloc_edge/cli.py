"""The `toloc-edge` command line: runtime verbs and lazily imported build verbs."""

from __future__ import annotations

import importlib
import os
import sys
import traceback

import typer

from toloc_edge import __version__
from toloc_edge.commands.defaults import show_every_default
from toloc_edge.errors import UserError

# `--debug` or TOLOC_DEBUG=1 (any value but empty or 0): show the traceback behind a one-line error
DEBUG_ENV = "TOLOC_DEBUG"
_debug = {"on": False}

# verb -> (module of toloc_edge.commands, its command function or sub-app), in the order help lists them
VERBS = {
    "maps": ("maps_cmd", "app"),
    "oracle": ("oracle_cmd", "oracle"),
    "report": ("report_cmd", "report"),
    "bundle": ("bundle_cmd", "app"),
    "export": ("export_cmd", "export"),
    "model": ("model_cmd", "app"),
    "localize": ("runtime_cmd", "localize"),
    "bench": ("runtime_cmd", "bench"),
    "train": ("train_cmd", "train"),
    "evaluate": ("train_cmd", "evaluate"),
}


def _version_callback(value: bool) -> None:
    if value:
        typer.echo(f"toloc-edge {__version__}")
        raise typer.Exit()


def _root(
    version: bool = typer.Option(False, "--version", callback=_version_callback, is_eager=True, help="Show version."),
    debug: bool = typer.Option(
        False, "--debug", help=f"On an error, also show the traceback behind its one line (or set {DEBUG_ENV}=1)."
    ),
) -> None:
    """Offline text-to-OpenStreetMap localization on CPU."""
    _debug["on"] = debug


def debug_requested() -> bool:
    """Whether the user asked to see tracebacks: `toloc-edge --debug VERB ...` or TOLOC_DEBUG set (not 0)."""
    return _debug["on"] or os.environ.get(DEBUG_ENV, "") not in ("", "0")


def build_app(verb: str | None = None) -> typer.Typer:
    """The CLI with every verb, or with `verb` alone: the other verbs' modules are then neither imported nor built,
    which a cold `localize` would otherwise pay for (~10 ms of CPU) although argv parses the same."""
    app = typer.Typer(
        name="toloc-edge",
        help="Offline text-to-OpenStreetMap localization on CPU.",
        no_args_is_help=True,
        add_completion=False,
        pretty_exceptions_enable=False,
        context_settings={"help_option_names": ["-h", "--help"]},  # inherited by every subcommand
    )
    app.callback()(_root)
    for name, (module, attr) in VERBS.items():
        if verb in (None, name):
            target = getattr(importlib.import_module(f"toloc_edge.commands.{module}"), attr)
            if isinstance(target, typer.Typer):
                app.add_typer(target, name=name)
            else:
                app.command(name)(target)
    return app


def main() -> None:
    """Entry point: click reports usage errors (exit 2); user errors become one line on stderr and their code
    (after the traceback, chained causes included, when debug_requested())."""
    verb = sys.argv[1] if len(sys.argv) > 1 and sys.argv[1] in VERBS else None
    command = typer.main.get_command(build_app(verb))
    show_every_default(command)
    try:
        command(prog_name="toloc-edge")
    except UserError as exc:
        if debug_requested():
            traceback.print_exception(exc)
        typer.echo(f"error: {exc}", err=True)
        sys.exit(exc.exit_code)
