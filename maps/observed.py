"""A dataset split's queries as an observer would say them: the same positions, their full visible lists (the
generator's `all` listing), then one description per position drawn by maps.observer, seeded."""

from __future__ import annotations

import numpy as np

from maps.dataset import Dataset
from maps.observer import observe_many, preset
from maps.oracle import describe_positions
from maps.templates import DEFAULT_LISTING
from toloc_edge.errors import InputFileError

OBSERVER_SEED = 0


def observed_hints(
    ds: Dataset, split: str, observer: str, seed: int = OBSERVER_SEED, limit: int = 0
) -> tuple[list[tuple[str, ...]], np.ndarray]:
    """(five sentences per query, "" for a sentence left out; true positions [N, 2]) of a split's queries written
    by the named observer preset. `limit`: that many queries, evenly spaced over the split (0: all)."""
    params = preset(observer)
    if not (ds.root / "raster.npy.gz").is_file():
        raise InputFileError(f"{ds.root} has no raster.npy.gz: an observer describes the map (run maps build)")
    records = ds.queries(split)
    if limit:
        records = records[:: max(1, len(records) // limit)][:limit]
    positions = np.array([r.position_xy for r in records], dtype=np.float64).reshape(-1, 2)
    visible = describe_positions(ds, positions, DEFAULT_LISTING)
    return observe_many(params, visible, seed), positions
