"""The CLIP BPE tokenizer JSON gives open_clip's own ids on the template corpus."""

from __future__ import annotations

import itertools

import numpy as np
import open_clip
from tokenizers import Tokenizer

from export.tokenizer import special_ids
from export.tokenizer_clip import clean_like_open_clip, clip_bpe_tokenizer_json
from maps.directions import DIRECTIONS
from maps.taxonomy import ALL_CLASSES
from maps.templates import NONE_WORD, sentence


def _template_corpus() -> list[str]:
    triples = list(itertools.islice(itertools.combinations(ALL_CLASSES, 3), 0, None, 97))
    lists = [[c] for c in ALL_CLASSES] + [list(t) for t in triples] + [[NONE_WORD]]
    return [sentence(d, classes) for d in DIRECTIONS for classes in lists]


def test_clip_bpe_json_reproduces_open_clip_ids_on_the_template_corpus() -> None:
    corpus = _template_corpus()
    assert all(clean_like_open_clip(s) == s.lower() for s in corpus)
    ours = np.array([e.ids for e in Tokenizer.from_str(clip_bpe_tokenizer_json(77)).encode_batch(corpus)])
    assert np.array_equal(ours, open_clip.tokenize(corpus).numpy())


def test_clip_bpe_json_reports_clip_special_ids() -> None:
    assert special_ids(clip_bpe_tokenizer_json(16)) == (49408, 0, 49407)
