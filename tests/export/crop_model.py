"""A seeded, untrained, narrow `tiny` model and a dataset of the real Helsinki crop, for export-side tests."""

from __future__ import annotations

from pathlib import Path

import torch

from export.checkpoint import build_model, save_checkpoint
from export.configs import TINY
from export.tokenizer import train_wordlevel
from maps.build import BuildOptions, build_dataset
from maps.dataset import Dataset, load_dataset
from maps.taxonomy import ALL_CLASSES

CROP = Path(__file__).resolve().parents[1] / "data" / "helsinki_crop.osm.pbf"
SMALL = TINY.with_overrides(
    text_width=32, text_layers=1, hint_dim=32, vision_width=32, vision_layers=1, embed_dim=32,
    toa_width=16, map_token_dim=16,
)  # fmt: skip


def crop_dataset_and_checkpoint(root: Path) -> tuple[Dataset, Path]:
    """Build the crop's dataset (25 m stride, seed 0) and save a seeded random-init model for it under root."""
    torch.set_num_threads(1)
    build_dataset(CROP, root / "ds", BuildOptions(stride_m=25.0, seed=0))
    dataset = load_dataset(root / "ds")
    corpus = [h for q in dataset.queries("train") for h in q.hints]
    tokenizer_json = train_wordlevel(corpus, SMALL.context_length, list(ALL_CLASSES))
    torch.manual_seed(0)
    state = {"epoch_done": 0, "history": [], "train_seconds": 0.0}
    save_checkpoint(root / "tiny.pt", build_model(SMALL, tokenizer_json), tokenizer_json, state)
    return dataset, root / "tiny.pt"
