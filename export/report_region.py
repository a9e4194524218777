"""The region sections of docs/RESULTS.md (issue 28.4): Helsinki val on the Helsinki bundle alone and on the four
shipped towns as one region index, and a linear projection of build CPU, disk and query time to a country's
mapped urban area. Every figure is read from docs/results/ (tools/region_bench.py's, tools/region_near_bench.py's,
tools/region_walk_bench.py's and `bundle build`'s JSON);
a section is left out while its files do not exist."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

FOUR_TOWNS = "region_four_towns.json"
FOUR_TOWNS_NEAR = "region_four_towns_near.json"
FOUR_TOWN_WALKS = "region_walks_four_towns.json"
REGION_BENCHES = ("region_helsinki_monaco.json", "region_helsinki_monaco_kotka.json", FOUR_TOWNS)
TOWNS = ("helsinki", "monaco", "kotka", "boras")
# A shard's file stem -> the town whose `bundle build` figures it shares (the shipped bundle is Helsinki's).
TOWN_OF_STEM = {"default": "helsinki"}
PROJECTED_KM2 = (100.0, 1_000.0, 10_000.0)


def _load(path: Path) -> Any:
    return json.loads(path.read_text()) if path.is_file() else None


def _builds(results_dir: Path) -> dict[str, dict[str, Any]]:
    """Each town's one-process `bundle build` record (CPU, bytes, mapped km2), where it exists."""
    found = {town: _load(results_dir / f"bundle_build_{town}.json") for town in TOWNS}
    return {town: record for town, record in found.items() if record}


def _shard_km2(bench: dict[str, Any], builds: dict[str, dict[str, Any]]) -> float | None:
    """The mapped km2 a region bench searched: its shards' towns' as `bundle build` measured them."""
    towns = [Path(shard["file"]).stem for shard in bench["shards"]]
    towns = [TOWN_OF_STEM.get(stem, stem) for stem in towns]
    if not all(town in builds for town in towns):
        return None
    return sum(builds[town]["report"]["mapped_km2"] for town in towns)


def _load_average(bench: dict[str, Any]) -> str:
    uptime = bench.get("machine", {}).get("uptime_before", "")
    return uptime.split("load average:")[-1].split(",")[0].strip() if "load average:" in uptime else "?"


def _answered(counts: dict[str, int]) -> str:
    """How many queries each shard answered, shards named by town."""
    return ", ".join(f"{TOWN_OF_STEM.get(shard, shard)} {count}" for shard, count in sorted(counts.items()))


def four_towns_table(results_dir: Path) -> list[str]:
    """Helsinki val on the Helsinki bundle alone and on the four-town region index, same queries and process."""
    bench = _load(results_dir / FOUR_TOWNS)
    if not bench:
        return []
    alone, region = bench["helsinki"], bench["region"]
    answered = _answered(region["answering_shards"])
    lines = [
        "## Four towns as one region",
        "",
        f"`{bench['command']}`: {bench['queries']['count']} Helsinki val queries ({bench['queries']['hints']}) on",
        "the Helsinki bundle alone and on the region index of the four shipped towns (one shard each), in one",
        "process, in rotating order. The region bounds each shard's best log-likelihood first (one pass over its",
        "lists) and searches the shards from the highest bound down, skipping those whose bound cannot reach the",
        "answer; `--exhaustive` searches every shard. A region answer counts for SR@10 only when the Helsinki shard",
        f"gives it. {bench['machine']['cpu']}, {bench['machine']['cores']} cores, load average "
        f"{_load_average(bench)} before.",
        "",
        "| bundle | SR@10 | ECE (10 bins) | mean confidence | p50 ms | p99 ms | answering shards |",
        "|---|---|---|---|---|---|---|",
        f"| Helsinki alone | {alone['sr10']:.2f} | {alone['ece_10m']:.4f} | {alone['mean_confidence_10m']:.3f} | "
        f"{alone['p50_ms']:.1f} | {alone['p99_ms']:.1f} | - |",
        f"| four-town region ({len(bench['shards'])} shards) | {region['sr10']:.2f} | {region['ece_10m']:.4f} | "
        f"{region['mean_confidence_10m']:.3f} | {region['p50_ms']:.1f} | {region['p99_ms']:.1f} | {answered} |",
        *_exhaustive_row(bench),
        "",
        f"Region over alone: SR@10 x{bench['ratios']['sr10_region_over_helsinki']:.3f}, p50 "
        f"x{bench['ratios']['p50_region_over_helsinki']:.2f}, p99 x{bench['ratios']['p99_region_over_helsinki']:.2f};"
        f" queries with several shards fitting equally: {region['queries_with_several_shards_fitting']}; opening"
        f" the index: {region['open_index_ms']:.2f} ms.",
        *_bound_line(bench),
        "",
    ]
    return lines


def region_walks_table(results_dir: Path) -> list[str]:
    """Helsinki val walks fused on the Helsinki bundle alone and over the four-town region index."""
    bench = _load(results_dir / FOUR_TOWN_WALKS)
    if not bench:
        return []
    lines = [
        "### Walks over the region",
        "",
        f"`{bench['command']}`: {bench['walks']} walks of `evaluate --walks` (Helsinki val, the `{bench['observer']}`",
        "observer, 5 % odometry noise, steps of 15-30 m) tracked on the Helsinki bundle alone and over the",
        "four-town region index. Over the region a walk starts in every shard, each weighted by its summed",
        "likelihood of the first text, and each later step weighs every shard by how well its belief explains the",
        "step; the heaviest shard answers, its confidence times its share. A region answer counts for SR@10 only",
        f"when the Helsinki shard gives it. {bench['machine']['cpu']}, {bench['machine']['cores']} cores, load",
        f"average {_load_average(bench)} before; step ms over the region: every shard's step together (each shard in"
        " play fuses the step, only the answering one runs the single search and sums up its belief).",
        "",
        "| after | bundle | SR@10 | ECE (10 bins) | mean confidence | answered by another town | shards in play"
        " | step p50 ms |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for k in bench["helsinki_alone"]:
        for name, label in (("helsinki_alone", "Helsinki alone"), ("region", "four-town region")):
            row = bench[name][k]
            lines.append(
                f"| {k} | {label} | {row['sr10']:.1f} | {row['ece_10m']:.4f} | {row['mean_confidence_10m']:.3f} | "
                f"{100 * row['answered_elsewhere_share']:.1f} % | {row['shards_in_play_mean']:.2f} | "
                f"{row['step_ms_p50']:.1f} |"
            )
    lines += [
        "",
        f"The region's single query on each walk's first text: SR@10 {bench['region_single_query_sr10']:.1f}.",
        "",
    ]
    return lines


def _exhaustive_row(bench: dict[str, Any]) -> list[str]:
    """The table row of the same region searched exhaustively, where the bench measured it."""
    every = bench.get("region_exhaustive")
    if not every:
        return []
    return [
        f"| four-town region, `--exhaustive` | {every['sr10']:.2f} | {every['ece_10m']:.4f} | "
        f"{every['mean_confidence_10m']:.3f} | {every['p50_ms']:.1f} | {every['p99_ms']:.1f} | "
        f"{_answered(every['answering_shards'])} |"
    ]


def _bound_line(bench: dict[str, Any]) -> list[str]:
    """What the bound skipped and what it cost, where the bench measured the exhaustive scan beside it."""
    every, region, ratios = bench.get("region_exhaustive"), bench["region"], bench["ratios"]
    if not every:
        return []
    return [
        f"Shards searched per query: {region['searched_shards_mean']:.2f} of {len(bench['shards'])} with the bound,"
        f" {every['searched_shards_mean']:.0f} exhaustively; answers that differ from the exhaustive scan's: "
        f"{region['answers_other_than_exhaustive']} of {bench['queries']['count']} (SR@10 "
        f"{ratios['sr10_points_bound_minus_exhaustive']:+.2f} points); exhaustive over alone: p50 "
        f"x{ratios['p50_exhaustive_over_helsinki']:.2f}, p99 x{ratios['p99_exhaustive_over_helsinki']:.2f}."
    ]


def _latency_slopes(results_dir: Path, builds: dict[str, dict[str, Any]]) -> tuple[dict[str, float], list[str]]:
    """Extra query ms per extra mapped km2 searched, p50 and p99: the least-squares slope through the origin of
    (region ms - Helsinki ms) against (region km2 - Helsinki km2), each pair from one bench's own sitting, with
    every shard searched (the exhaustive scan: the benches before the bound measured only that)."""
    pairs, used = [], []
    helsinki_km2 = builds["helsinki"]["report"]["mapped_km2"]
    for name in REGION_BENCHES:
        bench = _load(results_dir / name)
        km2 = _shard_km2(bench, builds) if bench else None
        if bench and km2 is not None and km2 > helsinki_km2:
            pairs.append((km2 - helsinki_km2, bench))
            used.append(name)
    slopes = {}
    for stat in ("p50_ms", "p99_ms"):
        num = sum(dk * (b.get("region_exhaustive", b["region"])[stat] - b["helsinki"][stat]) for dk, b in pairs)
        slopes[stat] = num / sum(dk * dk for dk, _ in pairs) if pairs else 0.0
    return slopes, used


def projection_table(results_dir: Path) -> list[str]:
    """CPU hours, GB on disk and query ms for 100 / 1,000 / 10,000 km2 of mapped urban area, extrapolated linearly
    from the four towns' build records and the region benches (all shards, and only those --near the user)."""
    builds = _builds(results_dir)
    four, near = _load(results_dir / FOUR_TOWNS), _load(results_dir / FOUR_TOWNS_NEAR)
    if len(builds) < len(TOWNS) or not four or not near:
        return []
    km2 = sum(b["report"]["mapped_km2"] for b in builds.values())
    cpu_s = sum(b["user_s"] + b["system_s"] for b in builds.values())
    disk_bytes = sum(b["report"]["bundle_bytes"] for b in builds.values())
    shard_bytes = sum(shard["bytes"] for shard in four["shards"])
    shard_km2 = _shard_km2(four, builds) or km2
    slopes, used = _latency_slopes(results_dir, builds)
    base = four["helsinki"]
    base_km2 = builds["helsinki"]["report"]["mapped_km2"]
    extra_km2 = shard_km2 - base_km2
    bounded = {stat: (four["region"][stat] - base[stat]) / extra_km2 for stat in ("p50_ms", "p99_ms")}
    lines = [
        "## Projection to a country's mapped urban area",
        "",
        "A linear extrapolation from the measurements above, not a measurement. It assumes that cost grows with",
        "mapped area as it did across the four towns, on cores of this host's kind.",
        "",
        f"- Build: {cpu_s / km2:.1f} CPU-s and {disk_bytes / km2 / 1e6:.1f} MB per mapped km2, the four towns'",
        f"  one-process `bundle build` records together ({km2:.2f} km2; `{builds['helsinki']['command']}` and",
        "  likewise for each town, at those records' settings; a denser tile grid costs more CPU). On disk at the",
        f"  region shards' own settings (those of the shipped bundle): {shard_bytes / shard_km2 / 1e6:.1f} MB per",
        "  mapped km2, the four-town bench's shards.",
        "- Query over all shards, every shard searched (`--exhaustive`; an upper bound, since the default skips",
        "  the shards whose bound cannot reach the answer, see above): they are searched one after another, so the",
        f"  time grows by {slopes['p50_ms']:.2f} ms (p50) and {slopes['p99_ms']:.2f} ms (p99) per extra mapped km2"
        " (the paired",
        "  least-squares slope of region minus Helsinki alone, each pair from one sitting, over",
        f"  {', '.join(used)}), from the four-town bench's Helsinki-alone {base['p50_ms']:.1f} /",
        f"  {base['p99_ms']:.1f} ms on {base_km2:.2f} km2.",
        "- Query over all shards, each bounded first (the default): the four-town bench's region minus Helsinki",
        f"  alone per extra mapped km2, {bounded['p50_ms']:.2f} ms (p50) and {bounded['p99_ms']:.2f} ms (p99): every",
        "  shard's bound is one pass over its lists, and a shard is searched only where its bound reaches the answer",
        "  (assumed: as few shards pass it in a country as among the four towns, where they fit one text alike"
        " rarely).",
        f"- Query with `--near`: only the shards within {near['radius_km']:g} km of the user are searched, so the",
        "  time is that of the area near the user, whatever the country's size: measured on the four-town index",
        f"  `--near` Helsinki (`{near['command']}`, {near['queries']['count']} queries, answering shards",
        f"  {_answered(near['answering_shards'])}, load average {_load_average(near)} before),",
        f"  {near['near']['p50_ms']:.1f} / {near['near']['p99_ms']:.1f} ms against the Helsinki bundle alone's",
        f"  {near['helsinki']['p50_ms']:.1f} / {near['helsinki']['p99_ms']:.1f} ms in the same run (assumed: shards",
        "  no larger than a town, so that a radius holds as few of them in a country as here).",
        "",
        "| mapped km2 | build CPU hours | bundles GB | bundles GB, shipped settings | query p50 / p99 ms, all "
        "shards, exhaustive | query p50 / p99 ms, all shards, bounded | query p50 / p99 ms, --near |",
        "|---|---|---|---|---|---|---|",
    ]
    for area in PROJECTED_KM2:
        p50 = base["p50_ms"] + slopes["p50_ms"] * (area - base_km2)
        p99 = base["p99_ms"] + slopes["p99_ms"] * (area - base_km2)
        b50, b99 = (base[stat] + bounded[stat] * (area - base_km2) for stat in ("p50_ms", "p99_ms"))
        lines.append(
            f"| {area:,.0f} | {cpu_s / km2 * area / 3600:,.1f} | {disk_bytes / km2 * area / 1e9:,.1f} | "
            f"{shard_bytes / shard_km2 * area / 1e9:,.1f} | {p50:,.0f} / {p99:,.0f} | {b50:,.0f} / {b99:,.0f} | "
            f"{near['near']['p50_ms']:.1f} / {near['near']['p99_ms']:.1f} |"
        )
    return [*lines, ""]
