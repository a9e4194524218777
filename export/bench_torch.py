"""`bench --vs-torch CKPT`: the same queries through torch eager, stage by stage, in this process.

Build side (needs the [train] extra): the CLI imports it only for that flag. Both sides read the same hints
(the runtime's reader), retrieve over the same bundle d_O and run the same algorithm: the exported inference
form of the text encoder (last block on the pooled row, the bundle's fixed prefix skipped, ids cut to the
longest hint) and the PE head's per-query part on the bundle's per-tile memory (with the text folded into the
TOA's cross-attention, export.model.toa_inference, as the exported graph does), so the per-stage ratio is
onnxruntime against torch eager on equal work, not against the training-form model.
Each side is measured at every requested thread count; the ratio is taken between each side's best setting.
Where the runtime answers through its joined session (text graph, retrieval and TOA in one call), its stages
compare as `learned`: the three stages' sum on each side.
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from export.model.text_inference import InferenceTextEncoder
from export.model.toa_inference import FoldedToaDecode
from export.model_package import load_any_model
from toloc_edge.bench import LEARNED, WARMUP_QUERIES, bench_threads, percentiles_ms
from toloc_edge.runtime import Localizer

TORCH_STAGES = ("hints", "tokenize", "text_graph", "retrieval", "toa", "total")


def _torch_one(torch: Any, decode: Any, text_encoder: Any, tokenizer: Any, loc: Localizer, d_o: Any, text: str
               ) -> dict[str, float]:  # fmt: skip
    """One query through torch eager; wall ms per stage."""
    t0 = time.perf_counter_ns()
    hints = loc.reader.read(text)
    t1 = time.perf_counter_ns()
    ids = torch.from_numpy(loc.trim_padding(tokenizer.encode([hints.sentences])))
    t2 = time.perf_counter_ns()
    d_t, hint_tokens = text_encoder(ids)
    t3 = time.perf_counter_ns()
    top = torch.topk(d_t @ d_o.T, k=min(5, d_o.shape[0]), dim=1).indices
    t4 = time.perf_counter_ns()
    memory = torch.from_numpy(loc.bundle.memory_f32(top[:, 0].numpy()))
    decode(d_t, hint_tokens, memory)
    t5 = time.perf_counter_ns()
    stamps = (t0, t1, t2, t3, t4, t5)
    laps = {s: (stamps[i + 1] - stamps[i]) / 1e6 for i, s in enumerate(TORCH_STAGES[:-1])}
    laps[LEARNED] = (t5 - t2) / 1e6
    laps["total"] = (t5 - t0) / 1e6
    return laps


def torch_threads(checkpoint: Path, bundle: Path, texts: list[str], threads: int) -> dict[str, Any]:
    """Warm per-stage latency of torch eager at one intra-op thread count."""
    torch.set_num_threads(threads)
    model, tokenizer, _ = load_any_model(checkpoint)
    model.eval()
    loc = Localizer.open(bundle)
    prefix = loc.tokenizer.fixed_prefix
    text_encoder = InferenceTextEncoder(model.text, None if prefix is None else torch.from_numpy(prefix))
    decode = model.pe_decode if model.toa_head is None else FoldedToaDecode(model.toa_head)
    d_o = torch.from_numpy(np.array(loc.d_o, dtype=np.float32))
    stage_ms: dict[str, list[float]] = {s: [] for s in (*TORCH_STAGES, LEARNED)}
    with torch.inference_mode():
        for text in texts[:WARMUP_QUERIES]:
            _torch_one(torch, decode, text_encoder, tokenizer, loc, d_o, text)
        t0 = time.perf_counter()
        for text in texts:
            for stage, ms in _torch_one(torch, decode, text_encoder, tokenizer, loc, d_o, text).items():
                stage_ms[stage].append(ms)
        wall_s = time.perf_counter() - t0
    return {
        "threads": threads,
        "warm_ms": {s: percentiles_ms(v) for s, v in stage_ms.items()},
        "queries_per_s": round(len(texts) / wall_s, 1),
        "torch": torch.__version__,
        "load_average_1m_after": round(os.getloadavg()[0], 2),
    }


def _best(runs: list[dict[str, Any]]) -> dict[str, Any]:
    return min(runs, key=lambda r: r["warm_ms"]["total"]["p50"])


def parity(checkpoint: Path, bundle: Path, texts: list[str]) -> dict[str, Any]:
    """Max |d_T| difference and top-1 tile agreement between torch eager and the shipped graphs."""
    model, tokenizer, _ = load_any_model(checkpoint)
    model.eval()
    loc = Localizer.open(bundle)
    sentences = [loc.reader.read(t).sentences for t in texts]
    with torch.inference_mode():
        d_t_torch = model.encode_text(torch.from_numpy(tokenizer.encode(sentences)))[0].numpy()
    d_t_ort, _ = loc.encode(loc.tokenizer.encode(sentences))
    same_top = (d_t_torch @ loc.d_o.T).argmax(1) == (d_t_ort @ loc.d_o.T).argmax(1)
    return {
        "max_abs_diff_d_T": float(np.abs(d_t_torch - d_t_ort).max()),
        "top1_agreement": float(same_top.mean()),
    }


def torch_comparison(bundle: Path, checkpoint: Path, texts: list[str], threads: list[int]) -> dict[str, Any]:
    """Runtime and torch eager at each thread count, and the per-stage p50 ratio of the best of each."""
    ort_runs = [bench_threads(bundle, texts, t) for t in threads]
    torch_runs = [torch_threads(checkpoint, bundle, texts, t) for t in threads]
    best_ort, best_torch = _best(ort_runs), _best(torch_runs)
    # Stages the runtime ran apart; where it joined text graph, retrieval and TOA into one session, those three
    # compare only as LEARNED (their sum on each side).
    ratios = {
        s: round(best_torch["warm_ms"][s]["p50"] / best_ort["warm_ms"][s]["p50"], 2)
        for s in (*TORCH_STAGES, LEARNED)
        if best_ort["warm_ms"][s]["p50"] > 0
    }
    return {
        "checkpoint": str(checkpoint),
        "runtime_runs": ort_runs,
        "torch_runs": torch_runs,
        "best_runtime_threads": best_ort["threads"],
        "best_torch_threads": best_torch["threads"],
        "torch_over_runtime_p50": ratios,
        "parity": parity(checkpoint, bundle, texts[:64]),
        "note": "torch eager at batch 1 with 2 threads was seen to fall into a ~100x slower mode on these "
        "2-core machines; compare p95 as well as p50",
    }
