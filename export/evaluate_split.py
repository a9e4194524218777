"""`toloc-edge evaluate`: a checkpoint on one split of a dataset folder (all the split's tiles are the database)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from export.evaluate import encode_database, evaluate
from export.model_package import load_any_model
from export.train_data import QuerySet, TileInputs, load_queries
from maps.dataset import load_dataset


def _subsample(queries: QuerySet, max_queries: int, seed: int) -> QuerySet:
    if max_queries <= 0 or max_queries >= len(queries):
        return queries
    pick = np.sort(np.random.default_rng(seed).permutation(len(queries))[:max_queries])
    return QuerySet(queries.token_ids[pick], queries.tile_ids[pick], queries.tile_centres_xy[pick],
                    queries.positions_xy[pick])  # fmt: skip


def evaluate_checkpoint(
    checkpoint: Path,
    data_dir: Path,
    split: str,
    pe_as_centre: bool = False,
    threads: int = 1,
    max_queries: int = 0,
    with_pr_only: bool = False,
    seed: int = 0,
) -> dict[str, Any]:
    """Metrics of a checkpoint on a split; with_pr_only adds the PR-only row from the same encoded database.

    max_queries > 0 scores a seeded subsample of the queries (the database stays the whole split).
    """
    torch.set_num_threads(threads)
    model, tokenizer, payload = load_any_model(checkpoint)
    dataset = load_dataset(data_dir)
    queries = _subsample(load_queries(dataset, split, tokenizer), max_queries, seed)
    tile_ids = dataset.tile_ids(split)
    database = encode_database(model, TileInputs(dataset, tile_ids, model.cfg), dataset.tile_centres_xy[tile_ids])
    cfg = model.cfg
    pr_only = pe_as_centre or cfg.pe_head == "none"
    report = {
        "checkpoint": str(checkpoint),
        "data": str(data_dir),
        "split": split,
        "method": "PR-only" if pr_only else cfg.pe_head.upper(),
        "config": cfg.name,
        "pe_head": cfg.pe_head,
        "pooling": cfg.pooling,
        "text_fusion": cfg.text_fusion,
        "epochs": payload.get("epoch_done"),
        "train_seconds": payload.get("train_seconds"),
        "query_subsample_seed": seed if max_queries > 0 else None,
        **evaluate(model, database, queries, pe_as_centre=pr_only),
    }
    if with_pr_only and not pr_only:
        report["pr_only"] = evaluate(model, database, queries, pe_as_centre=True)
    return report
