"""RESULTS.md sections on descriptions as people give them: observer presets beside their oracles, walks, free
English. Each reads the JSON its command wrote (tools/measure_observers.sh, `evaluate --walks`,
tools/free_text_val.py) and renders nothing when that JSON is absent."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

PRESETS = ("full", "omit-one", "drop", "mix", "nearest-3", "casual")
CITIES = (("helsinki", "Helsinki val"), ("monaco", "Monaco (unseen)"))


def _load(path: Path) -> Any:
    return json.loads(path.read_text()) if path.is_file() else None


def _ece(record: dict[str, Any]) -> str:
    """The confidence's ECE, with (where the JSON has it) what a perfectly calibrated confidence would show on as
    many queries by chance."""
    cal = record.get("calibration_10m")
    if not cal:
        return "-"
    chance = cal.get("ece_if_calibrated")
    return f"{cal['ece']:.3f}" + ("" if chance is None else f" ({chance:.3f})")


def observer_table(results_dir: Path) -> list[str]:
    """Per city and observer preset: the default path (SR, confidence ECE), the preset's oracle over the same
    search space, their ratio, and the learned path (TOA)."""
    rows = []
    for city, label in CITIES:
        for preset in PRESETS:
            search = _load(results_dir / f"observer_{city}_{preset}_search.json")
            oracle = _load(results_dir / f"observer_{city}_{preset}_oracle.json")
            toa = _load(results_dir / f"observer_{city}_{preset}_toa.json")
            if search is None:
                continue
            m = search["metrics"]
            lim = oracle["metrics"]["SR@10m"] if oracle else None
            ratio = f"{m['SR@10m'] / lim:.2f}" if lim else "-"
            toa_sr10 = f"{toa['metrics']['SR@10m']:.1f}" if toa else "-"
            rows.append(
                f"| {label} | {preset} | {search['queries']} | {m['SR@5m']:.1f} | {m['SR@10m']:.1f} | "
                f"{m['SR@25m']:.1f} | {_ece(search)} | {f'{lim:.1f}' if lim is not None else '-'} | {ratio} | "
                f"{toa_sr10} |"
            )
    if not rows:
        return []
    return [
        "## What people say: observer presets",
        "",
        "The same positions described by each observer preset of `maps/observer.py` (`full`: the generator's "
        "listing; `omit-one`: one directional sentence left out; `drop`: classes and sentences left out at random; "
        "`mix`: each class kept with p 0.85, one spurious class with p 0.3, one direction left out with p 0.1, "
        "order shuffled; `nearest-3`: the three nearest classes; `casual`: a few salient things, far ones rarely, "
        "a neighbouring direction's class, a related ground word, a sentence forgotten, order loose), answered by "
        "the default path (the observer likelihood with the bundle's own broad styles, not told who wrote them) "
        "beside the oracle (`oracle --bundle --observer`: the same search space scored with the true observer's "
        "parameters) and the learned path (`--method toa`). `bash tools/measure_observers.sh`; confidence: the "
        "bundle's fit (select split, eight observers: these six and the terse `nearest-1`, `nearest-2`), its "
        "expected calibration error over ten bins (in brackets, "
        "where the JSON has it: the ECE a perfectly calibrated confidence shows on as many queries by chance).",
        "",
        "| data | observer | queries | SR@5 m | SR@10 m | SR@25 m | confidence ECE | oracle SR@10 m | "
        "default / oracle | TOA SR@10 m |",
        "|---|---|---|---|---|---|---|---|---|---|",
        *rows,
        "",
    ]


def every_query_table(results_dir: Path) -> list[str]:
    """The default path on every query of each city's split under each observer (tools/summarize_observers.py's
    JSON), where the 600-query table above is a sample: the figures an issue's floor is held to, beside each
    observer's oracle on the same queries where its JSON (observers_all_CITY_oracle.json) is there."""
    rows = []
    for city, label in CITIES:
        record = _load(results_dir / f"observers_all_{city}.json")
        oracle = _load(results_dir / f"observers_all_{city}_oracle.json")
        limits = {} if oracle is None else {(r["observer"], r["queries"]): r["SR@10m"] for r in oracle["rows"]}
        for row in [] if record is None else record["rows"]:
            chance = row.get("ece_if_calibrated")
            ece = "-" if row["ece_10m"] is None else f"{row['ece_10m']:.3f}"
            limit = limits.get((row["observer"], row["queries"]))
            beside = f"{limit:.2f} | {row['SR@10m'] / limit:.3f}" if limit else "- | -"
            rows.append(
                f"| {label} | {row['observer']} | {row['queries']:,} | {row['SR@5m']:.2f} | {row['SR@10m']:.2f} | "
                f"{row['SR@25m']:.2f} | {ece}{'' if chance is None else f' ({chance:.3f})'} | {beside} |"
            )
    if not rows:
        return []
    return [
        "### Every query of the split",
        "",
        "The same observers on every Helsinki val query and on 4,000 Monaco queries (evenly spaced), default path "
        "(`toloc-edge evaluate --bundle B --data D --split S --observer PRESET --out F`, summed up by "
        "`python -m tools.summarize_observers`): the table above samples 600. In brackets: the ECE a perfectly "
        "calibrated confidence shows on as many queries by chance. Beside it, the oracle on the same queries and "
        "search space (`toloc-edge oracle D --bundle B --split S --observer PRESET [--limit 4000]`): what any "
        "search could do with those words.",
        "",
        "| data | observer | queries | SR@5 m | SR@10 m | SR@25 m | confidence ECE | oracle SR@10 m | "
        "default / oracle |",
        "|---|---|---|---|---|---|---|---|---|",
        *rows,
        "",
    ]


def walks_table(results_dir: Path) -> list[str]:
    """SR, places still fitting and confidence ECE after 1, 2, 3 and 5 descriptions of a walk."""
    lines: list[str] = []
    for city, label in CITIES:
        record = _load(results_dir / f"walks_{city}_casual.json")
        if record is None:
            continue
        oracle = _load(results_dir / f"walks_{city}_casual_oracle.json")
        oracle_steps = {} if oracle is None else oracle["after_steps"]
        if not lines:
            lines = [
                "## Walks",
                "",
                "Walks along roads and paths (steps of 15-30 m, odometry with 5 % noise), each step described by "
                "the `casual` observer, fused by the grid filter over the bundle's 2 m cells "
                f"(`toloc-edge evaluate --walks {record['walks']} --observer casual`); after one description a walk "
                "answers as `localize` does. In brackets beside each ECE: the ECE a perfectly calibrated confidence "
                "shows on as many walks by chance alone (outcomes drawn with the stated probabilities). The oracle "
                "column: the same walks fused by the same filter with every step scored by the casual observer's "
                "own parameters (`toloc-edge oracle DATA --bundle B --walks N`). It is not an upper bound: from the "
                "second step on it lies below the bundle's broad styles (one preset's likelihood only approximates "
                "its sampler: order evidence pair by pair, spurious classes per sentence, and over several steps "
                "what it gets wrong adds up).",
                "",
                "| data | after | SR@5 m | SR@10 m | SR@25 m | oracle SR@10 m | places fitting (mean) | confidence ECE "
                "| step p50 ms |",
                "|---|---|---|---|---|---|---|---|---|",
            ]
        for step, m in sorted(record["after_steps"].items(), key=lambda kv: int(kv[0])):
            limit = oracle_steps.get(step)
            lines.append(
                f"| {label} | {step} | {m['SR@5m']:.1f} | {m['SR@10m']:.1f} | {m['SR@25m']:.1f} | "
                f"{'-' if limit is None else format(limit['SR@10m'], '.1f')} | "
                f"{m['places_fitting_mean']:.2f} | {_ece(m)} | {m.get('step_ms_p50', '-')} |"
            )
    if lines:
        lines += [
            "",
            *_walk_memory_lines(results_dir),
            "![A Helsinki walk's belief after each step](figures/walk_helsinki.png)",
            "",
        ]
    return lines


def _walk_memory_lines(results_dir: Path) -> list[str]:
    """One line per city on a walk's peak memory against single queries of its descriptions."""
    lines = []
    for city, label in CITIES:
        record = _load(results_dir / f"walks_{city}_casual.json")
        memory = None if record is None else record.get("memory")
        if not memory or "ratio_to_heaviest_step_max" not in memory:
            continue
        m = memory
        lines.append(
            f"- {label}, memory (tracemalloc peak, {m['walks']} walks of 5 steps): a walk {m['walk_peak_mib_p50']} MiB "
            f"p50; over its first description asked alone {m['ratio_p50']}x p50, {m['ratio_max']}x max; over the "
            f"heaviest of its descriptions asked alone {m['ratio_to_heaviest_step_p50']}x p50, "
            f"{m['ratio_to_heaviest_step_max']}x max."
        )
    return [*lines, ""] if lines else []


def free_text_table(results_dir: Path) -> list[str]:
    """The same Helsinki val positions as template sentences, as full free English and as casual English."""
    record = _load(results_dir / "free_text_val.json")
    if record is None:
        return []
    lines = [
        "## Free English",
        "",
        "150 Helsinki val queries (every 29th) written by hand as free English that says everything the template "
        "sentences say, and again casually (1-3 things a direction, one direction forgotten): "
        "`python tools/free_text_val.py`.",
        "",
        "| texts | SR@5 m | SR@10 m | SR@25 m | refused |",
        "|---|---|---|---|---|",
    ]
    for name, m in record["summary"].items():
        lines.append(f"| {name} | {m['SR@5m']:.1f} | {m['SR@10m']:.1f} | {m['SR@25m']:.1f} | {m['refused']} |")
    return [*lines, ""]
