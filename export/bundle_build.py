"""`toloc-edge bundle build`: an OSM extract -> a bundle with the shipped model, without torch.

OSM -> raster -> deployment tiles (a 25 m grid, so every position lies in the central 25 m square of a tile)
-> map tower (onnxruntime, the package's map_tower.onnx) -> d_O and PE memory -> description grid -> bundle.
Cost follows what is mapped: tiles whose 50 m window holds no mapped pixel, or whose central square no query
could stand in, are skipped (their places can only be answered as "nothing mapped here"), and so are the
description cells no kept tile of the 25 m grid covers (at any stride, so the search answers alike); the raster
is drawn band by band, each band only as wide as what is mapped in it (export.bundle_plan), never whole. The
plan (tiles, cells, seconds, memory) is printed first. Each band is an independent part (build_band); the parts
are merged in band order (merge_bands), so `--workers N` / `--scheduler ADDRESS` run them as tasks on
dask.distributed (export.bundle_dask, the [scale] extra) and write the same bytes.
numpy, onnxruntime, tokenizers and maps/ only (the [maps] extra): never torch, and dask only when asked for.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from export.bundle_bands import GridMerger, TownMap, covering_tiles, draw_band, encode, kept_tiles
from export.bundle_payload import EncodedTiles, manifest_fields, write_tile_bundle
from export.bundle_plan import BAND_BUDGET_BYTES, Plan, available_memory_bytes, check_fits, element_extents, plan_build
from export.calibrate import shipped_confidence
from export.package_reader import DEFAULT_PACKAGE_DIR, MAP_TOWER_GRAPH, TEXT_GRAPH, TOA_GRAPH, read_model_package
from export.text_prefix import fixed_prefix_ids
from export.tokenizer import HintTokenizer
from maps.osm_reader import Element, OsmMap, read_osm
from maps.tiles import DEFAULT_GRID_STRIDE_M
from toloc_edge.errors import InputFileError
from toloc_edge.geo import LocalFrame
from toloc_edge.sessions import available_cores, make_session

Progress = Callable[[str, int, int], None]
DEFAULT_RERANK_GRID_M = 2.0


def _no_progress(stage: str, done: int, total: int) -> None:
    return None


def _silent(line: str) -> None:
    return None


@dataclass(frozen=True)
class BandInputs:
    """What every band of one build reads: the extract's elements, the plan, the map tower graph and the empty
    description-grid merger (None: no grid); sent once to each worker of a distributed build."""

    elements: list[Element]
    extents: np.ndarray
    frame: LocalFrame
    plan: Plan
    graph: bytes
    pool_px: int
    merger: GridMerger | None

    @classmethod
    def of(cls, osm: OsmMap, plan: Plan, graph: bytes, pool_px: int, grid_m: float) -> BandInputs:
        merger = GridMerger.over(plan.grid, grid_m, plan) if grid_m > 0 else None
        return cls(osm.elements, element_extents(osm.elements), osm.frame, plan, graph, pool_px, merger)


@dataclass(frozen=True)
class BandPart:
    """One band's share of the bundle: its kept tiles' ids, d_O and PE memory, and its own description cells."""

    index: int
    tile_ids: np.ndarray
    d_o: np.ndarray | None
    memory: np.ndarray | None
    cells: tuple[np.ndarray, np.ndarray, np.ndarray] | None


def build_band(inputs: BandInputs, index: int, session: Any) -> BandPart:
    """Draw band `index`, encode its kept tiles with the map tower `session`, describe its cells."""
    plan, band = inputs.plan, inputs.plan.bands[index]
    town = draw_band(band, plan.grid, inputs.elements, inputs.extents, inputs.frame)
    own = kept_tiles(town, plan, band.row0, band.row1)
    d_o, memory = encode(town, plan.centres_xy[own], session, inputs.pool_px) if len(own) else (None, None)
    cells = None
    if inputs.merger is not None:
        cells = inputs.merger.band_cells(town, band, plan.centres_xy[covering_tiles(town, plan, band)])
    return BandPart(index, own, d_o, memory, cells)


def band_tiles(plan: Plan, index: int) -> int:
    """Candidate tiles in band `index`'s rows (what its progress counts)."""
    band = plan.bands[index]
    rows = plan.tile_rows()
    return int((plan.candidates & (rows >= band.row0) & (rows < band.row1)).sum())


def bands_in_process(inputs: BandInputs, progress: Progress) -> Iterator[BandPart]:
    """Every band in order, in this process, the map tower on every core."""
    session = make_session(inputs.graph, available_cores(), MAP_TOWER_GRAPH)
    total, done = int(inputs.plan.candidates.sum()), 0
    progress("bands", 0, total)
    for index in range(len(inputs.plan.bands)):
        yield build_band(inputs, index, session)
        done += band_tiles(inputs.plan, index)
        progress("bands", done, total)


def merge_bands(inputs: BandInputs, parts: Iterable[BandPart]) -> tuple:
    """(EncodedTiles, description payload or None) from every band's part, taken in band order."""
    merger = None if inputs.merger is None else GridMerger.over(inputs.plan.grid, inputs.merger.grid_m, inputs.plan)
    ids, d_os, memories = [], [], []
    for part in sorted(parts, key=lambda p: p.index):
        if part.d_o is not None and part.memory is not None:
            ids.append(part.tile_ids)
            d_os.append(part.d_o)
            memories.append(part.memory)
        if merger is not None and part.cells is not None:
            merger.add_cells(part.cells)
    if not ids:
        raise InputFileError("no tile of this extract holds a mapped pixel a query could see: nothing to localize on")
    tile_ids = np.concatenate(ids)
    centres = inputs.plan.centres_xy[tile_ids]
    tiles = EncodedTiles(np.concatenate(d_os), np.concatenate(memories), centres, tile_ids)
    return tiles, None if merger is None else merger.payload()


def build_town_bundle(
    osm_path: Path,
    out: Path,
    package_dir: Path = DEFAULT_PACKAGE_DIR,
    quantize: str = "int8",
    rerank_grid_m: float = DEFAULT_RERANK_GRID_M,
    memory_limit_bytes: int | None = None,
    progress: Progress = _no_progress,
    announce: Callable[[str], None] = _silent,
    band_budget_bytes: int = BAND_BUDGET_BYTES,
    stride_m: float = DEFAULT_GRID_STRIDE_M,
    workers: int | None = None,
    scheduler: str | None = None,
    cluster: Any = None,
) -> dict[str, Any]:
    """Build a bundle for one extract with a model package, its tiles every stride_m; returns timings, counts and
    the plan's estimate. With `workers` (a local cluster of that many processes) or `scheduler` (the address of
    a running one) the bands run as dask.distributed tasks; the bundle is the same. `cluster`: an open
    export.bundle_dask.BandCluster to run them on instead (a region's shards share one; it stays open)."""
    t0 = time.perf_counter()
    package = read_model_package(package_dir)
    cfg = package.model_config
    prefix = package.fixed_prefix_ids
    if prefix is not None and not np.array_equal(prefix, fixed_prefix_ids(HintTokenizer(package.tokenizer_json))):
        raise InputFileError(f"model package {package_dir} was exported for other hint templates; package it again")
    if cfg.map_input != "histogram":
        raise InputFileError(f"model package {package_dir} has no numpy map input ({cfg.map_input})")
    osm = read_osm(osm_path)
    if not osm.elements:
        raise InputFileError(
            f"no element of {osm_path} matches the taxonomy ({osm.untyped_count} untyped): nothing to localize on"
        )
    tile_bytes = 4 * (cfg.embed_dim + cfg.f_o_grid**2 * max(cfg.toa_width, cfg.map_token_dim))
    with contextlib.ExitStack() as stack:
        distributed = None
        if cluster is None and (workers is not None or scheduler is not None):
            from export.bundle_dask import BandCluster

            cluster = stack.enter_context(BandCluster(workers, scheduler, announce))
        if cluster is not None:
            distributed = {"worker_threads": cluster.threads, "local_cluster": cluster.local}

        def replan(budget_bytes: int) -> Plan:
            return plan_build(osm, rerank_grid_m, tile_bytes, budget_bytes, stride_m)

        plan = replan(band_budget_bytes) if cluster is None else cluster.plan(replan, band_budget_bytes)
        announce(plan.describe())
        check_fits(plan, available_memory_bytes() if memory_limit_bytes is None else memory_limit_bytes)
        read_s = time.perf_counter() - t0
        inputs = BandInputs.of(osm, plan, package.graph(MAP_TOWER_GRAPH), cfg.histogram_pool_px, rerank_grid_m)
        parts = bands_in_process(inputs, progress) if cluster is None else cluster.run(inputs, tile_bytes, progress)
        tiles, description = merge_bands(inputs, parts)
    build_s = time.perf_counter() - t0 - read_s

    progress("write", 0, 1)
    fields = manifest_fields(
        cfg, package.tokenizer_json, TownMap(np.zeros((3, 0, 0), np.uint8), plan.grid, osm.frame), package.metrics
    )
    fields["export"] = {
        "builder": "bundle build",
        "features": quantize,
        "graphs": "fp32",
        "tile_layout": {"kind": "grid", "stride_m": plan.stride_m, "tiles": len(plan.centres_xy)},
        "skipped_tiles": len(plan.centres_xy) - len(tiles.tile_ids),
        "source": {"file": osm_path.name},
    }
    confidence = shipped_confidence(package_dir)
    if confidence is not None:
        fields["confidence"] = confidence  # the shipped fit, made for this model's search (bundle calibrate refits)
    else:
        announce(f"note: no confidence fit for the model in {package_dir}: fit one with 'toloc-edge bundle calibrate'")
    graphs = {name: package.graph(name) for name in (TEXT_GRAPH, TOA_GRAPH)}
    write_tile_bundle(out, fields, tiles, graphs, package.tokenizer_json, quantize, prefix, description)
    progress("write", 1, 1)
    return {
        "tiles_in_layout": len(plan.centres_xy),
        "tiles_estimated": int(plan.candidates.sum()),
        "tiles_kept": len(tiles.tile_ids),
        "bands": len(plan.bands),
        "box_km2": round(plan.box_km2, 4),
        "mapped_km2": round(len(tiles.tile_ids) * (plan.stride_m / 1000.0) ** 2, 4),
        "estimate": {"seconds": round(plan.seconds, 1), "peak_bytes": plan.peak_bytes, "cells": plan.cells},
        "seconds": {
            "read_and_plan_s": round(read_s, 2),
            "bands_s": round(build_s, 2),
            "write_s": round(time.perf_counter() - t0 - read_s - build_s, 2),
            "total_s": round(time.perf_counter() - t0, 2),
        },
        "bundle_bytes": out.stat().st_size,
        "quantize": quantize,
        "rerank_grid_m": rerank_grid_m,
        "confidence": "the shipped bundle's fit" if confidence is not None else None,
        **({} if distributed is None else {"distributed": distributed}),
    }
