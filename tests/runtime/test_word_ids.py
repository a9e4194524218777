"""The word-level fast path gives exactly the ids `tokenizers` gives for the same tokenizer.json."""

from __future__ import annotations

import json

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from tokenizers import Tokenizer, models, normalizers, pre_tokenizers, processors

from toloc_edge.token_ids import BundleTokenizer
from toloc_edge.word_ids import WordLevelIds

WORDS = ["the", "pose", "is", "north", "of", "on", "top", "road", "building", "and", "tree", "bus", "stop"]


def _tokenizer_json() -> str:
    vocab = {"[PAD]": 0, "[UNK]": 1, "[EOS]": 2, ".": 3, ",": 4, ":": 5} | {w: i + 6 for i, w in enumerate(WORDS)}
    tok = Tokenizer(models.WordLevel(vocab, unk_token="[UNK]"))
    tok.normalizer = normalizers.Sequence([normalizers.NFKC(), normalizers.Lowercase()])
    tok.pre_tokenizer = pre_tokenizers.Sequence([pre_tokenizers.WhitespaceSplit(), pre_tokenizers.Punctuation()])
    tok.post_processor = processors.TemplateProcessing(single="$A [EOS]", special_tokens=[("[EOS]", 2)])
    tok.add_special_tokens(["[PAD]", "[UNK]", "[EOS]"])
    return tok.to_str()


TOKENIZER_JSON = _tokenizer_json()
SENTENCE = st.lists(
    st.sampled_from([*WORDS, "Road", "TREE", "bench", ".", ",", ":", "-", "x9", "  ", "\t", "road.", "(tree)", "é"]),
    max_size=30,
).map(" ".join)


@settings(max_examples=300, deadline=None)
@given(st.lists(SENTENCE, min_size=5, max_size=5), st.integers(4, 24))
def test_fast_ids_equal_the_tokenizers_library(sentences: list[str], context_length: int) -> None:
    settings_ = {"context_length": context_length, "pad_id": 0}
    fast = BundleTokenizer(TOKENIZER_JSON, settings_)
    lib = Tokenizer.from_str(TOKENIZER_JSON)
    lib.enable_truncation(context_length)
    lib.enable_padding(length=context_length, pad_id=0, pad_token="[PAD]")
    want = np.array([lib.encode(" ".join(s.split())).ids for s in sentences]).reshape(1, 5, context_length)
    np.testing.assert_array_equal(fast.encode([sentences]), want)


def test_other_tokenizer_shapes_take_the_library_path() -> None:
    spec = json.loads(TOKENIZER_JSON)
    spec["pre_tokenizer"] = {"type": "Whitespace"}
    assert WordLevelIds.from_json(json.dumps(spec)) is None
    assert WordLevelIds.from_json(TOKENIZER_JSON) is not None


def test_sentences_naming_a_special_token_are_declined() -> None:
    fast = WordLevelIds.from_json(TOKENIZER_JSON)
    assert fast is not None and fast.ids("the [EOS] road") is None
