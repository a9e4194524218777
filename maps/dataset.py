"""Datasets: building them from an OSM extract, splitting by region, writing them to a folder and reading back.

Folder layout (docs/INTERFACES.md): meta.json, raster.npy.gz, tiles.npz, queries_<split>.jsonl (train, val, test,
select), stats.json.
Every file is written deterministically for a seed (gzip and zip timestamps fixed), so two builds compare
byte for byte.
"""

from __future__ import annotations

import gzip
import io
import json
import zipfile
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from maps.tiles import TILE_SIZE_M, crop, tile_size_px
from toloc_edge.errors import InputFileError
from toloc_edge.geo import LocalFrame, RasterGrid

DATASET_FORMAT = "toloc-dataset"
DATASET_VERSION = 1
SPLIT_NAMES = ("train", "val", "test", "select")
DROPPED = 255


@dataclass(frozen=True)
class QueryRecord:
    """One text query: its five hints, the tile it belongs to and where it truly is (local metres)."""

    query_id: int
    tile_id: int
    tile_centre_xy: tuple[float, float]
    position_xy: tuple[float, float]
    hints: tuple[str, str, str, str, str]


def _band_edge_y(centres_xy: np.ndarray, grid: RasterGrid, share: float) -> float:
    """The y (metres) below which about `share` of the tile centres lie, snapped to a pixel boundary."""
    y = float(np.quantile(centres_xy[:, 1], share))
    return grid.y_max_m - round((grid.y_max_m - y) * grid.px_per_m) / grid.px_per_m


def split_by_region(
    centres_xy: np.ndarray,
    grid: RasterGrid,
    val_share: float,
    select_share: float = 0.0,
    tile_size_m: float = TILE_SIZE_M,
) -> np.ndarray:
    """Split codes (SPLIT_NAMES indices, DROPPED): from south to north, val holds the southern band of about
    val_share of the tiles, select the next band of about select_share (none at 0), train the rest.

    Each dividing line lies on a pixel boundary; tiles that would reach across one are dropped, so no raster pixel
    belongs to tiles of two splits. Val does not depend on select_share, so val figures stay comparable; select
    lies south of train, where the trainer's positions (kept north of the train band's south edge) never reach.
    """
    y_val = _band_edge_y(centres_xy, grid, val_share)
    y_train = _band_edge_y(centres_xy, grid, val_share + select_share) if select_share > 0 else y_val
    half = tile_size_m / 2.0
    south, north = centres_xy[:, 1] - half, centres_xy[:, 1] + half
    codes = np.full(len(centres_xy), DROPPED, dtype=np.uint8)
    codes[north <= y_val] = SPLIT_NAMES.index("val")
    if select_share > 0:
        codes[(south >= y_val) & (north <= y_train)] = SPLIT_NAMES.index("select")
    codes[south >= y_train] = SPLIT_NAMES.index("train")
    return codes


def _zip_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    """An .npz archive with fixed timestamps (numpy's savez stamps the current time)."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        for name, array in arrays.items():
            info = zipfile.ZipInfo(f"{name}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            payload = io.BytesIO()
            np.save(payload, array, allow_pickle=False)
            archive.writestr(info, payload.getvalue())
    return buffer.getvalue()


def write_dataset(
    out_dir: Path,
    meta: dict,
    raster: np.ndarray,
    centres_xy: np.ndarray,
    splits: np.ndarray,
    queries: dict[str, list[QueryRecord]],
    stats: dict,
) -> None:
    """Write every file of a dataset folder."""
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "meta.json").write_text(json.dumps(meta, indent=2, sort_keys=True) + "\n")
    raw = io.BytesIO()
    np.save(raw, raster, allow_pickle=False)
    with (
        open(out_dir / "raster.npy.gz", "wb") as fh,
        gzip.GzipFile(fileobj=fh, mode="wb", mtime=0, compresslevel=6) as gz,
    ):
        gz.write(raw.getvalue())
    (out_dir / "tiles.npz").write_bytes(_zip_bytes({"centre_xy": centres_xy, "split": splits}))
    for split, records in queries.items():
        with open(out_dir / f"queries_{split}.jsonl", "w") as fh:
            for r in records:
                fh.write(
                    json.dumps(
                        {
                            "query_id": r.query_id,
                            "tile_id": r.tile_id,
                            "tile_centre": list(r.tile_centre_xy),
                            "position": list(r.position_xy),
                            "hints": list(r.hints),
                        }
                    )
                    + "\n"
                )
    (out_dir / "stats.json").write_text(json.dumps(stats, indent=2, sort_keys=True) + "\n")


class Dataset:
    """A dataset folder, read lazily: the city raster, its tiles and the queries of each split."""

    def __init__(self, root: Path) -> None:
        self.root = root
        meta_path = root / "meta.json"
        if not meta_path.is_file():
            raise InputFileError(f"not a dataset folder (no meta.json): {root}")
        try:
            self.meta = json.loads(meta_path.read_text())
        except json.JSONDecodeError as exc:
            raise InputFileError(f"corrupt meta.json in {root}: {exc}") from exc
        if self.meta.get("format") != DATASET_FORMAT or self.meta.get("version") != DATASET_VERSION:
            raise InputFileError(f"unsupported dataset format in {root}: {self.meta.get('format')}")
        g = self.meta["grid"]
        self.grid = RasterGrid(g["x_min_m"], g["y_max_m"], g["px_per_m"], g["rows"], g["cols"])
        self.frame = LocalFrame(self.meta["origin_lat_deg"], self.meta["origin_lon_deg"])
        try:
            with np.load(root / "tiles.npz", allow_pickle=False) as tiles:
                self.tile_centres_xy = tiles["centre_xy"]
                self.tile_split = tiles["split"]
        except (OSError, KeyError, ValueError, zipfile.BadZipFile) as exc:
            raise InputFileError(f"missing or corrupt tiles.npz in dataset folder {root}: {exc}") from None

    @cached_property
    def raster(self) -> np.ndarray:
        """The city raster, uint8 [3, rows, cols]."""
        try:
            with gzip.open(self.root / "raster.npy.gz", "rb") as gz:
                return np.lib.format.read_array(gz, allow_pickle=False)
        except (OSError, EOFError, ValueError) as exc:
            raise InputFileError(f"missing or corrupt raster.npy.gz in dataset folder {self.root}: {exc}") from None

    @property
    def tile_size_px(self) -> int:
        return tile_size_px(self.grid, self.meta.get("tile_size_m", TILE_SIZE_M))

    def splits(self) -> list[str]:
        """The split names that hold queries."""
        return [s for s in SPLIT_NAMES if (self.root / f"queries_{s}.jsonl").is_file()]

    def tile_ids(self, split: str) -> np.ndarray:
        """Indices of the split's tiles: its retrieval database."""
        if split not in SPLIT_NAMES:
            raise InputFileError(f"unknown split {split!r}; this dataset has {self.splits()}")
        return np.flatnonzero(self.tile_split == SPLIT_NAMES.index(split))

    def queries(self, split: str) -> list[QueryRecord]:
        """Every query of a split, in file order."""
        path = self.root / f"queries_{split}.jsonl"
        if not path.is_file():
            raise InputFileError(f"dataset {self.root} has no split {split!r}; it has {self.splits()}")
        out = []
        with open(path) as fh:
            for number, line in enumerate(fh, start=1):
                try:
                    d = json.loads(line)
                    record = QueryRecord(
                        d["query_id"], d["tile_id"], tuple(d["tile_centre"]), tuple(d["position"]), tuple(d["hints"])
                    )
                except (json.JSONDecodeError, KeyError, TypeError) as exc:
                    raise InputFileError(f"{path}:{number}: not a dataset query record ({exc!r})") from None
                out.append(record)
        return out

    def crop_at(self, centre_xy: tuple[float, float]) -> np.ndarray:
        """The tile window of the raster at any centre, uint8 [3, 200, 200], zero-padded at the edge."""
        return crop(self.raster, self.grid, centre_xy, self.tile_size_px)

    def crop_tile(self, tile_id: int) -> np.ndarray:
        """The raster window of tile `tile_id`."""
        if not 0 <= tile_id < len(self.tile_centres_xy):
            raise InputFileError(f"tile {tile_id} does not exist (this dataset has {len(self.tile_centres_xy)})")
        centre = self.tile_centres_xy[tile_id]
        return self.crop_at((float(centre[0]), float(centre[1])))


def load_dataset(root: Path | str) -> Dataset:
    """Open a dataset folder written by `toloc-edge maps build`."""
    return Dataset(Path(root))
