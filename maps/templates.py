"""The hint templates of the paper (sec. 3.3) and the listing protocol: how several classes in one region are listed.

Listing rule (the paper leaves it open): the classes seen in a region are named nearest first (distance of
their nearest visible sample; ties in taxonomy order), joined as "a", "a and b", "a, b and c". No class seen:
the word None. The protocol `all` (the default, as the authors' generator) names every class seen;
`nearest-N` names at most the N nearest (the human-like variant, `nearest-3` being the first build's rule).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from maps.directions import DIRECTIONS
from maps.lexicon import lexicon_manifest
from maps.taxonomy import ALL_CLASSES, TAXONOMY_VERSION

TEMPLATES_VERSION = 2
TOP_TEMPLATE = "The pose is on top of {semantic}."
DIRECTION_TEMPLATE = "The pose is {direction} of {semantic}."
NONE_WORD = "None"
LIST_SEPARATOR = ", "
LIST_LAST_SEPARATOR = " and "
_NEAREST = re.compile(r"nearest-([1-9][0-9]?)")


@dataclass(frozen=True)
class Listing:
    """A listing protocol: `all` (cap None) or `nearest-N` (cap N classes per hint, nearest first)."""

    name: str
    cap: int | None

    @classmethod
    def parse(cls, text: str) -> Listing:
        """`all` or `nearest-N` (1 <= N <= 99); ValueError otherwise."""
        if text == "all":
            return cls("all", None)
        m = _NEAREST.fullmatch(text)
        if m is None:
            raise ValueError(f"unknown listing {text!r} (all or nearest-N, e.g. nearest-3)")
        return cls(text, int(m.group(1)))


DEFAULT_LISTING = Listing.parse("all")


def join_classes(classes: Sequence[str]) -> str:
    """The <semantic> phrase for an ordered list of class names."""
    if not classes:
        return NONE_WORD
    if len(classes) == 1:
        return classes[0]
    return LIST_SEPARATOR.join(classes[:-1]) + LIST_LAST_SEPARATOR + classes[-1]


def sentence(direction: str, classes: Sequence[str]) -> str:
    """One hint sentence for a direction of DIRECTIONS and the (already ordered, listed) classes seen there."""
    semantic = join_classes(classes)
    if direction == "top":
        return TOP_TEMPLATE.format(semantic=semantic)
    if direction not in DIRECTIONS:
        raise ValueError(f"unknown direction {direction!r}")
    return DIRECTION_TEMPLATE.format(direction=direction, semantic=semantic)


def word_pre_tokenizer() -> Any:
    """How the word-level hint tokenizer splits a sentence (whitespace, then punctuation): the one definition,
    used by the tokenizer export/ trains and by every count of tokens per hint."""
    from tokenizers import pre_tokenizers

    return pre_tokenizers.Sequence([pre_tokenizers.WhitespaceSplit(), pre_tokenizers.Punctuation()])


def hint_token_count(sentence: str, splitter: Any = None) -> int:
    """Tokens the word-level tokenizer makes of one hint sentence, its [EOS] included."""
    return len((splitter or word_pre_tokenizer()).pre_tokenize_str(sentence)) + 1


def template_manifest(listing: Listing = DEFAULT_LISTING) -> dict[str, object]:
    """Everything a runtime needs to read and rewrite hints, without importing maps/.

    `max_classes_per_hint` is the listing's cap, or None when every class seen is named. `lexicon` is the
    English that names each class (maps/lexicon.py), for reading free descriptions.
    """
    return {
        "version": TEMPLATES_VERSION,
        "taxonomy_version": TAXONOMY_VERSION,
        "directions": list(DIRECTIONS),
        "top_template": TOP_TEMPLATE,
        "direction_template": DIRECTION_TEMPLATE,
        "none_word": NONE_WORD,
        "list_separator": LIST_SEPARATOR,
        "list_last_separator": LIST_LAST_SEPARATOR,
        "listing": listing.name,
        "max_classes_per_hint": listing.cap,
        "classes": list(ALL_CLASSES),
        "lexicon": lexicon_manifest(),
    }
