"""No silent truncation: the longest hints of the real Helsinki and Monaco datasets, and any hint of up to ten
classes, fit the shipped model's and the default bundle's context length, [EOS] included.

The tokenizer truncates at L and still appends [EOS], so "[EOS] is there" proves nothing; a hint was cut exactly
when its encoding overflows (tools/longest_hints.py records the real datasets' longest hints).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from tokenizers import Tokenizer

from export.package_reader import read_model_package
from maps.taxonomy import ALL_CLASSES
from maps.templates import DIRECTIONS, hint_token_count, sentence
from toloc_edge.bundle.reader import open_bundle
from toloc_edge.shipped import DEFAULT_BUNDLE

LONGEST = json.loads((Path(__file__).resolve().parents[1] / "data" / "longest_hints.json").read_text())
# The worst ten-class hint of the taxonomy is 38 tokens with [EOS]: exactly the shipped context length.
CLASSES_THAT_ALWAYS_FIT = 10


def _package_tokenizer() -> tuple[Tokenizer, int]:
    package = read_model_package()
    return Tokenizer.from_str(package.tokenizer_json), package.model_config.context_length


def _bundle_tokenizer() -> tuple[Tokenizer, int]:
    with open_bundle(DEFAULT_BUNDLE) as bundle:
        tokenizer = Tokenizer.from_str(bundle.blob("tokenizer.json").decode("utf-8"))
        return tokenizer, bundle.manifest["tokenizer"]["context_length"]


TOKENIZERS = {"shipped_model": _package_tokenizer, "default_bundle": _bundle_tokenizer}


def _untruncated_length(tokenizer: Tokenizer, length: int, text: str) -> int:
    """Tokens of `text` with [EOS], failing if the tokenizer cut it to fit `length`."""
    encoded = tokenizer.encode(text)
    assert len(encoded.ids) == length
    assert not encoded.overflowing, f"truncated to {length} tokens: {text!r}"
    assert "[UNK]" not in encoded.tokens
    return sum(encoded.attention_mask)


def _longest_hint(n_classes: int) -> str:
    """The hint of `n_classes` classes with the most tokens the templates and the taxonomy can make."""
    wordiest = sorted(ALL_CLASSES, key=hint_token_count, reverse=True)[:n_classes]
    return max((sentence(d, wordiest) for d in DIRECTIONS), key=hint_token_count)


@pytest.mark.parametrize("source", sorted(TOKENIZERS))
@pytest.mark.parametrize("city", sorted(LONGEST))
def test_the_longest_real_hint_fits_untruncated(source: str, city: str) -> None:
    tokenizer, length = TOKENIZERS[source]()
    assert _untruncated_length(tokenizer, length, LONGEST[city]["sentence"]) == LONGEST[city]["tokens_with_eos"]


@pytest.mark.parametrize("source", sorted(TOKENIZERS))
def test_any_hint_of_up_to_ten_classes_fits_untruncated(source: str) -> None:
    tokenizer, length = TOKENIZERS[source]()
    for n_classes in range(1, CLASSES_THAT_ALWAYS_FIT + 1):
        _untruncated_length(tokenizer, length, _longest_hint(n_classes))
