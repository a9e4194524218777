"""Hint sentences -> token ids [B, 5, L]: a thin wrapper over the bundle's own `tokenizers` JSON."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from tokenizers import Tokenizer

from toloc_edge.errors import BundleError


class HintTokenizer:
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
        self._tok.no_padding()
        self._tok.enable_truncation(self.context_length)

    def encode(self, hint_sets: Sequence[Sequence[str]]) -> np.ndarray:
        """B sets of 5 sentences -> int64 [B, 5, L], each row truncated to L and padded with pad_id."""
        flat = [" ".join(s.split()) for hints in hint_sets for s in hints]
        if self._lowercase:
            flat = [s.lower() for s in flat]
        out = np.full((len(flat), self.context_length), self.pad_id, dtype=np.int64)
        for row, enc in zip(out, self._tok.encode_batch(flat, add_special_tokens=True), strict=True):
            ids = enc.ids
            row[: len(ids)] = ids
        per_set = len(hint_sets[0]) if hint_sets else 5
        return out.reshape(len(hint_sets), per_set, self.context_length)
