"""Training and evaluation data from a dataset folder: token ids, cached tower inputs, positions, tile centres.

Tiles are crops of the dataset's city raster (ds.crop_tile), cut when a batch needs them (45K Helsinki tiles
would take 6 GB as cached histograms). For the histogram input the per-cell class counts are a numpy bincount
(about 1 ms a tile, export.tower_input), which spares training the comparison-heavy one-hot of MapInput.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from export.configs import ModelConfig
from export.tokenizer import HintTokenizer
from export.tower_input import class_counts


class TileInputs:
    """Tower inputs for a set of tile ids (rows = positions in tile_ids): class shares (histogram) or raw tiles."""

    def __init__(self, dataset: object, tile_ids: np.ndarray, cfg: ModelConfig) -> None:
        self.dataset = dataset
        self.histogram = cfg.map_input == "histogram"
        self.pool_px = cfg.histogram_pool_px
        self.tile_ids = np.asarray(tile_ids, dtype=np.int64)
        self.row_of = {int(t): i for i, t in enumerate(self.tile_ids)}

    def rows(self, tile_ids: np.ndarray) -> np.ndarray:
        """Cache rows of the given tile ids."""
        return np.array([self.row_of[int(t)] for t in tile_ids], dtype=np.int64)

    def batch(self, rows: np.ndarray) -> torch.Tensor:
        """Float tower input for the histogram kind, uint8 tiles for rgb."""
        crops = [self.dataset.crop_tile(int(t)) for t in self.tile_ids[rows]]
        if not self.histogram:
            return torch.from_numpy(np.stack(crops))
        counts = np.stack([class_counts(c, self.pool_px) for c in crops])
        return torch.from_numpy(counts).float() / float(self.pool_px**2)


@dataclass
class QuerySet:
    """One split's queries as arrays: token ids [N, P, L], tile id, tile centre and true position (metres)."""

    token_ids: torch.Tensor
    tile_ids: np.ndarray
    tile_centres_xy: np.ndarray
    positions_xy: np.ndarray

    def __len__(self) -> int:
        return len(self.tile_ids)


def load_queries(dataset: object, split: str, tokenizer: HintTokenizer) -> QuerySet:
    """Tokenize every query of a split."""
    records = dataset.queries(split)
    ids = tokenizer.encode([r.hints for r in records])
    return QuerySet(
        token_ids=torch.from_numpy(ids),
        tile_ids=np.array([r.tile_id for r in records], dtype=np.int64),
        tile_centres_xy=np.array([r.tile_centre_xy for r in records], dtype=np.float64),
        positions_xy=np.array([r.position_xy for r in records], dtype=np.float64),
    )
