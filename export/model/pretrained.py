"""Load towers from a local open_clip checkpoint file (`--pretrained PATH`); nothing is downloaded.

open_clip's CLIP state dict keeps the vision tower under `visual.` and the text tower at the top level
(`token_embedding`, `positional_embedding`, `transformer.`, `ln_final`, `text_projection`); custom-text models
keep it under `text.`. Keys whose shapes differ from ours (e.g. `visual.proj`, our patch conv) are skipped.
"""

from __future__ import annotations

from pathlib import Path

import torch

from export.model.toloc import TOLocModel

_TEXT_TOP_LEVEL = ("token_embedding.", "positional_embedding", "transformer.", "ln_final.", "text_projection")


def _tower_state(state: dict[str, torch.Tensor]) -> tuple[dict[str, torch.Tensor], dict[str, torch.Tensor]]:
    visual = {k[len("visual.") :]: v for k, v in state.items() if k.startswith("visual.")}
    if any(k.startswith("text.") for k in state):
        text = {k[len("text.") :]: v for k, v in state.items() if k.startswith("text.")}
    else:
        text = {k: v for k, v in state.items() if k.startswith(_TEXT_TOP_LEVEL)}
    return text, visual


def load_open_clip_weights(model: TOLocModel, path: Path) -> dict[str, int]:
    """Copy matching tower weights into `model`; returns how many tensors each tower received."""
    state = torch.load(path, map_location="cpu", weights_only=True)
    state = state.get("state_dict", state)
    state = {k.removeprefix("module."): v for k, v in state.items()}
    text, visual = _tower_state(state)
    loaded = {}
    for name, tower, source in (("text", model.text.tower, text), ("map", model.map.tower, visual)):
        own = tower.state_dict()
        matching = {k: v for k, v in source.items() if k in own and own[k].shape == v.shape}
        tower.load_state_dict(matching, strict=False)
        loaded[name] = len(matching)
    if not loaded["text"] and not loaded["map"]:
        raise ValueError(f"{path}: no tensor matches this model's towers")
    return loaded
