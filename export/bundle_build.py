"""`toloc-edge bundle build`: an OSM extract -> a bundle with the shipped model, without torch.

OSM -> raster -> deployment tiles (a 25 m grid, so every position lies in the central 25 m square of a tile)
-> map tower (onnxruntime, the package's map_tower.onnx) -> d_O and PE memory -> description grid -> bundle.
Cost follows what is mapped: tiles whose 50 m window holds no mapped pixel are skipped (their places can only
be answered as "nothing mapped here"), and so are the description cells no kept tile covers. The plan
(tiles, cells, seconds, memory) is estimated from the elements' extents before any raster is drawn.
numpy, onnxruntime, tokenizers and maps/ only (the [maps] extra): never torch.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from export.bundle_payload import EncodedTiles, description_grid_payload, manifest_fields, write_tile_bundle
from export.package_reader import DEFAULT_PACKAGE_DIR, MAP_TOWER_GRAPH, TEXT_GRAPH, TOA_GRAPH, read_model_package
from export.text_prefix import fixed_prefix_ids
from export.tokenizer import HintTokenizer
from export.tower_input import histogram_batch
from maps.osm_reader import Element, OsmMap, read_osm
from maps.queries import standable_mask
from maps.raster import PX_PER_M, grid_for_bounds, rasterize
from maps.taxonomy import NODE_RADIUS_M
from maps.templates import DEFAULT_LISTING
from maps.tiles import DEFAULT_GRID_STRIDE_M, TILE_SIZE_M, crop, grid_centres, tile_size_px
from toloc_edge.errors import InputFileError
from toloc_edge.geo import LocalFrame, RasterGrid
from toloc_edge.sessions import available_cores, make_session

Progress = Callable[[str, int, int], None]
ENCODE_BATCH = 64
DEFAULT_RERANK_GRID_M = 2.0
# Cost model, measured on the 2-core build machine (docs/results/bundle_build_*.json): bytes of memory per
# raster pixel at the peak (raster, packed visibility raster, drawing canvas and their temporaries), and
# seconds per raster megapixel, per encoded tile and per described cell.
PEAK_BYTES_PER_PX = 12.0
SECONDS_PER_MPX = 0.35
SECONDS_PER_TILE = 0.004
SECONDS_PER_CELL = 0.0005
FIXED_BYTES = 300 * 1024 * 1024


@dataclass
class TownMap:
    """An extract's raster in memory, shaped like maps.dataset.Dataset for the description grid and manifest."""

    raster: np.ndarray
    grid: RasterGrid
    frame: LocalFrame

    @cached_property
    def meta(self) -> dict[str, Any]:
        """The dataset meta keys the bundle needs."""
        return {"tile_size_m": TILE_SIZE_M, "px_per_m": self.grid.px_per_m, "listing": DEFAULT_LISTING.name}

    @property
    def tile_size_px(self) -> int:
        return tile_size_px(self.grid, TILE_SIZE_M)

    def crop_at(self, centre_xy: tuple[float, float]) -> np.ndarray:
        """The tile window at any centre, uint8 [3, S, S], zero-padded at the edge."""
        return crop(self.raster, self.grid, centre_xy, self.tile_size_px)

    def can_stand_in_centre(self, centre_xy: tuple[float, float]) -> bool:
        """Whether a query could stand in the tile's central square (maps.queries' rule: on the map, not inside
        a building); tiles where none can are left out, as `maps build` leaves them out."""
        half_px = self.tile_size_px // 4
        row = round((self.grid.y_max_m - centre_xy[1]) * self.grid.px_per_m)
        col = round((centre_xy[0] - self.grid.x_min_m) * self.grid.px_per_m)
        r0, r1 = max(row - half_px, 0), min(row + half_px, self.grid.rows)
        c0, c1 = max(col - half_px, 0), min(col + half_px, self.grid.cols)
        return bool(standable_mask(self.raster[:, r0:r1, c0:c1]).any())


@dataclass(frozen=True)
class Plan:
    """What a build will cost, estimated from the elements' extents before anything is drawn."""

    grid: RasterGrid
    centres_xy: np.ndarray  # every tile centre of the 25 m layout; ids are indices into it
    maybe_mapped: np.ndarray  # bool per centre: some element's extent reaches its window
    cells: int
    peak_bytes: int
    seconds: float

    @property
    def area_km2(self) -> float:
        return self.grid.rows * self.grid.cols / self.grid.px_per_m**2 / 1e6

    def describe(self) -> str:
        """One line for stderr."""
        return (
            f"estimate: {int(self.maybe_mapped.sum()):,} of {len(self.centres_xy):,} tiles hold mapped elements "
            f"({self.area_km2:.2f} km2 box, raster {self.grid.cols:,} x {self.grid.rows:,} px), "
            f"{self.cells:,} description cells, about {self.seconds:.0f} s and {self.peak_bytes / 2**30:.1f} GiB"
        )


def element_extents(elements: list[Element]) -> np.ndarray:
    """[n, 4] (x_min, y_min, x_max, y_max) metres of each element as drawn (line widths and node discs included)."""
    boxes = np.zeros((len(elements), 4))
    for i, e in enumerate(elements):
        if e.point_xy is not None:
            xy, pad = np.array([e.point_xy]), NODE_RADIUS_M
        elif e.line_xy is not None:
            xy, pad = e.line_xy, e.width_m / 2.0
        else:
            rings = [p.exterior for p in e.polygons if len(p.exterior)]
            xy, pad = (np.concatenate(rings) if rings else np.zeros((0, 2))), 0.0
        if len(xy) == 0:
            boxes[i] = (np.inf, np.inf, -np.inf, -np.inf)
            continue
        boxes[i, :2], boxes[i, 2:] = xy.min(axis=0) - pad, xy.max(axis=0) + pad
    return boxes


def windows_touched(centres_xy: np.ndarray, stride_m: float, boxes: np.ndarray) -> np.ndarray:
    """bool per centre of a regular layout: some box overlaps the centre's 50 m window (a 2-D prefix sum)."""
    xs, ys = np.unique(centres_xy[:, 0]), np.unique(centres_xy[:, 1])[::-1]
    half = TILE_SIZE_M / 2.0
    boxes = boxes[np.isfinite(boxes).all(axis=1)]
    j0 = np.searchsorted(xs, boxes[:, 0] - half, side="left")
    j1 = np.searchsorted(xs, boxes[:, 2] + half, side="right")
    i0 = np.searchsorted(-ys, -(boxes[:, 3] + half), side="left")
    i1 = np.searchsorted(-ys, -(boxes[:, 1] - half), side="right")
    marks = np.zeros((len(ys) + 1, len(xs) + 1), dtype=np.int64)
    np.add.at(marks, (i0, j0), 1)
    np.add.at(marks, (i0, j1), -1)
    np.add.at(marks, (i1, j0), -1)
    np.add.at(marks, (i1, j1), 1)
    touched = marks.cumsum(axis=0).cumsum(axis=1)[: len(ys), : len(xs)] > 0
    col = np.searchsorted(xs, centres_xy[:, 0])
    row = np.searchsorted(-ys, -centres_xy[:, 1])
    return touched[row, col]


def plan_build(osm: OsmMap, rerank_grid_m: float, stride_m: float = DEFAULT_GRID_STRIDE_M) -> Plan:
    """The tile layout over the extract and the estimated cost of building on it."""
    grid = grid_for_bounds(osm.bounds_xy, PX_PER_M)
    centres = grid_centres(grid, stride_m)
    touched = windows_touched(centres, stride_m, element_extents(osm.elements))
    kept = int(touched.sum())
    # Kept windows overlap their neighbours: each adds about one stride square of new cells.
    cells = 0 if rerank_grid_m <= 0 else int(kept * (stride_m / rerank_grid_m) ** 2)
    pixels = grid.rows * grid.cols
    seconds = pixels / 1e6 * SECONDS_PER_MPX + kept * SECONDS_PER_TILE + cells * SECONDS_PER_CELL
    peak = int(pixels * PEAK_BYTES_PER_PX + FIXED_BYTES)
    return Plan(grid, centres, touched, cells, peak, seconds)


def available_memory_bytes() -> int:
    """MemAvailable of /proc/meminfo (the kernel's estimate of what can be allocated without swapping)."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 1 << 62


def check_fits(plan: Plan, limit_bytes: int) -> None:
    """One-line InputFileError when the build would need more memory than it may use."""
    if plan.peak_bytes <= limit_bytes:
        return
    width_km = plan.grid.cols / plan.grid.px_per_m / 1000.0
    height_km = plan.grid.rows / plan.grid.px_per_m / 1000.0
    raise InputFileError(
        f"this extract's box is {width_km:.1f} x {height_km:.1f} km: building it needs about "
        f"{plan.peak_bytes / 2**30:.1f} GiB of memory, more than the {limit_bytes / 2**30:.1f} GiB available; "
        "cut it into smaller extracts (osmium extract --bbox ...) or run where more memory is free"
    )


def encode_tiles(
    town: TownMap, centres_xy: np.ndarray, candidates: np.ndarray, graph: bytes, pool_px: int, progress: Progress
) -> EncodedTiles:
    """Run the map tower over every candidate tile whose window holds a mapped pixel and whose central square
    a query could stand in; the others are skipped."""
    session = make_session(graph, available_cores(), MAP_TOWER_GRAPH)
    ids = np.flatnonzero(candidates)
    kept: list[int] = []
    d_os: list[np.ndarray] = []
    memories: list[np.ndarray] = []
    progress("map tower", 0, len(ids))
    for start in range(0, len(ids), ENCODE_BATCH):
        centres = [(int(t), (float(centres_xy[t, 0]), float(centres_xy[t, 1]))) for t in ids[start:][:ENCODE_BATCH]]
        batch = [(t, town.crop_at(c)) for t, c in centres if town.can_stand_in_centre(c)]
        batch = [(t, tile) for t, tile in batch if tile.any()]
        if batch:
            feeds = {"tower_input": histogram_batch([tile for _, tile in batch], pool_px)}
            d_o, memory = session.run(["d_O", "pe_memory"], feeds)
            kept += [t for t, _ in batch]
            d_os.append(d_o)
            memories.append(memory)
        progress("map tower", min(start + ENCODE_BATCH, len(ids)), len(ids))
    if not kept:
        raise InputFileError("no tile of this extract holds a mapped pixel: nothing to localize on")
    tile_ids = np.asarray(kept, dtype=np.int64)
    return EncodedTiles(np.concatenate(d_os), np.concatenate(memories), centres_xy[tile_ids], tile_ids)


def _stage(progress: Progress, name: str) -> Callable[[int, int], None]:
    return lambda done, total: progress(name, done, total)


def build_town_bundle(
    osm_path: Path,
    out: Path,
    package_dir: Path = DEFAULT_PACKAGE_DIR,
    quantize: str = "int8",
    rerank_grid_m: float = DEFAULT_RERANK_GRID_M,
    memory_limit_bytes: int | None = None,
    progress: Progress = lambda stage, done, total: None,
    announce: Callable[[str], None] = lambda line: None,
) -> dict[str, Any]:
    """Build a bundle for one extract with a model package; returns timings, counts and the plan's estimate."""
    t0 = time.perf_counter()
    package = read_model_package(package_dir)
    tokenizer = HintTokenizer(package.tokenizer_json)
    prefix = package.fixed_prefix_ids
    if prefix is not None and not np.array_equal(prefix, fixed_prefix_ids(tokenizer)):
        raise InputFileError(f"model package {package_dir} was exported for other hint templates; package it again")
    if package.model_config.map_input != "histogram":
        raise InputFileError(f"model package {package_dir} has no numpy map input ({package.model_config.map_input})")
    osm = read_osm(osm_path)
    if not osm.elements:
        raise InputFileError(
            f"no element of {osm_path} matches the taxonomy ({osm.untyped_count} untyped): nothing to localize on"
        )
    plan = plan_build(osm, rerank_grid_m)
    announce(plan.describe())
    check_fits(plan, available_memory_bytes() if memory_limit_bytes is None else memory_limit_bytes)
    times = {"read_s": time.perf_counter() - t0}

    progress("raster", 0, 1)
    town = TownMap(rasterize(osm.elements, plan.grid), plan.grid, osm.frame)
    progress("raster", 1, 1)
    times["raster_s"] = time.perf_counter() - t0 - sum(times.values())
    cfg = package.model_config
    tiles = encode_tiles(
        town, plan.centres_xy, plan.maybe_mapped, package.graph(MAP_TOWER_GRAPH), cfg.histogram_pool_px, progress
    )
    times["map_tower_s"] = time.perf_counter() - t0 - sum(times.values())
    description = None
    if rerank_grid_m > 0:
        description = description_grid_payload(town, rerank_grid_m, tiles.centres_xy, _stage(progress, "descriptions"))
    times["descriptions_s"] = time.perf_counter() - t0 - sum(times.values())

    progress("write", 0, 1)
    fields = manifest_fields(cfg, package.tokenizer_json, town, package.metrics)
    fields["export"] = {
        "builder": "bundle build",
        "features": quantize,
        "graphs": "fp32",
        "tile_layout": {"kind": "grid", "stride_m": DEFAULT_GRID_STRIDE_M, "tiles": len(plan.centres_xy)},
        "skipped_empty_tiles": len(plan.centres_xy) - len(tiles.tile_ids),
        "source": {"file": osm_path.name},
    }
    graphs = {name: package.graph(name) for name in (TEXT_GRAPH, TOA_GRAPH)}
    write_tile_bundle(out, fields, tiles, graphs, package.tokenizer_json, quantize, prefix, description)
    progress("write", 1, 1)
    times["write_s"] = time.perf_counter() - t0 - sum(times.values())
    return {
        "tiles_in_layout": len(plan.centres_xy),
        "tiles_estimated": int(plan.maybe_mapped.sum()),
        "tiles_kept": len(tiles.tile_ids),
        "box_km2": round(plan.area_km2, 4),
        "mapped_km2": round(len(tiles.tile_ids) * (DEFAULT_GRID_STRIDE_M / 1000.0) ** 2, 4),
        "estimate": {"seconds": round(plan.seconds, 1), "peak_bytes": plan.peak_bytes, "cells": plan.cells},
        "seconds": {k: round(v, 2) for k, v in times.items()} | {"total_s": round(time.perf_counter() - t0, 2)},
        "bundle_bytes": out.stat().st_size,
        "quantize": quantize,
        "rerank_grid_m": rerank_grid_m,
    }
