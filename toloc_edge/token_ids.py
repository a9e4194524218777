"""Hint sentences -> token ids [B, 5, L]: the bundle's own tokenizer JSON, read by `tokenizers` or, for the
word-level shape that toloc_edge.word_ids reproduces exactly, straight from its vocabulary (no `tokenizers`
import, ~10x faster per query)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from toloc_edge.errors import BundleError, MissingExtraError
from toloc_edge.word_ids import WordLevelIds

if TYPE_CHECKING:
    from tokenizers import Tokenizer

_SEQUENTIAL_MAX = 16


class BundleTokenizer:
    """Encodes canonical hint sentences exactly as training did: fixed length L, the bundle's pad id."""

    def __init__(self, tokenizer_json: str, settings: Mapping[str, Any]) -> None:
        self._json = tokenizer_json
        self.context_length = int(settings["context_length"])
        self.pad_id = int(settings["pad_id"])
        # Open_clip's cleaning (whitespace, lower()) is what training applied before the BPE; canonical
        # sentences are ASCII, so for them the cleaning reduces to this.
        self._lowercase = bool(settings.get("lowercase", False))
        self._words = WordLevelIds.from_json(tokenizer_json)
        self._tok: Tokenizer | None = None
        if self._words is None:
            self._library()
        elif not self._words.knows_id(self.pad_id):
            raise BundleError(f"bundle tokenizer has no token for pad_id {self.pad_id}")
        self.fixed_prefix = _fixed_prefix(settings.get("fixed_prefix_ids"), self.context_length)

    def _library(self) -> Tokenizer:
        """The `tokenizers` Tokenizer, loaded on first need (BPE bundles, or a sentence the fast path declines)."""
        if self._tok is None:
            try:
                from tokenizers import Tokenizer
            except ModuleNotFoundError:
                raise MissingExtraError(
                    "this bundle's tokenizer needs the [bpe] extra (tokenizers is not installed): "
                    "pip install 'toloc-edge[bpe]'"
                ) from None
            try:
                tok = Tokenizer.from_str(self._json)
            except Exception as exc:
                raise BundleError(f"bundle tokenizer.json does not load: {exc}") from exc
            pad_token = tok.id_to_token(self.pad_id)
            if pad_token is None:
                raise BundleError(f"bundle tokenizer has no token for pad_id {self.pad_id}")
            tok.enable_truncation(self.context_length)
            tok.enable_padding(length=self.context_length, pad_id=self.pad_id, pad_token=pad_token)
            self._tok = tok
        return self._tok

    def starts_with_prefix(self, token_ids: np.ndarray) -> bool:
        """Whether ids [B, 5, L] start, slot by slot, with the prefix the text graph was exported for."""
        if self.fixed_prefix is None:
            return True
        width = self.fixed_prefix.shape[1]
        return bool((token_ids[..., :width] == self.fixed_prefix).all())

    def encode(self, hint_sets: Sequence[Sequence[str]], pad_to_longest: bool = False) -> np.ndarray:
        """B sets of 5 sentences -> int64 [B, 5, L], each row truncated to L and padded with pad_id; with
        `pad_to_longest`, L is the batch's longest row instead (`tokenizers`' "longest" padding): the ids a
        causal tower pooled before its padding reads, without the tail (toloc_edge.runtime)."""
        flat = [" ".join(s.split()) for hints in hint_sets for s in hints]
        if self._lowercase:
            flat = [s.lower() for s in flat]
        per_set = len(hint_sets[0]) if hint_sets else 5
        rows = self._word_rows(flat)
        if rows is None:
            tok = self._library()
            # One query's five sentences encode faster one by one than through the parallel batch path.
            sequential = len(flat) <= _SEQUENTIAL_MAX
            encodings = [tok.encode(s) for s in flat] if sequential else tok.encode_batch(flat)
            rows = [e.ids[: sum(e.attention_mask)] for e in encodings]
        width = max((len(row) for row in rows), default=1) if pad_to_longest else self.context_length
        ids = np.full((len(rows), max(width, 1)), self.pad_id, dtype=np.int64)
        for i, row in enumerate(rows):
            ids[i, : len(row)] = row
        return ids.reshape(len(hint_sets), per_set, ids.shape[1])

    def _word_rows(self, flat: list[str]) -> list[list[int]] | None:
        """Unpadded id rows from the word-level fast path, truncated as `tokenizers` does; None if it declines."""
        if self._words is None:
            return None
        suffix = self._words.suffix_ids
        keep = self.context_length - len(suffix)
        rows = []
        for sentence in flat:
            words = self._words.ids(sentence)
            if words is None or keep < 0:
                return None
            rows.append(words[:keep] + suffix)
        return rows


def _fixed_prefix(value: Any, context_length: int) -> np.ndarray | None:
    """The manifest's fixed_prefix_ids as int64 [5, P] (0 < P < L), or None when the bundle has none."""
    if value is None:
        return None
    try:
        prefix = np.asarray(value, dtype=np.int64)
    except (TypeError, ValueError, OverflowError) as exc:
        raise BundleError(f"bundle tokenizer fixed_prefix_ids is not an integer table: {exc}") from None
    if prefix.ndim != 2 or prefix.shape[0] != 5 or not 0 < prefix.shape[1] < context_length:
        raise BundleError(f"bundle tokenizer fixed_prefix_ids has shape {prefix.shape}, not [5, P] with P < L")
    return prefix
