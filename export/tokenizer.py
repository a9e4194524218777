"""The hint tokenizer: one `tokenizers` JSON, identical at training and at run time.

For `tiny` a WordLevel vocabulary is trained on the generated corpus (plus every class name of the taxonomy, so an
unseen city's hints tokenize without [UNK]). Lowercasing, whitespace/punctuation splitting, the trailing [EOS],
padding and truncation to the fixed length L all live inside the JSON: the runtime only calls
`Tokenizer.from_str(json).encode_batch(sentences)`.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np
from tokenizers import Tokenizer, normalizers, processors
from tokenizers.models import WordLevel
from tokenizers.trainers import WordLevelTrainer

from maps.templates import word_pre_tokenizer

PAD, UNK, EOS = "[PAD]", "[UNK]", "[EOS]"
SPECIAL_TOKENS = (PAD, UNK, EOS)


def train_wordlevel(corpus: Iterable[str], length: int, extra_words: Sequence[str] = ()) -> str:
    """Train a WordLevel tokenizer on `corpus`; every sequence becomes exactly `length` ids ending in [EOS]."""
    tokenizer = Tokenizer(WordLevel(unk_token=UNK))
    tokenizer.normalizer = normalizers.Sequence([normalizers.NFKC(), normalizers.Lowercase()])
    tokenizer.pre_tokenizer = word_pre_tokenizer()
    trainer = WordLevelTrainer(special_tokens=list(SPECIAL_TOKENS), min_frequency=1, show_progress=False)
    tokenizer.train_from_iterator([*corpus, *extra_words], trainer=trainer)
    eos_id = tokenizer.token_to_id(EOS)
    tokenizer.post_processor = processors.TemplateProcessing(single=f"$A {EOS}", special_tokens=[(EOS, eos_id)])
    tokenizer.enable_truncation(max_length=length)
    tokenizer.enable_padding(length=length, pad_id=tokenizer.token_to_id(PAD), pad_token=PAD)
    return tokenizer.to_str()


def special_ids(tokenizer_json: str) -> tuple[int, int, int]:
    """(vocab_size, pad_id, eos_id) of a tokenizer JSON: ours ([EOS]) or the CLIP BPE one (<end_of_text>)."""
    tokenizer = Tokenizer.from_str(tokenizer_json)
    eos_id = tokenizer.token_to_id(EOS)
    if eos_id is None:
        eos_id = tokenizer.token_to_id("<end_of_text>")
    return tokenizer.get_vocab_size(), tokenizer.padding["pad_id"], eos_id


class HintTokenizer:
    """Encodes queries (five hint sentences each) to token ids [B, 5, L], or [B, 1, L] as one paragraph."""

    def __init__(self, tokenizer_json: str, paragraph: bool = False) -> None:
        self.json = tokenizer_json
        self.paragraph = paragraph
        self._tokenizer = Tokenizer.from_str(tokenizer_json)

    def encode(self, queries: Sequence[Sequence[str]]) -> np.ndarray:
        """int64 token ids for a batch of queries."""
        if self.paragraph:
            texts = [" ".join(hints) for hints in queries]
            parts = 1
        else:
            texts = [sentence for hints in queries for sentence in hints]
            parts = len(queries[0]) if queries else 5
        ids = np.array([e.ids for e in self._tokenizer.encode_batch(texts)], dtype=np.int64)
        return ids.reshape(len(queries), parts, -1)
