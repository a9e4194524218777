"""Hint sentences -> token ids [B, 5, L]: a thin wrapper over the bundle's own `tokenizers` JSON."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from tokenizers import Tokenizer

from toloc_edge.errors import BundleError

_SEQUENTIAL_MAX = 16


class BundleTokenizer:
    """Encodes canonical hint sentences exactly as training did: fixed length L, the bundle's pad id."""

    def __init__(self, tokenizer_json: str, settings: Mapping[str, Any]) -> None:
        try:
            self._tok = Tokenizer.from_str(tokenizer_json)
        except Exception as exc:
            raise BundleError(f"bundle tokenizer.json does not load: {exc}") from exc
        self.context_length = int(settings["context_length"])
        self.pad_id = int(settings["pad_id"])
        # Open_clip's cleaning (whitespace, lower()) is what training applied before the BPE; canonical
        # sentences are ASCII, so for them the cleaning reduces to this.
        self._lowercase = bool(settings.get("lowercase", False))
        pad_token = self._tok.id_to_token(self.pad_id)
        if pad_token is None:
            raise BundleError(f"bundle tokenizer has no token for pad_id {self.pad_id}")
        self._tok.enable_truncation(self.context_length)
        self._tok.enable_padding(length=self.context_length, pad_id=self.pad_id, pad_token=pad_token)
        self.fixed_prefix = _fixed_prefix(settings.get("fixed_prefix_ids"), self.context_length)

    def starts_with_prefix(self, token_ids: np.ndarray) -> bool:
        """Whether ids [B, 5, L] start, slot by slot, with the prefix the text graph was exported for."""
        if self.fixed_prefix is None:
            return True
        width = self.fixed_prefix.shape[1]
        return bool((token_ids[..., :width] == self.fixed_prefix).all())

    def encode(self, hint_sets: Sequence[Sequence[str]]) -> np.ndarray:
        """B sets of 5 sentences -> int64 [B, 5, L], each row truncated to L and padded with pad_id."""
        flat = [" ".join(s.split()) for hints in hint_sets for s in hints]
        if self._lowercase:
            flat = [s.lower() for s in flat]
        # One query's five sentences encode faster one by one than through the parallel batch path.
        sequential = len(flat) <= _SEQUENTIAL_MAX
        encodings = [self._tok.encode(s) for s in flat] if sequential else self._tok.encode_batch(flat)
        ids = np.array([e.ids for e in encodings], dtype=np.int64)
        per_set = len(hint_sets[0]) if hint_sets else 5
        return ids.reshape(len(hint_sets), per_set, self.context_length)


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
