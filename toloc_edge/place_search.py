"""The search index over a map's description cells, the places that tied cells form, and nearest tiles.

Candidates (grid cells) are grouped by their description, so a query scores each distinct description once
(toloc_edge.likelihood_search, by the observer model of toloc_edge.likelihood) and only the best ones are expanded
to cells. Cells that tie are clustered into places (cells in 8-neighbouring buckets of CLUSTER_LINK_M belong to
one place): how many places fit a description equally. Which place answers is the likelihood search's rule
(toloc_edge.likelihood_search: the most posterior mass within 10 m, the learned prior between tied places).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from toloc_edge.hint_match import ListTable, distinct_lists

CLUSTER_LINK_M = 6.0
# place_labels numbers its buckets through a dense array of the box while that holds at most this many keys per
# cell, plus this many (a city at CLUSTER_LINK_M: some 10^5), else by sorting
_DENSE_KEYS_PER_KEY = 16
_DENSE_KEYS_ANYWAY = 1 << 20
PRIOR_TEMPERATURE = 0.05
# A fitted temperature this large switches the prior off: posterior mass alone decides between equally good places
# and the learned model is not consulted (bundle calibrate's sweep offers it beside the finite temperatures).
PRIOR_OFF_TEMPERATURE = 1e6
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
    picked_by: str = "only place"  # what chose places[0]: "only place", "learned prior" or "posterior mass"
    mass_near: float = 1.0  # posterior mass within 10 m of the answer (the likelihood search's; 1 for others)
    explains_all: bool = True  # the answer sees everything the text names where it names it, and nothing denied
    named_classes: int = 0  # distinct classes the text names, summed over its directions (the likelihood search's)


@dataclass(frozen=True)
class GridGeometry:
    """A north-up grid of square cells, numbered row-major from its north-west corner (rows grow south)."""

    rows: int
    cols: int
    x_min_m: float
    y_max_m: float
    grid_m: float

    def centres_xy(self, cells: np.ndarray) -> np.ndarray:
        """[n, 2] local metres of the centres of cells numbered `cells` [n]: cell (i, j) lies at
        x = x_min_m + (j + 0.5) grid_m, y = y_max_m - (i + 0.5) grid_m."""
        ii, jj = np.divmod(np.asarray(cells, dtype=np.int64), self.cols)
        return np.stack([self.x_min_m + (jj + 0.5) * self.grid_m, self.y_max_m - (ii + 0.5) * self.grid_m], axis=1)


@dataclass(frozen=True, eq=False, repr=False)  # holds arrays: == would be elementwise, repr megabytes
class DescriptionIndex:
    """Candidate cells grouped by description: description k owns cells[starts[k]:starts[k + 1]], and its list in
    direction d is entry local_ids[d, k] of that direction's part of the table."""

    table: ListTable  # the distinct lists of each direction, grouped by direction
    local_ids: np.ndarray  # [5, D] unsigned: each description's entry within each direction
    starts: np.ndarray  # [D + 1] int32 or int64
    cells: np.ndarray  # grouped by description: [n] cell numbers of `grid`, or [n, 2] metres when grid is None
    grid: GridGeometry | None = None

    @classmethod
    def build(
        cls,
        lists: np.ndarray,
        descriptions: np.ndarray,
        cell_desc: np.ndarray,
        cells: np.ndarray,
        grid: GridGeometry | None = None,
    ) -> DescriptionIndex:
        """From distinct lists [V, S], descriptions as list indices [D, 5], each cell's description [n] (< 0: not a
        candidate) and the cells ([n] numbers of `grid`, or [n, 2] metres).

        Descriptions are numbered by their first cell and each direction's entries by their first description,
        so cells near each other get near numbers: the grid payload (toloc_edge.grid_payload) compresses well.
        """
        keep = np.flatnonzero(cell_desc >= 0)
        used, first, inverse = np.unique(cell_desc[keep], return_index=True, return_inverse=True)
        by_first = np.argsort(first, kind="stable")
        rank = np.empty(len(used), dtype=np.int64)
        rank[by_first] = np.arange(len(used))
        desc = rank[inverse.ravel()]
        counts = np.bincount(desc, minlength=len(used))
        starts = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        local, entries = _first_use_ids(np.asarray(descriptions, dtype=np.int64)[used[by_first]])
        directions = np.repeat(np.arange(len(entries)), [len(e) for e in entries])
        table = ListTable.of_lists(lists[np.concatenate(entries)], directions)
        order = np.argsort(desc, kind="stable")
        return cls(table, local, starts, np.asarray(cells)[keep[order]], grid)

    @classmethod
    def of_codes(cls, codes: np.ndarray, cell_xy: np.ndarray) -> DescriptionIndex:
        """From per-cell codes [n, 5, S] (the oracle's candidates) and their positions [n, 2] in metres."""
        lists, list_ids = distinct_lists(codes)
        descriptions, cell_desc = distinct_descriptions(list_ids)
        return cls.build(lists, descriptions, cell_desc, cell_xy)

    @property
    def descriptions(self) -> int:
        return len(self.starts) - 1

    @cached_property
    def cell_counts(self) -> np.ndarray:
        """[D] how many cells each description holds (made once: every search weighs its candidates by them)."""
        counts = np.diff(self.starts)
        counts.flags.writeable = False
        return counts

    def exact(self, query_codes: np.ndarray) -> int | None:
        """The description identical to the query's, or None: the entry of the most selective direction that
        lists the query's classes in its order (lists are distinct within a direction), then, among the
        descriptions using it, the one whose other directions list the query's too (descriptions are distinct)."""
        first = self.gather_order[0]
        entry = self.table.entry_of(query_codes[first], first)
        if entry is None:
            return None
        order, bounds = self._by_first_entry
        local = entry - self.table.direction_entries(first).start
        rows = order[bounds[local] : bounds[local + 1]]
        for d in self.gather_order[1:]:
            entries = self.local_ids[d][rows].astype(np.int64) + self.table.direction_entries(d).start
            rows = rows[self.table.matching(query_codes[d], entries)]
            if len(rows) == 0:
                return None
        return int(rows[0])

    @cached_property
    def _by_first_entry(self) -> tuple[np.ndarray, np.ndarray]:
        """(descriptions sorted by their entry in the most selective direction, where each entry's run starts):
        the exact lookup reads one run instead of comparing every description."""
        first = self.gather_order[0]
        ids = self.local_ids[first]
        entries = self.table.direction_entries(first)
        counts = np.bincount(ids, minlength=entries.stop - entries.start)
        return np.argsort(ids, kind="stable"), np.concatenate([[0], np.cumsum(counts)])

    @cached_property
    def gather_order(self) -> list[int]:
        """Directions by how many distinct lists they hold, most first: the most selective are looked up first."""
        counts = np.bincount(self.table.entry_direction, minlength=self.local_ids.shape[0])
        return [int(d) for d in np.argsort(-counts, kind="stable")]

    def description_codes(self, desc: np.ndarray) -> np.ndarray:
        """[m, 5, S] codes of the given descriptions."""
        first = np.searchsorted(self.table.entry_direction, np.arange(self.local_ids.shape[0]))
        entries = self.local_ids[:, desc].astype(np.int64) + first[:, None]
        return self.table.padded(entries.T)

    def cells_of(self, desc: np.ndarray) -> np.ndarray:
        """[m, 2] positions (local metres) of the cells of the given descriptions."""
        lo, hi = self.starts[desc], self.starts[desc + 1]
        lengths = hi - lo
        if lengths.sum() == 0:
            return np.zeros((0, 2))
        idx = np.repeat(lo - np.concatenate([[0], np.cumsum(lengths)[:-1]]), lengths) + np.arange(lengths.sum())
        found = self.cells[idx]
        if self.grid is None:
            return found
        x_of_col, y_of_row = self._grid_axes
        rows, cols = np.divmod(found, self.grid.cols)
        return np.stack([x_of_col[cols], y_of_row[rows]], axis=1)

    @cached_property
    def _grid_axes(self) -> tuple[np.ndarray, np.ndarray]:
        """(x of each grid column, y of each grid row), local metres: cells_of reads a cell's centre from them
        (GridGeometry.centres_xy's arithmetic, done once per column and row instead of once per cell)."""
        assert self.grid is not None
        g = self.grid
        return g.centres_xy(np.arange(g.cols))[:, 0], g.centres_xy(np.arange(g.rows) * g.cols)[:, 1]


def entry_id_dtype(entries_per_direction: Sequence[int]) -> np.dtype:
    """The narrowest unsigned type of the local entry ids: uint16 while no direction has more than 65,536."""
    return np.dtype(np.uint16 if max(entries_per_direction, default=0) <= 1 << 16 else np.uint32)


def _first_use_ids(descriptions: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
    """(local ids [K, D], per direction the list indices of its entries): entries numbered by first use."""
    local, entries = [], []
    for column in descriptions.T:
        used, first, inverse = np.unique(column, return_index=True, return_inverse=True)
        by_first = np.argsort(first, kind="stable")
        rank = np.empty(len(used), dtype=np.int64)
        rank[by_first] = np.arange(len(used))
        local.append(rank[inverse.ravel()])
        entries.append(used[by_first])
    dtype = entry_id_dtype([len(e) for e in entries])
    width = descriptions.shape[0]
    return np.stack(local).astype(dtype) if local else np.zeros((0, width), dtype), entries


def _row_hash(rows: np.ndarray) -> np.ndarray:
    """[n] uint64 hash of integer rows [n, k]."""
    with np.errstate(over="ignore"):
        keys = np.zeros(len(rows), dtype=np.uint64)
        for d in range(rows.shape[-1]):
            keys = keys * _HASH_PRIME + rows[:, d].astype(np.uint64) + np.uint64(1)
    return keys


def distinct_descriptions(list_ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(distinct rows [D, 5] of per-cell list indices [n, 5], each cell's row index [n])."""
    if len(list_ids) == 0:
        return np.zeros((0, list_ids.shape[-1]), dtype=np.int64), np.zeros(0, dtype=np.int64)
    keys = _row_hash(list_ids)
    _, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
    return list_ids[first], inverse.ravel()


def place_labels(xy: np.ndarray, link_m: float) -> np.ndarray:
    """[n] place label (0..P-1, numbered by first cell) of each cell [n, 2]: cells in 8-neighbouring square buckets
    of side link_m belong to one place, however many buckets there are (connected components by vectorized
    hooking and pointer jumping: no Python loop over cells, no coarsening)."""
    if len(xy) == 0:
        return np.zeros(0, dtype=np.int64)
    parent, inverse = _bucket_roots(xy, link_m)
    roots = parent[inverse]
    first = np.full(len(parent), len(roots), dtype=np.int64)  # each root's first cell (len: no cell)
    first[roots[::-1]] = np.arange(len(roots) - 1, -1, -1)  # the last write, the lowest cell, wins
    used = np.flatnonzero(first < len(roots))
    rank = np.empty(len(parent), dtype=np.int64)
    rank[used[np.argsort(first[used], kind="stable")]] = np.arange(len(used))
    return rank[roots]


def place_count(xy: np.ndarray, link_m: float) -> int:
    """How many places the cells [n, 2] form (place_labels(xy, link_m).max() + 1), without labelling each cell."""
    if len(xy) == 0:
        return 0
    parent, _ = _bucket_roots(xy, link_m)
    return int(np.count_nonzero(parent == np.arange(len(parent))))


def _bucket_roots(xy: np.ndarray, link_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(each occupied bucket's root bucket [B], each cell's bucket [n]) of place_labels' components."""
    # per column: numpy's axis-0 reductions of [n, 2] arrays are some 20x slower
    if np.ptp(xy[:, 0]) < link_m and np.ptp(xy[:, 1]) < link_m:  # every bucket touches every other: one place
        return np.zeros(1, dtype=np.int64), np.zeros(len(xy), dtype=np.int64)
    buckets = np.floor(xy / link_m).astype(np.int64)
    buckets -= np.array([buckets[:, 0].min(), buckets[:, 1].min()])
    width = int(buckets[:, 1].max()) + 3  # a margin so that neighbours' keys never wrap a row
    keys = (buckets[:, 0] + 1) * width + buckets[:, 1] + 1
    unique, inverse, slots = _unique_keys(keys, (int(buckets[:, 0].max()) + 3) * width)
    parent = np.arange(len(unique))
    sources, targets = [], []
    for step in (width, 1, width + 1, width - 1):  # +x, +y, +x+y, +x-y: each neighbour pair once
        if slots is not None:
            at = slots[unique + step]
            found = at >= 0
        else:
            at = np.searchsorted(unique, unique + step)
            found = at < len(unique)
            found[found] = unique[at[found]] == unique[found] + step
        sources.append(np.flatnonzero(found))
        targets.append(at[found])
    a, b = np.concatenate(sources), np.concatenate(targets)
    while len(a):
        pa, pb = parent[a], parent[b]
        differ = pa != pb
        if not differ.any():
            break
        np.minimum.at(parent, np.maximum(pa, pb)[differ], np.minimum(pa, pb)[differ])
        while True:  # pointer jumping: every bucket points at its root
            grand = parent[parent]
            if np.array_equal(grand, parent):
                break
            parent = grand
    return parent, inverse


def _unique_keys(keys: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """np.unique(keys, return_inverse=True) of non-negative keys below `size`, and each key's number in `unique`
    ([size], -1 where absent) or None: by marking a dense array where that stays small (bucket keys of a city: no
    sort, and a neighbour's number is one lookup), else by np.unique."""
    if size > _DENSE_KEYS_PER_KEY * len(keys) + _DENSE_KEYS_ANYWAY:
        unique, inverse = np.unique(keys, return_inverse=True)
        return unique, inverse.ravel(), None
    seen = np.zeros(size, dtype=bool)
    seen[keys] = True
    unique = np.flatnonzero(seen)
    number = np.cumsum(seen) - 1
    slots = np.where(seen, number, -1)
    return unique, number[keys], slots


def grid_cell_centres_xy(rows: int, cols: int, x_min_m: float, y_max_m: float, grid_m: float) -> np.ndarray:
    """[rows * cols, 2] local metres of every cell centre of a north-up grid, row-major (GridGeometry.centres_xy)."""
    return GridGeometry(rows, cols, x_min_m, y_max_m, grid_m).centres_xy(np.arange(rows * cols))


class _Lattice:
    """Tile centres that all sit on one rectangular lattice (a bundle's tile grid): the nearest node of a point is
    its coordinates rounded, so where that node holds a tile, it is the nearest tile (two array lookups)."""

    def __init__(self, nodes: np.ndarray, origin: np.ndarray, step_m: np.ndarray) -> None:
        """From each tile's node [Z, 2] (column, row numbers), the lattice's first node and its steps (metres)."""
        self.origin, self.step_m = origin, step_m
        self.shape = nodes.max(axis=0) + 1
        self._origin, self._step, self._shape = origin.tolist(), step_m.tolist(), self.shape.tolist()
        self.tiles = np.full(int(self.shape[0] * self.shape[1]), -1, dtype=np.int64)
        flat = nodes[:, 1] * self.shape[0] + nodes[:, 0]
        self.tiles[flat[::-1]] = np.arange(len(nodes) - 1, -1, -1)  # a node's lowest tile index wins

    @classmethod
    def of(cls, centres: np.ndarray) -> _Lattice | None:
        """The lattice of the centres, or None when they do not sit on one (or it would be mostly empty)."""
        if len(centres) < 2:
            return None
        origin = centres.min(axis=0)
        steps = []
        for axis in range(2):  # a sort, not np.unique: its plain form imports numpy.ma (10 ms of a fresh process)
            gaps = np.diff(np.sort(centres[:, axis]))
            gaps = gaps[gaps > _LATTICE_TOLERANCE]
            steps.append(float(gaps.min()) if len(gaps) else 1.0)
        step_m = np.array(steps)
        scaled = (centres - origin) / step_m
        nodes = np.rint(scaled)
        if np.max(np.abs(scaled - nodes)) > _LATTICE_TOLERANCE:
            return None
        extent = nodes.max(axis=0) + 1
        if float(extent[0] * extent[1]) > _LATTICE_MAX_NODES_PER_TILE * len(centres):
            return None
        return cls(nodes.astype(np.int64), origin, step_m)

    def one(self, x_m: float, y_m: float) -> int:
        """__call__ for one point in Python floats: the same arithmetic, without array set-up (a query's few
        places)."""
        col, row = (x_m - self._origin[0]) / self._step[0], (y_m - self._origin[1]) / self._step[1]
        node_col, node_row = round(col), round(row)  # half to even, as np.rint
        if abs(abs(col - node_col) - 0.5) <= _LATTICE_TOLERANCE or abs(abs(row - node_row) - 0.5) <= _LATTICE_TOLERANCE:
            return -1
        if not (0 <= node_col < self._shape[0] and 0 <= node_row < self._shape[1]):
            return -1
        return int(self.tiles[node_row * self._shape[0] + node_col])

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """[n] the tile at each point's nearest node, -1 where that node holds none, lies outside, or where the
        point is (within rounding) as near to a second node."""
        scaled = (points - self.origin) / self.step_m
        nodes = np.rint(scaled)
        clear = np.all(np.abs(np.abs(scaled - nodes) - 0.5) > _LATTICE_TOLERANCE, axis=1)
        nodes = nodes.astype(np.int64)
        inside = clear & np.all((nodes >= 0) & (nodes < self.shape), axis=1)
        out = np.full(len(points), -1, dtype=np.int64)
        out[inside] = self.tiles[nodes[inside, 1] * self.shape[0] + nodes[inside, 0]]
        return out


# centres within this many lattice steps of a node are on it; a lattice with more nodes per tile is not used
_LATTICE_TOLERANCE = 1e-6
_LATTICE_MAX_NODES_PER_TILE = 16
# up to this many points (a query's places) are rounded one by one in Python: array set-up costs more
_FEW_POINTS = 8


class _Buckets:
    """Tile centres in square buckets of side bucket_m: a point's nearest centre is among its 3 x 3 buckets'."""

    def __init__(self, centres: np.ndarray, bucket_m: float) -> None:
        self.centres, self.bucket_m = centres, bucket_m
        self.origin = centres.min(axis=0) if len(centres) else np.zeros(2)
        keys = np.floor((centres - self.origin) / bucket_m).astype(np.int64)
        self.shape = keys.max(axis=0) + 1 if len(keys) else np.ones(2, dtype=np.int64)
        flat = keys[:, 1] * self.shape[0] + keys[:, 0]
        counts = np.bincount(flat, minlength=int(self.shape[0] * self.shape[1]))
        # members[b] lists bucket b's tiles, padded with -1
        self.members = np.full((len(counts), max(int(counts.max(initial=0)), 1)), -1, dtype=np.int64)
        order = np.argsort(flat, kind="stable")
        rank = np.arange(len(flat)) - np.concatenate([[0], np.cumsum(counts)])[flat[order]]
        self.members[flat[order], rank] = order
        self._neighbours = np.array([[dx, dy] for dx in (-1, 0, 1) for dy in (-1, 0, 1)], dtype=np.int64)

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """[n] nearest tile of each point [n, 2] (exact)."""
        key = np.floor((points - self.origin) / self.bucket_m).astype(np.int64)
        near = key[:, None, :] + self._neighbours  # [n, 9, 2] neighbouring buckets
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


class NearestTile:
    """Nearest tile centre of many points: by rounding where the tiles sit on a lattice (a bundle's tile grid),
    else through square buckets of the tiles' spacing (built on first need: no O(points x tiles))."""

    def __init__(self, centres_xy: np.ndarray, bucket_m: float = 25.0) -> None:
        self.centres = np.asarray(centres_xy, dtype=np.float64).reshape(-1, 2)
        self.bucket_m = bucket_m
        self._lattice = _Lattice.of(self.centres)

    @cached_property
    def _buckets(self) -> _Buckets:
        return _Buckets(self.centres, self.bucket_m)

    def __call__(self, points_xy: np.ndarray) -> np.ndarray:
        """[n] indices of the nearest tile centre to each of points_xy [n, 2] (exact)."""
        points = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
        if self._lattice is None:
            return self._buckets(points)
        if len(points) <= _FEW_POINTS:
            out = np.array([self._lattice.one(x, y) for x, y in points.tolist()], dtype=np.int64)
        else:
            out = self._lattice(points)
        missed = np.flatnonzero(out < 0)
        if len(missed):
            out[missed] = self._buckets(points[missed])
        return out
