"""Finding the places whose description agrees best with a query: one search for the oracle and the runtime.

Candidates (grid cells) are grouped by their description, so a query scores each distinct description once
(toloc_edge.hint_match) and only the best ones are expanded to cells. The cells tied at the best score are
clustered into places (cells closer than CLUSTER_LINK_M belong to one place). The tie rule, in one home: each
place's probability is proportional to its size times exp(prior / T) (the prior: the learned
similarity of the place's nearest tile; without one, size alone); the most probable place wins (ties: the
first), and the answer is its centroid.
"""

from __future__ import annotations

import zlib
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from toloc_edge.bundle.schema import DESCRIPTION_GRID
from toloc_edge.hint_match import EXACT_BONUS, TIE_TOLERANCE, ListTable, distinct_lists, list_keys, score

CLUSTER_LINK_M = 6.0
MAX_PLACE_BUCKETS = 4096
PRIOR_TEMPERATURE = 0.05
_HASH_PRIME = np.uint64(0x9E3779B97F4A7C15)


@dataclass(frozen=True)
class Place:
    """A cluster of equally good cells: centroid (local metres), cell count, share of the probability."""

    x_m: float
    y_m: float
    cells: int
    share: float


@dataclass(frozen=True)
class SearchResult:
    """The answer of a search and how ambiguous the description is."""

    position_xy: tuple[float, float]
    score: float
    tied_cells: int
    places: tuple[Place, ...]  # best first; the answer is places[0]
    place_count: int
    spread_m: float  # diagonal of the box holding every tied cell


@dataclass(frozen=True)
class DescriptionIndex:
    """Candidate cells grouped by description: description k owns cell_xy[starts[k]:starts[k + 1]]."""

    table: ListTable  # the lists of each direction; table.ids [D, 5] are the descriptions
    cell_xy: np.ndarray  # [n, 2] float64, grouped by description
    starts: np.ndarray  # [D + 1] int64
    entry_hashes: np.ndarray  # [E] sorted hashes of (order key, direction) of the table's entries
    entry_of_hash: np.ndarray  # [E] entry index of each sorted hash
    desc_hashes: np.ndarray  # [D] sorted hashes of the descriptions' entry ids
    desc_of_hash: np.ndarray  # [D] description index of each sorted hash

    @classmethod
    def build(
        cls, lists: np.ndarray, descriptions: np.ndarray, cell_desc: np.ndarray, cell_xy: np.ndarray
    ) -> DescriptionIndex:
        """From distinct lists [V, S], descriptions as list indices [D, 5], each cell's description [n] (< 0:
        not a candidate) and the cells' positions [n, 2]."""
        keep = cell_desc >= 0
        desc, xy = cell_desc[keep], cell_xy[keep]
        order = np.argsort(desc, kind="stable")
        counts = np.bincount(desc, minlength=len(descriptions))
        starts = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        table = ListTable.from_lists(lists, descriptions)
        e_hash = _entry_hash(table.keys, table.entry_direction)
        e_order = np.argsort(e_hash, kind="stable")
        d_hash = _row_hash(table.ids.astype(np.int64))
        d_order = np.argsort(d_hash, kind="stable")
        return cls(table, xy[order].astype(np.float64), starts, e_hash[e_order], e_order, d_hash[d_order], d_order)

    @classmethod
    def of_codes(cls, codes: np.ndarray, cell_xy: np.ndarray) -> DescriptionIndex:
        """From per-cell codes [n, 5, S] (the oracle's candidates)."""
        lists, list_ids = distinct_lists(codes)
        descriptions, cell_desc = distinct_descriptions(list_ids)
        return cls.build(lists, descriptions, cell_desc, cell_xy)

    @property
    def descriptions(self) -> int:
        return len(self.starts) - 1

    def exact(self, query_codes: np.ndarray) -> int | None:
        """The description identical to the query's, by hash lookups (no scoring), or None."""
        hashes = _entry_hash(list_keys(query_codes), np.arange(len(query_codes)))
        at = np.minimum(np.searchsorted(self.entry_hashes, hashes), len(self.entry_hashes) - 1)
        if len(self.entry_hashes) == 0 or not (self.entry_hashes[at] == hashes).all():
            return None
        entries = self.entry_of_hash[at]
        if not (self.table.keys[entries] == list_keys(query_codes)).all():
            return None
        h = _row_hash(entries[None, :].astype(np.int64))[0]
        k = int(np.searchsorted(self.desc_hashes, h))
        if k >= len(self.desc_hashes) or self.desc_hashes[k] != h:
            return None
        desc = int(self.desc_of_hash[k])
        return desc if (self.table.ids[desc].astype(np.int64) == entries).all() else None

    def scores(self, query_codes: np.ndarray) -> np.ndarray:
        """[D] float32 agreement of every distinct description with the query."""
        values = self.table.direction_table(query_codes)
        return np.take(values, self.table.ids.T).sum(axis=0, dtype=np.float32)

    def best(self, query_codes: np.ndarray) -> tuple[float, np.ndarray]:
        """(best score, the descriptions within TIE_TOLERANCE of it), exactly, gathering as little as it can.

        Every direction's list values are computed (a few thousand lists each); the two directions with the
        most lists are then gathered for every description, the rest only for the descriptions that can still
        reach the best: a description's partial sum plus the most the directions not yet added can give
        (1/5 + EXACT_BONUS each) must reach a lower bound, the full score of the partial leader. The
        survivors' scores are summed in direction order, as scores() sums them.
        """
        table = self.table
        directions = table.ids.shape[1]
        values = [table.one_direction_table(query_codes, d) for d in range(directions)]
        local = self.local_ids
        order = self.gather_order
        part = values[order[0]][local[order[0]]] + values[order[1]][local[order[1]]]
        leader = int(np.argmax(part))
        lower = float(sum(values[d][local[d][leader]] for d in range(directions)))
        most = 1.0 / directions + EXACT_BONUS
        cand = np.flatnonzero(part >= np.float32(lower - (directions - 2) * most - 2 * TIE_TOLERANCE))
        part = part[cand]
        for step, d in enumerate(order[2:], start=3):
            part = part + values[d][local[d][cand]]
            keep = part >= np.float32(lower - (directions - step) * most - 2 * TIE_TOLERANCE)
            cand, part = cand[keep], part[keep]
        s = np.zeros(len(cand), dtype=np.float32)
        for d in range(directions):
            s += values[d][local[d][cand]]
        best = float(s.max())
        return best, cand[s >= best - TIE_TOLERANCE]

    @cached_property
    def local_ids(self) -> list[np.ndarray]:
        """Per direction, each description's entry index local to that direction (int32)."""
        table = self.table
        return [
            (table.ids[:, d].astype(np.int64) - table.direction_entries(d).start).astype(np.int32)
            for d in range(table.ids.shape[1])
        ]

    @cached_property
    def gather_order(self) -> list[int]:
        """Directions by how many distinct lists they hold, most first: the most selective are gathered first."""
        counts = np.bincount(self.table.entry_direction, minlength=self.table.ids.shape[1])
        return [int(d) for d in np.argsort(-counts, kind="stable")]

    def scores_of(self, query_codes: np.ndarray, desc: np.ndarray) -> np.ndarray:
        """Agreement of some descriptions with the query, scored directly (as scores() would give them)."""
        codes = self.table.lists[self.table.ids[desc].astype(np.int64)]
        return score(query_codes, codes)

    def cells_of(self, desc: np.ndarray) -> np.ndarray:
        """[m, 2] positions of the cells of the given descriptions."""
        lo, hi = self.starts[desc], self.starts[desc + 1]
        lengths = hi - lo
        if lengths.sum() == 0:
            return np.zeros((0, 2))
        idx = np.repeat(lo - np.concatenate([[0], np.cumsum(lengths)[:-1]]), lengths) + np.arange(lengths.sum())
        return self.cell_xy[idx]


def _row_hash(rows: np.ndarray) -> np.ndarray:
    """[n] uint64 hash of integer rows [n, k]."""
    with np.errstate(over="ignore"):
        keys = np.zeros(len(rows), dtype=np.uint64)
        for d in range(rows.shape[-1]):
            keys = keys * _HASH_PRIME + rows[:, d].astype(np.uint64) + np.uint64(1)
    return keys


def _entry_hash(order_keys: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """[E] uint64 hash of (list order key, direction)."""
    with np.errstate(over="ignore"):
        return order_keys.astype(np.uint64) * _HASH_PRIME + directions.astype(np.uint64) + np.uint64(1)


def distinct_descriptions(list_ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(distinct rows [D, 5] of per-cell list indices [n, 5], each cell's row index [n])."""
    if len(list_ids) == 0:
        return np.zeros((0, list_ids.shape[-1]), dtype=np.int64), np.zeros(0, dtype=np.int64)
    keys = _row_hash(list_ids)
    _, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
    return list_ids[first], inverse.ravel()


def _bucket_labels(xy: np.ndarray, link_m: float) -> np.ndarray:
    """Place label of each cell: cells in 8-neighbouring buckets of side link_m are joined (union-find)."""
    while True:
        buckets = np.floor(xy / link_m).astype(np.int64)
        keys = buckets[:, 0] * (1 << 32) + buckets[:, 1]  # one integer per bucket: a 1-D unique, not a row sort
        _, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
        unique = buckets[first]
        if len(unique) <= MAX_PLACE_BUCKETS:
            break
        link_m *= 2.0
    index = {(int(bx), int(by)): i for i, (bx, by) in enumerate(unique)}
    parent = list(range(len(unique)))

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for i, (bx, by) in enumerate(unique.tolist()):
        for dx, dy in ((1, 0), (0, 1), (1, 1), (1, -1)):
            j = index.get((bx + dx, by + dy))
            if j is not None:
                a, b = find(i), find(j)
                if a != b:
                    parent[max(a, b)] = min(a, b)
    roots = np.array([find(i) for i in range(len(unique))])
    return roots[inverse.ravel()]


def search(
    index: DescriptionIndex,
    query_codes: np.ndarray,
    prior: Callable[[np.ndarray], np.ndarray] | None = None,
    max_places: int = 5,
    temperature: float = PRIOR_TEMPERATURE,
) -> SearchResult | None:
    """The best-agreeing place for a query, or None when the index holds no cell.

    `prior(centroids [P, 2]) -> [P]` scores places (higher is better); it decides between tied places and gives
    their probability shares (softmax at `temperature`, weighted by size); without it shares follow size.
    """
    if index.descriptions == 0:
        return None
    exact = index.exact(query_codes)
    if exact is not None:  # the identical description is the unique best: nothing needs scoring
        best = float(index.scores_of(query_codes, np.array([exact]))[0])
        xy = index.cells_of(np.array([exact]))
    else:
        best, tied = index.best(query_codes)
        xy = index.cells_of(tied)
    labels = _bucket_labels(xy, CLUSTER_LINK_M)
    roots, label_of = np.unique(labels, return_inverse=True)
    sizes = np.bincount(label_of).astype(np.float64)
    centroids = np.stack([np.bincount(label_of, weights=xy[:, k]) for k in range(2)], axis=1) / sizes[:, None]
    if prior is not None and len(roots) > 1:
        p = np.asarray(prior(centroids), dtype=np.float64)
        logits = np.log(sizes) + (p - p.max()) / temperature
    else:
        logits = np.log(sizes)
    order = np.argsort(-logits, kind="stable")
    shares = np.exp(logits - logits.max())
    shares /= shares.sum()
    places = tuple(
        Place(float(centroids[i, 0]), float(centroids[i, 1]), int(sizes[i]), float(shares[i]))
        for i in order[:max_places]
    )
    span = xy.max(axis=0) - xy.min(axis=0)
    return SearchResult(
        (places[0].x_m, places[0].y_m), best, len(xy), places, len(roots), float(np.hypot(span[0], span[1]))
    )


GRID_FORMAT = 2
GRID_BLOB = DESCRIPTION_GRID  # the payload name lives in the bundle schema's registry
MAX_GRID_BYTES = 512 * 1024 * 1024
GRID_M_RANGE = (0.01, 1000.0)
MAX_GRID_CORNER_M = 1e6  # 1000 km: a town's grid lies far inside; beyond, cell arithmetic loses its metres
_GRID_KEYS = ("format", "rows", "cols", "lists", "slots", "descriptions", "directions", "grid_m", "x_min_m", "y_max_m")


def pack_grid(
    lists: np.ndarray, descriptions: np.ndarray, cells: np.ndarray, x_min_m: float, y_max_m: float, grid_m: float
) -> tuple[bytes, dict[str, Any]]:
    """The bundle payload of a description grid (zlib of lists uint8 [V, S], descriptions uint32 [D, 5] and
    cells int32 [rows, cols], little-endian) and its manifest entry."""
    rows, cols = cells.shape
    spec = {
        "format": GRID_FORMAT,
        "rows": int(rows),
        "cols": int(cols),
        "lists": int(lists.shape[0]),
        "slots": int(lists.shape[1]),
        "descriptions": int(descriptions.shape[0]),
        "directions": int(descriptions.shape[1]),
        "grid_m": float(grid_m),
        "x_min_m": float(x_min_m),
        "y_max_m": float(y_max_m),
    }
    raw = b"".join(
        np.ascontiguousarray(a).tobytes()
        for a in (lists.astype(np.uint8), descriptions.astype("<u4"), cells.astype("<i4"))
    )
    return zlib.compress(raw, 9), spec


def grid_spec_problem(spec: Any) -> str | None:
    """Why a description grid manifest entry cannot be used, or None: the one check of its keys and ranges."""
    if not isinstance(spec, dict) or any(k not in spec for k in _GRID_KEYS):
        return f"description grid entry needs keys {', '.join(_GRID_KEYS)}"
    ints = [spec[k] for k in _GRID_KEYS if k not in ("grid_m", "x_min_m", "y_max_m")]
    floats = [spec[k] for k in ("grid_m", "x_min_m", "y_max_m")]
    if not all(isinstance(v, int) and not isinstance(v, bool) for v in ints):
        return "description grid sizes must be integers"
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) for v in floats):
        return "description grid geometry must be finite numbers"
    if spec["format"] != GRID_FORMAT:
        return f"description grid format {spec['format']} (this runtime reads {GRID_FORMAT})"
    if spec["directions"] != 5 or not 1 <= spec["slots"] <= 64 or spec["lists"] < 1 or spec["descriptions"] < 1:
        return "description grid: implausible lists, slots, descriptions or directions"
    if spec["rows"] < 1 or spec["cols"] < 1 or not GRID_M_RANGE[0] <= spec["grid_m"] <= GRID_M_RANGE[1]:
        return "description grid: implausible shape or spacing"
    if max(abs(spec["x_min_m"]), abs(spec["y_max_m"])) > MAX_GRID_CORNER_M:
        return f"description grid corner more than {MAX_GRID_CORNER_M / 1000:.0f} km from the origin"
    if _grid_bytes(spec) > MAX_GRID_BYTES:
        return f"description grid over {MAX_GRID_BYTES >> 20} MiB inflated"
    return None


def _grid_bytes(spec: dict[str, Any]) -> int:
    return (
        spec["lists"] * spec["slots"] + spec["descriptions"] * spec["directions"] * 4 + spec["rows"] * spec["cols"] * 4
    )


def unpack_grid(blob: bytes, spec: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(lists, descriptions, cells) of a description grid payload; ValueError for anything inconsistent."""
    problem = grid_spec_problem(spec)
    if problem is not None:
        raise ValueError(problem)
    expected = _grid_bytes(spec)
    inflater = zlib.decompressobj()
    try:
        raw = inflater.decompress(blob, expected + 1)
    except zlib.error as exc:
        raise ValueError(f"description grid: corrupt zlib stream ({exc})") from exc
    if len(raw) != expected or inflater.unconsumed_tail or not inflater.eof:
        raise ValueError(f"description grid: {len(raw)} bytes inflated, manifest says {expected}")
    v, s, d, k = spec["lists"], spec["slots"], spec["descriptions"], spec["directions"]
    lists = np.frombuffer(raw, dtype=np.uint8, count=v * s).reshape(v, s)
    descriptions = np.frombuffer(raw, dtype="<u4", count=d * k, offset=v * s).reshape(d, k).astype(np.int64)
    cells = np.frombuffer(raw, dtype="<i4", offset=v * s + d * k * 4).reshape(spec["rows"], spec["cols"])
    if descriptions.max(initial=0) >= v or cells.max(initial=-1) >= d or cells.min(initial=-1) < -1:
        raise ValueError("description grid: an index points outside its table")
    return lists, descriptions, cells


def index_of_grid(blob: bytes, spec: Any) -> DescriptionIndex:
    """The search index of a bundle's description grid payload (cells of index -1 are not candidates)."""
    lists, descriptions, cells = unpack_grid(blob, spec)
    rows, cols = cells.shape
    xy = grid_cell_centres_xy(rows, cols, spec["x_min_m"], spec["y_max_m"], float(spec["grid_m"]))
    return DescriptionIndex.build(lists, descriptions, cells.ravel().astype(np.int64), xy)


def grid_cell_centres_xy(rows: int, cols: int, x_min_m: float, y_max_m: float, grid_m: float) -> np.ndarray:
    """[rows * cols, 2] local metres of the cell centres of a north-up grid, row-major (rows grow south):
    cell (i, j) at x = x_min_m + (j + 0.5) grid_m, y = y_max_m - (i + 0.5) grid_m."""
    ii, jj = np.divmod(np.arange(rows * cols), cols)
    return np.stack([x_min_m + (jj + 0.5) * grid_m, y_max_m - (ii + 0.5) * grid_m], axis=1)


class NearestTile:
    """Nearest tile centre of many points, through square buckets of the tiles' spacing (no O(points x tiles))."""

    def __init__(self, centres_xy: np.ndarray, bucket_m: float = 25.0) -> None:
        self.centres = np.asarray(centres_xy, dtype=np.float64).reshape(-1, 2)
        self.bucket_m = bucket_m
        self.origin = self.centres.min(axis=0) if len(self.centres) else np.zeros(2)
        keys = np.floor((self.centres - self.origin) / bucket_m).astype(np.int64)
        self.shape = keys.max(axis=0) + 1 if len(keys) else np.ones(2, dtype=np.int64)
        flat = keys[:, 1] * self.shape[0] + keys[:, 0]
        counts = np.bincount(flat, minlength=int(self.shape[0] * self.shape[1]))
        # members[b] lists bucket b's tiles, padded with -1
        self.members = np.full((len(counts), max(int(counts.max(initial=0)), 1)), -1, dtype=np.int64)
        order = np.argsort(flat, kind="stable")
        rank = np.arange(len(flat)) - np.concatenate([[0], np.cumsum(counts)])[flat[order]]
        self.members[flat[order], rank] = order

    def __call__(self, points_xy: np.ndarray) -> np.ndarray:
        """[n] indices of the nearest tile centre to each of points_xy [n, 2] (exact)."""
        points = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
        key = np.floor((points - self.origin) / self.bucket_m).astype(np.int64)
        near = np.stack(
            [key + np.array([dx, dy]) for dx in (-1, 0, 1) for dy in (-1, 0, 1)], axis=1
        )  # [n, 9, 2] neighbouring buckets
        inside = np.all((near >= 0) & (near < self.shape), axis=-1)
        bucket = np.where(inside, near[..., 1] * self.shape[0] + near[..., 0], 0)
        cand = np.where(inside[..., None], self.members[bucket], -1).reshape(len(points), -1)
        d2 = np.where(cand >= 0, ((self.centres[cand] - points[:, None, :]) ** 2).sum(axis=-1), np.inf)
        best = np.argmin(d2, axis=1)
        out = cand[np.arange(len(points)), best]
        # a centre outside the 3 x 3 buckets lies farther than bucket_m: the local best is exact within it
        unsure = ~(np.sqrt(d2[np.arange(len(points)), best]) <= self.bucket_m)
        for i in np.flatnonzero(unsure):
            out[i] = int(np.argmin(((self.centres - points[i]) ** 2).sum(axis=1)))
        return out
