"""`bench --vs-torch CKPT`: the same queries through torch eager, stage by stage, in this process.

Build side (needs the [train] extra): the CLI imports it only for that flag. Both sides read the same hints
(the runtime's reader), retrieve over the same bundle d_O and run the same algorithm: the exported inference
form of the text encoder (last block on the pooled row, the bundle's fixed prefix skipped, ids cut to the
longest hint) and the PE head's per-query part on the bundle's per-tile memory (with the text folded into the
TOA's cross-attention, export.model.toa_inference, as the exported graph does), so the per-stage ratio is
onnxruntime against torch eager on equal work, not against the training-form model.
Each side is measured at every requested thread count, all of them taking turns on the same blocks of queries (a
shared host drifts by tens of percent within a minute); the ratio is taken between each side's best setting.
Where the runtime answers through its joined session (text graph, retrieval and TOA in one call), its stages
compare as `learned`: the three stages' sum on each side.
"""

from __future__ import annotations

import os
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from export.model.text_inference import InferenceTextEncoder
from export.model.toa_inference import FoldedToaDecode
from export.model_package import load_any_model
from toloc_edge.bench import LEARNED, WARMUP_QUERIES, percentiles_ms, with_learned
from toloc_edge.runtime import STAGES, Localizer

TORCH_STAGES = ("hints", "tokenize", "text_graph", "retrieval", "toa", "total")
ROUND_QUERIES = 25


class _TorchSide:
    """Torch eager at one intra-op thread count: the shipped model's inference forms over the bundle's d_O."""

    def __init__(self, checkpoint: Path, bundle: Path, threads: int) -> None:
        model, self.tokenizer, _ = load_any_model(checkpoint)
        model.eval()
        self.threads = threads
        self.loc = Localizer.open(bundle)
        prefix = self.loc.tokenizer.fixed_prefix
        self.text_encoder = InferenceTextEncoder(model.text, None if prefix is None else torch.from_numpy(prefix))
        self.decode = model.pe_decode if model.toa_head is None else FoldedToaDecode(model.toa_head)
        self.d_o = torch.from_numpy(np.array(self.loc.d_o, dtype=np.float32))

    def laps(self, texts: list[str]) -> list[dict[str, float]]:
        """Per-stage wall ms of each text, at this side's thread count (set before each block: it is global)."""
        torch.set_num_threads(self.threads)
        with torch.inference_mode():
            return [self._one(text) for text in texts]

    def _one(self, text: str) -> dict[str, float]:
        """One query through torch eager; wall ms per stage."""
        loc = self.loc
        t0 = time.perf_counter_ns()
        hints = loc.reader.read(text)
        t1 = time.perf_counter_ns()
        ids = torch.from_numpy(loc.trim_padding(self.tokenizer.encode([hints.sentences])))
        t2 = time.perf_counter_ns()
        d_t, hint_tokens = self.text_encoder(ids)
        t3 = time.perf_counter_ns()
        top = torch.topk(d_t @ self.d_o.T, k=min(5, self.d_o.shape[0]), dim=1).indices
        t4 = time.perf_counter_ns()
        memory = torch.from_numpy(loc.bundle.memory_f32(top[:, 0].numpy()))
        self.decode(d_t, hint_tokens, memory)
        t5 = time.perf_counter_ns()
        stamps = (t0, t1, t2, t3, t4, t5)
        laps = {s: (stamps[i + 1] - stamps[i]) / 1e6 for i, s in enumerate(TORCH_STAGES[:-1])}
        laps[LEARNED] = (t5 - t2) / 1e6
        laps["total"] = (t5 - t0) / 1e6
        return laps


class _RuntimeSide:
    """The runtime at one intra-op thread count on the paper's path, as `bench` times it."""

    def __init__(self, bundle: Path, threads: int) -> None:
        self.threads = threads
        self.loc = Localizer.open(bundle, threads=threads)
        self.loc.warm_up()

    def laps(self, texts: list[str]) -> list[dict[str, float]]:
        return [with_learned(self.loc.localize(text, method="toa").timings_ms) for text in texts]


def _interleaved(sides: list[Any], texts: list[str]) -> tuple[list[list[dict[str, float]]], list[list[float]]]:
    """Every side answers the same block of queries in turn, the order reversed every other round, so a shared
    host's drift falls on all sides alike; per side, the laps of every query and each round's p50 total."""
    for side in sides:
        side.laps(texts[:WARMUP_QUERIES])
    laps: list[list[dict[str, float]]] = [[] for _ in sides]
    round_p50: list[list[float]] = [[] for _ in sides]
    for r, start in enumerate(range(0, len(texts), ROUND_QUERIES)):
        block = texts[start : start + ROUND_QUERIES]
        order = range(len(sides)) if r % 2 == 0 else reversed(range(len(sides)))
        for i in order:
            got = sides[i].laps(block)
            laps[i] += got
            round_p50[i].append(statistics.median(lap["total"] for lap in got))
    return laps, round_p50


def _run_record(side: Any, laps: list[dict[str, float]], stages: tuple[str, ...]) -> dict[str, Any]:
    return {
        "threads": side.threads,
        "warm_ms": {s: percentiles_ms([lap[s] for lap in laps]) for s in stages},
        "queries_timed": len(laps),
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
    """Runtime and torch eager at each thread count, taking turns on the same query blocks, and the per-stage p50
    ratio of each side's best setting, with the median over rounds of the two best settings' paired ratio."""
    runtime = [_RuntimeSide(bundle, t) for t in threads]
    torch_sides = [_TorchSide(checkpoint, bundle, t) for t in threads]
    laps, round_p50 = _interleaved([*runtime, *torch_sides], texts)
    ort_runs = [_run_record(side, laps[i], (*STAGES, LEARNED)) for i, side in enumerate(runtime)]
    torch_runs = [
        _run_record(side, laps[len(runtime) + i], (*TORCH_STAGES, LEARNED)) for i, side in enumerate(torch_sides)
    ]
    best_ort, best_torch = _best(ort_runs), _best(torch_runs)
    # Stages the runtime ran apart; where it joined text graph, retrieval and TOA into one session, those three
    # compare only as LEARNED (their sum on each side).
    ratios = {
        s: round(best_torch["warm_ms"][s]["p50"] / best_ort["warm_ms"][s]["p50"], 2)
        for s in (*TORCH_STAGES, LEARNED)
        if best_ort["warm_ms"][s]["p50"] > 0
    }
    paired = [
        t / o
        for t, o in zip(
            round_p50[len(runtime) + torch_runs.index(best_torch)], round_p50[ort_runs.index(best_ort)], strict=True
        )
    ]
    return {
        "checkpoint": str(checkpoint),
        "protocol": f"each side at each thread count answers the same {ROUND_QUERIES}-query blocks in turn, "
        f"the order reversed every other round, after {WARMUP_QUERIES} warm-up queries",
        "runtime_runs": ort_runs,
        "torch_runs": torch_runs,
        "best_runtime_threads": best_ort["threads"],
        "best_torch_threads": best_torch["threads"],
        "torch_over_runtime_p50": ratios,
        "torch_over_runtime_total_paired_rounds": {
            "median": round(statistics.median(paired), 3),
            "iqr": [round(float(np.percentile(paired, q)), 3) for q in (25, 75)],
            "rounds": len(paired),
        },
        "parity": parity(checkpoint, bundle, texts[:64]),
        "note": "torch eager at batch 1 with 2 threads was seen to fall into a ~100x slower mode on these "
        "2-core machines; compare p95 as well as p50",
    }
