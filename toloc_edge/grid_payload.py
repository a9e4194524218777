"""The description grid as a bundle stores it (format 3): the search index's own arrays, zlib-compressed.

The runtime's place search (place_search.DescriptionIndex over a grid) is stored as the arrays it searches, so
loading it is one inflate, a few range checks and segment sums: no sort, no hashing, no padded table.
    firsts  uint8 [ceil(n / 8)]   bits, most significant first: grouped cell i is the first of its description
    steps   int32 [n]             the cell numbers, grouped by description, each as its step from the previous
    ids     uint16 | uint32 [5, D] each description's entry in each direction (place_search.entry_id_dtype)
    sizes   uint8 [E]             codes of each entry (entries grouped by direction, `entries` per direction)
    codes   uint8 [C]             the entries' class codes (class index + 1, nearest first), concatenated
little-endian, in that order, as one zlib stream. DescriptionIndex.build numbers descriptions by first cell and
entries by first description, so neighbouring cells hold alike numbers: Helsinki's 2 m grid (281,730 cells,
159,547 descriptions) takes 1.19 MB, where format 2 (zlib of the raw list, description and cell tables, sorted
and hashed at load) took 2.54 MB. LZMA would take 0.93 MB but inflates 3.5x slower (50 against 14 ms here),
and the load is on every fresh `localize`.
"""

from __future__ import annotations

import zlib
from typing import Any

import numpy as np

from toloc_edge.bundle.schema import DESCRIPTION_GRID, MAX_CLASSES, NUM_DIRECTIONS
from toloc_edge.hint_match import ListTable
from toloc_edge.place_search import DescriptionIndex, GridGeometry, entry_id_dtype

GRID_FORMAT = 3
GRID_BLOB = DESCRIPTION_GRID  # the payload name lives in the bundle schema's registry
MAX_GRID_BYTES = 512 * 1024 * 1024
MAX_GRID_CELLS = (1 << 31) - 1  # cell numbers and their steps are int32
GRID_M_RANGE = (0.01, 1000.0)
MAX_GRID_CORNER_M = 1e6  # 1000 km: a town's grid lies far inside; beyond, cell arithmetic loses its metres
_INT_KEYS = ("format", "rows", "cols", "descriptions", "cells", "codes", "slots")
_FLOAT_KEYS = ("grid_m", "x_min_m", "y_max_m")


def pack_grid(
    lists: np.ndarray, descriptions: np.ndarray, cells: np.ndarray, x_min_m: float, y_max_m: float, grid_m: float
) -> tuple[bytes, dict[str, Any]]:
    """The bundle payload and manifest entry of a description grid: distinct lists uint8 [V, S], descriptions as
    list indices [D, 5] and each cell's description int [rows, cols] (-1: not a candidate)."""
    rows, cols = cells.shape
    grid = GridGeometry(int(rows), int(cols), float(x_min_m), float(y_max_m), float(grid_m))
    index = DescriptionIndex.build(lists, descriptions, cells.ravel(), np.arange(rows * cols), grid)
    table = index.table
    entries = np.bincount(table.entry_direction, minlength=NUM_DIRECTIONS).tolist()
    firsts = np.zeros(len(index.cells), dtype=bool)
    firsts[index.starts[:-1]] = True
    parts = (
        np.packbits(firsts),
        np.diff(index.cells, prepend=0).astype("<i4"),
        index.local_ids.astype(entry_id_dtype(entries).newbyteorder("<")),
        np.diff(table.starts).astype(np.uint8),
        table.codes.astype(np.uint8),
    )
    spec = {
        "format": GRID_FORMAT,
        "rows": int(rows),
        "cols": int(cols),
        "descriptions": index.descriptions,
        "cells": len(index.cells),
        "entries": entries,
        "codes": len(table.codes),
        "slots": table.slots,
        "grid_m": float(grid_m),
        "x_min_m": float(x_min_m),
        "y_max_m": float(y_max_m),
    }
    raw = b"".join(np.ascontiguousarray(a).tobytes() for a in parts)
    return zlib.compress(raw, 9), spec


def grid_spec_problem(spec: Any) -> str | None:
    """Why a description grid manifest entry cannot be used, or None: the one check of its keys and ranges."""
    keys = (*_INT_KEYS, *_FLOAT_KEYS, "entries")
    if isinstance(spec, dict) and spec.get("format", GRID_FORMAT) != GRID_FORMAT:
        return f"description grid format {spec['format']!r} (this runtime reads {GRID_FORMAT}): rebuild the bundle"
    if not isinstance(spec, dict) or any(k not in spec for k in keys):
        return f"description grid entry needs keys {', '.join(keys)}"
    entries = spec["entries"]
    ints = [spec[k] for k in _INT_KEYS] + (entries if isinstance(entries, list) else [None])
    if not all(isinstance(v, int) and not isinstance(v, bool) for v in ints):
        return "description grid sizes must be integers"
    floats = [spec[k] for k in _FLOAT_KEYS]
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) for v in floats):
        return "description grid geometry must be finite numbers"
    if len(entries) != NUM_DIRECTIONS or min(entries) < 1 or not 1 <= spec["slots"] <= MAX_CLASSES:
        return f"description grid: implausible entries or slots ({NUM_DIRECTIONS} directions, 1..{MAX_CLASSES})"
    if not 1 <= spec["descriptions"] <= spec["cells"] <= spec["rows"] * spec["cols"] <= MAX_GRID_CELLS:
        return "description grid: implausible descriptions, cells or shape"
    if not 0 <= spec["codes"] <= sum(entries) * spec["slots"] or min(spec["rows"], spec["cols"]) < 1:
        return "description grid: implausible code count or shape"
    if not GRID_M_RANGE[0] <= spec["grid_m"] <= GRID_M_RANGE[1]:
        return "description grid: implausible spacing"
    if max(abs(spec["x_min_m"]), abs(spec["y_max_m"])) > MAX_GRID_CORNER_M:
        return f"description grid corner more than {MAX_GRID_CORNER_M / 1000:.0f} km from the origin"
    if _grid_bytes(spec) > MAX_GRID_BYTES:
        return f"description grid over {MAX_GRID_BYTES >> 20} MiB inflated"
    return None


def _grid_bytes(spec: dict[str, Any]) -> int:
    ids = entry_id_dtype(spec["entries"]).itemsize
    return (
        -(-spec["cells"] // 8)
        + 4 * spec["cells"]
        + ids * NUM_DIRECTIONS * spec["descriptions"]
        + (sum(spec["entries"]) + spec["codes"])
    )


def _inflate(blob: bytes, expected: int) -> bytes:
    inflater = zlib.decompressobj()
    try:
        raw = inflater.decompress(blob, expected + 1)
    except zlib.error as exc:
        raise ValueError(f"description grid: corrupt zlib stream ({exc})") from None
    if len(raw) != expected or inflater.unconsumed_tail or not inflater.eof or inflater.unused_data:
        raise ValueError(f"description grid: {len(raw)} bytes inflated, manifest says {expected}")
    return raw


def index_of_grid(blob: bytes, spec: Any) -> DescriptionIndex:
    """The search index of a bundle's description grid payload; ValueError for anything inconsistent."""
    problem = grid_spec_problem(spec)
    if problem is not None:
        raise ValueError(problem)
    raw = _inflate(blob, _grid_bytes(spec))
    d, n, entries = spec["descriptions"], spec["cells"], spec["entries"]
    ids_dtype = entry_id_dtype(entries).newbyteorder("<")
    at = 0

    def take(dtype: np.dtype | str, count: int) -> np.ndarray:
        nonlocal at
        out = np.frombuffer(raw, dtype=dtype, count=count, offset=at)
        at += out.nbytes
        return out

    firsts, steps = take("|u1", -(-n // 8)), take("<i4", n)
    local = take(ids_dtype, NUM_DIRECTIONS * d).reshape(NUM_DIRECTIONS, d)
    sizes, codes = take("|u1", sum(entries)), take("|u1", spec["codes"])
    starts = np.append(np.flatnonzero(np.unpackbits(firsts, count=n)), n)
    if len(starts) != d + 1 or starts[0] != 0:
        raise ValueError("description grid: its cells do not start the manifest's number of descriptions")
    cells = np.cumsum(steps, dtype=np.int64)
    if cells.min() < 0 or cells.max() >= spec["rows"] * spec["cols"]:
        raise ValueError("description grid: a cell lies outside the grid")
    if any(int(local[k].max()) >= entries[k] for k in range(NUM_DIRECTIONS)):
        raise ValueError("description grid: a description names an entry outside its direction")
    if int(sizes.max()) > spec["slots"] or int(sizes.sum(dtype=np.int64)) != len(codes):
        raise ValueError("description grid: entry sizes do not add up to the manifest's codes")
    if len(codes) and not (int(codes.min()) >= 1 and int(codes.max()) <= MAX_CLASSES):
        raise ValueError(f"description grid: a class code outside 1..{MAX_CLASSES}")
    table = ListTable.of_codes(codes, sizes, spec["slots"], np.repeat(np.arange(NUM_DIRECTIONS), entries))
    grid = GridGeometry(spec["rows"], spec["cols"], float(spec["x_min_m"]), float(spec["y_max_m"]), spec["grid_m"])
    return DescriptionIndex(table, local, starts, cells, grid)
