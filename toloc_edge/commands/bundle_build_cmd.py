"""`toloc-edge bundle build`: a bundle for any town from its OSM extract, with the shipped model, no torch."""

from __future__ import annotations

import json
from pathlib import Path

import typer


def build(
    osm_file: Path = typer.Argument(..., help="OSM extract (.osm.pbf or .osm, sorted or not)."),
    out: Path = typer.Option(..., "--out", help="Bundle to write (.tolb)."),
    model: Path | None = typer.Option(None, "--model", help="Model package folder [the shipped default model]."),
    quantize: str = typer.Option(
        "int8",
        "--quantize",
        help="PE memory storage: none (fp32) | fp16 | int8 | pq (8 codes a token) | pq4 (4 codes).",
    ),
    rerank_grid_m: float = typer.Option(
        2.0, "--rerank-grid-m", min=0.0, help="Description grid spacing for the place search, metres (0: none)."
    ),
    max_memory_gb: float | None = typer.Option(
        None, "--max-memory-gb", min=0.1, help="Refuse builds estimated above this [the memory available now]."
    ),
    grid_stride_m: float = typer.Option(
        25.0, "--grid-stride-m", help="Tile grid stride: 25, 12.5, 6.25 or 5 m (denser: more tiles, better TOA)."
    ),
) -> None:
    """Build a bundle for any town from its OSM extract with the shipped model: no torch, no training."""
    from toloc_edge.bundle.schema import MEMORY_STORAGE
    from toloc_edge.commands.lazy import import_build_module
    from toloc_edge.commands.progress import StageProgress
    from toloc_edge.errors import UsageError

    if quantize not in MEMORY_STORAGE:
        raise UsageError(f"--quantize must be one of {', '.join(MEMORY_STORAGE)}")
    builder = import_build_module("export.bundle_build", "maps")
    try:
        import_build_module("export.bundle_plan", "maps").check_stride(grid_stride_m)
    except ValueError as exc:
        raise UsageError(f"--grid-stride-m: {exc}") from None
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
            stride_m=grid_stride_m,
        )
    except BaseException:
        progress.close(finished=False)
        raise
    progress.close()
    typer.echo(json.dumps(report, sort_keys=True))
