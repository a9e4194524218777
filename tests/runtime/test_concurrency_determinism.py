"""One Localizer answers identically from 8 threads; the same bundle and text give identical JSON bytes."""

from __future__ import annotations

import json
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from maps.templates import template_manifest
from tests.runtime.conftest import QUERY, run_cli
from toloc_edge.bench import synthetic_texts
from toloc_edge.runtime import Localizer, answer_record


def _json(localizer: Localizer, text: str) -> str:
    return json.dumps(answer_record(localizer.localize(text), profile=False), sort_keys=True)


def test_eight_threads_give_the_same_answers_as_one_thread_query_for_query(bundle_path: Path) -> None:
    texts = synthetic_texts(template_manifest(), 160, seed=3)
    shared = Localizer.open(bundle_path)
    sequential = [_json(shared, t) for t in texts]
    fresh = Localizer.open(bundle_path)  # sessions are created under contention by the first calls
    with ThreadPoolExecutor(max_workers=8) as pool:
        concurrent = list(pool.map(lambda t: _json(fresh, t), texts))
    assert concurrent == sequential


def test_same_text_gives_bitwise_identical_json_within_a_process(localizer: Localizer) -> None:
    assert len({_json(localizer, QUERY) for _ in range(20)}) == 1


def test_same_text_gives_bitwise_identical_json_across_processes(bundle_path: Path) -> None:
    outputs = {run_cli("localize", QUERY, "--bundle", str(bundle_path), "--json").stdout for _ in range(3)}
    assert len(outputs) == 1 and outputs.pop().count("\n") == 1


def test_json_without_profile_has_no_timing_fields(localizer: Localizer) -> None:
    assert "timing" not in _json(localizer, QUERY)


def test_single_query_sessions_agree_with_the_batch_sessions(localizer: Localizer) -> None:
    texts = synthetic_texts(template_manifest(), 6, seed=5)
    ids = localizer.tokenizer.encode([localizer.reader.read(t).sentences for t in texts])
    d_t, hint_tokens = localizer.encode(ids)
    tiles = np.arange(len(texts)) % localizer.d_o.shape[0]
    offsets = localizer.offsets(d_t, hint_tokens, tiles)
    for q in range(len(texts)):
        one_d_t, one_hints = localizer.encode(ids[q : q + 1])
        np.testing.assert_allclose(one_d_t, d_t[q : q + 1], atol=1e-5)
        np.testing.assert_allclose(one_hints, hint_tokens[q : q + 1], atol=1e-5)
        one_offset = localizer.offsets(one_d_t, one_hints, tiles[q : q + 1])
        np.testing.assert_allclose(one_offset, offsets[q : q + 1], atol=1e-4)
    assert localizer.text_session_1.get().get_inputs()[0].shape[0] == 1
