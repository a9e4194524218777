"""No silent truncation: the longest hints of the real Helsinki and Monaco datasets fit the shipped model's
context length and the default bundle's tokenizer, [EOS] included (tools/longest_hints.py records them)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from tokenizers import Tokenizer

from export.package_reader import read_model_package
from toloc_edge.bundle.reader import open_bundle
from toloc_edge.shipped import DEFAULT_BUNDLE

LONGEST = json.loads((Path(__file__).resolve().parents[1] / "data" / "longest_hints.json").read_text())


@pytest.mark.parametrize("city", sorted(LONGEST))
def test_the_longest_real_hint_fits_the_shipped_model_untruncated(city: str) -> None:
    package = read_model_package()
    length = package.model_config.context_length
    encoded = Tokenizer.from_str(package.tokenizer_json).encode(LONGEST[city]["sentence"])
    assert LONGEST[city]["tokens_with_eos"] <= length
    assert "[EOS]" in encoded.tokens and "[UNK]" not in encoded.tokens


@pytest.mark.parametrize("city", sorted(LONGEST))
def test_the_longest_real_hint_fits_the_default_bundle(city: str) -> None:
    with open_bundle(DEFAULT_BUNDLE) as bundle:
        tokenizer = Tokenizer.from_str(bundle.blob("tokenizer.json").decode("utf-8"))
    assert "[EOS]" in tokenizer.encode(LONGEST[city]["sentence"]).tokens
