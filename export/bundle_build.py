"""`toloc-edge bundle build`: an OSM extract -> a bundle with the shipped model, without torch.

OSM -> raster -> deployment tiles (a 25 m grid, so every position lies in the central 25 m square of a tile)
-> map tower (onnxruntime, the package's map_tower.onnx) -> d_O and PE memory -> description grid -> bundle.
Cost follows what is mapped: tiles whose 50 m window holds no mapped pixel, or whose central square no query
could stand in, are skipped (their places can only be answered as "nothing mapped here"), and so are the
description cells no kept tile of the 25 m grid covers (at any stride, so the search answers alike); the raster
is drawn band by band, each band only as wide as what is mapped in it (export.bundle_plan), never whole. The
plan (tiles, cells, seconds, memory) is printed first.
numpy, onnxruntime, tokenizers and maps/ only (the [maps] extra): never torch.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from export.bundle_bands import GridMerger, TownMap, covering_tiles, draw_band, encode, kept_tiles
from export.bundle_payload import EncodedTiles, manifest_fields, write_tile_bundle
from export.bundle_plan import BAND_BUDGET_BYTES, Plan, available_memory_bytes, check_fits, element_extents, plan_build
from export.package_reader import DEFAULT_PACKAGE_DIR, MAP_TOWER_GRAPH, TEXT_GRAPH, TOA_GRAPH, read_model_package
from export.text_prefix import fixed_prefix_ids
from export.tokenizer import HintTokenizer
from maps.osm_reader import OsmMap, read_osm
from maps.tiles import DEFAULT_GRID_STRIDE_M
from toloc_edge.errors import InputFileError
from toloc_edge.sessions import available_cores, make_session

Progress = Callable[[str, int, int], None]
DEFAULT_RERANK_GRID_M = 2.0


def _no_progress(stage: str, done: int, total: int) -> None:
    return None


def _silent(line: str) -> None:
    return None


def build_bands(osm: OsmMap, plan: Plan, graph: bytes, pool_px: int, grid_m: float, progress: Progress) -> tuple:
    """(EncodedTiles, description payload or None): every band drawn, its tiles encoded, its cells described."""
    session = make_session(graph, available_cores(), MAP_TOWER_GRAPH)
    extents = element_extents(osm.elements)
    merger = GridMerger.over(plan.grid, grid_m, plan) if grid_m > 0 else None
    ids, d_os, memories = [], [], []
    total = int(plan.candidates.sum())
    rows = plan.tile_rows()
    progress("bands", 0, total)
    for band in plan.bands:
        town = draw_band(band, plan.grid, osm.elements, extents, osm.frame)
        own = kept_tiles(town, plan, band.row0, band.row1)
        if len(own):
            d_o, memory = encode(town, plan.centres_xy[own], session, pool_px)
            ids.append(own)
            d_os.append(d_o)
            memories.append(memory)
        if merger is not None:
            merger.add_band(town, band, plan.centres_xy[covering_tiles(town, plan, band)])
        progress("bands", int((plan.candidates & (rows < band.row1)).sum()), total)
    if not ids:
        raise InputFileError("no tile of this extract holds a mapped pixel a query could see: nothing to localize on")
    tile_ids = np.concatenate(ids)
    tiles = EncodedTiles(np.concatenate(d_os), np.concatenate(memories), plan.centres_xy[tile_ids], tile_ids)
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
) -> dict[str, Any]:
    """Build a bundle for one extract with a model package, its tiles every stride_m; returns timings, counts and
    the plan's estimate."""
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
    plan = plan_build(osm, rerank_grid_m, tile_bytes, band_budget_bytes, stride_m)
    announce(plan.describe())
    check_fits(plan, available_memory_bytes() if memory_limit_bytes is None else memory_limit_bytes)
    read_s = time.perf_counter() - t0
    graph = package.graph(MAP_TOWER_GRAPH)
    tiles, description = build_bands(osm, plan, graph, cfg.histogram_pool_px, rerank_grid_m, progress)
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
    }
