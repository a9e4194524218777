"""`toloc-edge export`: checkpoint + dataset -> one .tolb bundle (database encoded by torch, graphs checked).

The database is encoded exactly as the torch evaluation does (export.evaluate.encode_database on TileInputs),
so the bundle and the torch pipeline score the same d_O; each tile's F_O is then run through the PE head's
text-independent part (TOLocModel.pe_memory) once, here, and the bundle stores that memory instead of F_O.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from export.bundle_payload import EncodedTiles, description_grid_payload, manifest_fields, write_tile_bundle
from export.evaluate import Database, encode_database
from export.model.text_inference import pools_one_causal_row
from export.model_package import last_metrics, load_any_model
from export.onnx_export import export_graphs
from export.onnx_quantize import quantize_graph
from export.text_prefix import fixed_prefix_ids
from export.tokenizer import special_ids
from export.train_data import TileInputs
from maps.dataset import load_dataset
from maps.tiles import on_default_grid
from toloc_edge.bundle.reader import open_bundle
from toloc_edge.bundle.summary import summarize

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


@dataclass
class Encoded:
    """A checkpoint's model and tokenizer, one database encoded by torch: what all bundle variants share."""

    model: Any
    tokenizer: Any
    dataset: Any
    tile_ids: np.ndarray
    database: Database
    metrics: dict[str, float]


def encode(checkpoint: Path | None, data_dir: Path, split: str = "all", threads: int = 1) -> Encoded:
    """Load the checkpoint or model package (None: the shipped one) and dataset, and encode the database tiles
    with the torch map encoder."""
    torch.set_num_threads(threads)
    model, tokenizer, payload = load_any_model(checkpoint)
    dataset = load_dataset(data_dir)
    tile_ids = database_tile_ids(dataset, split)
    centres = np.asarray(dataset.tile_centres_xy[tile_ids], dtype=np.float64)
    database = encode_database(model, TileInputs(dataset, tile_ids, model.cfg), centres)
    return Encoded(model, tokenizer, dataset, tile_ids, database, last_metrics(payload))


def write(
    encoded: Encoded, out: Path, quantize: str = "none", quantize_graphs: bool = False, rerank_grid_m: float = 0.0
) -> dict[str, Any]:
    """Export and check both graphs (int8-quantize them if asked), write the bundle; parity and a summary.

    rerank_grid_m > 0 adds the description grid at that spacing, for the runtime place search."""
    vocab, pad_id, eos_id = special_ids(encoded.tokenizer.json)
    prefix = fixed_prefix_ids(encoded.tokenizer) if pools_one_causal_row(encoded.model.text.tower) else None
    graphs, parity = export_graphs(encoded.model, vocab, pad_id, eos_id, prefix_ids=prefix)
    if quantize_graphs:
        graphs = {name: quantize_graph(graph) for name, graph in graphs.items()}
    tiles = EncodedTiles(
        encoded.database.d_o.numpy(),
        pe_memory(encoded.model, encoded.database.f_o),
        encoded.database.centres_xy,
        encoded.tile_ids,
    )
    fields = manifest_fields(encoded.model.cfg, encoded.tokenizer.json, encoded.dataset, encoded.metrics)
    fields["export"] = {
        "features": quantize,
        "graphs": "int8-dynamic-matmul" if quantize_graphs else "fp32",
        "fp32_parity_max_abs_diff": {name: max(per.values()) for name, per in parity.items()},
    }
    description = None
    if rerank_grid_m > 0:
        covering = encoded.database.centres_xy
        if encoded.dataset.meta.get("layout") == "grid":  # as bundle build: the 25 m grid's windows at any stride
            covering = covering[on_default_grid(encoded.dataset.grid, covering)]
        description = description_grid_payload(encoded.dataset, rerank_grid_m, covering)
    write_tile_bundle(out, fields, tiles, graphs, encoded.tokenizer.json, quantize, prefix, description)
    with open_bundle(out) as bundle:
        summary = summarize(bundle)
    return {"parity_max_abs_diff": parity, "quantize": quantize, "quantize_graphs": quantize_graphs, "bundle": summary}


def build_bundle(
    checkpoint: Path | None,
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
