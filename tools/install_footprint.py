"""What a runtime-only install costs on disk: the venv's size and every distribution in it, with why it is there.

`python tools/install_footprint.py measure --out docs/results/install_footprint.json` clones this repository's HEAD
(what a fresh clone installs: no build/ leftovers, no uncommitted files), makes `python3.11 -m venv V`, runs
`V/bin/pip install CLONE`, takes `du -sm V` and lists V's distributions by running this file there (`list`: sizes
are the sums of each distribution's RECORD files, what `pip uninstall` would remove, in MiB). `table` prints the
README's package table from the JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import sysconfig
import tempfile
from importlib.metadata import distributions
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
TARGET_MIB = 210  # issue 26: the free-English reader may add up to 10 MB to the 200 MB runtime install

# Why each distribution of a runtime-only install is there; a new one without a reason fails `measure`.
REASONS = {
    "onnxruntime": "runs the text and TOA graphs and the int8 scan (MatMulInteger)",
    "numpy": "every array: descriptors, scores, memory, geometry",
    "toloc-edge": "this package: the default bundle, the model package `bundle build` reads (no weights), the code",
    "pip": "venv scaffolding (python -m venv), not a runtime dependency",
    "setuptools": "venv scaffolding (python -m venv on 3.11), not a runtime dependency",
    "protobuf": "required by onnxruntime's metadata (its Python tools); the runtime never imports it",
    "msgpack": "the bundle manifest",
    "packaging": "required by onnxruntime's metadata",
    "typer-slim": "the CLI (typer without rich): verbs, options, help",
    "click": "required by typer-slim; usage errors (exit 2)",
    "annotated-doc": "required by typer-slim 0.21",
    "typing_extensions": "required by typer-slim 0.20",
    "flatbuffers": "required by onnxruntime's metadata",
    "jellyfish": "typos in free-English descriptions (Damerau-Levenshtein edit distance)",
}


# toloc-edge's own files by what they are for (path prefix inside site-packages; the rest is code and bytecode)
OWN_PARTS = {"default bundle": "toloc_edge/data/", "model package": "export/models/"}


def footprint() -> list[dict[str, Any]]:
    """Every distribution of this interpreter with its version, MiB on disk and unconditional requirements
    (toloc-edge's split into OWN_PARTS), largest first."""
    site = sysconfig.get_paths()["purelib"]
    rows: list[dict[str, Any]] = []
    for dist in distributions():
        paths = {str(f): os.path.join(site, str(f)) for f in dist.files or []}
        sizes = {f: os.path.getsize(p) for f, p in paths.items() if os.path.isfile(p)}
        requires = [r.split(";")[0].strip() for r in dist.requires or [] if "extra ==" not in r]
        row = {"package": dist.metadata["Name"], "version": dist.version, "mib": _mib(sum(sizes.values()))}
        if row["package"] == "toloc-edge":
            parts = {k: _mib(sum(n for f, n in sizes.items() if f.startswith(v))) for k, v in OWN_PARTS.items()}
            row["parts_mib"] = {**parts, "code": round(row["mib"] - sum(parts.values()), 2)}
        rows.append({**row, "requires": requires})
    return sorted(rows, key=lambda r: -r["mib"])


def _mib(size: int) -> float:
    return round(size / 2**20, 2)


def _stdout(*argv: str) -> str:
    return subprocess.run(argv, capture_output=True, text=True, check=True).stdout.strip()


def measure(python: str) -> dict[str, Any]:
    """Clone HEAD, install it alone into a fresh venv of `python`, and describe that venv."""
    with tempfile.TemporaryDirectory(prefix="toloc_footprint_") as tmp:
        clone, venv = Path(tmp) / "clone", Path(tmp) / "venv"
        subprocess.run(["git", "clone", "-q", str(REPO), str(clone)], check=True)
        commit = _stdout("git", "-C", str(clone), "rev-parse", "--short", "HEAD")
        subprocess.run([python, "-m", "venv", str(venv)], check=True)
        subprocess.run([str(venv / "bin" / "pip"), "install", "-q", str(clone)], check=True)
        venv_mib = int(_stdout("du", "-sm", str(venv)).split()[0])
        listed = json.loads(_stdout(str(venv / "bin" / "python"), __file__, "list"))
    unknown = [p["package"] for p in listed["packages"] if p["package"] not in REASONS]
    if unknown:
        raise SystemExit(f"no reason recorded for {', '.join(unknown)}: add it to REASONS in {__file__}")
    return {
        "command": f"git clone {REPO} C && {python} -m venv V && V/bin/pip install C && du -sm V",
        "commit": commit,
        "python": listed["python"],
        "machine": platform.machine(),
        "venv_du_mib": venv_mib,
        "target_mib": TARGET_MIB,
        "within_target": venv_mib <= TARGET_MIB,
        "site_packages_mib": round(sum(p["mib"] for p in listed["packages"]), 1),
        "packages": [{**p, "why": REASONS[p["package"]]} for p in listed["packages"]],
    }


def table(record: dict[str, Any]) -> str:
    """The README's markdown table of a `measure` record."""
    lines = ["| package | version | MiB | why |", "|---|---|---|---|"]
    for p in record["packages"]:
        parts = ", ".join(f"{k} {v:.1f}" for k, v in p.get("parts_mib", {}).items())
        lines.append(
            f"| {p['package']} | {p['version']} | {p['mib']:.1f} | {p['why']}{f' ({parts})' if parts else ''} |"
        )
    return "\n".join(lines)


def main() -> None:
    """`measure`, `list` or `table` (see the module docstring)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="verb", required=True)
    run = sub.add_parser("measure", help="install HEAD into a fresh venv and describe it")
    run.add_argument("--python", default="python3.11")
    run.add_argument("--out", type=Path)
    sub.add_parser("list", help="this interpreter's distributions as JSON")
    show = sub.add_parser("table", help="the README table of a measure JSON")
    show.add_argument("json", type=Path)
    args = parser.parse_args()
    if args.verb == "list":
        print(json.dumps({"python": platform.python_version(), "packages": footprint()}))
    elif args.verb == "table":
        print(table(json.loads(args.json.read_text(encoding="utf-8"))))
    else:
        record = measure(args.python)
        text = json.dumps(record, indent=1) + "\n"
        if args.out is not None:
            args.out.write_text(text, encoding="utf-8")
        sys.stdout.write(text)


if __name__ == "__main__":
    main()
