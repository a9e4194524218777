"""`toloc-edge bundle build`: a bundle for any town from its OSM extract, with the shipped model, no torch;
several extracts: a region folder of one shard each and its index (export.bundle_region)."""

from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path

import click
import typer

from toloc_edge.bundle.schema import MEMORY_STORAGE
from toloc_edge.errors import UsageError


def build(
    osm_files: list[Path] = typer.Argument(
        ..., help="OSM extract (.osm.pbf or .osm, sorted or not); several make one region (--out FOLDER)."
    ),
    out: Path = typer.Option(
        ..., "--out", help="Bundle to write (.tolb); with several extracts, a new folder for the shards and index."
    ),
    model: Path | None = typer.Option(None, "--model", help="Model package folder [the shipped default model]."),
    quantize: str = typer.Option(
        "int8",
        "--quantize",
        click_type=click.Choice(MEMORY_STORAGE),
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
    workers: int | None = typer.Option(
        None, "--workers", min=1, help="Run the bands as tasks on a local dask cluster of N processes ([scale])."
    ),
    scheduler: str | None = typer.Option(
        None, "--scheduler", help="Run the bands on the running dask cluster at this address ([scale])."
    ),
) -> None:
    """Build a bundle for any town from its OSM extract with the shipped model: no torch, no training.
    Several extracts: one shard each (its own local frame, the same model and options) and a region index."""
    from toloc_edge.commands.lazy import import_build_module
    from toloc_edge.commands.progress import StageProgress

    regions = import_build_module("export.bundle_region", "maps")
    region = regions.plan_region(osm_files, out) if len(osm_files) > 1 else None
    if region is None:
        check_out_file(out)
    if workers is not None and scheduler is not None:
        raise UsageError("--workers starts a local cluster and --scheduler names a running one: give one of them")
    builder = import_build_module("export.bundle_build", "maps")
    dask_build = None
    if workers is not None or scheduler is not None:
        dask_build = import_build_module("export.bundle_dask", "scale")
    try:
        import_build_module("export.bundle_plan", "maps").check_stride(grid_stride_m)
    except ValueError as exc:
        raise UsageError(f"--grid-stride-m: {exc}") from None
    progress = StageProgress()
    try:
        with contextlib.ExitStack() as stack:
            # a region's shards share one cluster: its workers start, load the map tower and compile once
            shared = None
            if region is not None and dask_build is not None:
                shared = stack.enter_context(dask_build.BandCluster(workers, scheduler, progress.say))

            def build_one(osm_file: Path, bundle: Path) -> dict:
                return builder.build_town_bundle(
                    osm_file,
                    bundle,
                    package_dir=model or builder.DEFAULT_PACKAGE_DIR,
                    quantize=quantize,
                    rerank_grid_m=rerank_grid_m,
                    memory_limit_bytes=None if max_memory_gb is None else int(max_memory_gb * 2**30),
                    progress=progress,
                    announce=progress.say,
                    stride_m=grid_stride_m,
                    workers=workers,
                    scheduler=scheduler,
                    cluster=shared,
                )

            report = (
                build_one(osm_files[0], out)
                if region is None
                else regions.build_region(region, build_one, progress.say)
            )
    except BaseException:
        progress.close(finished=False)
        raise
    progress.close()
    typer.echo(json.dumps(report, sort_keys=True))


def check_out_file(out: Path) -> None:
    """Refuse (UsageError, before any work) an --out the build could not write at its end: a folder, or a file in
    a folder that does not exist or is not writable."""
    if out.is_dir():
        raise UsageError(f"--out {out} is a folder; name the file to write in it (e.g. {out / 'town.tolb'})")
    folder = out.parent
    if not folder.is_dir():
        raise UsageError(f"--out {out}: folder {folder} does not exist; create it first (mkdir -p {folder})")
    if not os.access(folder, os.W_OK):
        raise UsageError(f"--out {out}: folder {folder} is not writable")
