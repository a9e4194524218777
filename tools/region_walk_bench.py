"""Helsinki val walks fused on the Helsinki bundle alone and on a region index of it with other towns (issue 27/28).

    python -m tools.region_walk_bench --shard runs/region/monaco.tolb --shard runs/region/kotka.tolb \\
        --shard runs/region/boras.tolb --walks 200 --out docs/results/region_walks_four_towns.json

The walks are those of `evaluate --walks` (export.evaluate_walks.generate_walks: the `casual` observer, 5 %
odometry noise, steps of 15-30 m, seeded). Each walk is tracked by the Helsinki bundle's Localizer and by the
region's RegionLocalizer; after 1, 2, 3 and 5 descriptions: SR@10 (a region answer counts only when the Helsinki
shard answers within 10 m), the ECE of the stated confidence in 10 bins, the mean confidence, the share of steps
answered by another shard, and the mean number of shards still in play; step time p50 beside them (over the region:
every shard's step together), CPU and load; and the region's single-query SR@10 on each walk's first text.
"""

from __future__ import annotations

import json
import math
import sys
import time
from typing import Any

import numpy as np

from export.evaluate_walks import REPORT_STEPS, generate_walks
from maps.dataset import load_dataset
from toloc_edge import metrics
from toloc_edge.bundle.region import write_index
from toloc_edge.region_localizer import RegionLocalizer
from toloc_edge.runtime import Localizer
from toloc_edge.walk_path import WalkStep
from tools.region_bench import _linked, _machine, _uptime, region_arguments

HIT_M = 10.0


def _scored(tracks: list[list[WalkStep]], truth: list[np.ndarray], helsinki_id: str | None) -> dict[str, Any]:
    """Per step count: SR@10, ECE, mean confidence, the share answered elsewhere, shards in play, step p50."""
    out = {}
    for k in REPORT_STEPS:
        steps = [track[k - 1] for track in tracks if len(track) >= k]
        where = [pos[k - 1] for pos, track in zip(truth, tracks, strict=True) if len(track) >= k]
        here = [s.shard is None or s.shard == helsinki_id for s in steps]
        hits = np.array(
            [h and math.hypot(s.x_m - p[0], s.y_m - p[1]) <= HIT_M for s, p, h in zip(steps, where, here, strict=True)]
        )
        conf = np.array([s.confidence_10m for s in steps])
        out[str(k)] = {
            "sr10": round(100.0 * float(hits.mean()), 2),
            "ece_10m": metrics.reliability(conf, hits)["ece"],
            "mean_confidence_10m": round(float(conf.mean()), 4),
            "answered_elsewhere_share": round(1.0 - float(np.mean(here)), 4),
            "shards_in_play_mean": round(float(np.mean([max(len(s.shard_shares), 1) for s in steps])), 3),
            "lost_share": round(float(np.mean([s.lost for s in steps])), 4),
            "step_ms_p50": round(float(np.median([s.time_ms for s in steps])), 3),
        }
    return out


def main() -> None:
    ap = region_arguments(__doc__.splitlines()[0])
    ap.add_argument("--walks", type=int, default=200)
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--observer", default="casual")
    args = ap.parse_args()
    args.workdir.mkdir(parents=True, exist_ok=True)
    shards = [_linked(p, args.workdir) for p in (args.helsinki, *args.shard)]
    index = args.workdir / "region.json"
    write_index(shards, index)
    helsinki_id = shards[0].stem
    walks = generate_walks(load_dataset(args.data), "val", args.walks, args.steps, args.observer, seed=0)
    uptime_before = _uptime()
    single, region = Localizer.open(args.helsinki), RegionLocalizer.open(index)
    single.warm_up()
    region.warm_up()
    alone: list[list[WalkStep]] = []
    joined: list[list[WalkStep]] = []
    single_hits = []
    t0 = time.perf_counter()
    for w, walk in enumerate(walks):
        alone.append(list(single.track(walk.steps())))
        joined.append(list(region.track(walk.steps())))
        first = region.localize(walk.texts[0])
        here = first.region is None or first.region.shard == helsinki_id
        single_hits.append(
            here and math.hypot(first.x_m - walk.positions[0, 0], first.y_m - walk.positions[0, 1]) <= HIT_M
        )
        print(f"\rwalk {w + 1}/{len(walks)}", end="", flush=True, file=sys.stderr)
    print(file=sys.stderr)
    truth = [w.positions for w in walks]
    report = {
        "command": "python -m tools.region_walk_bench "
        + " ".join(f"--shard {p}" for p in args.shard)
        + f" --walks {args.walks} --out {args.out}",
        "walks": len(walks),
        "observer": args.observer,
        "shards": [s.stem for s in shards],
        "helsinki_alone": _scored(alone, truth, None),
        "region": _scored(joined, truth, helsinki_id),
        "region_single_query_sr10": round(100.0 * float(np.mean(single_hits)), 2),
        "wall_s": round(time.perf_counter() - t0, 1),
        "machine": {**_machine(), "uptime_before": uptime_before},
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=1) + "\n", encoding="utf-8")
    for name in ("helsinki_alone", "region"):
        row = report[name]
        print(name, " ".join(f"after {k}: SR@10 {row[k]['sr10']} ECE {row[k]['ece_10m']}" for k in row))


if __name__ == "__main__":
    main()
