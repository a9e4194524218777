"""`toloc-edge bundle info|verify|build|calibrate`: inspect and check a .tolb bundle; build and calibrate one."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from toloc_edge.commands import bundle_build_cmd, calibrate_cmd

app = typer.Typer(help="Inspect and verify .tolb bundles.", no_args_is_help=True)


@app.command("info")
def info(
    path: Path = typer.Argument(..., help="Bundle file (.tolb)."),
    as_json: bool = typer.Option(False, "--json", help="Print a JSON object instead of words."),
) -> None:
    """Say what a bundle holds: model, tiles, storage, geo-reference, versions, class names, payloads."""
    from toloc_edge.bundle.reader import open_bundle
    from toloc_edge.bundle.summary import describe, summarize

    with open_bundle(path) as bundle:
        bundle.verify_payloads()  # info describes only a bundle that localize would load
        summary = summarize(bundle)
    if as_json:
        typer.echo(json.dumps(summary, sort_keys=True))
    else:
        typer.echo("\n".join(describe(summary)))


@app.command("verify")
def verify(path: Path = typer.Argument(..., help="Bundle file (.tolb).")) -> None:
    """Load the bundle as `localize` does (manifest contract, checksums, tokenizer, graphs, grid); exit 0 or 3."""
    from toloc_edge.verify import verify_bundle

    count = verify_bundle(path)
    typer.echo(
        f"ok: {path}: manifest and {count} payloads pass the bundle contract and sha256; "
        "tokenizer, templates, both graphs and the description grid load as localize loads them"
    )


app.command("build")(bundle_build_cmd.build)
app.command("calibrate")(calibrate_cmd.calibrate)
