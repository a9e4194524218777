"""Per-query latency of the paper's path (text graph + TOA graph, onnxruntime, batch 1) against model size.

The sizing half of issue 13's "size the model by measurement": each variant of the shipped config is built
untrained (latency does not depend on the weights), exported exactly as `model package` exports the shipped
model (fixed hint prefix, dynamic L) and timed on real Helsinki val hints. Accuracy is measured only for the
sizes that were trained (docs/RESULTS.md), not here.

    python -m tools.model_size_latency --data runs/data/helsinki --out docs/results/model_size_latency.json
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

from export.checkpoint import build_model
from export.configs import ModelConfig
from export.evaluate_bundle import read_queries
from export.model.text_inference import pools_one_causal_row
from export.onnx_export import export_graphs, session
from export.text_prefix import fixed_prefix_ids
from export.tokenizer import HintTokenizer, special_ids
from toloc_edge.bench import machine_info

SHIPPED = Path("export/models/default")
# (name, overrides of the shipped config), one axis changed at a time; a variant the shipped config already is
# is left out.
VARIANTS: list[tuple[str, dict[str, Any]]] = [
    ("text 1 layer", {"text_layers": 1}),
    ("text 2 layers", {"text_layers": 2}),
    ("text 4 layers", {"text_layers": 4}),
    ("text width 64", {"text_width": 64, "hint_dim": 64}),
    ("text width 256", {"text_width": 256, "hint_dim": 256}),
    ("TOA width 32", {"toa_width": 32, "map_token_dim": 32}),
    ("TOA width 128", {"toa_width": 128, "map_token_dim": 128}),
]


def _p50_ms(run: Any, feeds: list[dict[str, np.ndarray]], repeats: int) -> float:
    for f in feeds[:20]:
        run(f)
    times = []
    for _ in range(repeats):
        for f in feeds:
            t0 = time.perf_counter()
            run(f)
            times.append(time.perf_counter() - t0)
    return float(np.percentile(times, 50) * 1e3)


def measure(
    name: str, base: ModelConfig, overrides: dict[str, Any], token_ids: list[np.ndarray], tokenizer_json: str
) -> dict[str, Any]:
    """Parameters, graph bytes and p50 of both graphs for one variant of the shipped config."""
    torch.manual_seed(0)
    cfg = base.with_overrides(**overrides)
    model = build_model(cfg, tokenizer_json).eval()
    vocab, pad_id, eos_id = special_ids(tokenizer_json)
    prefix = fixed_prefix_ids(HintTokenizer(tokenizer_json)) if pools_one_causal_row(model.text.tower) else None
    graphs, _ = export_graphs(model, vocab, pad_id, eos_id, prefix_ids=prefix)
    text, toa = session(graphs["text.onnx"]), session(graphs["toa.onnx"])
    text_feeds = [{"token_ids": ids} for ids in token_ids]
    outputs = [text.run(["d_T", "hint_tokens"], f) for f in text_feeds]
    rng = np.random.default_rng(0)
    memory_shape = (1, cfg.f_o_grid * cfg.f_o_grid, cfg.toa_width)
    toa_feeds = [
        {"d_T": d_t, "hint_tokens": h, "memory": rng.standard_normal(memory_shape).astype(np.float32)}
        for d_t, h in outputs
    ]
    text_ms = _p50_ms(lambda f: text.run(["d_T", "hint_tokens"], f), text_feeds, 3)
    toa_ms = _p50_ms(lambda f: toa.run(["offset_m"], f), toa_feeds, 3)
    params = sum(p.numel() for p in model.parameters())
    return {
        "variant": name,
        "overrides": overrides,
        "parameters": int(params),
        "text_graph_bytes": len(graphs["text.onnx"]),
        "toa_graph_bytes": len(graphs["toa.onnx"]),
        "pe_memory_values_per_tile": int(memory_shape[1] * memory_shape[2]),
        "text_graph_p50_ms": round(text_ms, 4),
        "toa_graph_p50_ms": round(toa_ms, 4),
        "graphs_p50_ms": round(text_ms + toa_ms, 4),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, required=True)
    parser.add_argument("--queries", type=int, default=200)
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args()
    torch.set_num_threads(1)
    tokenizer_json = (SHIPPED / "tokenizer.json").read_text(encoding="utf-8")
    base = ModelConfig.from_dict(json.loads((SHIPPED / "config.json").read_text(encoding="utf-8"))["model_config"])
    tokenizer = HintTokenizer(tokenizer_json)
    _, pad_id, _ = special_ids(tokenizer_json)
    hints, _ = read_queries(args.data, "val")
    token_ids = []
    for sentences in hints[: args.queries]:
        ids = tokenizer.encode([list(sentences)])
        used = int(np.max(np.count_nonzero(ids != pad_id, axis=-1)))
        token_ids.append(np.ascontiguousarray(ids[..., :used]))
    shipped = f"shipped (text {base.text_width} x {base.text_layers}, TOA {base.toa_width})"
    variants = [(shipped, {})] + [
        (name, overrides)
        for name, overrides in VARIANTS
        if any(getattr(base, key) != value for key, value in overrides.items())
    ]
    rows = []
    for name, overrides in variants:
        rows.append(measure(name, base, overrides, token_ids, tokenizer_json))
        print(json.dumps(rows[-1]), flush=True)
    report = {
        "command": f"python -m tools.model_size_latency --data {args.data} --out {args.out}",
        "machine": machine_info(),
        "load_average_1m_at_end": round(os.getloadavg()[0], 2),
        "queries": len(token_ids),
        "variants": rows,
    }
    args.out.write_text(json.dumps(report, indent=1) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
