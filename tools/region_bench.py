"""Helsinki val queries on the Helsinki bundle alone and on a region index of it with other towns (issue 28.2).

    python -m tools.region_bench --shard runs/dev/monaco.tolb [--shard runs/dev/kotka.tolb] \\
        --out docs/results/region_helsinki_monaco.json

The shards are hard-linked (else copied) into --workdir beside the Helsinki bundle and joined by `bundle index`'s
writer. Each query runs on three localizers in the same process, in rotating order, after all are warmed up: the
Helsinki bundle alone, the region index (shards searched one after another from the highest bound of their best
log-likelihood down, those that cannot reach the answer skipped) and the same index with `exhaustive` (every shard
searched): SR@10 (a region answer counts only when the Helsinki shard answers within 10 m), the answering shards,
the shards searched, the ECE of the stated confidence in 10 bins, p50/p99 latency, and how many answers the bound
changed against the exhaustive scan; CPU and load beside them.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import time
from pathlib import Path
from typing import Any

import numpy as np

from toloc_edge import metrics
from toloc_edge.bundle.region import write_index
from toloc_edge.region_localizer import RegionLocalizer
from toloc_edge.runtime import Answer, Localizer

HIT_M = 10.0


def _machine() -> dict[str, str]:
    lscpu = subprocess.run(["lscpu"], capture_output=True, text=True, check=False).stdout
    model = next((ln.split(":", 1)[1].strip() for ln in lscpu.splitlines() if ln.startswith("Model name")), "")
    return {"cpu": model, "cores": str(os.cpu_count()), "uptime": _uptime()}


def _uptime() -> str:
    return subprocess.run(["uptime"], capture_output=True, text=True, check=False).stdout.strip()


def _linked(src: Path, folder: Path) -> Path:
    """`src` inside `folder` (a hard link where the file system allows, else a copy), replacing whatever an earlier
    run left there under that name unless it is the same file (a stale copy would be measured instead)."""
    dst = folder / src.name
    if dst.exists() and not (os.path.samefile(src, dst) or _same_bytes(src, dst)):
        dst.unlink()
    if not dst.exists():
        try:
            os.link(src, dst)
        except OSError:
            shutil.copy(src, dst)
    return dst


def _same_bytes(a: Path, b: Path) -> bool:
    """Whether two files hold the same bytes (a copy made where hard links fail)."""
    return a.stat().st_size == b.stat().st_size and a.read_bytes() == b.read_bytes()


def _queries(data: Path, count: int) -> tuple[list[str], np.ndarray]:
    texts, positions = [], []
    with open(data / "queries_val.jsonl", encoding="utf-8") as fh:
        for line in fh:
            rec = json.loads(line)
            texts.append(" ".join(rec["hints"]))
            positions.append(rec["position"])
            if len(texts) == count:
                break
    return texts, np.asarray(positions, dtype=np.float64)


def _timed(localizer: Localizer | RegionLocalizer, text: str) -> tuple[Answer, float]:
    t0 = time.perf_counter()
    answer = localizer.localize(text)
    return answer, (time.perf_counter() - t0) * 1e3


def _summary(answers: list[Answer], ms: list[float], hits: list[bool]) -> dict[str, Any]:
    conf = [a.confidence_10m if a.confidence_10m is not None else 0.0 for a in answers]
    return {
        "sr10": round(100.0 * float(np.mean(hits)), 2),
        "ece_10m": metrics.reliability(np.asarray(conf), np.asarray(hits))["ece"],
        "mean_confidence_10m": round(float(np.mean(conf)), 4),
        "p50_ms": round(float(np.percentile(ms, 50)), 3),
        "p99_ms": round(float(np.percentile(ms, 99)), 3),
    }


def region_arguments(description: str) -> argparse.ArgumentParser:
    """The options a Helsinki-against-region bench shares: the Helsinki bundle, the other towns' shards, the
    Helsinki dataset, the folder the index is joined in and the JSON out."""
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--helsinki", type=Path, default=Path("toloc_edge/data/default.tolb"))
    ap.add_argument("--shard", type=Path, action="append", required=True, help="another town's bundle")
    ap.add_argument("--data", type=Path, default=Path("runs/data/helsinki"))
    ap.add_argument("--workdir", type=Path, default=Path("runs/dev/region"))
    ap.add_argument("--out", type=Path, required=True)
    return ap


def main() -> None:
    ap = region_arguments(__doc__.splitlines()[0])
    ap.add_argument("--queries", type=int, default=500)
    args = ap.parse_args()
    args.workdir.mkdir(parents=True, exist_ok=True)
    shards = [_linked(p, args.workdir) for p in (args.helsinki, *args.shard)]
    index = args.workdir / "region.json"
    t0 = time.perf_counter()
    write_index(shards, index)
    index_s = time.perf_counter() - t0
    helsinki_id = shards[0].stem
    texts, positions = _queries(args.data, args.queries)
    uptime_before = _uptime()
    single = Localizer.open(args.helsinki)
    t0 = time.perf_counter()
    region = RegionLocalizer.open(index)
    open_ms = (time.perf_counter() - t0) * 1e3
    exhaustive = RegionLocalizer.open(index, exhaustive=True)
    localizers = {"helsinki": single, "region": region, "region_exhaustive": exhaustive}
    for localizer in localizers.values():
        localizer.warm_up()
    runs: dict[str, tuple[list[Answer], list[float]]] = {name: ([], []) for name in localizers}
    for i, text in enumerate(texts):
        order = list(localizers.items())
        for name, localizer in order[i % 3 :] + order[: i % 3]:
            answer, ms = _timed(localizer, text)
            runs[name][0].append(answer)
            runs[name][1].append(ms)

    def hit(answer: Answer, q: int) -> bool:
        in_helsinki = answer.region is None or answer.region.shard == helsinki_id
        return in_helsinki and float(np.hypot(answer.x_m - positions[q, 0], answer.y_m - positions[q, 1])) <= HIT_M

    report: dict[str, Any] = {"command": "python -m tools.region_bench " + " ".join(f"--shard {p}" for p in args.shard)}
    for name, (answers, ms) in runs.items():
        report[name] = _summary(answers, ms, [hit(a, q) for q, a in enumerate(answers)])
    for name in ("region", "region_exhaustive"):
        answered_by = [a.region.shard for a in runs[name][0] if a.region is not None]
        report[name]["answering_shards"] = {s: answered_by.count(s) for s in sorted(set(answered_by))}
        report[name]["queries_with_several_shards_fitting"] = sum(
            1 for a in runs[name][0] if a.region is not None and len(a.region.fitting) > 1
        )
        searched = [a.region.searched_shards for a in runs[name][0] if a.region is not None]
        report[name]["searched_shards_mean"] = round(float(np.mean(searched)), 3)
    report["region"]["answers_other_than_exhaustive"] = sum(
        (a.x_m, a.y_m, a.confidence_10m) != (b.x_m, b.y_m, b.confidence_10m)
        for a, b in zip(runs["region"][0], runs["region_exhaustive"][0], strict=True)
    )
    report["region"]["open_index_ms"] = round(open_ms, 3)
    report["region"]["write_index_s"] = round(index_s, 2)
    report["ratios"] = {
        "sr10_region_over_helsinki": round(report["region"]["sr10"] / report["helsinki"]["sr10"], 4),
        "p50_region_over_helsinki": round(report["region"]["p50_ms"] / report["helsinki"]["p50_ms"], 3),
        "p99_region_over_helsinki": round(report["region"]["p99_ms"] / report["helsinki"]["p99_ms"], 3),
        "p50_exhaustive_over_helsinki": round(report["region_exhaustive"]["p50_ms"] / report["helsinki"]["p50_ms"], 3),
        "p99_exhaustive_over_helsinki": round(report["region_exhaustive"]["p99_ms"] / report["helsinki"]["p99_ms"], 3),
        "sr10_points_bound_minus_exhaustive": round(report["region"]["sr10"] - report["region_exhaustive"]["sr10"], 2),
    }
    report["shards"] = [{"file": str(p), "bytes": p.stat().st_size} for p in (args.helsinki, *args.shard)]
    report["queries"] = {"data": str(args.data), "split": "val", "count": len(texts), "hints": "the five joined"}
    report["machine"] = {**_machine(), "uptime_before": uptime_before}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    print(json.dumps(report["ratios"] | {k: report[k] for k in ("helsinki",)}, sort_keys=True))


if __name__ == "__main__":
    main()
