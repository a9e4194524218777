"""`toloc-edge model package`: a training checkpoint -> the model package that ships (build side)."""

from __future__ import annotations

import json
from pathlib import Path

import click

from toloc_edge.commands.lazy import import_build_module
from toloc_edge.commands.params import PATH
from toloc_edge.errors import InputFileError


@click.group("model", no_args_is_help=True)
def model() -> None:
    """Package a trained model for shipping."""


@model.command("package")
@click.argument("checkpoint", type=PATH, help="Trained checkpoint (best.pt or last.pt of `toloc-edge train`).")
@click.option("--out", type=PATH, default=Path("export/models/default"), help="Package folder to (over)write.")
def package(checkpoint: Path, out: Path) -> None:
    """Write weights (safetensors), config, tokenizer, text/TOA/map-tower ONNX (parity-checked) and model card."""
    if not checkpoint.is_file():
        raise InputFileError(f"no checkpoint at {checkpoint}")
    packager = import_build_module("export.model_package", "train")
    report = packager.write_model_package(checkpoint, out)
    summary = {k: report[k] for k in ("out", "bytes", "total_bytes", "trained", "metrics", "parity_max_abs_diff")}
    click.echo(json.dumps(summary, sort_keys=True))
