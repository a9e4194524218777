"""An in-memory dataset with maps.dataset's API: random class raster, tiles on a grid, template hints."""

from __future__ import annotations

import numpy as np

from maps.dataset import QueryRecord

DIRECTION_WORDS = ("on top of", "north of", "south of", "west of", "east of")
CLASSES = ("building", "road", "tree", "bench", "grass")


class SyntheticDataset:
    """n_side x n_side tiles 10 m apart on a random block raster at 4 px/m; one query a tile; every 4th tile is val."""

    def __init__(self, n_side: int = 6, seed: int = 0) -> None:
        rng = np.random.default_rng(seed)
        side_px = 200 + 40 * (n_side - 1)
        blocks = -(-side_px // 20)
        coarse = [rng.integers(0, n, (blocks, blocks), dtype=np.uint8) for n in (8, 10, 34)]
        # 5 m blocks of one class each, so tiles differ from one another as real ones do
        self.raster = np.stack([np.kron(c, np.ones((20, 20), np.uint8))[:side_px, :side_px] for c in coarse])
        offsets = 25.0 + 10.0 * np.arange(n_side)
        xs, ys = np.meshgrid(offsets, -offsets)
        self.tile_centres_xy = np.stack([xs.ravel(), ys.ravel()], axis=-1)
        self.split = np.where(np.arange(len(self.tile_centres_xy)) % 4 == 3, 1, 0)
        self._queries = []
        for tile_id, (cx, cy) in enumerate(self.tile_centres_xy):
            position = (float(cx + rng.uniform(-12.5, 12.5)), float(cy + rng.uniform(-12.5, 12.5)))
            hints = tuple(
                f"The pose is {word} {', '.join(rng.choice(CLASSES, 2, replace=False))}." for word in DIRECTION_WORDS
            )
            self._queries.append(QueryRecord(tile_id, tile_id, (float(cx), float(cy)), position, hints))

    def tile_ids(self, split: str) -> np.ndarray:
        return np.flatnonzero(self.split == ("train", "val").index(split))

    def queries(self, split: str) -> list[QueryRecord]:
        wanted = set(self.tile_ids(split).tolist())
        return [q for q in self._queries if q.tile_id in wanted]

    def crop_tile(self, tile_id: int) -> np.ndarray:
        cx, cy = self.tile_centres_xy[tile_id]
        col0 = round((cx - 25.0) * 4)
        row0 = round((-cy - 25.0) * 4)
        return self.raster[:, row0 : row0 + 200, col0 : col0 + 200].copy()
