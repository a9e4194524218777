"""`toloc-edge bundle info|verify`: inspect a .tolb bundle and check it end to end."""

from __future__ import annotations

import json
from pathlib import Path

import typer

app = typer.Typer(help="Inspect and verify .tolb bundles.", no_args_is_help=True)


@app.command("info")
def info(
    path: Path = typer.Argument(..., help="Bundle file (.tolb)."),
    as_json: bool = typer.Option(False, "--json", help="Print a JSON object instead of words."),
) -> None:
    """Say what a bundle holds: model, tiles, storage, geo-reference, versions, payloads."""
    from toloc_edge.bundle.reader import open_bundle
    from toloc_edge.bundle.summary import describe, summarize

    with open_bundle(path) as bundle:
        summary = summarize(bundle)
    if as_json:
        typer.echo(json.dumps(summary, indent=2, sort_keys=True))
    else:
        typer.echo("\n".join(describe(summary)))


@app.command("verify")
def verify(path: Path = typer.Argument(..., help="Bundle file (.tolb).")) -> None:
    """Check every checksum and shape, and both ONNX graphs' signatures in onnxruntime; exit 0 or 3."""
    from toloc_edge.bundle.graphs import check_graphs
    from toloc_edge.bundle.reader import open_bundle

    with open_bundle(path) as bundle:
        check_graphs(bundle)
        count = len(bundle.names())
    typer.echo(f"ok: {path}: {count} payloads pass sha256, shapes and limits; both graphs match the manifest")
