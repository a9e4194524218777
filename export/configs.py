"""The backbone registry: one frozen dataclass per architecture, so a checkpoint carries the config it was built from.

`tiny` is trained from scratch on CPU; the CLIP/SigLIP entries follow open_clip's ViT-B configs and load weights
only from a local open_clip checkpoint file (`--pretrained PATH`): nothing here downloads.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace
from typing import Any

TILE_SIZE_M = 50.0
CHANNEL_CLASS_COUNTS = (8, 10, 34)  # raster values per channel (area, way, node), 0 = empty


@dataclass(frozen=True)
class ModelConfig:
    """Every size and switch of one TOLoc model; `pe_head`, `pooling`, `text_fusion` select the paper's baselines."""

    name: str
    # text tower (open_clip TextTransformer)
    tokenizer: str  # "wordlevel" (trained on our corpus) or "clip_bpe" (open_clip's vocabulary)
    vocab_size: int  # 0: taken from the trained tokenizer
    context_length: int  # tokens per hint (L); a paragraph uses paragraph_context_length
    paragraph_context_length: int
    text_width: int
    text_layers: int
    text_heads: int
    text_pool: str  # open_clip pool_type: "eos" (our tokenizer's [EOS]), "argmax" (CLIP), "last" (SigLIP)
    text_causal: bool
    hint_dim: int  # H: per-hint feature width (the text tower's output_dim)
    # map tower (open_clip VisionTransformer)
    map_input: str  # "histogram": per-channel class counts pooled to a coarse grid; "rgb": fixed colour rendering
    histogram_pool_px: int  # raster pixels per histogram cell (histogram input only)
    image_size: int  # the tower's input side in its own pixels (histogram cells or RGB pixels)
    patch_size: int
    vision_width: int
    vision_layers: int
    vision_heads: int
    f_o_grid: int  # Q: patch grid of F_O (tower tokens are average-pooled to Q x Q when the tower is finer)
    map_token_dim: int  # C: width of F_O
    # descriptors and heads
    embed_dim: int  # D: width of d_T and d_O
    toa_width: int
    toa_heads: int
    max_offset_m: float
    pe_head: str = "toa"  # "none" (PR only), "mlp" (MLP on [d_T, d_O]), "toa"
    pe_readout: str = "heatmap"  # "heatmap" (soft-argmax over patch centres + residual) or "flatten" (MLP)
    pooling: str = "direction"  # "direction" (five masked means) or "global" (one mean, CT2Loc-like)
    text_fusion: str = "hints"  # "hints" (five sequences, TNSWE) or "paragraph" (one sequence, CT2Loc-like)
    top_radius_m: float = 3.0  # sigma of the direction rule

    def to_dict(self) -> dict[str, Any]:
        """Plain dict for checkpoints and JSON."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> ModelConfig:
        """Inverse of to_dict; unknown keys are an error so a stale checkpoint fails loudly."""
        names = {f.name for f in fields(cls)}
        unknown = set(data) - names
        if unknown:
            raise ValueError(f"unknown model config keys: {sorted(unknown)}")
        return cls(**data)

    def with_overrides(self, **overrides: Any) -> ModelConfig:
        """A copy with the given fields replaced (None values are ignored)."""
        return replace(self, **{k: v for k, v in overrides.items() if v is not None})

    @property
    def patch_size_m(self) -> float:
        """Side of one F_O patch in metres."""
        return TILE_SIZE_M / self.f_o_grid


TINY = ModelConfig(
    name="tiny",
    tokenizer="wordlevel",
    vocab_size=0,
    context_length=16,  # longest hint: 14 words and marks (3 two-word classes) + [EOS]
    paragraph_context_length=72,
    text_width=128,
    text_layers=2,
    text_heads=4,
    text_pool="eos",
    text_causal=True,
    hint_dim=128,
    map_input="histogram",
    histogram_pool_px=4,
    image_size=50,
    patch_size=5,
    vision_width=128,  # 128 x 2 layers: the 160 x 3 tower cost 3x as much per step on these 2 cores
    vision_layers=2,
    vision_heads=4,
    f_o_grid=10,
    map_token_dim=64,
    embed_dim=128,
    toa_width=64,
    toa_heads=4,
    max_offset_m=25.0,
)

_CLIP_TEXT = dict(
    tokenizer="clip_bpe",
    vocab_size=49408,
    context_length=77,
    paragraph_context_length=77,
    text_width=512,
    text_layers=12,
    text_heads=8,
    text_pool="argmax",
    text_causal=True,
    hint_dim=512,
    map_input="rgb",
    histogram_pool_px=1,
    image_size=224,
    vision_width=768,
    vision_layers=12,
    vision_heads=12,
    f_o_grid=7,
    map_token_dim=64,
    embed_dim=512,
    toa_width=128,
    toa_heads=4,
    max_offset_m=25.0,
)

CLIP_B32 = ModelConfig(name="clip-b32", patch_size=32, **_CLIP_TEXT)
CLIP_B16 = ModelConfig(name="clip-b16", patch_size=16, **_CLIP_TEXT)
# SigLIP-B/16-224 sizes with open_clip's native towers (bidirectional text, last-token pooling); the stock
# SigLIP vision tower is a timm model, whose weights do not map onto the native VisionTransformer.
SIGLIP_B16_224 = ModelConfig(
    name="siglip-b16-224",
    patch_size=16,
    **{
        **_CLIP_TEXT,
        "vocab_size": 32000,
        "context_length": 64,
        "paragraph_context_length": 64,
        "text_width": 768,
        "text_heads": 12,
        "text_pool": "last",
        "text_causal": False,
        "hint_dim": 768,
        "embed_dim": 768,
    },
)

REGISTRY: dict[str, ModelConfig] = {c.name: c for c in (TINY, CLIP_B32, CLIP_B16, SIGLIP_B16_224)}


def get_config(name: str) -> ModelConfig:
    """The registered config called `name`."""
    if name not in REGISTRY:
        raise KeyError(f"unknown config {name!r}; known: {', '.join(REGISTRY)}")
    return REGISTRY[name]
