"""`toloc-edge model package`: a training checkpoint -> the model package that ships (build side)."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from toloc_edge.commands.lazy import import_build_module
from toloc_edge.errors import InputFileError

app = typer.Typer(help="Package a trained model for shipping.", no_args_is_help=True)


@app.command("package")
def package(
    checkpoint: Path = typer.Argument(..., help="Trained checkpoint (best.pt or last.pt of `toloc-edge train`)."),
    out: Path = typer.Option(
        ...,
        "--out",
        help="Package folder to (over)write (the shipped one, export/models/default, only if named).",
    ),
) -> None:
    """Write weights (safetensors), config, tokenizer, text/TOA/map-tower ONNX (parity-checked) and model card."""
    if not checkpoint.is_file():
        raise InputFileError(f"no checkpoint at {checkpoint}")
    packager = import_build_module("export.model_package", "train")
    report = packager.write_model_package(checkpoint, out)
    summary = {k: report[k] for k in ("out", "bytes", "total_bytes", "trained", "metrics", "parity_max_abs_diff")}
    typer.echo(json.dumps(summary, sort_keys=True))
