"""`maps build`: OSM extract -> city raster -> tiles -> queries -> dataset folder, deterministic for a seed."""

from __future__ import annotations

import hashlib
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from maps.dataset import DATASET_FORMAT, DATASET_VERSION, SPLIT_NAMES, QueryRecord, split_by_region, write_dataset
from maps.osm_reader import read_osm
from maps.queries import iter_hint_batches, sample_position, semantic_mask
from maps.raster import PX_PER_M, rasterize_map
from maps.taxonomy import ALL_CLASSES, TAXONOMY_VERSION
from maps.templates import NONE_WORD, TEMPLATES_VERSION
from maps.tiles import (
    DEFAULT_GRID_STRIDE_M,
    DEFAULT_TRAJECTORY_STRIDE_M,
    TILE_SIZE_M,
    grid_centres,
    trajectory_centres,
)
from toloc_edge.errors import InputFileError


@dataclass(frozen=True)
class BuildOptions:
    """What `maps build` was asked for."""

    layout: str = "trajectory"
    stride_m: float | None = None
    seed: int = 0
    split: str = "regions"  # "regions": train / val bands; "whole": every tile in "test"
    val_share: float = 0.15

    @property
    def effective_stride_m(self) -> float:
        if self.stride_m is not None:
            return self.stride_m
        return DEFAULT_TRAJECTORY_STRIDE_M if self.layout == "trajectory" else DEFAULT_GRID_STRIDE_M


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _class_counts(hints: list[list[str]]) -> tuple[dict[str, int], float]:
    """How many sentences name each class, and the share of sentences that say None."""
    counts: Counter[str] = Counter()
    none = 0
    total = 0
    by_length = sorted(ALL_CLASSES, key=len, reverse=True)
    for five in hints:
        for s in five:
            total += 1
            semantic = s.rstrip(".").split(" of ", 1)[1]
            if semantic == NONE_WORD:
                none += 1
                continue
            for cls in by_length:
                if cls in semantic:
                    counts[cls] += 1
                    semantic = semantic.replace(cls, "")
    return dict(sorted(counts.items())), (none / total if total else 0.0)


def build_dataset(
    osm_path: Path, out_dir: Path, options: BuildOptions, progress: Callable[[int, int], None] | None = None
) -> dict:
    """Build and write a dataset folder; returns its stats. `progress(done, total)` reports queries."""
    t0 = time.perf_counter()
    osm = read_osm(osm_path)
    if not osm.elements:
        raise InputFileError(f"no element of {osm_path} matches the taxonomy ({osm.untyped_count} untyped)")
    raster, grid = rasterize_map(osm, PX_PER_M)
    t_raster = time.perf_counter()
    stride_m = options.effective_stride_m
    if options.layout == "trajectory":
        centres, km = trajectory_centres(osm.trajectory_lines(), grid, stride_m)
    elif options.layout == "grid":
        centres, km = grid_centres(grid, stride_m), 0.0
    else:
        raise InputFileError(f"unknown layout {options.layout!r} (trajectory or grid)")
    if options.split == "regions":
        splits = split_by_region(centres, grid, options.val_share)
    elif options.split == "whole":
        splits = np.full(len(centres), SPLIT_NAMES.index("test"), dtype=np.uint8)
    else:
        raise InputFileError(f"unknown split mode {options.split!r} (regions or whole)")
    keep = splits != 255
    centres, splits = centres[keep], splits[keep]
    if len(centres) == 0:
        raise InputFileError(f"{osm_path} gives no tiles for layout {options.layout!r}")

    rng = np.random.default_rng(options.seed)
    mask = semantic_mask(raster)
    positions = np.stack([sample_position(mask, grid, c, rng) for c in centres])
    done = 0

    def _tick(n: int) -> None:
        nonlocal done
        done += n
        if progress is not None:
            progress(done, len(positions))

    hints = list(iter_hint_batches(raster, grid, positions, _tick))
    queries: dict[str, list[QueryRecord]] = {}
    for tile_id, (centre, pos, five) in enumerate(zip(centres, positions, hints, strict=True)):
        split = SPLIT_NAMES[splits[tile_id]]
        record = QueryRecord(
            tile_id, tile_id, (float(centre[0]), float(centre[1])), (float(pos[0]), float(pos[1])), tuple(five)
        )  # type: ignore[arg-type]
        queries.setdefault(split, []).append(record)

    class_counts, none_share = _class_counts(hints)
    meta = {
        "format": DATASET_FORMAT,
        "version": DATASET_VERSION,
        "origin_lat_deg": osm.frame.origin_lat_deg,
        "origin_lon_deg": osm.frame.origin_lon_deg,
        "projection": "enu-wgs84",
        "grid": {
            "x_min_m": grid.x_min_m,
            "y_max_m": grid.y_max_m,
            "px_per_m": grid.px_per_m,
            "rows": grid.rows,
            "cols": grid.cols,
        },
        "tile_size_m": TILE_SIZE_M,
        "px_per_m": PX_PER_M,
        "channels": ["area", "way", "node"],
        "taxonomy_version": TAXONOMY_VERSION,
        "templates_version": TEMPLATES_VERSION,
        "split_codes": list(SPLIT_NAMES),
        "layout": options.layout,
        "stride_m": stride_m,
        "seed": options.seed,
        "split_mode": options.split,
        "val_share": options.val_share,
        "source": {"file": osm_path.name, "sha256": _sha256(osm_path)},
    }
    stats = {
        "queries": {s: len(q) for s, q in queries.items()},
        "tiles": {s: int((splits == SPLIT_NAMES.index(s)).sum()) for s in queries},
        "trajectory_km": round(km, 3),
        "elements": len(osm.elements),
        "untyped_elements": osm.untyped_count,
        "hidden_from_ground": {
            "elements_by_rule": dict(sorted(osm.hidden_by_rule.items())),
            "way_km_by_class": {c: round(m / 1000.0, 3) for c, m in sorted(osm.hidden_way_m_by_class.items())},
        },
        "element_class_counts": dict(sorted(osm.class_counts.items())),
        "sentence_class_counts": class_counts,
        "classes_in_sentences": len(class_counts),
        "none_sentence_share": round(none_share, 4),
        "raster_shape": list(raster.shape),
        "seconds_rasterize": round(t_raster - t0, 2),
        "seconds_total": round(time.perf_counter() - t0, 2),
    }
    write_dataset(out_dir, meta, raster, centres, splits, queries, stats)
    return stats
