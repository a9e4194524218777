"""Shapes, determinism and the direction masks of the TOLoc model and its tokenizer (1 torch thread)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from tokenizers import Tokenizer

from export.checkpoint import build_model
from export.configs import REGISTRY, TINY
from export.model.map_input import class_histogram
from export.model.pooling import direction_masks, patch_centres_m
from export.tokenizer import EOS, PAD, HintTokenizer, train_wordlevel
from export.train_data import class_counts
from maps.directions import DIRECTIONS, TOP, direction_of_offset
from maps.taxonomy import ALL_CLASSES
from maps.templates import sentence

torch.set_num_threads(1)

HINTS = (
    "The pose is on top of road.",
    "The pose is north of building, road and tree.",
    "The pose is south of None.",
    "The pose is west of street lamp and water fountain.",
    "The pose is east of grass.",
)


@pytest.fixture(scope="module")
def tokenizer_json() -> str:
    return train_wordlevel(HINTS, TINY.context_length, extra_words=ALL_CLASSES)


def _tiles(batch: int, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return torch.stack([torch.randint(0, n, (batch, 200, 200), generator=g) for n in (8, 10, 34)], 1).to(torch.uint8)


def test_graph_methods_have_the_interface_shapes(tokenizer_json: str) -> None:
    model = build_model(TINY, tokenizer_json).eval()
    ids = torch.from_numpy(HintTokenizer(tokenizer_json).encode([HINTS] * 3))
    with torch.no_grad():
        d_t, hint_tokens = model.encode_text(ids)
        d_o, f_o = model.encode_map(_tiles(3))
        offset = model.toa(d_t, hint_tokens, f_o)
    assert ids.shape == (3, 5, TINY.context_length) and ids.dtype == torch.int64
    assert d_t.shape == (3, TINY.embed_dim) and hint_tokens.shape == (3, 5, TINY.hint_dim)
    assert d_o.shape == (3, TINY.embed_dim) and f_o.shape == (3, TINY.f_o_grid**2, TINY.map_token_dim)
    assert offset.shape == (3, 2)
    assert torch.allclose(d_t.norm(dim=1), torch.ones(3)) and torch.allclose(d_o.norm(dim=1), torch.ones(3))
    assert TINY.f_o_grid**2 <= 100 and TINY.map_token_dim <= 64


@pytest.mark.parametrize("readout", ["heatmap", "flatten"])
def test_toa_offset_is_bounded_and_batch_independent(tokenizer_json: str, readout: str) -> None:
    model = build_model(TINY.with_overrides(pe_readout=readout), tokenizer_json).eval()
    g = torch.Generator().manual_seed(1)
    d_t = torch.randn(4, TINY.embed_dim, generator=g)
    hints = torch.randn(4, 5, TINY.hint_dim, generator=g)
    f_o = torch.randn(4, 100, TINY.map_token_dim, generator=g) * 50
    with torch.no_grad():
        batched = model.toa(d_t, hints, f_o)
        single = torch.cat([model.toa(d_t[i : i + 1], hints[i : i + 1], f_o[i : i + 1]) for i in range(4)])
    assert batched.abs().max() <= TINY.max_offset_m
    assert torch.allclose(batched, single, atol=1e-5)


def test_direction_masks_follow_the_text_generators_rule_at_patch_centres() -> None:
    masks = direction_masks(TINY.f_o_grid, TINY.top_radius_m)
    centres = patch_centres_m(TINY.f_o_grid)
    assert masks.shape == (len(DIRECTIONS), 100)
    assert (masks.sum(axis=0) == 1).all(), "every patch lies in exactly one region"
    assert masks.sum(axis=1).min() > 0, "no region is empty"
    # top: the four patches touching the 3 m disc around the tile centre (none has its centre inside it)
    assert set(np.flatnonzero(masks[TOP])) == {44, 45, 54, 55}
    assert (np.hypot(centres[:, 0], centres[:, 1]) > TINY.top_radius_m).all()
    rule = direction_of_offset(centres[:, 0], centres[:, 1], TINY.top_radius_m)
    others = ~masks[TOP]
    assert (masks.argmax(axis=0)[others] == rule[others]).all()
    # row 0 is north: the top-middle patch is north, the left-middle one west
    assert DIRECTIONS[masks[:, 4].argmax()] == "north" and DIRECTIONS[masks[:, 40].argmax()] == "west"


def test_numpy_class_counts_equal_the_models_histogram_input() -> None:
    tiles = _tiles(2, seed=3)
    counts = np.stack([class_counts(t.numpy(), TINY.histogram_pool_px) for t in tiles])
    expected = class_histogram(tiles, TINY.histogram_pool_px).numpy()
    assert np.array_equal(counts / TINY.histogram_pool_px**2, expected)


def test_paragraph_fusion_and_global_pooling_make_the_ct2loc_like_variant() -> None:
    cfg = TINY.with_overrides(text_fusion="paragraph", pooling="global", pe_head="none")
    tok_json = train_wordlevel(HINTS, cfg.paragraph_context_length)
    tokenizer = HintTokenizer(tok_json, paragraph=True)
    model = build_model(cfg, tok_json).eval()
    ids = torch.from_numpy(tokenizer.encode([HINTS] * 2))
    with torch.no_grad():
        d_t, hint_tokens = model.encode_text(ids)
        d_o, f_o = model.encode_map(_tiles(2))
        offset = model.toa(d_t, hint_tokens, f_o)
    assert ids.shape == (2, 1, cfg.paragraph_context_length)
    assert hint_tokens.shape == (2, 5, cfg.hint_dim) and d_o.shape == (2, cfg.embed_dim)
    assert torch.equal(offset, torch.zeros(2, 2))
    assert model.pooling.region_weights.shape == (1, 100)


def test_tokenizer_json_lowercases_splits_punctuation_pads_and_ends_with_eos(tokenizer_json: str) -> None:
    runtime = Tokenizer.from_str(tokenizer_json)
    encoded = runtime.encode("THE POSE is north of Building,road and tree.")
    tokens = [t for t in encoded.tokens if t != PAD]
    assert tokens == ["the", "pose", "is", "north", "of", "building", ",", "road", "and", "tree", ".", EOS]
    assert len(encoded.ids) == TINY.context_length
    longest = sentence("north", ["water fountain", "recycling station", "charging station"])
    assert runtime.encode(longest).tokens[-1] in (PAD, EOS)
    assert EOS in runtime.encode(longest).tokens


@pytest.mark.parametrize("name", ["clip-b32", "clip-b16", "siglip-b16-224"])
def test_big_backbone_configs_construct_on_the_meta_device(name: str) -> None:
    cfg = REGISTRY[name]
    with torch.device("meta"):
        model = build_model(cfg, train_wordlevel(HINTS, 8))
    n_params = sum(p.numel() for p in model.parameters())
    assert 120e6 < n_params < 260e6, n_params
    assert model.text.tower.context_length == cfg.context_length
    assert model.map.tower_grid == cfg.image_size // cfg.patch_size
