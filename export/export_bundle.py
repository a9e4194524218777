"""`toloc-edge export`: checkpoint + dataset -> one .tolb bundle (database encoded by torch, graphs checked).

The database is encoded exactly as the torch evaluation does (export.evaluate.encode_database on TileInputs),
so the bundle and the torch pipeline score the same d_O; each tile's F_O is then run through the PE head's
text-independent part (TOLocModel.pe_memory) once, here, and the bundle stores that memory instead of F_O.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from export.bundle_writer import quantize_features, write_bundle
from export.checkpoint import load_model
from export.evaluate import Database, encode_database
from export.model.text_inference import pools_one_causal_row
from export.onnx_export import export_graphs
from export.onnx_quantize import quantize_graph
from export.text_prefix import fixed_prefix_ids
from export.tokenizer import special_ids
from export.train_data import TileInputs
from maps.dataset import load_dataset
from maps.description_grid import build_description_grid
from maps.taxonomy import TAXONOMY_VERSION
from maps.templates import TEMPLATES_VERSION, template_manifest
from toloc_edge.bundle import schema as s
from toloc_edge.bundle.reader import open_bundle
from toloc_edge.bundle.summary import summarize
from toloc_edge.rerank import DESCRIPTION_BLOB

FEATURE_STORAGE = ("none", "fp16", "int8")
MEMORY_BATCH = 256


def database_tile_ids(dataset: Any, split: str) -> np.ndarray:
    """Tile ids of the database: every tile ("all") or one split's."""
    if split == "all":
        return np.arange(len(dataset.tile_centres_xy), dtype=np.int64)
    return np.asarray(dataset.tile_ids(split), dtype=np.int64)


def pe_memory(model: Any, f_o: torch.Tensor) -> np.ndarray:
    """float32 [Z, M, C]: the PE head's per-tile memory of every database tile, in batches of MEMORY_BATCH."""
    with torch.no_grad():
        parts = [model.pe_memory(f_o[i : i + MEMORY_BATCH]) for i in range(0, f_o.shape[0], MEMORY_BATCH)]
    return torch.cat(parts).numpy().astype(np.float32)


def feature_arrays(memory: np.ndarray, quantize: str) -> dict[str, np.ndarray]:
    """The memory as stored: float32 ("none"), float16, or per-tile symmetric int8 with its float32 scales."""
    if quantize == "int8":
        q, scale = quantize_features(memory)
        return {s.PE_MEMORY: q, s.PE_MEMORY_SCALE: scale}
    return {s.PE_MEMORY: memory.astype(np.float16 if quantize == "fp16" else np.float32)}


def _metrics(payload: dict[str, Any]) -> dict[str, float]:
    history = payload.get("history") or [{}]
    last = history[-1]
    return {k: float(v) for k, v in last.items() if isinstance(v, (int, float)) and not isinstance(v, bool)}


def manifest_fields(model: Any, tokenizer_json: str, dataset: Any, metrics: dict[str, float]) -> dict[str, Any]:
    """Everything the writer does not fill: model, templates, geometry, geo-reference, metrics, tokenizer."""
    _, pad_id, _ = special_ids(tokenizer_json)
    frame = dataset.frame
    return {
        "backbone": model.cfg.name,
        "model_config": model.cfg.to_dict(),
        "taxonomy_version": TAXONOMY_VERSION,
        "template_version": TEMPLATES_VERSION,
        "templates": template_manifest(),
        "tile_size_m": float(dataset.meta["tile_size_m"]),
        "px_per_m": float(dataset.meta["px_per_m"]),
        "geo": {
            "origin_lat_deg": float(frame.origin_lat_deg),
            "origin_lon_deg": float(frame.origin_lon_deg),
            "projection": s.PROJECTION,
        },
        "metrics": metrics,
        "tokenizer": {"context_length": model.cfg.context_length, "pad_id": pad_id},
    }


@dataclass
class Encoded:
    """A checkpoint's model and tokenizer, one database encoded by torch: what all bundle variants share."""

    model: Any
    tokenizer: Any
    dataset: Any
    tile_ids: np.ndarray
    database: Database
    metrics: dict[str, float]


def encode(checkpoint: Path, data_dir: Path, split: str = "all", threads: int = 1) -> Encoded:
    """Load the checkpoint and dataset, and encode the database tiles with the torch map encoder."""
    torch.set_num_threads(threads)
    model, tokenizer, payload = load_model(checkpoint)
    dataset = load_dataset(data_dir)
    tile_ids = database_tile_ids(dataset, split)
    centres = np.asarray(dataset.tile_centres_xy[tile_ids], dtype=np.float64)
    database = encode_database(model, TileInputs(dataset, tile_ids, model.cfg), centres)
    return Encoded(model, tokenizer, dataset, tile_ids, database, _metrics(payload))


def description_grid_payload(dataset: Any, grid_m: float, centres_xy: np.ndarray) -> tuple[bytes, dict[str, Any]]:
    """The zlib-compressed description grid for runtime re-ranking (cells inside the bundle's tiles), and its
    manifest entry."""
    grid = build_description_grid(dataset, grid_m, centres_xy)
    rows, cols, directions, slots = grid.codes.shape
    spec = {
        "rows": rows,
        "cols": cols,
        "directions": directions,
        "slots": slots,
        "grid_m": grid_m,
        "x_min_m": grid.x_min_m,
        "y_max_m": grid.y_max_m,
    }
    return zlib.compress(np.ascontiguousarray(grid.codes).tobytes(), 9), spec


def write(
    encoded: Encoded, out: Path, quantize: str = "none", quantize_graphs: bool = False, rerank_grid_m: float = 0.0
) -> dict[str, Any]:
    """Export and check both graphs (int8-quantize them if asked), write the bundle; parity and a summary.

    rerank_grid_m > 0 adds the description grid at that spacing, for description-verified re-ranking."""
    vocab, pad_id, eos_id = special_ids(encoded.tokenizer.json)
    prefix = fixed_prefix_ids(encoded.tokenizer) if pools_one_causal_row(encoded.model.text.tower) else None
    graphs, parity = export_graphs(encoded.model, vocab, pad_id, eos_id, prefix_ids=prefix)
    if quantize_graphs:
        graphs = {name: quantize_graph(graph) for name, graph in graphs.items()}
    arrays = {
        s.D_O: encoded.database.d_o.numpy().astype(np.float32),
        s.TILE_CENTRES: encoded.database.centres_xy,
        s.TILE_IDS: encoded.tile_ids,
        **feature_arrays(pe_memory(encoded.model, encoded.database.f_o), quantize),
    }
    blobs = {s.TOKENIZER: encoded.tokenizer.json.encode("utf-8"), **graphs}
    fields = manifest_fields(encoded.model, encoded.tokenizer.json, encoded.dataset, encoded.metrics)
    if prefix is not None:
        fields["tokenizer"]["fixed_prefix_ids"] = prefix.tolist()
    if rerank_grid_m > 0:
        blobs[DESCRIPTION_BLOB], fields["description_grid"] = description_grid_payload(
            encoded.dataset, rerank_grid_m, encoded.database.centres_xy
        )
    fields["export"] = {
        "features": quantize,
        "graphs": "int8-dynamic-matmul" if quantize_graphs else "fp32",
        "fp32_parity_max_abs_diff": {name: max(per.values()) for name, per in parity.items()},
    }
    write_bundle(out, fields, arrays, blobs)
    with open_bundle(out) as bundle:
        summary = summarize(bundle)
    return {"parity_max_abs_diff": parity, "quantize": quantize, "quantize_graphs": quantize_graphs, "bundle": summary}


def build_bundle(
    checkpoint: Path,
    data_dir: Path,
    out: Path,
    quantize: str = "none",
    split: str = "all",
    threads: int = 1,
    quantize_graphs: bool = False,
    rerank_grid_m: float = 0.0,
) -> dict[str, Any]:
    """Encode the database, export and check both graphs, write the bundle; returns parity and a summary."""
    report = write(encode(checkpoint, data_dir, split, threads), out, quantize, quantize_graphs, rerank_grid_m)
    return {**report, "split": split}
