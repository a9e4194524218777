"""A checkpoint that does not fit the model says which weights do not fit (load_state_dict's words, one line)."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from export.checkpoint import build_model, load_model, save_checkpoint
from export.configs import TINY
from export.tokenizer import train_wordlevel
from maps.taxonomy import ALL_CLASSES
from toloc_edge.errors import InputFileError

SMALL = TINY.with_overrides(text_width=32, text_layers=1, hint_dim=32, vision_width=32, vision_layers=1,
                            embed_dim=32, toa_width=16, map_token_dim=16)  # fmt: skip


def test_a_checkpoint_missing_a_weight_names_it_on_one_line(tmp_path: Path) -> None:
    tokenizer_json = train_wordlevel(["The pose is on top of road."], SMALL.context_length, list(ALL_CLASSES))
    path = tmp_path / "cut.pt"
    save_checkpoint(path, build_model(SMALL, tokenizer_json), tokenizer_json, {})
    payload = torch.load(path, weights_only=True)
    dropped = sorted(payload["model"])[0]
    del payload["model"][dropped]
    torch.save(payload, path)
    with pytest.raises(InputFileError) as refused:
        load_model(path)
    message = str(refused.value)
    assert "Missing key" in message and dropped in message and "\n" not in message
    assert isinstance(refused.value.__cause__, RuntimeError)
