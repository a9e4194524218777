"""`toloc-edge export`: pack a trained checkpoint and a dataset's tiles into a .tolb bundle (build side)."""

from __future__ import annotations

from pathlib import Path

import click

from toloc_edge.commands.heartbeat import Heartbeat
from toloc_edge.commands.lazy import import_build_module
from toloc_edge.commands.output import json_line
from toloc_edge.commands.params import PATH
from toloc_edge.errors import InputFileError, UsageError

QUANTIZE_CHOICES = ("none", "fp16", "int8", "pq")


@click.command("export")
@click.argument(
    "checkpoint",
    type=PATH,
    required=False,
    help="Trained checkpoint (last.pt of `toloc-edge train`) or model package folder [the shipped one].",
)
@click.option("--data", type=PATH, required=True, help="Dataset folder (toloc-edge maps build).")
@click.option("--out", type=PATH, required=True, help="Bundle to write (.tolb).")
@click.option(
    "--quantize", default="none", help="Per-tile PE memory storage: none (fp32) | fp16 | int8 | pq (~2 KB a tile)."
)
@click.option("--split", default="all", help="Database tiles: all, or one split (train, val, test).")
@click.option(
    "--quantize-graphs", default=False, is_flag=True, help="Also int8-quantize the graphs' MatMul weights (dynamic)."
)
@click.option("--threads", type=int, default=1, help="torch intra-op threads for encoding the map.")
@click.option(
    "--rerank-grid-m",
    type=click.FloatRange(min=0.0),
    default=2.0,
    help="Description grid spacing for the place search, metres (0: none).",
)
def export(
    checkpoint: Path | None,
    data: Path,
    out: Path,
    quantize: str,
    split: str,
    quantize_graphs: bool,
    threads: int,
    rerank_grid_m: float,
) -> None:
    """Encode the database tiles with the torch map encoder, export and check both graphs, write a bundle."""
    if quantize not in QUANTIZE_CHOICES:
        raise UsageError(f"--quantize must be one of {', '.join(QUANTIZE_CHOICES)}")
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
    click.echo(json_line(report))
