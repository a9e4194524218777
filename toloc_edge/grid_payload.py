"""The description grid as a bundle stores it (format 4): the search index's own arrays, stored as they are.

The runtime's place search (place_search.DescriptionIndex over a grid) is stored as the arrays it searches, so
loading it is a few range checks over views of the payload: no inflate, no sort, no hashing, no table to build.
Little-endian, in this order, each starting at a multiple of 8 bytes (zero padding between):
    starts        int32 [D + 1]           description k owns grouped cells starts[k]:starts[k + 1]
    cells         int32 [n]               the cell numbers, grouped by description
    ids           uint16 | uint32 [5, D]  each description's entry in each direction (place_search.entry_id_dtype)
    entry_starts  int32 [E + 1]           entry e's codes are codes[entry_starts[e]:entry_starts[e + 1]] (entries
                                          grouped by direction, `entries` per direction)
    masks         uint64 [E]              each entry's class bitmask (hint_match.class_masks)
    codes         uint8 [C]               the entries' class codes (class index + 1, nearest first), concatenated
DescriptionIndex.build numbers descriptions by first cell and entries by first description. Helsinki's 2 m grid
(281,730 cells, 159,547 descriptions) takes 5.5 MB; format 3 (description bits, cell steps and entry sizes as one
zlib stream, the masks rebuilt at load) took 1.19 MB but cost a fresh `localize` about 30 ms to inflate and
rebuild, on every run.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from toloc_edge.bundle.schema import DESCRIPTION_GRID, MAX_CLASSES, NUM_DIRECTIONS
from toloc_edge.hint_match import ListTable
from toloc_edge.place_search import DescriptionIndex, GridGeometry, entry_id_dtype

GRID_FORMAT = 4
_PART_ALIGN = 8
GRID_BLOB = DESCRIPTION_GRID  # the payload name lives in the bundle schema's registry
MAX_GRID_BYTES = 512 * 1024 * 1024
MAX_GRID_CELLS = (1 << 31) - 1  # cell numbers and description starts are int32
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
    parts = (
        index.starts.astype("<i4"),
        np.asarray(index.cells).astype("<i4"),
        index.local_ids.astype(entry_id_dtype(entries).newbyteorder("<")),
        table.starts.astype("<i4"),
        table.masks.astype("<u8"),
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
    return b"".join(_padded(np.ascontiguousarray(a).tobytes()) for a in parts), spec


def _padded(part: bytes) -> bytes:
    return part + bytes(-len(part) % _PART_ALIGN)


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
        return f"description grid over {MAX_GRID_BYTES >> 20} MiB"
    return None


def _part_sizes(spec: dict[str, Any]) -> list[tuple[np.dtype, int]]:
    """(dtype, count) of each stored part, in order."""
    d, entries = spec["descriptions"], spec["entries"]
    e = sum(entries)
    return [
        (np.dtype("<i4"), d + 1),
        (np.dtype("<i4"), spec["cells"]),
        (entry_id_dtype(entries).newbyteorder("<"), NUM_DIRECTIONS * d),
        (np.dtype("<i4"), e + 1),
        (np.dtype("<u8"), e),
        (np.dtype("|u1"), spec["codes"]),
    ]


def _part_bytes(dtype: np.dtype, count: int) -> int:
    return -(-dtype.itemsize * count // _PART_ALIGN) * _PART_ALIGN


def _grid_bytes(spec: dict[str, Any]) -> int:
    return sum(_part_bytes(dtype, count) for dtype, count in _part_sizes(spec))


def index_of_grid(blob: bytes | memoryview, spec: Any) -> DescriptionIndex:
    """The search index of a bundle's description grid payload (its arrays are read-only views of `blob`);
    ValueError for anything inconsistent."""
    problem = grid_spec_problem(spec)
    if problem is not None:
        raise ValueError(problem)
    if len(blob) != _grid_bytes(spec):
        raise ValueError(f"description grid: {len(blob)} bytes, manifest says {_grid_bytes(spec)}")
    views, at = [], 0
    for dtype, count in _part_sizes(spec):
        views.append(np.frombuffer(blob, dtype=dtype, count=count, offset=at))
        at += _part_bytes(dtype, count)
    starts, cells, local, entry_starts, masks, codes = views
    n, entries, slots = spec["cells"], spec["entries"], spec["slots"]
    local = local.reshape(NUM_DIRECTIONS, spec["descriptions"])
    if starts[0] != 0 or starts[-1] != n or np.any(np.diff(starts) <= 0):
        raise ValueError("description grid: its cells do not start the manifest's number of descriptions")
    if cells.min() < 0 or cells.max() >= spec["rows"] * spec["cols"]:
        raise ValueError("description grid: a cell lies outside the grid")
    if any(int(local[k].max()) >= entries[k] for k in range(NUM_DIRECTIONS)):
        raise ValueError("description grid: a description names an entry outside its direction")
    lengths = np.diff(entry_starts)
    if entry_starts[0] != 0 or entry_starts[-1] != len(codes) or lengths.min() < 0 or lengths.max() > slots:
        raise ValueError("description grid: entry sizes do not add up to the manifest's codes")
    if len(codes) and not (int(codes.min()) >= 1 and int(codes.max()) <= MAX_CLASSES):
        raise ValueError(f"description grid: a class code outside 1..{MAX_CLASSES}")
    sizes = np.bitwise_count(masks)
    if np.any(sizes > lengths):
        raise ValueError("description grid: an entry's class mask names more classes than it lists")
    table = ListTable(codes, entry_starts, slots, masks, sizes, np.repeat(np.arange(NUM_DIRECTIONS), entries))
    grid = GridGeometry(spec["rows"], spec["cols"], float(spec["x_min_m"]), float(spec["y_max_m"]), spec["grid_m"])
    return DescriptionIndex(table, local, starts, cells, grid)
