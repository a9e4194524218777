"""What reading free English adds to a query: p50 / p95 of HintReader.read per description, after warm-up.

`python tools/bench_free_text.py` reads every description of tests/data/free_text_descriptions.jsonl (free
English) and the same number of template-form queries with the default bundle's manifest wording and lexicon
(maps.templates.template_manifest), round after round, and prints per-query times in milliseconds with the
machine's CPU and load average. Template-form queries never reach the free reader: their figure is the
baseline, the difference is what free English adds. Not a test: timings are reported, never asserted.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import platform
import statistics
import time
from pathlib import Path

from maps.templates import sentence, template_manifest
from toloc_edge.errors import UsageError
from toloc_edge.hints import HintReader

CORPUS = Path(__file__).resolve().parents[1] / "tests" / "data" / "free_text_descriptions.jsonl"


def _template_texts(entries: list[dict]) -> list[str]:
    """The gold reading of each description written in the paper's template form."""
    out = []
    for entry in entries:
        hints = []
        for d in ("top", "north", "south", "west", "east"):
            value = entry.get(d)
            if value is not None:
                hints.append(sentence(d, [] if value == "none" else value))
        out.append(" ".join(hints) or sentence("top", ["road"]))
    return out


def _times_ms(reader: HintReader, texts: list[str], rounds: int) -> list[float]:
    """Per-query read times over `rounds` passes, after one warm-up pass."""
    for text in texts:
        _read(reader, text)
    times = []
    for _ in range(rounds):
        for text in texts:
            start = time.perf_counter()
            _read(reader, text)
            times.append((time.perf_counter() - start) * 1e3)
    return times


def _read(reader: HintReader, text: str) -> None:
    """Read one text; a refused one (UsageError) costs its time too."""
    with contextlib.suppress(UsageError):
        reader.read(text)


def _cpu() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=20)
    args = parser.parse_args()
    entries = [json.loads(line) for line in CORPUS.read_text(encoding="utf-8").splitlines() if line.strip()]
    reader = HintReader(template_manifest())
    free = _times_ms(reader, [e["text"] for e in entries], args.rounds)
    template = _times_ms(reader, _template_texts(entries), args.rounds)
    p50_free, p50_template = statistics.median(free), statistics.median(template)
    print(f"cpu: {_cpu()}; load average: {' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print(f"{len(entries)} descriptions x {args.rounds} rounds, one thread")
    for name, times in (("free English", free), ("template form", template)):
        q = statistics.quantiles(times, n=20)
        print(f"{name:>14}: p50 {statistics.median(times):.4f} ms, p95 {q[18]:.4f} ms")
    print(f"free English adds p50 {p50_free - p50_template:.4f} ms per query over the template form")


if __name__ == "__main__":
    main()
