"""The sections of docs/RESULTS.md beyond the paper's two tables: the learning curve, the training-city ablation,
the nearest-3 listing, model size against latency, the 10 m confidence's reliability, the cross-city table in
the paper's layout and the cost of building bundles. Each reads the JSON
its command wrote to docs/results/ and is left out while that file does not exist."""

from __future__ import annotations

import itertools
import json
from pathlib import Path
from typing import Any

from export import paper_reference as paper

# The shipped model's training runs in order: each later run starts from the previous run's best checkpoint.
CURVE_FILES = (
    "train_main_curve.jsonl",
    "train_cont_curve.jsonl",
    "train_cont2_curve.jsonl",
    "train_cont3_curve.jsonl",
)
CALIBRATED = (
    ("eval_default_helsinki_val_search.json", "Helsinki val, default bundle"),
    ("eval_monaco_test_search.json", "Monaco (unseen), its bundle with the Helsinki fit"),
)
CROSS_CITY = (
    ("eval_monacotiles_test_toa.json", "TOLoc tiny + TOA over the trajectory tiles (Z 40,038)"),
    ("eval_monaco_test_toa.json", "TOLoc tiny + TOA, city bundle (Z {bundle_tiles:,})"),
    ("eval_monaco_test_search.json", "TOLoc tiny + search (the default)"),
    ("eval_monaco_test_hints.json", "search without prior (the bundle's limit)"),
)


def _load(path: Path) -> Any:
    return json.loads(path.read_text()) if path.is_file() else None


def curve_records(path: Path) -> list[dict[str, Any]]:
    """The evaluation lines of one run's curve.jsonl (none if the file is missing)."""
    if not path.is_file():
        return []
    records = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
    return [r for r in records if "samples_seen" in r and "val_R@1_eta25m" in r]


def best_record(records: list[dict[str, Any]]) -> dict[str, Any]:
    """The evaluation whose checkpoint became best.pt: the best val SR@10 of the joint stage (first of ties)."""
    joint = [r for r in records if r.get("stage") == "joint"] or records
    return max(joint, key=lambda r: r["val_SR@10m"])


def chained_curve(results_dir: Path) -> list[dict[str, Any]]:
    """The evaluations of the shipped model's runs on one axis: `samples_total` counts the samples behind each
    checkpoint, a restart adding its samples to those of the best (val SR@10) checkpoint it started from."""
    chained: list[dict[str, Any]] = []
    offset = 0
    for name in CURVE_FILES:
        records = curve_records(results_dir / name)
        if not records:
            break
        for r in records:
            chained.append({**r, "run": name.removesuffix("_curve.jsonl"), "samples_total": offset + r["samples_seen"]})
        offset += best_record(records)["samples_seen"]
    return chained


def learning_curve_section(results_dir: Path, figures: Path) -> list[str]:
    """Val R@1, R@10 and SR@10 on the fixed val subset against samples seen, as a figure and a short table."""
    records = chained_curve(results_dir)
    if not records:
        return []
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    samples = [r["samples_total"] for r in records]
    fig, ax = plt.subplots(figsize=(7, 3.8), dpi=120)
    for key, label in (("val_R@1_eta25m", "R@1 (25 m)"), ("val_R@10_eta25m", "R@10 (25 m)"), ("val_SR@10m", "SR@10 m")):
        ax.plot(samples, [r[key] for r in records], marker=".", label=label)
    for prev, r in itertools.pairwise(records):
        if r["run"] != prev["run"]:
            ax.axvline(r["samples_total"], color="grey", linestyle=":", linewidth=1)
    ax.set_xlabel("training samples behind the checkpoint (dotted: restart from the best so far)")
    ax.set_ylabel("Helsinki val subset (%)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    figures.mkdir(parents=True, exist_ok=True)
    fig.savefig(figures / "learning_curve.png")
    plt.close(fig)
    last = records[-1]
    z = last.get("val_subset_Z", "?")
    runs = ", ".join(f"`{name}`" for name in CURVE_FILES[: len({r["run"] for r in records})])
    lines = [
        "## Learning curve",
        "",
        f"{runs}: validation on a fixed Helsinki val subset ({last.get('val_subset_queries', '?')} queries, "
        f"database of their {z} tiles) against the samples behind each checkpoint, training on positions drawn "
        "afresh from the generator; each restart begins from the previous run's best checkpoint with a new "
        "learning-rate schedule (tools/make_default_bundle.sh).",
        "",
        "![Learning curve](figures/learning_curve.png)",
        "",
        "| run | samples | stage | R@1 (25 m) | R@10 (25 m) | SR@10 m |",
        "|---|---|---|---|---|---|",
    ]
    picks = records[:: max(1, len(records) // 10)]
    if picks[-1] is not records[-1]:
        picks.append(records[-1])
    for r in picks:
        lines.append(
            f"| {r['run']} | {r['samples_total']:,} | {r.get('stage', '')} | {r['val_R@1_eta25m']:.1f} | "
            f"{r['val_R@10_eta25m']:.1f} | {r['val_SR@10m']:.1f} |"
        )
    return [*lines, ""]


def calibration_section(results_dir: Path) -> list[str]:
    """The reliability table of the 10 m confidence and its expected calibration error, per dataset."""
    lines: list[str] = []
    for name, label in CALIBRATED:
        record = _load(results_dir / name)
        if not record or "calibration_10m" not in record:
            continue
        cal = record["calibration_10m"]
        if not lines:
            lines = [
                "## Confidence",
                "",
                "P(answer within 10 m), fitted on Helsinki select-region queries said by eight observers (the "
                "presets, terse `nearest-1` and `nearest-2` among them; `toloc-edge "
                "bundle calibrate --split select --select-split select`: the weights, and the prior's temperature, "
                "off included, chosen there; nothing fitted on Helsinki val or Monaco), measured on the dataset's "
                "own (generator) sentences of:",
                "",
            ]
        lines += [f"**{label}**: expected calibration error {cal['ece']:.3f} over {cal['queries']} queries.", ""]
        lines += ["| confidence bin | queries | mean confidence | observed within 10 m |", "|---|---|---|---|"]
        for b in cal["bins"]:
            lo, hi = b["bin"]
            lines.append(f"| {lo:.1f}-{hi:.1f} | {b['count']} | {b['confidence']:.3f} | {b['observed']:.3f} |")
        lines.append("")
    return lines


def cross_city_table(results_dir: Path) -> list[str]:
    """R@1 (25 m) and SR@10 m in a city never trained on, beside the paper's best TOL-K360 rows."""
    ours = [(label, _load(results_dir / name)) for name, label in CROSS_CITY]
    ours = [(label, r) for label, r in ours if r]
    if not ours:
        return []
    seqs = paper.CROSS_CITY_SEQUENCES
    lines = [
        "## Cross-city generalization",
        "",
        "Trained on Helsinki, Kotka and Borås; evaluated in Monaco, never seen (the paper: trained on TOL-N, "
        "evaluated on each TOL-K360 sequence).",
        "",
        "| method | Monaco R@1 (25 m) | Monaco SR@10 m | " + " | ".join(f"K360 {s}" for s in seqs) + " |",
        "|---|---|---|" + "---|" * len(seqs),
    ]
    for label, r in ours:
        m = r["metrics"]
        name = label.format(bundle_tiles=r.get("bundle_tiles", 0))
        lines.append(f"| {name} | {m['R@1_eta25m']:.2f} | {m['SR@10m']:.2f} |" + " - |" * len(seqs))
    for label, values in paper.CROSS_CITY_R1:
        lines.append(f"| {label} (paper), R@1 | - | - | " + " | ".join(f"{v:.2f}" for v in values) + " |")
    for label, values in paper.CROSS_CITY_SR10:
        lines.append(f"| {label} (paper), SR@10 m | - | - | " + " | ".join(f"{v:.2f}" for v in values) + " |")
    return [*lines, ""]


def bundle_build_table(results_dir: Path) -> list[str]:
    """Time, peak memory and size of `toloc-edge bundle build` on each shipped extract, per mapped km2."""
    records = [
        (p.stem.removeprefix("bundle_build_"), _load(p)) for p in sorted(results_dir.glob("bundle_build_*.json"))
    ]
    if not records:
        return []
    lines = [
        "## Building a bundle without torch",
        "",
        "`toloc-edge bundle build CITY.osm.pbf --out CITY.tolb` with the shipped model (onnxruntime, no torch).",
        "",
        "| extract | box km2 | mapped km2 | tiles kept | bundle MB | wall s | peak RSS MiB | s per mapped km2 | "
        "CPU-s per mapped km2 | MB per mapped km2 | CPU | load average | steal % |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for city, r in records:
        rep = r["report"]
        per = r.get("per_mapped_km2", {})
        machine = r.get("machine", {})
        load = machine.get("load_average_before", ["?"])[0]
        steal = machine.get("steal_share")
        lines.append(
            f"| {city} | {rep['box_km2']:.2f} | {rep['mapped_km2']:.2f} | {rep['tiles_kept']:,} | "
            f"{rep['bundle_bytes'] / 1e6:.1f} | {r['wall_s']:.0f} | {r['peak_rss_mib']:.0f} | "
            f"{per.get('wall_s', 0):.1f} | {per.get('cpu_s', 0):.1f} | {per.get('bundle_mib', 0) * 1.048576:.1f} | "
            f"{machine.get('cpu', '?')} | {load} | {'-' if steal is None else f'{100 * steal:.1f}'} |"
        )
    lines += [
        "",
        "Steal: the share of the machine's CPU time the host's hypervisor kept for other guests during the build",
        "(tools.cpu_steal); these shared VMs read 0-28 % within one afternoon: compare builds of one sitting only.",
    ]
    return [*lines, ""]


ABLATION = (
    ("h", "Helsinki train"),
    ("hk", "Helsinki train + Kotka"),
    ("hkb", "Helsinki train + Kotka + Borås"),
)


def ablation_table(results_dir: Path) -> list[str]:
    """What each added city buys: equal wall-clock budgets from scratch, scored on Helsinki val and Monaco."""
    rows = []
    for key, label in ABLATION:
        val = _load(results_dir / f"eval_torch_abl_{key}_helsinki_val.json")
        monaco = _load(results_dir / f"eval_torch_abl_{key}_monaco_test.json")
        run = _load(results_dir / f"abl_{key}_run.json")
        curve = curve_records(results_dir / f"abl_{key}_curve.jsonl")
        if val and monaco and run and curve:
            rows.append((label, val, monaco, {**run, "samples_seen": best_record(curve)["samples_seen"]}))
    if not rows:
        return []
    minutes = rows[0][3]["options"]["minutes"]
    layers = rows[0][3].get("config", {}).get("text_layers", "?")
    lines = [
        "## Training cities",
        "",
        f"Each row: the tiny model ({layers}-layer text tower) trained from scratch for the same {minutes:g}-minute "
        "budget on these 2 cores "
        "(`toloc-edge train --minutes`, same seed), then `toloc-edge evaluate` (torch) on Helsinki val (Z = its "
        f"{rows[0][1]['Z']:,} trajectory tiles) and on Monaco (Z {rows[0][2]['Z']:,}, "
        f"{rows[0][2]['queries']:,} queries). The budget is short of the shipped model's: compare rows, not "
        "with the shipped model.",
        "",
        "| training cities | samples behind best.pt | Helsinki val R@1 (25 m) | R@10 (25 m) | SR@10 m | "
        "Monaco R@1 (25 m) | Monaco SR@10 m |",
        "|---|---|---|---|---|---|---|",
    ]
    for label, val, monaco, run in rows:
        lines.append(
            f"| {label} | {run.get('samples_seen', 0):,} | {val['R@1_eta25m']:.2f} | {val['R@10_eta25m']:.2f} | "
            f"{val['SR@10m']:.2f} | {monaco['R@1_eta25m']:.2f} | {monaco['SR@10m']:.2f} |"
        )
    return [*lines, ""]


NEAREST3 = (
    ("eval_torch_shipped_helsinki_val_nearest3.json", "shipped model (trained on the full listing)"),
    ("eval_torch_n3_helsinki_val_nearest3.json", "shipped model fine-tuned on nearest-3 hints"),
)


def nearest3_table(results_dir: Path) -> list[str]:
    """The human-like listing: Helsinki val queries naming only the 3 nearest classes per direction."""
    rows = [(label, _load(results_dir / name)) for name, label in NEAREST3]
    rows = [(label, r) for label, r in rows if r]
    if not rows:
        return []
    lines = [
        "## Nearest-3 listing",
        "",
        "Helsinki val queries built with `--listing nearest-3` (each hint names at most the 3 nearest classes, "
        f"as a person might), the database their {rows[0][1]['Z']:,} trajectory tiles, TOA path (torch).",
        "",
        "| model | R@1 (25 m) | R@10 (25 m) | SR@10 m |",
        "|---|---|---|---|",
    ]
    for label, r in rows:
        lines.append(f"| {label} | {r['R@1_eta25m']:.2f} | {r['R@10_eta25m']:.2f} | {r['SR@10m']:.2f} |")
    return [*lines, ""]


# The sizes that were trained by the same recipe, scored through the runtime on the val trajectory tiles.
TRAINED_SIZES = (
    ("eval_valtiles_2layer_helsinki_val_toa.json", "text 2 layers (the previous shipped model, commit d9d073f)"),
    ("eval_valtiles_helsinki_val_toa.json", "text 1 layer (the shipped model)"),
)


def model_size_table(results_dir: Path) -> list[str]:
    """Per-query graph latency of untrained variants of the shipped config (tools/model_size_latency.py), then
    the accuracy of the sizes that were trained."""
    record = _load(results_dir / "model_size_latency.json")
    if not record:
        return []
    machine = record["machine"]
    load = record["load_average_1m_at_end"]
    lines = [
        "## Model size against latency",
        "",
        f"`{record['command']}`: onnxruntime p50 at batch 1 on {record['queries']} Helsinki val queries, "
        f"{machine['cpu']}, load average {load}"
        + (" (other work shared the cores: compare rows, not with the runtime table)" if load > 1.5 else "")
        + ". The variants are untrained: the rows price them, they do not score them.",
        "",
        "| variant | parameters | text graph ms | TOA graph ms | both ms | PE memory values per tile |",
        "|---|---|---|---|---|---|",
    ]
    for v in record["variants"]:
        lines.append(
            f"| {v['variant']} | {v['parameters']:,} | {v['text_graph_p50_ms']:.3f} | {v['toa_graph_p50_ms']:.3f} | "
            f"{v['graphs_p50_ms']:.3f} | {v['pe_memory_values_per_tile']:,} |"
        )
    trained = [(label, _load(results_dir / name)) for name, label in TRAINED_SIZES]
    trained = [(label, r) for label, r in trained if r]
    if trained:
        lines += [
            "",
            "Trained by the same recipe (`tools/make_default_bundle.sh`), through the runtime on the "
            f"{trained[0][1]['Z']:,} Helsinki val trajectory tiles (`evaluate --bundle --method toa`):",
            "",
            "| trained size | R@1 (25 m) | R@10 (25 m) | SR@10 m |",
            "|---|---|---|---|",
        ]
        for label, r in trained:
            m = r["metrics"]
            lines.append(f"| {label} | {m['R@1_eta25m']:.2f} | {m['R@10_eta25m']:.2f} | {m['SR@10m']:.2f} |")
    return [*lines, ""]
