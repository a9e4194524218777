"""Manifest edits re-sealed with a valid checksum, and the rule they are judged by: `bundle verify` exits 0
exactly when `localize` answers (with a finite position), and neither ends in a traceback or exit 1 (issue 17).
Both verbs run through the CLI's own entry point, in this process.

Every field of the manifest except the payload table (tools.bundle_mutations lies about that) is edited in
turn: removed, given a value of each wrong type, an out-of-range number, or a shortened or emptied list. The
payloads are laid out again after the edited manifest, so every checksum in the file is honest.
"""

from __future__ import annotations

import contextlib
import copy
import hashlib
import io
import json
import math
import struct
import sys
from collections.abc import Iterator
from pathlib import Path

import msgpack

from toloc_edge.bundle import schema as s
from toloc_edge.bundle.reader import data_start
from toloc_edge.cli import main
from tools.bundle_mutations import split_manifest

Path_ = tuple[str | int, ...]
OK = "exit 0"
FAULTS = ("traceback", "exit 1", "disagree", "nonsense")
_WRONG_TYPES: tuple[object, ...] = (None, True, "x", 7, -1, 0.5, [], {}, [1, 2])
_NUMBERS: tuple[object, ...] = (0, -1, 1, 99, 1 << 31, 1 << 62, -(1 << 62), 1e300, -1e300, math.nan, math.inf, 1e-300)


def reseal(data: bytes, manifest: dict) -> bytes:
    """The bundle with `manifest` (payload table replaced) and the same payload bytes, laid out after it."""
    original, _ = split_manifest(data)
    payloads = [(e, data[e["offset"] : e["offset"] + e["length"]]) for e in original["payloads"]]
    manifest = dict(manifest)
    start = 0
    while True:
        table, cursor = [], start
        for entry, _ in payloads:
            table.append({**entry, "offset": cursor})
            cursor += -(-entry["length"] // s.ALIGN) * s.ALIGN
        manifest["payloads"] = table
        raw = msgpack.packb(manifest, use_bin_type=True)
        if data_start(len(raw)) == start:
            break
        start = data_start(len(raw))
    out = bytearray(s.MAGIC + struct.pack("<Q", len(raw)) + hashlib.sha256(raw).digest() + raw)
    for entry, body in zip(table, (b for _, b in payloads), strict=True):
        out += b"\0" * (entry["offset"] - len(out)) + body
    return bytes(out)


def _fields(obj: object, path: Path_ = ()) -> Iterator[tuple[Path_, object]]:
    """Every (path, value) below the manifest's top level, depth first, the payload table left out."""
    items = obj.items() if isinstance(obj, dict) else enumerate(obj) if isinstance(obj, list) else ()
    for key, value in items:
        if path == () and key == "payloads":
            continue
        yield (*path, key), value
        yield from _fields(value, (*path, key))


def _variants(value: object) -> Iterator[tuple[str, object]]:
    """Replacement values for one field: wrong types, out-of-range numbers, cut lists, odd strings."""
    for wrong in _WRONG_TYPES:
        if type(wrong) is not type(value) or wrong != value:
            yield f"type_{type(wrong).__name__}", wrong
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        for number in _NUMBERS:
            yield f"number={number!r}", number
        yield "negated", -value
        yield "scaled", value * 1000
    if isinstance(value, list):
        yield "list_cut", value[: max(len(value) // 2, 1) - 1] if len(value) > 1 else []
        yield "list_first_two", value[:2]
        yield "list_doubled", value + value
    if isinstance(value, str):
        yield "str_empty", ""
        yield "str_brace", value + " {x}"
        yield "str_upper", value.upper()


def manifest_edits(manifest: dict) -> list[tuple[str, dict]]:
    """Every edit of every field: (label, edited manifest), the label naming the field's path and the edit."""
    edits: list[tuple[str, dict]] = []
    for path, value in list(_fields(manifest)):
        where = ".".join(str(p) for p in path)
        if isinstance(path[-1], str):
            edits.append((f"{where}:missing", _edited(manifest, path, None, remove=True)))
        for kind, new in _variants(value):
            edits.append((f"{where}:{kind}", _edited(manifest, path, new)))
    return edits


def _edited(manifest: dict, path: Path_, value: object, remove: bool = False) -> dict:
    out = copy.deepcopy(manifest)
    parent: object = out
    for key in path[:-1]:
        parent = parent[key]  # type: ignore[index]
    if remove:
        del parent[path[-1]]  # type: ignore[attr-defined]
    else:
        parent[path[-1]] = value  # type: ignore[index]
    return out


def cli_outcome(*args: str) -> str:
    """How `toloc-edge ARGS` ends, run in this process: `exit N`, or `traceback: ...` for an uncaught error."""
    return cli_run(*args)[0]


def cli_run(*args: str) -> tuple[str, str]:
    """(outcome as cli_outcome says it, stdout) of `toloc-edge ARGS` run in this process."""
    argv, out = sys.argv, io.StringIO()
    sys.argv = ["toloc-edge", *args]
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
            main()
    except SystemExit as exc:
        return f"exit {exc.code or 0}", out.getvalue()
    except Exception as exc:
        return f"traceback: {type(exc).__name__}: {str(exc)[:120]}", out.getvalue()
    finally:
        sys.argv = argv
    return "exit 0", out.getvalue()


def _finite_answer(stdout: str) -> bool:
    """Whether localize --json printed a position of finite numbers, lat/lon on the globe."""
    try:
        record = json.loads(stdout)
        values = [float(record[k]) for k in ("lat_deg", "lon_deg", "x_m", "y_m")]
    except (ValueError, KeyError, TypeError):
        return False
    return all(math.isfinite(v) for v in values) and abs(values[0]) <= 90.0 and abs(values[1]) <= 180.0


def query_text(manifest: dict) -> str:
    """A query in the manifest's own templates (its first class everywhere), or the paper's form if they fail."""
    try:
        templates = manifest["templates"]
        name = templates["classes"][0]
        top = templates["top_template"].format(semantic=name)
        rest = [templates["direction_template"].format(direction=d, semantic=name) for d in templates["directions"][1:]]
        return " ".join([top, *rest])
    except Exception:
        return "The pose is on top of road. The pose is north of building."


def judge(path: Path, manifest: dict) -> tuple[str, str, str]:
    """(verify outcome, localize outcome, fault or "") of the bundle at `path`, written with `manifest`."""
    verified = cli_outcome("bundle", "verify", str(path))
    localized, stdout = cli_run("localize", query_text(manifest), "--bundle", str(path), "--json")
    if localized == OK and not _finite_answer(stdout):
        return verified, localized, "nonsense"
    for outcome in (verified, localized):
        if outcome.startswith("traceback"):
            return verified, localized, "traceback"
        if outcome == "exit 1":
            return verified, localized, "exit 1"
    if (verified == OK) != (localized == OK):
        return verified, localized, "disagree"
    return verified, localized, ""
