"""Free English against the template form of the same Helsinki val queries, through the runtime (issue 26).

`python tools/free_text_val.py` localizes, on the default path of the shipped default bundle (or --bundle), three
texts per query of tests/data/free_text_val_full.jsonl:
(a) the query's five template sentences joined, (b) the hand-written free description that says everything the
hints say, (c) the hand-written casual one (tests/data/free_text_val_casual.jsonl: a few salient things per
direction, one direction left out). It prints and saves (docs/results/free_text_val.json) SR@5/10/25 m of each,
how many texts the reader refused, and per text the read_as line, the unknown words, the class words it could not
place (no direction read for them), the error in metres and how the reading differs from the template's (per
direction, the classes missed and the classes added; "nothing" or "not said" where the template says otherwise).
A casual text names only true things, so what it is read as beyond the template (read_beyond_template: a class
the template lacks there, "nothing" against classes) is a misreading; what it leaves out is by design. Each
"line" is the 1-based line of runs/data/helsinki/queries_val.jsonl. Not a test: figures are reported, never
asserted.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import subprocess
from pathlib import Path
from typing import Any

import numpy as np

from maps.dataset import load_dataset
from maps.observed import OBSERVER_SEED
from maps.observer import observe_many, preset
from maps.oracle import describe_positions
from maps.templates import DEFAULT_LISTING
from toloc_edge import Localizer
from toloc_edge.errors import UserError
from toloc_edge.hints import Hints
from toloc_edge.metrics import success_rate

ROOT = Path(__file__).resolve().parents[1]
QUERIES = ROOT / "runs" / "data" / "helsinki" / "queries_val.jsonl"
FULL = ROOT / "tests" / "data" / "free_text_val_full.jsonl"
CASUAL = ROOT / "tests" / "data" / "free_text_val_casual.jsonl"
OUT = ROOT / "docs" / "results" / "free_text_val.json"
# the observer presets the search is measured under, and the nearest analogues of the casual set (at most K
# classes per direction, one directional sentence left out of every description)
OBSERVERS = ("casual", "nearest-3", "omit-one", "nearest-2+omit-one", "nearest-3+omit-one")


def _jsonl(path: Path) -> list[dict[str, Any]]:
    with path.open(encoding="utf-8") as f:
        return [json.loads(line) for line in f if line.strip()]


def _templates(lines: set[int]) -> dict[int, dict[str, Any]]:
    """The val queries at the given 1-based lines."""
    out = {}
    with QUERIES.open(encoding="utf-8") as f:
        for n, line in enumerate(f, 1):
            if n in lines:
                out[n] = json.loads(line)
    return out


def _said(hints: Hints) -> dict[str, Any]:
    """Per direction what a reading says: a list of classes, "nothing", or None (not said)."""
    out: dict[str, Any] = {}
    for direction, classes in zip(hints.directions, hints.classes, strict=True):
        if direction in hints.missing:
            out[direction] = None
        else:
            out[direction] = list(classes) if classes else "nothing"
    return out


def _differences(gold: dict[str, Any], read: dict[str, Any]) -> dict[str, Any]:
    """Per direction where the reading differs from the template's: missed/added classes, or what was said."""
    out: dict[str, Any] = {}
    for direction, want in gold.items():
        got = read.get(direction)
        if isinstance(want, list) and isinstance(got, list):
            missed = [c for c in want if c not in got]
            added = [c for c in got if c not in want]
            if missed or added:
                out[direction] = {"missed": missed, "added": added}
        elif want != got:
            out[direction] = {"template": want, "read": got}
    return out


def _run(localizer: Localizer, text: str, position: list[float], gold: dict[str, Any] | None) -> dict[str, Any]:
    """One text localized: its reading, the error in metres, and how the reading differs from the template."""
    try:
        answer = localizer.localize(text)
    except UserError as err:
        return {"text": text, "refused": str(err), "error_m": None}
    read = _said(answer.hints)
    row: dict[str, Any] = {
        "text": text,
        "read_as": answer.hints.read_as(),
        "unknown_words": list(answer.hints.unknown_words),
        "unplaced_words": list(answer.hints.unplaced),
        "error_m": round(float(np.hypot(answer.x_m - position[0], answer.y_m - position[1])), 2),
        "said": read,
    }
    if gold is not None:
        row["differs"] = _differences(gold, read)
    return row


def _beyond(differs: dict[str, Any]) -> bool:
    """Whether a reading says something the template does not: a class it lacks, or emptiness against classes
    (or the reverse); for casual texts, which name only true things, that is a misreading."""
    for d in differs.values():
        if d.get("added"):
            return True
        if "read" in d and d["read"] is not None and d["template"] is not None:
            return True
    return False


def _summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """SR over every text (a refused text counts as a miss), refusals, and texts read unlike the template."""
    errors = np.array([np.inf if r["error_m"] is None else r["error_m"] for r in rows])
    return {
        **{k: round(v, 1) for k, v in success_rate(errors).items()},
        "texts": len(rows),
        "refused": sum(1 for r in rows if r["error_m"] is None),
        "read_unlike_template": sum(1 for r in rows if r.get("differs")),
        "read_beyond_template": sum(1 for r in rows if _beyond(r.get("differs", {}))),
        "with_unknown_words": sum(1 for r in rows if r.get("unknown_words")),
        "with_unplaced_words": sum(1 for r in rows if r.get("unplaced_words")),
    }


def _observer(name: str) -> Any:
    """A preset, or "PRESET+omit-one": that preset with one directional sentence left out of every description."""
    base, _, extra = name.partition("+")
    params = preset(base)
    return dataclasses.replace(params, name=name, drop_one=1.0) if extra == "omit-one" else params


def _observer_reference(localizer: Localizer, positions: np.ndarray) -> dict[str, Any]:
    """SR of the same positions described by each of OBSERVERS (maps.observer, seeded as evaluate --observer)."""
    visible = describe_positions(load_dataset(QUERIES.parent), positions, DEFAULT_LISTING)
    out = {}
    for name in OBSERVERS:
        texts = [" ".join(s for s in five if s) for five in observe_many(_observer(name), visible, OBSERVER_SEED)]
        rows = [_run(localizer, text, list(xy), None) for text, xy in zip(texts, positions, strict=True)]
        out[name] = {k: v for k, v in _summary(rows).items() if k.startswith("SR") or k in {"texts", "refused"}}
    return out


def _machine() -> dict[str, Any]:
    model = next(
        (
            ln.split(":", 1)[1].strip()
            for ln in Path("/proc/cpuinfo").read_text().splitlines()
            if ln.startswith("model name")
        ),
        platform.processor(),
    )
    return {"cpu": model, "load_avg": [round(x, 2) for x in os.getloadavg()], "python": platform.python_version()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bundle", default="default", help="Bundle to answer on (default: the shipped one).")
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args()
    full = _jsonl(FULL)
    casual = {r["line"]: r for r in _jsonl(CASUAL)} if CASUAL.exists() else {}
    queries = _templates({r["line"] for r in full})
    localizer = Localizer.open(args.bundle)
    per_query, sets = [], {"template": [], "full": [], "casual": []}
    for entry in full:
        line, position = entry["line"], queries[entry["line"]]["position"]
        template = _run(localizer, " ".join(queries[line]["hints"]), position, None)
        gold = template.get("said")
        row = {"line": line, "position": position, "template": template}
        row["full"] = _run(localizer, entry["text"], position, gold)
        if line in casual:
            row["casual"] = _run(localizer, casual[line]["text"], position, gold)
        for name in sets:
            if name in row:
                sets[name].append(row[name])
        per_query.append(row)
    for row in per_query:
        for name in sets:
            row.get(name, {}).pop("said", None)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True)
    report = {
        "bundle": args.bundle,
        "commit": commit.stdout.strip(),
        "method": "search (default path)",
        "summary": {name: _summary(rows) for name, rows in sets.items() if rows},
        "observer_reference": _observer_reference(localizer, np.array([q["position"] for q in per_query])),
        "machine": _machine(),
        "queries": per_query,
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=1, ensure_ascii=False) + "\n", encoding="utf-8")
    print(
        json.dumps({k: report[k] for k in ("bundle", "commit", "summary", "observer_reference", "machine")}, indent=1)
    )
    for row in per_query:
        for name in ("full", "casual"):
            r = row.get(name)
            if r is None:
                continue
            differs = r.get("differs", {})
            misread = _beyond(differs) if name == "casual" else bool(differs)
            if misread or r.get("unknown_words") or r.get("unplaced_words") or "refused" in r:
                print(
                    f"line {row['line']} {name}: {r.get('refused') or differs} "
                    f"unknown={r.get('unknown_words')} unplaced={r.get('unplaced_words')} error_m={r['error_m']}"
                )


if __name__ == "__main__":
    main()
