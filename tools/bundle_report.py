"""Measured bundle report: torch vs runtime (fp32, int8 features, int8 features + graphs) on val queries.

    python -m tools.bundle_report --checkpoint runs/helsinki_tiny/last.pt --data runs/data/helsinki \
        [--split val] [--queries 1000] [--out docs/results/bundle_int8_vs_fp32.json]

Every variant is scored by the same metric code on the same queries and database (the split's tiles); the
runtime runs through toloc_edge.runtime.Localizer (bundle + onnxruntime, 1 thread).
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import onnxruntime as ort
import torch

from export.evaluate import localize
from export.export_bundle import Encoded, encode, write
from export.train_data import load_queries
from toloc_edge.bundle.reader import open_bundle
from toloc_edge.metrics import localization_report
from toloc_edge.runtime import Localizer

VARIANTS = {"fp32": ("none", False), "int8_features": ("int8", False), "int8_features_and_graphs": ("int8", True)}
K = 10
HEADLINE = ("R@1_eta25m", "R@5_eta25m", "SR@10m", "SR@25m")


def _torch_text(encoded: Encoded, token_ids: torch.Tensor) -> tuple[np.ndarray, np.ndarray]:
    with torch.no_grad():
        d_t, hints = encoded.model.encode_text(token_ids)
    return d_t.numpy(), hints.numpy()


def _graph_diffs(localizer: Localizer, encoded: Encoded, token_ids: torch.Tensor, top1: np.ndarray) -> dict:
    """Max abs diff vs torch over all queries: text graph d_T, and the TOA offset from the bundle's stored memory
    of the torch top-1 tile against torch's model.toa on that tile's F_O (so memory storage error is included)."""
    d_t, hints = _torch_text(encoded, token_ids)
    got_d_t, got_hints = localizer.encode(token_ids.numpy())
    f_o = encoded.database.f_o[torch.from_numpy(top1)]
    with torch.no_grad():
        want = encoded.model.toa(torch.from_numpy(d_t), torch.from_numpy(hints), f_o).numpy()
    memory = localizer.bundle.memory_f32(top1)
    session = localizer.toa_session.get()
    (got,) = session.run(["offset_m"], {"d_T": d_t, "hint_tokens": hints, "memory": memory})
    return {
        "text_d_T": float(np.abs(got_d_t - d_t).max()),
        "text_hint_tokens": float(np.abs(got_hints - hints).max()),
        "toa_offset_m": float(np.abs(got - want).max()),
    }


def _variant(encoded: Encoded, path: Path, queries: Any, hint_sets: list, torch_top: np.ndarray,
             torch_xy: np.ndarray) -> dict:  # fmt: skip
    centres = encoded.database.centres_xy
    with open_bundle(path) as bundle:
        localizer = Localizer(bundle, threads=1)
        started = time.perf_counter()
        top, _, xy = localizer.predict_batch(hint_sets, K)
        seconds = time.perf_counter() - started
        diffs = _graph_diffs(localizer, encoded, queries.token_ids, torch_top[:, 0])
    same_top1 = top[:, 0] == torch_top[:, 0]
    position_diff = np.linalg.norm(xy - torch_xy, axis=1)[same_top1]
    report = localization_report(centres[top], xy, queries.positions_xy)
    return {
        "metrics": {k: float(v) for k, v in report.items()},
        "agreement_with_torch": {
            "top1_same": float(same_top1.mean()),
            "top5_same_order": float(np.all(top[:, :5] == torch_top[:, :5], axis=1).mean()),
            "position_diff_m_max_same_top1": float(position_diff.max()) if position_diff.size else None,
            "position_diff_m_p99_same_top1": float(np.percentile(position_diff, 99)) if position_diff.size else None,
        },
        "graph_max_abs_diff_vs_torch": diffs,
        "runtime_batch_seconds": round(seconds, 3),
    }


def run(checkpoint: Path, data: Path, split: str, n_queries: int, workdir: Path) -> dict:
    """Encode once, write each variant, score torch and every variant on the first n val queries."""
    encoded = encode(checkpoint, data, split, threads=1)
    queries = load_queries(encoded.dataset, split, encoded.tokenizer)
    keep = np.arange(min(n_queries, len(queries)))
    queries.token_ids, queries.tile_ids = queries.token_ids[keep], queries.tile_ids[keep]
    queries.tile_centres_xy, queries.positions_xy = queries.tile_centres_xy[keep], queries.positions_xy[keep]
    hint_sets = [encoded.dataset.queries(split)[i].hints for i in keep]
    torch_top, torch_xy = localize(encoded.model, encoded.database, queries)
    centres = encoded.database.centres_xy
    result: dict[str, Any] = {
        "checkpoint": str(checkpoint),
        "config": encoded.model.cfg.name,
        "checkpoint_metrics": encoded.metrics,
        "data": str(data),
        "split": split,
        "queries": len(keep),
        "database_tiles": len(centres),
        "torch": {"metrics": {k: float(v) for k, v in localization_report(centres[torch_top], torch_xy,
                                                                          queries.positions_xy).items()}},
        "variants": {},
    }  # fmt: skip
    for name, (quantize, graphs) in VARIANTS.items():
        path = workdir / f"{name}.tolb"
        export_report = write(encoded, path, quantize, graphs)
        entry = _variant(encoded, path, queries, hint_sets, torch_top, torch_xy)
        entry["file_bytes"] = export_report["bundle"]["file_bytes"]
        entry["bytes_per_tile"] = export_report["bundle"]["bytes_per_tile"]
        entry["export_parity_max_abs_diff_fp32"] = export_report["parity_max_abs_diff"]
        result["variants"][name] = entry
    base = result["variants"]["fp32"]["metrics"]
    for entry in result["variants"].values():
        entry["delta_vs_fp32"] = {k: round(entry["metrics"][k] - base[k], 4) for k in HEADLINE if k in base}
    result["environment"] = {"machine": platform.machine(), "python": platform.python_version(),
                             "torch": torch.__version__, "onnxruntime": ort.__version__, "threads": 1}  # fmt: skip
    return result


def main(argv: list[str] | None = None) -> int:
    """Parse arguments, run, print and save the JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", type=Path, required=True)
    parser.add_argument("--data", type=Path, required=True)
    parser.add_argument("--split", default="val")
    parser.add_argument("--queries", type=int, default=1000)
    parser.add_argument("--out", type=Path, default=Path("docs/results/bundle_int8_vs_fp32.json"))
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        result = run(args.checkpoint, args.data, args.split, args.queries, Path(tmp))
    text = json.dumps(result, indent=2, sort_keys=True)
    sys.stdout.write(text + "\n")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
