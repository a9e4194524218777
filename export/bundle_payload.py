"""What goes into a bundle besides the model's arithmetic, shared by `export` (torch) and `bundle build` (no torch).

Both encode tiles their own way and hand the results here: per-tile PE memory storage (fp32, fp16 or int8),
the manifest fields, the description grid, and the write itself. numpy, msgpack and maps/ only.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from export.bundle_writer import quantize_features, write_bundle
from export.configs import ModelConfig
from export.memory_pq import fit_encode
from export.tokenizer import special_ids
from maps.description_grid import build_description_grid
from maps.oracle import dataset_listing
from maps.taxonomy import TAXONOMY_VERSION
from maps.templates import TEMPLATES_VERSION, template_manifest
from toloc_edge.bundle import schema as s
from toloc_edge.grid_payload import GRID_BLOB, pack_grid
from toloc_edge.observer import default_search_styles, styles_to_manifest

# "pq": the 2 KB-a-tile storage, all-in. Memory tokens as 8 one-byte product-quantization codes (8 values each,
# float16 codebooks) and d_O as int8 rows. Helsinki's bundle build (2,482 tiles, fp16-stored graphs, grid format 3):
# 2,045 B a tile all-in, against 2,998 with 16 codes, float32 books and fp16 d_O; TOA path R@10 67.26 vs 67.45,
# SR@10 18.11 vs 18.48 (16 -> 8 codes 0.28 point, d_O int8 0.07, float16 books 0); search path SR@10 91.57 vs 91.78.
# "pq4": 4 codes a token (16 values each), for dense grids: on the 12.5 m grid (9,752 tiles) TOA SR@10 23.88 vs
# 24.06 with 8 codes, 400 B a tile less.


def feature_arrays(memory: np.ndarray, quantize: str) -> dict[str, np.ndarray]:
    """The memory as stored: float32 ("none"), float16, per-tile symmetric int8 with its float32 scales, or
    product-quantization codes with their codebooks ("pq", export.memory_pq)."""
    if quantize in s.PQ_CODES_PER_TOKEN:
        codes, books = fit_encode(memory, s.PQ_CODES_PER_TOKEN[quantize])
        return {s.PE_MEMORY: codes, s.PE_MEMORY_CODEBOOK: books}
    if quantize == "int8":
        q, scale = quantize_features(memory)
        return {s.PE_MEMORY: q, s.PE_MEMORY_SCALE: scale}
    return {s.PE_MEMORY: memory.astype(np.float16 if quantize == "fp16" else np.float32)}


def descriptors_int8(d_o: np.ndarray) -> np.ndarray:
    """d_O as int8 rows, each scaled to a peak of 127: only a row's direction matters, the runtime re-normalizes."""
    rows = np.asarray(d_o, dtype=np.float32)
    peak = np.maximum(np.abs(rows).max(axis=1, keepdims=True), 1e-12)
    return np.clip(np.rint(rows / peak * 127.0), -127, 127).astype(np.int8)


def narrowest(values: np.ndarray, narrow: type[np.generic]) -> np.ndarray:
    """`values` as the narrower type when that keeps every value exactly, else unchanged."""
    cast = values.astype(narrow)
    return cast if np.array_equal(cast.astype(values.dtype), values) else values


def manifest_fields(cfg: ModelConfig, tokenizer_json: str, dataset: Any, metrics: dict[str, float]) -> dict[str, Any]:
    """Everything the writer does not fill: model, templates, geometry, geo-reference, metrics, tokenizer, and the
    observer styles the search assumes.

    `dataset` is a maps.dataset.Dataset or anything with the same `meta` (tile_size_m, px_per_m) and `frame`.
    """
    _, pad_id, _ = special_ids(tokenizer_json)
    frame = dataset.frame
    return {
        "backbone": cfg.name,
        "model_config": cfg.to_dict(),
        "taxonomy_version": TAXONOMY_VERSION,
        "template_version": TEMPLATES_VERSION,
        "templates": template_manifest(dataset_listing(dataset)),
        "tile_size_m": float(dataset.meta["tile_size_m"]),
        "px_per_m": float(dataset.meta["px_per_m"]),
        "geo": {
            "origin_lat_deg": float(frame.origin_lat_deg),
            "origin_lon_deg": float(frame.origin_lon_deg),
            "projection": s.PROJECTION,
        },
        "metrics": metrics,
        "tokenizer": {"context_length": cfg.context_length, "pad_id": pad_id},
        "observer": styles_to_manifest(default_search_styles()),
    }


def description_grid_payload(
    dataset: Any, grid_m: float, centres_xy: np.ndarray, progress: Callable[[int, int], None] | None = None
) -> tuple[bytes, dict[str, Any]]:
    """The description grid payload for the runtime place search (cells inside the bundle's tiles), and its
    manifest entry. `dataset` needs `grid` and `raster` (maps.description_grid.build_description_grid)."""
    grid = build_description_grid(dataset, grid_m, centres_xy, progress=progress)
    return pack_grid(grid.lists, grid.descriptions, grid.cells, grid.x_min_m, grid.y_max_m, grid.grid_m)


@dataclass
class EncodedTiles:
    """A database encoded by some map tower: d_O [Z, D], the PE memory [Z, M, C], centres [Z, 2] and tile ids."""

    d_o: np.ndarray
    memory: np.ndarray
    centres_xy: np.ndarray
    tile_ids: np.ndarray


def write_tile_bundle(
    out: Any,
    fields: dict[str, Any],
    tiles: EncodedTiles,
    graphs: dict[str, bytes],
    tokenizer_json: str,
    quantize: str,
    prefix_ids: np.ndarray | None,
    description: tuple[bytes, dict[str, Any]] | None,
) -> dict[str, Any]:
    """Store the encoded tiles (memory as `quantize` says), graphs, tokenizer and description grid; the manifest."""
    if quantize not in s.MEMORY_STORAGE:
        raise ValueError(f"quantize must be one of {s.MEMORY_STORAGE}, not {quantize!r}")
    arrays = {
        s.D_O: descriptors_int8(tiles.d_o)
        if quantize in s.PQ_CODES_PER_TOKEN
        else np.asarray(tiles.d_o, dtype=np.float32),
        s.TILE_CENTRES: narrowest(np.asarray(tiles.centres_xy, dtype=np.float64), np.float32),
        s.TILE_IDS: narrowest(np.asarray(tiles.tile_ids, dtype=np.int64), np.int32),
        **feature_arrays(np.asarray(tiles.memory, dtype=np.float32), quantize),
    }
    blobs = {s.TOKENIZER: tokenizer_json.encode("utf-8"), **graphs}
    fields = {**fields, "tokenizer": dict(fields["tokenizer"])}
    if prefix_ids is not None:
        fields["tokenizer"]["fixed_prefix_ids"] = np.asarray(prefix_ids).tolist()
    if description is not None:
        blobs[GRID_BLOB], fields["description_grid"] = description
    return write_bundle(out, fields, arrays, blobs)
