"""Token ids of ASCII hint sentences straight from a word-level vocabulary, without loading `tokenizers`.

It reproduces exactly one tokenizer.json shape, the one the word-level models are trained with (checked against
`tokenizers` in tests/runtime/test_word_ids.py): normalizer NFKC then Lowercase, pre-tokenizer WhitespaceSplit
then Punctuation (isolated), a WordLevel model with an unknown token, and a TemplateProcessing post-processor
that appends special tokens after the sentence. Any other shape returns None from `WordLevelIds.from_json`.
"""

from __future__ import annotations

import json
import re
import string
from typing import Any

# Rust's char::is_whitespace over ASCII (Python's \s would also take \x1c-\x1f).
_WHITESPACE = "\t\n\v\f\r "
_WORDS = re.compile(f"[{re.escape(string.punctuation)}]|[^{re.escape(string.punctuation + _WHITESPACE)}]+")
_NORMALIZERS = [{"type": "NFKC"}, {"type": "Lowercase"}]
_PRE_TOKENIZERS = [{"type": "WhitespaceSplit"}, {"type": "Punctuation", "behavior": "Isolated"}]


class WordLevelIds:
    """Sentence -> ids for the word-level tokenizer shape above; ASCII sentences only."""

    def __init__(self, vocab: dict[str, int], unk_id: int, suffix_ids: list[int], added: list[str]) -> None:
        self._vocab = vocab
        self._unk_id = unk_id
        self.suffix_ids = suffix_ids
        self._added = added
        self._known_ids = frozenset(vocab.values())

    @classmethod
    def from_json(cls, tokenizer_json: str) -> WordLevelIds | None:
        """The fast encoder for this tokenizer.json, or None when its shape is not exactly the supported one."""
        try:
            spec = json.loads(tokenizer_json)
            return cls._from_spec(spec)
        except (ValueError, TypeError, KeyError, AttributeError):
            return None

    @classmethod
    def _from_spec(cls, spec: dict[str, Any]) -> WordLevelIds | None:
        model, post = spec["model"], spec.get("post_processor")
        if model.get("type") != "WordLevel":
            return None
        if _steps(spec.get("normalizer"), "normalizers") != _NORMALIZERS:
            return None
        if _steps(spec.get("pre_tokenizer"), "pretokenizers") != _PRE_TOKENIZERS:
            return None
        vocab = {str(k): int(v) for k, v in model["vocab"].items()}
        unk = model.get("unk_token")
        if unk not in vocab:
            return None
        suffix = _suffix_ids(post)
        added = [str(t["content"]) for t in spec.get("added_tokens", [])]
        return None if suffix is None else cls(vocab, vocab[unk], suffix, added)

    def knows_id(self, token_id: int) -> bool:
        """Whether the vocabulary has a token with this id."""
        return token_id in self._known_ids

    def ids(self, sentence: str) -> list[int] | None:
        """The ids of one sentence's words, before the special suffix; None when not ASCII or naming a special token.

        (`tokenizers` matches added tokens in the raw text before splitting, which this does not reproduce.)
        """
        if not sentence.isascii() or any(token in sentence for token in self._added):
            return None
        get, unk = self._vocab.get, self._unk_id
        return [get(word, unk) for word in _WORDS.findall(sentence.lower())]


def _steps(value: Any, key: str) -> list[Any] | None:
    """A normalizer or pre-tokenizer as its list of steps (a Sequence's items, or the one step)."""
    if value is None:
        return None
    if value.get("type") == "Sequence":
        return list(value[key])
    return [value]


def _suffix_ids(post: Any) -> list[int] | None:
    """The special-token ids a TemplateProcessing `single` template appends after $A, or None otherwise."""
    if post is None:
        return []
    if post.get("type") != "TemplateProcessing":
        return None
    single, specials = post["single"], post["special_tokens"]
    if not single or "Sequence" not in single[0] or single[0]["Sequence"]["id"] != "A":
        return None
    out: list[int] = []
    for piece in single[1:]:
        if "SpecialToken" not in piece:
            return None
        out.extend(int(i) for i in specials[piece["SpecialToken"]["id"]]["ids"])
    return out
