"""The `toloc-edge` command line: runtime verbs and lazily imported build verbs."""

from __future__ import annotations

import importlib
import sys

import click

from toloc_edge import __version__
from toloc_edge.commands.defaults import show_every_default
from toloc_edge.errors import UserError

# verb -> (module of toloc_edge.commands, its click command or group), in the order help lists them
VERBS = {
    "oracle": ("oracle_cmd", "oracle"),
    "report": ("report_cmd", "report"),
    "export": ("export_cmd", "export"),
    "localize": ("runtime_cmd", "localize"),
    "bench": ("runtime_cmd", "bench"),
    "train": ("train_cmd", "train"),
    "evaluate": ("train_cmd", "evaluate"),
    "maps": ("maps_cmd", "maps"),
    "bundle": ("bundle_cmd", "bundle"),
    "model": ("model_cmd", "model"),
}


class Verbs(click.Group):
    """The root group: a verb's module is imported when that verb is asked for (help asks for every one), so a
    cold `localize` imports and builds no other verb."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return list(VERBS)

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        if cmd_name not in VERBS:
            return None
        module, attr = VERBS[cmd_name]
        command: click.Command = getattr(importlib.import_module(f"toloc_edge.commands.{module}"), attr)
        show_every_default(command)
        return command


def _show_version(ctx: click.Context, _param: click.Parameter, value: bool) -> None:
    if value:
        click.echo(f"toloc-edge {__version__}")
        ctx.exit()


@click.group(
    cls=Verbs,
    name="toloc-edge",
    no_args_is_help=True,
    context_settings={"help_option_names": ["-h", "--help"]},  # inherited by every subcommand
)
@click.option(
    "--version",
    is_flag=True,
    default=False,
    callback=_show_version,
    expose_value=False,
    is_eager=True,
    help="Show version.",
)
def cli() -> None:
    """Offline text-to-OpenStreetMap localization on CPU."""


def main() -> None:
    """Entry point: click reports usage errors (exit 2); user errors become one line on stderr and their code."""
    show_every_default(cli)
    try:
        cli(prog_name="toloc-edge")
    except UserError as exc:
        click.echo(f"error: {exc}", err=True)
        sys.exit(exc.exit_code)
