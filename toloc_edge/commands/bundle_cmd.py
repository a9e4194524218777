"""`toloc-edge bundle info|verify|build|calibrate`: inspect and check a .tolb bundle; build and calibrate one."""

from __future__ import annotations

import json
from pathlib import Path

import click

from toloc_edge.commands import bundle_build_cmd, calibrate_cmd
from toloc_edge.commands.params import PATH


@click.group("bundle", no_args_is_help=True)
def bundle() -> None:
    """Inspect and verify .tolb bundles."""


@bundle.command("info")
@click.argument("path", type=PATH, help="Bundle file (.tolb).")
@click.option("--json", "as_json", default=False, is_flag=True, help="Print a JSON object instead of words.")
def info(path: Path, as_json: bool) -> None:
    """Say what a bundle holds: model, tiles, storage, geo-reference, versions, class names, payloads."""
    from toloc_edge.bundle.reader import open_bundle
    from toloc_edge.bundle.summary import describe, summarize

    with open_bundle(path) as bundle:
        summary = summarize(bundle)
    if as_json:
        click.echo(json.dumps(summary, sort_keys=True))
    else:
        click.echo("\n".join(describe(summary)))


@bundle.command("verify")
@click.argument("path", type=PATH, help="Bundle file (.tolb).")
def verify(path: Path) -> None:
    """Load the bundle as `localize` does (manifest contract, checksums, tokenizer, graphs, grid); exit 0 or 3."""
    from toloc_edge.verify import verify_bundle

    count = verify_bundle(path)
    click.echo(
        f"ok: {path}: manifest and {count} payloads pass the bundle contract and sha256; "
        "tokenizer, templates, both graphs and the description grid load as localize loads them"
    )


bundle.add_command(bundle_build_cmd.build)
bundle.add_command(calibrate_cmd.calibrate)
