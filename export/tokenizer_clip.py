"""A `tokenizers` JSON reproducing open_clip's CLIP BPE ids (SimpleTokenizer, clean="lower"), for CLIP backbones.

Built offline from the BPE merges file shipped inside open_clip. The JSON's normalizer (NFC, whitespace collapse,
lowercase) equals open_clip's cleaning only for text that ftfy and html.unescape leave unchanged, as our template
hints are (DESIGN.md pitfall: curly quotes, ligatures, final sigma differ); `clean_like_open_clip` runs open_clip's
own cleaning first for any other text.
"""

from __future__ import annotations

import gzip
from pathlib import Path

from open_clip.tokenizer import _clean_lower, bytes_to_unicode, default_bpe
from tokenizers import Regex, Tokenizer, normalizers, pre_tokenizers, processors
from tokenizers.models import BPE

SOT, EOT = "<start_of_text>", "<end_of_text>"
_CLIP_SPLIT = r"""'s|'t|'re|'ve|'m|'ll|'d|[\p{L}]+|[\p{N}]|[^\s\p{L}\p{N}]+"""


def clean_like_open_clip(text: str) -> str:
    """open_clip's clean="lower": ftfy, double html.unescape, whitespace collapse, Python lower()."""
    return _clean_lower(text)


def clip_bpe_tokenizer_json(context_length: int = 77, bpe_path: str | Path | None = None) -> str:
    """The CLIP BPE tokenizer as JSON: [SOT] ids [EOT], padded with 0 (as open_clip) to context_length."""
    with gzip.open(bpe_path or default_bpe()) as fh:
        lines = fh.read().decode("utf-8").split("\n")
    merges = [tuple(line.split()) for line in lines[1 : 49152 - 256 - 2 + 1]]
    byte_chars = list(bytes_to_unicode().values())
    tokens = byte_chars + [c + "</w>" for c in byte_chars] + ["".join(m) for m in merges] + [SOT, EOT]
    vocab = {token: i for i, token in enumerate(tokens)}
    tokenizer = Tokenizer(BPE(vocab=vocab, merges=merges, end_of_word_suffix="</w>", fuse_unk=False))
    tokenizer.normalizer = normalizers.Sequence(
        [normalizers.NFC(), normalizers.Replace(Regex(r"\s+"), " "), normalizers.Strip(), normalizers.Lowercase()]
    )
    tokenizer.pre_tokenizer = pre_tokenizers.Sequence(
        [
            pre_tokenizers.Split(Regex(_CLIP_SPLIT), behavior="removed", invert=True),
            pre_tokenizers.ByteLevel(add_prefix_space=False, use_regex=False),
        ]
    )
    tokenizer.post_processor = processors.TemplateProcessing(
        single=f"{SOT} $A {EOT}", special_tokens=[(SOT, vocab[SOT]), (EOT, vocab[EOT])]
    )
    tokenizer.add_special_tokens([SOT, EOT])
    tokenizer.enable_truncation(max_length=context_length)
    tokenizer.enable_padding(length=context_length, pad_id=0, pad_token=byte_chars[0])
    return tokenizer.to_str()
