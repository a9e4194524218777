"""`toloc-edge bundle build`: a bundle for any town from its OSM extract, with the shipped model, no torch."""

from __future__ import annotations

import json
from pathlib import Path

import click

from toloc_edge.commands.params import PATH


@click.command("build")
@click.argument("osm_file", type=PATH, help="OSM extract (.osm.pbf or .osm, sorted or not).")
@click.option("--out", type=PATH, required=True, help="Bundle to write (.tolb).")
@click.option("--model", default=None, type=PATH, help="Model package folder [the shipped default model].")
@click.option(
    "--quantize", default="int8", help="Per-tile PE memory storage: none (fp32) | fp16 | int8 | pq (~2 KB a tile)."
)
@click.option(
    "--rerank-grid-m",
    type=click.FloatRange(min=0.0),
    default=2.0,
    help="Description grid spacing for the place search, metres (0: none).",
)
@click.option(
    "--max-memory-gb",
    default=None,
    type=click.FloatRange(min=0.1),
    help="Refuse builds estimated above this [the memory available now].",
)
def build(
    osm_file: Path, out: Path, model: Path | None, quantize: str, rerank_grid_m: float, max_memory_gb: float | None
) -> None:
    """Build a bundle for any town from its OSM extract with the shipped model: no torch, no training."""
    from toloc_edge.commands.lazy import import_build_module
    from toloc_edge.commands.progress import StageProgress
    from toloc_edge.errors import UsageError

    if quantize not in ("none", "fp16", "int8", "pq"):
        raise UsageError("--quantize must be one of none, fp16, int8, pq")
    builder = import_build_module("export.bundle_build", "maps")
    progress = StageProgress()
    try:
        report = builder.build_town_bundle(
            osm_file,
            out,
            package_dir=model or builder.DEFAULT_PACKAGE_DIR,
            quantize=quantize,
            rerank_grid_m=rerank_grid_m,
            memory_limit_bytes=None if max_memory_gb is None else int(max_memory_gb * 2**30),
            progress=progress,
            announce=progress.say,
        )
    except BaseException:
        progress.close(finished=False)
        raise
    progress.close()
    click.echo(json.dumps(report, sort_keys=True))
