"""Datasets built from a real crop: determinism for a seed, disjoint split regions, queries inside tiles."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from maps.build import BuildOptions, build_dataset
from maps.dataset import Dataset, load_dataset, split_by_region
from maps.directions import DIRECTIONS
from maps.taxonomy import BUILDING_VALUE
from tests.maps.conftest import CROP

STATS_TIMING_KEYS = ("seconds_rasterize", "seconds_total")


def _files(root: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(root.iterdir()) if p.name != "stats.json"}


def _stats_without_timing(root: Path) -> dict:
    stats = json.loads((root / "stats.json").read_text())
    return {k: v for k, v in stats.items() if k not in STATS_TIMING_KEYS}


def test_same_seed_gives_byte_identical_files(crop_dataset_dir: Path, tmp_path: Path) -> None:
    again = tmp_path / "again"
    build_dataset(CROP, again, BuildOptions(stride_m=10.0, seed=0))
    assert _files(again) == _files(crop_dataset_dir)
    assert _stats_without_timing(again) == _stats_without_timing(crop_dataset_dir)


def test_another_seed_moves_the_queries(crop_dataset_dir: Path, tmp_path: Path) -> None:
    other = tmp_path / "other"
    build_dataset(CROP, other, BuildOptions(stride_m=10.0, seed=1))
    a = load_dataset(crop_dataset_dir).queries("train")
    b = load_dataset(other).queries("train")
    assert [q.tile_id for q in a] == [q.tile_id for q in b]
    assert any(qa.position_xy != qb.position_xy for qa, qb in zip(a, b, strict=True))


@pytest.fixture(scope="module")
def select_dataset_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The crop with a select band wide enough for this small map (a quarter of its tiles)."""
    out = tmp_path_factory.mktemp("select") / "ds"
    build_dataset(CROP, out, BuildOptions(stride_m=10.0, seed=0, select_share=0.25))
    return out


def _window_rows(ds: Dataset, split: str) -> list[int]:
    return [ds.grid.window(tuple(ds.tile_centres_xy[i]), ds.tile_size_px)[0] for i in ds.tile_ids(split)]


def test_train_select_and_val_tiles_share_no_raster_pixel(select_dataset_dir: Path) -> None:
    ds = load_dataset(select_dataset_dir)
    size = ds.tile_size_px
    train, select, val = (_window_rows(ds, s) for s in ("train", "select", "val"))
    assert len(train) > 0 and len(select) > 0 and len(val) > 0
    assert max(train) + size <= min(select) and max(select) + size <= min(val)  # north to south
    assert ds.splits() == ["train", "val", "select"]
    assert len(ds.queries("select")) == len(select)


def test_the_val_region_does_not_depend_on_the_select_band(crop_dataset_dir: Path, select_dataset_dir: Path) -> None:
    with_default, with_wide = load_dataset(crop_dataset_dir), load_dataset(select_dataset_dir)
    assert np.array_equal(
        with_default.tile_centres_xy[with_default.tile_ids("val")], with_wide.tile_centres_xy[with_wide.tile_ids("val")]
    )
    centres = np.column_stack([np.zeros(100), np.linspace(-100.0, 100.0, 100)])
    grid = with_default.grid
    for share in (0.0, 0.1, 0.3):
        codes = split_by_region(centres, grid, 0.15, share)
        assert np.array_equal(codes == 1, split_by_region(centres, grid, 0.15, 0.0) == 1)


def test_every_query_lies_in_its_tiles_central_square_with_five_ordered_hints(crop_dataset_dir: Path) -> None:
    ds = load_dataset(crop_dataset_dir)
    for split in ds.splits():
        for q in ds.queries(split):
            offset = np.subtract(q.position_xy, q.tile_centre_xy)
            assert np.abs(offset).max() <= 12.5
            assert np.allclose(ds.tile_centres_xy[q.tile_id], q.tile_centre_xy)
            assert len(q.hints) == 5
            assert q.hints[0].startswith("The pose is on top of ")
            for hint, direction in zip(q.hints[1:], DIRECTIONS[1:], strict=True):
                assert hint.startswith(f"The pose is {direction} of ")


def test_tile_crop_is_the_raster_window_and_pads_at_the_edge(crop_dataset_dir: Path) -> None:
    ds = load_dataset(crop_dataset_dir)
    windows = [(t, *ds.grid.window(tuple(ds.tile_centres_xy[t]), 200)) for t in range(len(ds.tile_centres_xy))]
    inside = [
        (t, r, c) for t, r, c in windows if r >= 0 and c >= 0 and r + 200 <= ds.grid.rows and c + 200 <= ds.grid.cols
    ]
    assert inside, "the crop has no tile whose window lies wholly inside the raster"
    tile_id, row0, col0 = inside[0]
    tile = ds.crop_tile(tile_id)
    assert tile.shape == (3, 200, 200) and tile.dtype == np.uint8
    assert np.array_equal(tile, ds.raster[:, row0 : row0 + 200, col0 : col0 + 200])
    corner = ds.crop_at((ds.grid.x_min_m, ds.grid.y_max_m))
    assert not corner[:, :100, :].any() and not corner[:, :, :100].any()


def test_stats_count_queries_classes_and_none_share(crop_dataset_dir: Path) -> None:
    stats = json.loads((crop_dataset_dir / "stats.json").read_text())
    ds = load_dataset(crop_dataset_dir)
    assert stats["queries"] == {s: len(ds.queries(s)) for s in ds.splits()}
    assert stats["classes_in_sentences"] == len(stats["sentence_class_counts"]) >= 20
    hints = [h for split in ds.splits() for q in ds.queries(split) for h in q.hints]
    none_share = sum(h.endswith(" None.") for h in hints) / len(hints)
    assert stats["none_sentence_share"] == pytest.approx(none_share, abs=1e-4)
    assert stats["trajectory_km"] > 1.0


def test_grid_layout_covers_the_map_at_its_stride(tmp_path: Path) -> None:
    out = tmp_path / "grid"
    build_dataset(CROP, out, BuildOptions(layout="grid", stride_m=50.0, split="whole"))
    ds = load_dataset(out)
    centres = ds.tile_centres_xy
    assert len(ds.queries("test")) == len(centres)
    steps = np.diff(np.unique(np.round(centres[:, 0], 2)))
    assert np.allclose(steps, 50.0, atol=0.25)


def test_no_query_of_any_split_stands_inside_a_building(crop_dataset_dir: Path) -> None:
    ds = load_dataset(crop_dataset_dir)
    for split in ds.splits():
        xy = np.array([q.position_xy for q in ds.queries(split)])
        rc = ds.grid.xy_to_pixel(xy)
        assert (ds.raster[0, rc[:, 0], rc[:, 1]] != BUILDING_VALUE).all(), split


def test_the_full_listing_is_the_default_and_recorded_with_its_sentence_lengths(crop_dataset_dir: Path) -> None:
    ds = load_dataset(crop_dataset_dir)
    stats = json.loads((crop_dataset_dir / "stats.json").read_text())
    assert ds.meta["listing"] == "all"
    assert stats["classes_per_hint"]["max"] > 3
    assert stats["tokens_per_hint"]["max"] >= stats["tokens_per_hint"]["p99"] >= stats["tokens_per_hint"]["p50"] > 0


@pytest.mark.parametrize("broken", ["tiles.npz", "raster.npy.gz"])
def test_a_dataset_folder_missing_or_corrupt_in_part_is_refused_in_one_line(
    crop_dataset_dir: Path, tmp_path: Path, broken: str
) -> None:
    from toloc_edge.errors import InputFileError

    folder = tmp_path / "ds"
    folder.mkdir()
    for name in ("meta.json", "tiles.npz", "raster.npy.gz"):
        (folder / name).write_bytes((crop_dataset_dir / name).read_bytes())
    (folder / broken).write_bytes(b"not what it says")
    with pytest.raises(InputFileError, match=broken):
        _ = load_dataset(folder).raster
    (folder / broken).unlink()
    with pytest.raises(InputFileError, match=broken):
        _ = load_dataset(folder).raster


def test_a_query_record_lacking_a_field_is_refused_with_its_line(crop_dataset_dir: Path, tmp_path: Path) -> None:
    from toloc_edge.errors import InputFileError

    folder = tmp_path / "ds"
    folder.mkdir()
    for name in ("meta.json", "tiles.npz"):
        (folder / name).write_bytes((crop_dataset_dir / name).read_bytes())
    lines = (crop_dataset_dir / "queries_val.jsonl").read_text().splitlines()[:3]
    broken = json.loads(lines[1])
    del broken["tile_id"]
    (folder / "queries_val.jsonl").write_text("\n".join([lines[0], json.dumps(broken), lines[2]]) + "\n")
    with pytest.raises(InputFileError, match=r"queries_val.jsonl:2: .*tile_id"):
        load_dataset(folder).queries("val")
