"""Helsinki val queries on the Helsinki bundle alone and on a region index kept to the shards `--near` Helsinki
(issue 28.4: a query over a country searches only the shards near the user).

    python -m tools.region_near_bench --index runs/region/four/region.json \\
        --out docs/results/region_four_towns_near.json

Both localizers answer each query in the same process, alternating, after both are warmed up; p50/p99 latency,
the shards kept and answering, and the CPU and load beside them (tools.region_bench's helpers).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from toloc_edge.region_localizer import RegionLocalizer
from toloc_edge.runtime import Localizer
from tools.region_bench import _machine, _queries, _timed, _uptime

HELSINKI_DEG = (60.1716, 24.9443)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--helsinki", type=Path, default=Path("toloc_edge/data/default.tolb"))
    ap.add_argument("--index", type=Path, required=True, help="region index holding the Helsinki bundle")
    ap.add_argument("--radius-km", type=float, default=5.0)
    ap.add_argument("--data", type=Path, default=Path("runs/data/helsinki"))
    ap.add_argument("--queries", type=int, default=500)
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    texts, _ = _queries(args.data, args.queries)
    uptime_before = _uptime()
    near = RegionLocalizer.open(args.index, near=HELSINKI_DEG, radius_km=args.radius_km)
    localizers: dict[str, Localizer | RegionLocalizer] = {"helsinki": Localizer.open(args.helsinki), "near": near}
    for localizer in localizers.values():
        localizer.warm_up()
    ms: dict[str, list[float]] = {name: [] for name in localizers}
    answered_by: list[str] = []
    for i, text in enumerate(texts):
        order = list(localizers.items())
        for name, localizer in order if i % 2 == 0 else order[::-1]:
            answer, took_ms = _timed(localizer, text)
            ms[name].append(took_ms)
            if name == "near" and answer.region is not None:
                answered_by.append(answer.region.shard)
    report: dict[str, Any] = {
        "command": f"python -m tools.region_near_bench --index {args.index} --radius-km {args.radius_km:g}",
        "near_deg": list(HELSINKI_DEG),
        "radius_km": args.radius_km,
        "answering_shards": {s: answered_by.count(s) for s in sorted(set(answered_by))},
        "queries": {"data": str(args.data), "split": "val", "count": len(texts), "hints": "the five joined"},
        "machine": {**_machine(), "uptime_before": uptime_before},
    }
    for name, values in ms.items():
        report[name] = {f"p{q}_ms": round(float(np.percentile(values, q)), 3) for q in (50, 99)}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    print(json.dumps({k: report[k] for k in ("helsinki", "near", "answering_shards")}, sort_keys=True))


if __name__ == "__main__":
    main()
