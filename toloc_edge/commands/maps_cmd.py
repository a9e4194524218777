"""`toloc-edge maps build|render`: the map side, imported lazily (needs the [maps] extra)."""

from __future__ import annotations

import json
import sys
import typing
from pathlib import Path

import click
import typer

from toloc_edge.commands.heartbeat import Heartbeat
from toloc_edge.commands.lazy import import_build_module

# maps.build's layouts and split modes, written out so that `maps build -h` imports no maps/ module
LAYOUTS = ("trajectory", "grid")
SPLIT_MODES = ("regions", "whole")

app = typer.Typer(help="Build datasets from OpenStreetMap extracts and look at their tiles.", no_args_is_help=True)


class _LazyBar:
    """A progress bar on stderr that appears only once there is progress to show (so errors stay one line)."""

    def __init__(self, label: str) -> None:
        self.label = label
        self.bar: typing.Any = None
        self.done = 0

    def update(self, done: int, total: int) -> None:
        if self.bar is None:
            self.bar = typer.progressbar(length=total, label=self.label, file=sys.stderr)
            self.bar.__enter__()
        self.bar.update(done - self.done)
        self.done = done

    def close(self) -> None:
        if self.bar is not None:
            self.bar.__exit__(None, None, None)


@app.command()
def build(
    osm_file: Path = typer.Argument(..., help="OSM extract (.osm.pbf or .osm)."),
    out: Path = typer.Option(..., "--out", help="Dataset folder to write."),
    layout: str = typer.Option(
        "trajectory",
        click_type=click.Choice(LAYOUTS),
        help="trajectory (along roads and paths) or grid (whole map).",
    ),
    stride_m: float = typer.Option(None, "--stride-m", help="Tile spacing in metres [trajectory 3, grid 25]."),
    seed: int = typer.Option(0, help="Seed for query positions."),
    split: str = typer.Option(
        "regions",
        click_type=click.Choice(SPLIT_MODES),
        help="regions (train/val bands) or whole (all tiles in 'test').",
    ),
    val_share: float = typer.Option(0.15, help="Share of tiles in the val band (split=regions)."),
    listing: str = typer.Option(
        "all", help="Classes a hint names: all (every class seen, nearest first) or nearest-N (e.g. nearest-3)."
    ),
    observer: str = typer.Option(
        None,
        "--observer",
        help="Write the sentences as this observer says them (full, nearest-K, drop, casual, mix, omit-one; "
        "maps.observer), seeded by --seed; recorded in meta.json.",
    ),
) -> None:
    """Build a dataset folder: city raster, tiles, text queries, splits and stats.json."""
    build_mod = import_build_module("maps.build", "maps")
    from toloc_edge.errors import UsageError

    if stride_m is not None and stride_m <= 0:
        raise UsageError("--stride-m must be positive")
    if not 0.0 < val_share < 1.0:
        raise UsageError("--val-share must lie in (0, 1)")
    templates = import_build_module("maps.templates", "maps")
    try:
        chosen = templates.Listing.parse(listing)
    except ValueError as exc:
        raise UsageError(str(exc)) from exc
    options = build_mod.BuildOptions(
        layout=layout,
        stride_m=stride_m,
        seed=seed,
        split=split,
        val_share=val_share,
        listing=chosen,
        observer=observer,
    )
    bar = _LazyBar("queries")
    try:
        with Heartbeat("maps build"):
            stats = build_mod.build_dataset(osm_file, out, options, bar.update)
    finally:
        bar.close()
    summary = {
        k: stats[k]
        for k in ("queries", "tiles", "trajectory_km", "classes_in_sentences", "none_sentence_share", "seconds_total")
    }
    typer.echo(json.dumps(summary, sort_keys=True))


@app.command()
def render(
    data_dir: Path = typer.Argument(..., help="Dataset folder."),
    tile_id: int = typer.Argument(..., help="Tile id (its query is drawn too)."),
    out: Path = typer.Option(..., "--out", help="PNG to write."),
) -> None:
    """Draw a tile's three channels with its query position and five sentences, to check a query by eye."""
    render_mod = import_build_module("maps.render", "maps")
    render_mod.render_tile(Path(data_dir), tile_id, out)
    typer.echo(str(out))
