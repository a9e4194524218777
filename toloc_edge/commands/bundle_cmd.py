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
def verify(path: Path = typer.Argument(..., help="Bundle file (.tolb) or region index (bundle index).")) -> None:
    """Load the bundle as `localize` does (manifest contract, checksums, tokenizer, graphs, grid); exit 0 or 3.
    A region index: the index, then every shard in full."""
    from toloc_edge.bundle.region import is_index, verify_index
    from toloc_edge.verify import verify_bundle

    if is_index(path):
        shards = verify_index(path)
        payloads = sum(count for _, count in shards)
        typer.echo(f"ok: {path}: {len(shards)} shards ({payloads} payloads) match the index and pass bundle verify")
        return
    count = verify_bundle(path)
    typer.echo(
        f"ok: {path}: manifest and {count} payloads pass the bundle contract and sha256; "
        "tokenizer, templates, both graphs and the description grid load as localize loads them"
    )


@app.command("index")
def index(
    bundles: list[Path] = typer.Argument(..., help="Bundles (.tolb) built earlier, in the index's folder."),
    out: Path = typer.Option(..., "--out", help="Region index to write (JSON), beside the bundles."),
) -> None:
    """Join bundles built with the same model into one region index (shard ids, bounds, checksums)."""
    from toloc_edge.bundle.region import write_index

    doc = write_index(bundles, out)
    typer.echo(f"ok: {out}: {len(doc['shards'])} shards, {sum(e['tiles'] for e in doc['shards'])} tiles")


app.command("build")(bundle_build_cmd.build)
app.command("calibrate")(calibrate_cmd.calibrate)
