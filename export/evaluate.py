"""Evaluation: encode a split's database and queries, retrieve by cosine similarity, localize on the top-1 tile."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from export.model import TOLocModel
from export.train_data import QuerySet, TileInputs
from toloc_edge.metrics import localization_report, top_k_indices

TOP_K = 10


@dataclass
class Database:
    """Encoded tiles of one split: d_O [Z, D], F_O [Z, Q*Q, C], centres [Z, 2] metres."""

    d_o: torch.Tensor
    f_o: torch.Tensor
    centres_xy: np.ndarray


@torch.no_grad()
def encode_database(model: TOLocModel, tiles: TileInputs, centres_xy: np.ndarray, batch: int = 256) -> Database:
    """Encode every cached tile in cache order."""
    d_os, f_os = [], []
    for start in range(0, len(tiles.tile_ids), batch):
        rows = np.arange(start, min(start + batch, len(tiles.tile_ids)))
        f_o = model.map.encode_input(tiles.batch(rows))
        d_os.append(model.pooling(f_o))
        f_os.append(f_o)
    return Database(torch.cat(d_os), torch.cat(f_os), centres_xy)


@torch.no_grad()
def localize(
    model: TOLocModel, database: Database, queries: QuerySet, pe_as_centre: bool = False, batch: int = 256
) -> tuple[np.ndarray, np.ndarray]:
    """(top-K database rows [N, K], predicted positions [N, 2]); PR-only predicts the top-1 tile centre."""
    tops, predictions = [], []
    for start in range(0, len(queries), batch):
        d_t, hints = model.encode_text(queries.token_ids[start : start + batch])
        top = top_k_indices((d_t @ database.d_o.T).numpy(), TOP_K)
        centre = database.centres_xy[top[:, 0]]
        if pe_as_centre:
            offset = np.zeros_like(centre)
        else:
            offset = model.toa(d_t, hints, database.f_o[torch.from_numpy(top[:, 0])]).double().numpy()
        tops.append(top)
        predictions.append(centre + offset)
    return np.concatenate(tops), np.concatenate(predictions)


def evaluate(model: TOLocModel, database: Database, queries: QuerySet, pe_as_centre: bool = False) -> dict[str, float]:
    """The paper's metrics plus Z (database tiles) and the query count."""
    model.eval()
    top, predicted = localize(model, database, queries, pe_as_centre)
    report = localization_report(database.centres_xy[top], predicted, queries.positions_xy)
    return {**report, "Z": len(database.centres_xy), "queries": len(queries)}
