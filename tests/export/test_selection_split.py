"""Checkpoints are chosen on the select split where a dataset has one: val, the reported split, chooses nothing."""

from __future__ import annotations

from pathlib import Path

from export.train_generator import selection_split
from maps.build import BuildOptions, build_dataset
from maps.dataset import load_dataset

CROP = Path(__file__).resolve().parents[1] / "data" / "helsinki_crop.osm.pbf"


def test_the_select_split_chooses_and_val_only_where_there_is_no_select(tmp_path: Path) -> None:
    with_select = tmp_path / "with"
    build_dataset(CROP, with_select, BuildOptions(stride_m=10.0, seed=0, select_share=0.2))
    without = tmp_path / "without"
    build_dataset(CROP, without, BuildOptions(stride_m=10.0, seed=0, select_share=0.0))
    assert selection_split(load_dataset(with_select)) == "select"
    assert selection_split(load_dataset(without)) == "val"
