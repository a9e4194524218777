"""The exported inference forms compute what the training-form model computes (random tiny models, 1 thread)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from tokenizers import Tokenizer

from export.checkpoint import build_model
from export.configs import TINY
from export.model.text_inference import (
    InferenceTextEncoder,
    PooledRowTower,
    PrefixCachedTower,
    pools_one_causal_row,
)
from export.model.toa_inference import FoldedToaDecode
from export.onnx_export import example_token_ids
from export.text_prefix import fixed_prefix_ids
from export.tokenizer import HintTokenizer, special_ids, train_wordlevel
from maps.directions import DIRECTIONS
from maps.taxonomy import ALL_CLASSES
from maps.templates import sentence
from tests.export.test_model import HINTS

torch.set_num_threads(1)
TOLERANCE = 1e-5


@pytest.fixture(scope="module")
def tokenizer_json() -> str:
    return train_wordlevel(HINTS, TINY.context_length, extra_words=ALL_CLASSES)


def _ids(tokenizer_json: str, batch: int, length: int, seed: int) -> torch.Tensor:
    vocab, pad_id, eos_id = special_ids(tokenizer_json)
    return example_token_ids(np.random.default_rng(seed), batch, length, vocab, pad_id, eos_id)


@pytest.mark.parametrize("length", [16, 9, 2])
def test_pooled_row_text_encoder_matches_the_open_clip_tower(tokenizer_json: str, length: int) -> None:
    torch.manual_seed(0)
    model = build_model(TINY.with_overrides(text_layers=3), tokenizer_json).eval()
    inference = InferenceTextEncoder(model.text).eval()
    assert isinstance(inference.tower, PooledRowTower)
    ids = _ids(tokenizer_json, 6, TINY.context_length, seed=length)[..., :length]
    with torch.no_grad():
        want, got = model.encode_text(ids), inference(ids)
    for w, g in zip(want, got, strict=True):
        assert w.shape == g.shape and float((w - g).abs().max()) < TOLERANCE


def test_towers_that_do_not_pool_one_causal_row_run_unchanged(tokenizer_json: str) -> None:
    cfg = TINY.with_overrides(text_causal=False, text_pool="last")
    model = build_model(cfg, tokenizer_json).eval()
    assert not pools_one_causal_row(model.text.tower)
    inference = InferenceTextEncoder(model.text)
    assert inference.tower is model.text.tower
    with pytest.raises(ValueError, match="causal"):
        PooledRowTower(model.text.tower)


@pytest.mark.parametrize("head", ["toa", "mlp", "none"])
def test_pe_decode_of_pe_memory_is_toa(tokenizer_json: str, head: str) -> None:
    torch.manual_seed(1)
    model = build_model(TINY.with_overrides(pe_head=head), tokenizer_json).eval()
    g = torch.Generator().manual_seed(2)
    d_t = torch.nn.functional.normalize(torch.randn(3, TINY.embed_dim, generator=g), dim=-1)
    hints = torch.randn(3, 5, TINY.hint_dim, generator=g)
    f_o = torch.randn(3, TINY.f_o_grid**2, TINY.map_token_dim, generator=g)
    with torch.no_grad():
        memory = model.pe_memory(f_o)
        split, whole = model.pe_decode(d_t, hints, memory), model.toa(d_t, hints, f_o)
    assert memory.shape[0] == 3 and memory.ndim == 3
    assert torch.equal(split, whole)
    if head == "toa":
        assert memory.shape[1:] == (TINY.f_o_grid**2, TINY.toa_width)


def test_fixed_prefix_is_the_template_words_before_the_classes(tokenizer_json: str) -> None:
    tokenizer = HintTokenizer(tokenizer_json)
    prefix = fixed_prefix_ids(tokenizer)
    words = Tokenizer.from_str(tokenizer_json)
    decoded = [words.decode(row.tolist()) for row in prefix]
    assert decoded == [
        "the pose is on top",
        "the pose is north of",
        "the pose is south of",
        "the pose is west of",
        "the pose is east of",
    ]


@pytest.mark.parametrize("layers", [1, 3])
def test_prefix_cached_text_encoder_matches_the_open_clip_tower(tokenizer_json: str, layers: int) -> None:
    torch.manual_seed(layers)
    model = build_model(TINY.with_overrides(text_layers=layers), tokenizer_json).eval()
    tokenizer = HintTokenizer(tokenizer_json)
    prefix = fixed_prefix_ids(tokenizer)
    inference = InferenceTextEncoder(model.text, torch.from_numpy(prefix)).eval()
    assert isinstance(inference.prefix, PrefixCachedTower)
    hint_sets = [
        HINTS,
        tuple(sentence(d, ()) for d in DIRECTIONS),
        tuple(sentence(d, ALL_CLASSES[i : i + 3]) for i, d in enumerate(DIRECTIONS)),
    ]
    ids = torch.from_numpy(tokenizer.encode(hint_sets))
    used = int((ids != special_ids(tokenizer_json)[1]).sum(-1).max())
    for length in (TINY.context_length, used):
        with torch.no_grad():
            want, got = model.encode_text(ids[..., :length]), inference(ids[..., :length])
        for w, g in zip(want, got, strict=True):
            assert float((w - g).abs().max()) < TOLERANCE


@pytest.mark.parametrize(("readout", "heads"), [("heatmap", 4), ("flatten", 2), ("heatmap", 1)])
def test_folded_toa_decode_matches_the_cross_attention_head(tokenizer_json: str, readout: str, heads: int) -> None:
    torch.manual_seed(1)
    model = build_model(TINY.with_overrides(pe_readout=readout, toa_heads=heads), tokenizer_json).eval()
    head = model.toa_head
    folded = FoldedToaDecode(head).eval()
    cfg = model.cfg
    d_t = torch.nn.functional.normalize(torch.randn(5, cfg.embed_dim), dim=-1)
    hint_tokens = torch.randn(5, 5, cfg.hint_dim)
    with torch.no_grad():
        memory = head.memory(3.0 * torch.randn(5, cfg.f_o_grid**2, cfg.map_token_dim))
        want, got = head.decode(d_t, hint_tokens, memory), folded(d_t, hint_tokens, memory)
    assert got.shape == (5, 2) and float((want - got).abs().max()) < 1e-4
    assert float(want.abs().max()) > 0.1
