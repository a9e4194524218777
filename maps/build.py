"""`maps build`: OSM extract -> city raster -> tiles -> queries -> dataset folder, deterministic for a seed."""

from __future__ import annotations

import hashlib
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from maps.dataset import (
    DATASET_FORMAT,
    DATASET_VERSION,
    DROPPED,
    SPLIT_NAMES,
    QueryRecord,
    split_by_region,
    write_dataset,
)
from maps.observer import observe_many, preset
from maps.osm_reader import read_osm
from maps.queries import iter_hint_batches, sample_position, semantic_mask, standable_mask
from maps.raster import PX_PER_M, rasterize_map
from maps.taxonomy import ALL_CLASSES, TAXONOMY_VERSION
from maps.templates import (
    DEFAULT_LISTING,
    TEMPLATES_VERSION,
    Listing,
    hint_token_count,
    template_manifest,
    word_pre_tokenizer,
)
from maps.tiles import (
    DEFAULT_GRID_STRIDE_M,
    DEFAULT_TRAJECTORY_STRIDE_M,
    TILE_SIZE_M,
    grid_centres,
    trajectory_centres,
)
from maps.visibility import PackedRaster, ordered_codes, polar_grid, seen_classes
from toloc_edge.errors import InputFileError, UsageError

LAYOUTS = ("trajectory", "grid")
SPLIT_MODES = ("regions", "whole")


@dataclass(frozen=True)
class BuildOptions:
    """What `maps build` was asked for."""

    layout: str = "trajectory"
    stride_m: float | None = None
    seed: int = 0
    split: str = "regions"  # "regions": val / select / train bands, south to north; "whole": every tile in "test"
    val_share: float = 0.15
    select_share: float = 0.10
    listing: Listing = DEFAULT_LISTING
    observer: str | None = None  # a maps.observer preset writes the sentences (None: the listing's generator)

    def check(self) -> None:
        """Refuse options that cannot build, in one line, before any extract is read."""
        if self.layout not in LAYOUTS:
            raise UsageError(f"unknown layout {self.layout!r} ({' or '.join(LAYOUTS)})")
        if self.split not in SPLIT_MODES:
            raise UsageError(f"unknown split mode {self.split!r} ({' or '.join(SPLIT_MODES)})")
        if self.stride_m is not None and not self.stride_m > 0:
            raise UsageError(f"the tile stride must be positive (got {self.stride_m} m)")
        if self.observer is not None:
            try:
                preset(self.observer)
            except ValueError as exc:
                raise UsageError(str(exc)) from None
            if self.listing != DEFAULT_LISTING:
                raise UsageError("--observer writes its own sentences: it takes no --listing")
        if not (self.val_share > 0.0 and self.select_share >= 0.0 and self.val_share + self.select_share < 1.0):
            raise UsageError(
                f"val and select shares must be positive and sum below 1 (got {self.val_share}, {self.select_share})"
            )

    @property
    def effective_stride_m(self) -> float:
        if self.stride_m is not None:
            return self.stride_m
        return DEFAULT_TRAJECTORY_STRIDE_M if self.layout == "trajectory" else DEFAULT_GRID_STRIDE_M


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _sentence_stats(hints: list[list[str]], listing: Listing) -> dict:
    """How many sentences name each class, the share that say None, and tokens per hint (p50/p99/max).

    Sentences are read back by the runtime's hint reader (one parser); tokens are counted as the word-level
    tokenizer splits them (whitespace, then punctuation) plus its [EOS]."""
    from toloc_edge.hints import HintReader

    reader = HintReader(template_manifest(listing))
    splitter = word_pre_tokenizer()
    counts: Counter[str] = Counter()
    classes_per_hint: list[int] = []
    tokens: list[int] = []
    for five in hints:
        for per_dir in reader.read(" ".join(five)).classes:
            counts.update(per_dir)
            classes_per_hint.append(len(per_dir))
        tokens.extend(hint_token_count(sentence, splitter) for sentence in five)
    per_hint = np.array(classes_per_hint or [0])
    token_counts = np.array(tokens or [0])
    return {
        "sentence_class_counts": dict(sorted(counts.items())),
        "classes_in_sentences": len(counts),
        "none_sentence_share": round(float((per_hint == 0).mean()), 4),
        "classes_per_hint": {
            "p50": float(np.percentile(per_hint, 50)),
            "p99": float(np.percentile(per_hint, 99)),
            "max": int(per_hint.max()),
            "over_3_share": round(float((per_hint > 3).mean()), 4),
        },
        "tokens_per_hint": {
            "p50": float(np.percentile(token_counts, 50)),
            "p99": float(np.percentile(token_counts, 99)),
            "max": int(token_counts.max()),
        },
    }


def build_dataset(
    osm_path: Path, out_dir: Path, options: BuildOptions, progress: Callable[[int, int], None] | None = None
) -> dict:
    """Build and write a dataset folder; returns its stats. `progress(done, total)` reports queries."""
    options.check()
    t0 = time.perf_counter()
    osm = read_osm(osm_path)
    if not osm.elements:
        raise InputFileError(f"no element of {osm_path} matches the taxonomy ({osm.untyped_count} untyped)")
    raster, grid = rasterize_map(osm, PX_PER_M)
    t_raster = time.perf_counter()
    stride_m = options.effective_stride_m
    if options.layout == "trajectory":
        centres, km = trajectory_centres(osm.trajectory_lines(), grid, stride_m)
    else:
        centres, km = grid_centres(grid, stride_m), 0.0
    if options.split == "regions":
        splits = split_by_region(centres, grid, options.val_share, options.select_share)
    else:
        splits = np.full(len(centres), SPLIT_NAMES.index("test"), dtype=np.uint8)
    keep = splits != DROPPED
    centres, splits = centres[keep], splits[keep]
    if len(centres) == 0:
        raise InputFileError(f"{osm_path} gives no tiles for layout {options.layout!r}")

    rng = np.random.default_rng(options.seed)
    preferred, standable = semantic_mask(raster), standable_mask(raster)
    sampled = [sample_position(preferred, standable, grid, c, rng) for c in centres]
    has_position = np.array([p is not None for p in sampled], dtype=bool)
    dropped_no_position = {s: int(((splits == SPLIT_NAMES.index(s)) & ~has_position).sum()) for s in SPLIT_NAMES}
    centres, splits = centres[has_position], splits[has_position]
    if len(centres) == 0:
        raise InputFileError(f"{osm_path}: no tile offers a position outside a building")
    positions = np.stack([p for p in sampled if p is not None])
    done = 0

    def _tick(n: int) -> None:
        nonlocal done
        done += n
        if progress is not None:
            progress(done, len(positions))

    hints = list(iter_hint_batches(raster, grid, positions, _tick, options.listing))
    if options.observer is not None:  # the same positions, said by the observer (seeded by the build's seed)
        polar = polar_grid(grid.px_per_m)
        seen = seen_classes(PackedRaster.from_raster(raster, grid, polar), positions, polar)
        visible = ordered_codes(*seen, len(ALL_CLASSES))
        hints = [list(five) for five in observe_many(preset(options.observer), visible, options.seed)]
    queries: dict[str, list[QueryRecord]] = {}
    for tile_id, (centre, pos, five) in enumerate(zip(centres, positions, hints, strict=True)):
        split = SPLIT_NAMES[splits[tile_id]]
        record = QueryRecord(
            tile_id, tile_id, (float(centre[0]), float(centre[1])), (float(pos[0]), float(pos[1])), tuple(five)
        )  # type: ignore[arg-type]
        queries.setdefault(split, []).append(record)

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
        "listing": options.listing.name,
        "observer": options.observer or "generator",
        "split_codes": list(SPLIT_NAMES),
        "layout": options.layout,
        "stride_m": stride_m,
        "seed": options.seed,
        "split_mode": options.split,
        "val_share": options.val_share,
        "select_share": options.select_share,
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
        "tiles_dropped_no_position": {k: v for k, v in dropped_no_position.items() if v},
        **_sentence_stats(hints, options.listing),
        "raster_shape": list(raster.shape),
        "seconds_rasterize": round(t_raster - t0, 2),
        "seconds_total": round(time.perf_counter() - t0, 2),
    }
    write_dataset(out_dir, meta, raster, centres, splits, queries, stats)
    return stats
