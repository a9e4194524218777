"""`toloc-edge export`: pack a trained checkpoint and a dataset's tiles into a .tolb bundle (build side)."""

from __future__ import annotations

from pathlib import Path

import click
import typer

from toloc_edge.bundle.schema import MEMORY_STORAGE
from toloc_edge.commands.bundle_build_cmd import check_out_file
from toloc_edge.commands.heartbeat import Heartbeat
from toloc_edge.commands.lazy import import_build_module
from toloc_edge.commands.output import json_line
from toloc_edge.errors import InputFileError, UsageError


def export(
    checkpoint: Path | None = typer.Argument(
        None, help="Trained checkpoint (last.pt of `toloc-edge train`) or model package folder [the shipped one]."
    ),
    data: Path = typer.Option(..., "--data", help="Dataset folder (toloc-edge maps build)."),
    out: Path = typer.Option(..., "--out", help="Bundle to write (.tolb)."),
    quantize: str = typer.Option(
        "none",
        "--quantize",
        click_type=click.Choice(MEMORY_STORAGE),
        help="PE memory storage: none (fp32) | fp16 | int8 | pq (8 codes a token) | pq4 (4 codes).",
    ),
    split: str = typer.Option("all", "--split", help="Database tiles: all, or one split (train, val, test)."),
    quantize_graphs: bool = typer.Option(
        False, "--quantize-graphs", help="Also int8-quantize the graphs' MatMul weights (dynamic)."
    ),
    threads: int = typer.Option(1, "--threads", help="torch intra-op threads for encoding the map."),
    rerank_grid_m: float = typer.Option(
        2.0, "--rerank-grid-m", min=0.0, help="Description grid spacing for the place search, metres (0: none)."
    ),
) -> None:
    """Encode the database tiles with the torch map encoder, export and check both graphs, write a bundle."""
    check_out_file(out)
    if checkpoint is not None and not checkpoint.exists():
        raise InputFileError(f"no checkpoint at {checkpoint}")
    if not (data / "meta.json").is_file():
        raise InputFileError(f"{data} is not a dataset folder (no meta.json)")
    pipeline = import_build_module("export.export_bundle", "train")
    if split != "all" and split not in pipeline.load_dataset(data).splits():
        raise UsageError(f"dataset {data} has no split {split!r}")
    with Heartbeat("export"):
        report = pipeline.build_bundle(
            checkpoint,
            data,
            out,
            quantize=quantize,
            split=split,
            threads=threads,
            quantize_graphs=quantize_graphs,
            rerank_grid_m=rerank_grid_m,
        )
    typer.echo(json_line(report))
