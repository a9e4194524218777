"""--pretrained: towers take matching weights from a local open_clip checkpoint file (nothing downloads)."""

from __future__ import annotations

from pathlib import Path

import torch
from open_clip.model import CLIP, CLIPTextCfg, CLIPVisionCfg

from export.checkpoint import build_model
from export.configs import TINY
from export.model.pretrained import load_open_clip_weights
from export.tokenizer import special_ids, train_wordlevel

torch.set_num_threads(1)


def test_open_clip_state_dict_fills_the_text_and_map_towers(tmp_path: Path) -> None:
    tok_json = train_wordlevel(["the pose is north of road ."], TINY.context_length)
    vocab_size, _, _ = special_ids(tok_json)
    text_cfg = CLIPTextCfg(
        context_length=TINY.context_length,
        vocab_size=vocab_size,
        width=TINY.text_width,
        heads=TINY.text_heads,
        layers=TINY.text_layers,
    )
    vision_cfg = CLIPVisionCfg(
        image_size=TINY.image_size,
        patch_size=TINY.patch_size,
        width=TINY.vision_width,
        layers=TINY.vision_layers,
        head_width=TINY.vision_width // TINY.vision_heads,
    )
    source = CLIP(embed_dim=TINY.hint_dim, vision_cfg=vision_cfg, text_cfg=text_cfg)
    path = tmp_path / "open_clip.pt"
    torch.save({"state_dict": {f"module.{k}": v for k, v in source.state_dict().items()}}, path)

    model = build_model(TINY, tok_json)
    loaded = load_open_clip_weights(model, path)
    assert loaded["text"] > 10 and loaded["map"] > 10
    assert torch.equal(model.text.tower.token_embedding.weight, source.token_embedding.weight)
    assert torch.equal(
        model.map.tower.transformer.resblocks[0].attn.in_proj_weight,
        source.visual.transformer.resblocks[0].attn.in_proj_weight,
    )
    # our histogram patch conv has 52 input channels, CLIP's RGB one 3: it is skipped, not forced
    assert model.map.tower.conv1.weight.shape[1] == 52
