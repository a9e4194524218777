"""docs/RESULTS.md from the evaluation JSON in docs/results/: the paper's tables with our rows, figures, runtime.

Inputs (all written by commands): `eval_*.json` (toloc-edge evaluate ... --out, or `toloc-edge report
--evaluate`, one method on one dataset, with per-query errors), `oracle_*.json` (toloc-edge oracle), `bench_*.json`
(toloc-edge bench). Nothing in RESULTS.md is typed by hand except the paper's published rows, which come from
export/paper_reference.py and are marked as measured on the paper's own data.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from export import paper_reference as paper
from toloc_edge.bench import LEARNED

PR_KEYS = ("R@1_eta25m", "R@5_eta25m", "R@10_eta25m", "R@1_eta10m", "R@5_eta10m", "R@10_eta10m")
LOC_KEYS = ("SR@5m", "SR@10m", "SR@25m", "LE@5%", "LE@10%", "LE@25%")

HELSINKI_TILES = "Helsinki val, its trajectory tiles"
HELSINKI_REGION = "Helsinki val, 2 m grid of the val region"
HELSINKI_CITY = "Helsinki val, default bundle (whole city)"
MONACO = "Monaco (unseen), bundle over the city"
MONACO_REGION = "Monaco (unseen), 2 m grid of the city"
MONACO_TILES = "Monaco (unseen), its trajectory tiles"

# (file in docs/results, key inside it or None, row label, data label): the rows of our tables, in order.
ROWS = (
    ("eval_valtiles_helsinki_val_toa.json", None, "TOLoc tiny + TOA (paper's path), shipped model", HELSINKI_TILES),
    ("oracle_helsinki_val.json", None, "oracle: the true observer's likelihood, full listing", HELSINKI_REGION),
    ("oracle_helsinki_n3_val.json", None, "oracle: the true observer's likelihood, nearest-3 listing", HELSINKI_REGION),
    ("eval_default_helsinki_val_toa.json", None, "default bundle, TOA (--method toa)", HELSINKI_CITY),
    ("eval_default_helsinki_val_search.json", None, "default bundle, search (the default)", HELSINKI_CITY),
    (
        "eval_default_helsinki_val_hints.json",
        None,
        "default bundle, search without prior (oracle --bundle)",
        HELSINKI_CITY,
    ),
    ("eval_monacotiles_test_toa.json", None, "TOLoc tiny + TOA (paper's path), shipped model", MONACO_TILES),
    ("eval_monaco_test_toa.json", None, "Monaco bundle, TOA (--method toa)", MONACO),
    ("eval_monaco_test_search.json", None, "Monaco bundle, search (the default)", MONACO),
    ("eval_monaco_test_hints.json", None, "Monaco bundle, search without prior (oracle --bundle)", MONACO),
    ("oracle_monaco_test.json", None, "oracle: the true observer's likelihood, full listing", MONACO_REGION),
    ("oracle_monaco_n3_test.json", None, "oracle: the true observer's likelihood, nearest-3 listing", MONACO_REGION),
)


def load_results(results_dir: Path) -> list[dict[str, Any]]:
    """Our table rows from the evaluation JSON: metrics flattened, labelled; files not (yet) there are skipped."""
    rows = []
    for name, key, label, data in ROWS:
        path = results_dir / name
        if not path.is_file():
            continue
        record = json.loads(path.read_text())
        if key is not None:
            record = record[key]
        metrics = record.get("metrics", record)
        rows.append(
            {
                "label": label,
                "dataset": data,
                "source_file": name,
                "Z": record["Z"],
                "queries": record["queries"],
                "errors_m": record.get("errors_m"),
                "examples": record.get("examples", []),
                "data": record.get("data"),
                **{k: float(metrics[k]) for k in (*PR_KEYS, *LOC_KEYS)},
            }
        )
    return rows


def _fmt(value: float) -> str:
    return f"{value:.2f}"


def place_recognition_table(rows: list[dict[str, Any]]) -> str:
    """The paper's Tab. 2 layout: R@1/5/10 at eta 25 and 10 m, ours first, then the paper's rows."""
    lines = [
        "| method | data | Z | queries | R@1 (25 m) | R@5 (25 m) | R@10 (25 m) | R@1 (10 m) | R@5 (10 m) "
        "| R@10 (10 m) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        if "search" in r["label"]:  # a search row's recall is its bundle's learned retrieval: the TOA row's
            continue
        lines.append(
            f"| {r['label']} | {r['dataset']} | {r['Z']} | {r['queries']} | "
            + " | ".join(_fmt(r[k]) for k in PR_KEYS)
            + " |"
        )
    for method, backbone, r25, r10 in paper.PLACE_RECOGNITION:
        lines.append(
            f"| {method} {backbone} (paper) | {paper.PAPER_DATA} | ~3.4K | 3,427 | "
            + " | ".join(_fmt(v) for v in (*r25, *r10))
            + " |"
        )
    return "\n".join(lines)


def localization_table(rows: list[dict[str, Any]]) -> str:
    """The paper's Tab. 4 layout: SR@5/10/25 m and LE at the 5th/10th/25th percentiles."""
    lines = [
        "| method | data | Z | SR@5 m | SR@10 m | SR@25 m | LE@5 % (m) | LE@10 % (m) | LE@25 % (m) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(f"| {r['label']} | {r['dataset']} | {r['Z']} | " + " | ".join(_fmt(r[k]) for k in LOC_KEYS) + " |")
    for method, pe, sr, le in paper.LOCALIZATION:
        lines.append(
            f"| {method} PE={pe} (paper) | {paper.PAPER_DATA} | ~3.4K | "
            + " | ".join(_fmt(v) for v in (*sr, *le))
            + " |"
        )
    return "\n".join(lines)


def cdf_figure(rows: list[dict[str, Any]], out: Path) -> None:
    """Cumulative distribution of the localization error per method and dataset (rows with per-query errors)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2), dpi=120)
    for r in rows:
        if not r.get("errors_m"):
            continue
        errors = np.sort(np.asarray(r["errors_m"]))
        ax.plot(errors, 100.0 * np.arange(1, len(errors) + 1) / len(errors), label=f"{r['label']}, {r['dataset']}")
    ax.set_xscale("log")
    ax.set_xlim(0.3, 2000)
    ax.set_xlabel("localization error (m, log scale)")
    ax.set_ylabel("queries within (%)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    plt.close(fig)


def runtime_table(bench: dict[str, Any]) -> str:
    """Our warm per-stage latency (best thread setting) beside the paper's RTX 4090 figures for TOLoc-C-B32."""
    best = min(bench["runs"], key=lambda run: run["warm_ms"]["total"]["p50"])
    machine = bench["machine"]
    lines = [
        f"Ours: `{bench['bundle']}` ({bench['bundle_bytes'] / 1e6:.1f} MB) on {machine.get('cpu', 'this CPU')}, "
        f"{best['threads']} intra-op thread(s), onnxruntime {machine.get('onnxruntime')}, "
        f"{best['queries_timed']} warm queries.",
        "",
        "| stage | ours p50 (ms) | ours p95 (ms) | paper TOLoc-C-B32, RTX 4090 (ms) |",
        "|---|---|---|---|",
    ]
    text_ms, pe_ms = paper.RUNTIME_MS["text encoder"], paper.RUNTIME_MS["PE (TOA)"]
    paper_of = {"text_graph": text_ms, "toa": pe_ms, "joined_graph": f"{text_ms} + {pe_ms} (text encoder + PE)"}
    label_of = {
        "toa": "toa (per query: cross-attention + readout; the tile's self-attention is in the bundle)",
        "joined_graph": "joined graph (text encoder, retrieval and TOA in one session)",
    }
    for stage, figures in best["warm_ms"].items():
        # stages this path did not run (0 ms throughout), and `learned`, the sum of those it ran, stay out
        if stage == LEARNED or figures["p95"] == 0:
            continue
        ref = paper_of.get(stage, "-")
        lines.append(f"| {label_of.get(stage, stage)} | {figures['p50']:.3f} | {figures['p95']:.3f} | {ref} |")
    searched = [run for run in bench.get("search_runs", []) if run["threads"] == best["threads"]]
    for run in searched:
        figures = run["warm_ms"]
        lines.append(f"| search (default path) | {figures['search']['p50']:.3f} | {figures['search']['p95']:.3f} | - |")
        lines.append(f"| total, default path | {figures['total']['p50']:.3f} | {figures['total']['p95']:.3f} | - |")
    lines.append(f"| map encoder | precomputed in the bundle | - | {paper.RUNTIME_MS['map encoder']} |")
    lines.append(f"| parameters | {bench.get('parameters', 'see bundle info')} | - | {paper.RUNTIME_PARAMETERS} |")
    versus = bench.get("vs_torch")
    if versus:
        torch_best = min(versus["torch_runs"], key=lambda run: run["warm_ms"]["total"]["p50"])
        ratios = versus["torch_over_runtime_p50"]
        lines += [
            "",
            f"Torch eager on the same queries and the same algorithm (`--vs-torch`), at its best setting "
            f"({torch_best['threads']} thread(s)): total p50 {torch_best['warm_ms']['total']['p50']:.3f} ms; "
            f"torch / runtime p50: total {ratios['total']}x, "
            + ", ".join(f"{label} {ratios[key]}x" for key, label in _TORCH_RATIO_LABELS if key in ratios)
            + "."
            + _paired_note(versus),
        ]
    return "\n".join(lines)


def _paired_note(versus: dict[str, Any]) -> str:
    """The median over rounds of the paired total ratio, where the comparison took turns on the same queries."""
    paired = versus.get("torch_over_runtime_total_paired_rounds")
    if not paired:
        return ""
    low, high = paired["iqr"]
    return f" Paired by round ({paired['rounds']} rounds): total {paired['median']}x (IQR {low}-{high})."


_TORCH_RATIO_LABELS = (
    ("learned", "learned stages (text, retrieval, TOA)"),
    ("text_graph", "text"),
    ("toa", "PE"),
)


def render_examples(rows: list[dict[str, Any]], figures_dir: Path, per_row: int = 2) -> list[Path]:
    """Rendered tiles with the true (black) and the predicted (red) position of a few queries of each row."""
    from maps.render import render_tile

    written = []
    for r in rows:
        if not r["examples"] or not r["data"]:
            continue
        data_dir = Path(r["data"])
        split = "val" if "Helsinki" in r["dataset"] else "test"
        lines = (data_dir / f"queries_{split}.jsonl").read_text().splitlines()
        for example in r["examples"][:per_row]:
            tile_id = json.loads(lines[example["query_index"]])["tile_id"]
            out = figures_dir / f"example_{Path(r['source_file']).stem}_{tile_id}.png"
            render_tile(data_dir, tile_id, out, tuple(example["predicted_xy"]))
            written.append(out)
    return written


def extra_sections(results_dir: Path, figures: Path) -> list[str]:
    """Descriptions as people give them (observer presets, walks, free English), learning curve, training-city
    ablation, nearest-3 listing, model sizing, the 10 m confidence's reliability, the cross-city table, bundle
    build costs, the four towns as one region (queries and walks) and the projection to a country's mapped urban
    area."""
    from export.report_people import every_query_table, free_text_table, observer_table, walks_table
    from export.report_region import four_towns_table, projection_table, region_walks_table
    from export.report_sections import (
        ablation_table,
        bundle_build_table,
        calibration_section,
        cross_city_table,
        learning_curve_section,
        model_size_table,
        nearest3_table,
    )

    parts: list[str] = []
    for section in (
        observer_table(results_dir),
        every_query_table(results_dir),
        walks_table(results_dir),
        free_text_table(results_dir),
        learning_curve_section(results_dir, figures),
        ablation_table(results_dir),
        nearest3_table(results_dir),
        model_size_table(results_dir),
        calibration_section(results_dir),
        cross_city_table(results_dir),
        bundle_build_table(results_dir),
        four_towns_table(results_dir),
        region_walks_table(results_dir),
        projection_table(results_dir),
    ):
        parts += section
    return parts


def write_results(results_dir: Path, out_md: Path) -> str:
    """Write RESULTS.md and its figures from the JSON files in results_dir; returns the Markdown."""
    rows = load_results(results_dir)
    figures = out_md.parent / "figures"
    cdf_figure(rows, figures / "le_cdf.png")
    examples = render_examples([r for r in rows if "search (the default)" in r["label"]], figures)
    parts = [
        "# Results",
        "",
        "Written by `toloc-edge report` from the JSON in `docs/results/` (each file names the command that made it).",
        "Our rows: the shipped model, trained from scratch here on the Helsinki train region, Kotka and Borås;",
        "Helsinki val is a held-out region of the same city, Monaco a city never seen in training. The model was",
        "trained on the rasters of the previous round: this round's maps fixes (edge areas, surface rules, exact",
        "drawing) changed what it sees, and it was not retrained (its learned-path rows fell by 4-6 points of SR@10",
        "on Helsinki). Queries name every class seen in a direction (listing `all`) unless a row says nearest-3 or",
        "an observer preset. Paper rows: as published,",
        "measured by the paper's authors on their own data (TOL-N), with pretrained backbones - a reference, not",
        "a like-for-like comparison.",
        "",
        "## Place recognition",
        "",
        place_recognition_table(rows),
        "",
        "## Localization",
        "",
        localization_table(rows),
        "",
        "![Cumulative distribution of the localization error](figures/le_cdf.png)",
        "",
    ]
    if examples:
        parts += ["Examples (black: true position, red: predicted):", ""]
        parts += [f"![{p.stem}](figures/{p.name})" for p in examples] + [""]
    parts += extra_sections(results_dir, out_md.parent / "figures")
    bench_path = results_dir / "bench_default.json"
    if bench_path.is_file():
        parts += ["## Runtime", "", runtime_table(json.loads(bench_path.read_text())), ""]
    text = "\n".join(parts)
    out_md.write_text(text)
    return text
