"""How long a fresh `toloc-edge localize` process takes against importing numpy and onnxruntime, and where its imports
go, as JSON on stdout.

`python tools/cold_start.py --venv V [--out docs/results/cold_start.json]` runs, interleaved, `V/bin/python -c
"import numpy, onnxruntime"` and `V/bin/toloc-edge localize QUERY` RUNS times each and reports the medians of wall and
CPU time and their ratio (the aim: at most 1.5x). It then runs `V/bin/python -X importtime -m toloc_edge localize
QUERY` RUNS times and charges every module's own import time to an owner (numpy, onnxruntime, the CLI stack, the
runtime's modules, ...; a standard-library module to whoever imported it first), median per owner.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import re
import statistics
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any

QUERY = (
    "The pose is on top of road. The pose is north of building. The pose is south of road and tree. "
    "The pose is west of path. The pose is east of building and street lamp."
)
RUNS = 5
AIM = 1.5
CLI_STACK = "CLI stack (click; typer, rich, pydantic where installed)"
OWNERS = {"numpy": "numpy", "onnxruntime": "onnxruntime", "msgpack": "msgpack", "tokenizers": "tokenizers"}
OWNERS |= dict.fromkeys(("click", "typer", "rich", "pygments", "pydantic", "pydantic_core", "shellingham"), CLI_STACK)
_LINE = re.compile(r"import time:\s+(\d+) \|\s+\d+ \|( *)(\S+)")


def _owner(module: str) -> str | None:
    """Who a module's import time belongs to, or None for a standard-library module (its importer's)."""
    if module.startswith(("toloc_edge.cli", "toloc_edge.commands")):
        return "toloc_edge CLI modules"
    if module.split(".")[0] == "toloc_edge":
        return "toloc_edge runtime modules"
    return OWNERS.get(module.split(".")[0])


def import_owners(log: str) -> Counter[str]:
    """Milliseconds of own import time per owner in one -X importtime log."""
    rows = [(int(m[1]), (len(m[2]) - 1) // 2, m[3]) for m in map(_LINE.match, log.splitlines()) if m]
    owners: Counter[str] = Counter()
    stack: list[str] = []  # the owners above the current row: a child is printed before its parent
    for self_us, depth, module in reversed(rows):
        del stack[depth:]
        owner = _owner(module) or next((o for o in reversed(stack) if o), "interpreter start-up")
        stack.append(owner)
        owners[owner] += self_us / 1000.0
    return owners


def _timed(argv: list[str], cwd: Path) -> tuple[float, float]:
    """(wall s, CPU s) of one child process, which must succeed."""
    started = time.perf_counter()
    child = subprocess.Popen(argv, stdout=subprocess.DEVNULL, cwd=cwd)
    _, status, usage = os.wait4(child.pid, 0)
    if status != 0:
        raise SystemExit(f"{' '.join(argv[:3])} ... failed (status {status})")
    return time.perf_counter() - started, usage.ru_utime + usage.ru_stime


def cold_start(venv: Path, runs: int = RUNS) -> dict[str, Any]:
    """The interleaved timings and the per-owner import breakdown of `venv`'s toloc-edge.

    Every child runs in `venv` itself, so that `-m toloc_edge` finds the installed package, not a checkout that
    happens to be the current folder.
    """
    python, script = str(venv / "bin" / "python"), str(venv / "bin" / "toloc-edge")
    base, localize = [], []
    for _ in range(runs):
        base.append(_timed([python, "-c", "import numpy, onnxruntime"], venv))
        localize.append(_timed([script, "localize", QUERY], venv))
    argv = [python, "-X", "importtime", "-m", "toloc_edge", "localize", QUERY]
    logs = [subprocess.run(argv, capture_output=True, text=True, check=True, cwd=venv).stderr for _ in range(runs)]
    owners = [import_owners(log) for log in logs]
    names = sorted({k for o in owners for k in o}, key=lambda k: -statistics.median(o[k] for o in owners))
    medians = {
        k: [statistics.median(t[i] for t in runs_) for i in (0, 1)]
        for k, runs_ in (("import numpy, onnxruntime", base), ("toloc-edge localize", localize))
    }
    wall_ratio = medians["toloc-edge localize"][0] / medians["import numpy, onnxruntime"][0]
    bundle = next(venv.glob("lib/python*/site-packages/toloc_edge/data/default.tolb"))
    return {
        "venv": str(venv),
        "default_bundle": {"bytes": bundle.stat().st_size, "sha256": hashlib.sha256(bundle.read_bytes()).hexdigest()},
        "query": QUERY,
        "runs": runs,
        "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores",
        "load_average_1m": round(os.getloadavg()[0], 2),
        "median_wall_s": {k: round(v[0], 3) for k, v in medians.items()},
        "median_cpu_s": {k: round(v[1], 3) for k, v in medians.items()},
        "wall_ratio": round(wall_ratio, 2),
        "aim": AIM,
        "within_aim": wall_ratio <= AIM,
        "localize_wall_runs_s": [round(t[0], 3) for t in localize],
        "import_ms_by_owner": {k: round(statistics.median(o[k] for o in owners), 1) for k in names},
    }


def main() -> None:
    """Measure one venv; print (and with --out write) the JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--venv", type=Path, default=Path(sys.prefix))
    parser.add_argument("--runs", type=int, default=RUNS)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    text = json.dumps(cold_start(args.venv, args.runs), indent=1) + "\n"
    if args.out is not None:
        args.out.write_text(text, encoding="utf-8")
    sys.stdout.write(text)


if __name__ == "__main__":
    main()
