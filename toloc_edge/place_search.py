"""Finding the places whose description agrees best with a query: one search for the oracle and the runtime.

Candidates (grid cells) are grouped by their description, so a query scores each distinct description once
(toloc_edge.hint_match) and only the best ones are expanded to cells. The cells tied at the best score are
clustered into places (cells closer than CLUSTER_LINK_M belong to one place). The tie rule, in one home: with a
prior (the learned similarity of the place's nearest tile) the place with the highest prior wins, else the
largest place (then the first); the answer is that place's centroid.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from toloc_edge.hint_match import TIE_TOLERANCE, ListTable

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

    table: ListTable  # distinct lists; table.ids [D, 5] are the descriptions
    cell_xy: np.ndarray  # [n, 2] float64, grouped by description
    starts: np.ndarray  # [D + 1] int64

    @classmethod
    def build(cls, lists: np.ndarray, descriptions: np.ndarray, cell_desc: np.ndarray, cell_xy: np.ndarray):
        """From distinct lists [V, S], descriptions as list indices [D, 5], each cell's description [n] (< 0:
        not a candidate) and the cells' positions [n, 2]."""
        keep = cell_desc >= 0
        desc, xy = cell_desc[keep], cell_xy[keep]
        order = np.argsort(desc, kind="stable")
        counts = np.bincount(desc, minlength=len(descriptions))
        starts = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        return cls(ListTable.from_lists(lists, descriptions), xy[order].astype(np.float64), starts)

    @classmethod
    def of_codes(cls, codes: np.ndarray, cell_xy: np.ndarray) -> DescriptionIndex:
        """From per-cell codes [n, 5, S] (the oracle's candidates)."""
        lists, list_ids = distinct_lists(codes)
        descriptions, cell_desc = distinct_descriptions(list_ids)
        return cls.build(lists, descriptions, cell_desc, cell_xy)

    @property
    def descriptions(self) -> int:
        return len(self.starts) - 1

    def scores(self, query_codes: np.ndarray) -> np.ndarray:
        """[D] float32 agreement of every distinct description with the query."""
        values = self.table.direction_table(query_codes)
        return np.take(values, self.table.ids.T).sum(axis=0, dtype=np.float32)

    def cells_of(self, desc: np.ndarray) -> np.ndarray:
        """[m, 2] positions of the cells of the given descriptions."""
        lo, hi = self.starts[desc], self.starts[desc + 1]
        lengths = hi - lo
        if lengths.sum() == 0:
            return np.zeros((0, 2))
        idx = np.repeat(lo - np.concatenate([[0], np.cumsum(lengths)[:-1]]), lengths) + np.arange(lengths.sum())
        return self.cell_xy[idx]


def distinct_lists(codes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(distinct ordered lists [V, S], each [..., 5] entry's index into them)."""
    table = ListTable.of(codes)
    per_direction = table.ids.astype(np.int64) - np.arange(codes.shape[-2], dtype=np.int64) * len(table.lists)
    return table.lists, per_direction


def distinct_descriptions(list_ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(distinct rows [D, 5] of per-cell list indices [n, 5], each cell's row index [n])."""
    if len(list_ids) == 0:
        return np.zeros((0, list_ids.shape[-1]), dtype=np.int64), np.zeros(0, dtype=np.int64)
    with np.errstate(over="ignore"):
        keys = np.zeros(len(list_ids), dtype=np.uint64)
        for d in range(list_ids.shape[-1]):
            keys = keys * _HASH_PRIME + list_ids[:, d].astype(np.uint64) + np.uint64(1)
    _, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
    return list_ids[first], inverse.ravel()


def _bucket_labels(xy: np.ndarray, link_m: float) -> np.ndarray:
    """Place label of each cell: cells in 8-neighbouring buckets of side link_m are joined (union-find)."""
    while True:
        buckets = np.floor(xy / link_m).astype(np.int64)
        unique, inverse = np.unique(buckets, axis=0, return_inverse=True)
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
) -> SearchResult | None:
    """The best-agreeing place for a query, or None when the index holds no cell.

    `prior(centroids [P, 2]) -> [P]` scores places (higher is better); it decides between tied places and gives
    their probability shares (softmax at PRIOR_TEMPERATURE, weighted by size); without it shares follow size.
    """
    if index.descriptions == 0:
        return None
    s = index.scores(query_codes)
    best = float(s.max())
    xy = index.cells_of(np.flatnonzero(s >= best - TIE_TOLERANCE))
    labels = _bucket_labels(xy, CLUSTER_LINK_M)
    roots, label_of = np.unique(labels, return_inverse=True)
    sizes = np.bincount(label_of).astype(np.float64)
    centroids = np.stack([np.bincount(label_of, weights=xy[:, k]) for k in range(2)], axis=1) / sizes[:, None]
    if prior is not None and len(roots) > 1:
        p = np.asarray(prior(centroids), dtype=np.float64)
        logits = np.log(sizes) + (p - p.max()) / PRIOR_TEMPERATURE
        order = np.lexsort((-sizes, -p))
    else:
        logits = np.log(sizes)
        order = np.argsort(-sizes, kind="stable")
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
