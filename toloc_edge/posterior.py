"""The points of a posterior over cells that hold the most mass within a radius: the answer that maximises
P(within radius of the truth), which is what SR@radius and the stated confidence are about, rather than the
single most likely cell (a lone exact match beside a wide region of nearly as likely cells loses to the region).

One home for the single search (toloc_edge.likelihood_search) and the walk's belief (toloc_edge.walk).
Cells are put in square buckets of side radius / 2; a bucket's mass within the radius is approximated by the
buckets whose centres lie within it (the disc stencil), the heaviest buckets at least 1.5 radii apart are the
modes, and each mode is refined to the cell of its 3 x 3 buckets with the most exact mass within the radius (within
2 %: of those, the one with the most mass within half the radius, so that a flat top answers at its sharpest
point, not anywhere 10 m from the truth); a refined mode within 1.5 radii of a heavier one is dropped.
Known limit: a chosen bucket sets aside every bucket within a radius but refines among its 3 x 3 only, so a
heavier cell two buckets away can be missed (one in 985 Helsinki val full-listing posteriors, two in 910 under
`mix`: tools/posterior_mode_check.py; docs/RUNTIME.md has the fixes tried).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

# buckets per radius: side radius / 2
_BUCKETS_PER_RADIUS = 2
# modes lie at least this many radii apart (their discs overlap by at most half a radius)
_SEPARATION_RADII = 1.5
# points holding within this share of the most mass within the radius count as equally good; the sharpest wins
_FLAT_TOP = 0.02
# masses within this relative margin are the same (sums of the same cells, in another order)
_SAME_MASS = 1e-9
# buckets looked at when picking modes (the heaviest by their stencil sums)
_MODE_POOL = 4096
# at most this many buckets refined in one round per mode still wanted (a loose text's refined points often fall
# within the separation of a heavier one: 12 buckets refined in 4.4 rounds for 5 modes on average under `mix`)
_BATCH_PER_MODE = 4
# ... and this many in the first round: refining a bucket in a batch costs far less than another round, and a
# bucket refined but not needed is never settled (the same modes; posterior 0.88x on `mix`, 0.92x on full listings)
_FIRST_BATCH_PER_MODE = 3
# a skipped refinement's point is surely within the separation: rounding of a centroid stays far below this
_SURELY_M = 1e-6
# squared distances within this relative margin of the radius' square are settled by hypot
_UNSURE = 1e-9
# the stencil sums go through a dense array of every bucket in the box while it holds at most this many per bucket
# with mass, plus this many (a city's box at radius / 2: some 10^5 buckets), else by binary search
_DENSE_BUCKETS_PER_BUCKET = 16
_DENSE_BUCKETS_ANYWAY = 1 << 20


@dataclass(frozen=True, eq=False, repr=False)
class Modes:
    """Points [M, 2] (local metres), the mass within the radius of each [M] (unnormalised,
    heaviest first) and how many cells lie within it [M]; no two closer than 1.5 radii."""

    xy: np.ndarray
    mass: np.ndarray
    cells: np.ndarray


def posterior_modes(
    xy: np.ndarray, weight: np.ndarray, radius_m: float, max_modes: int, lattice_m: float | None = None
) -> Modes:
    """Up to `max_modes` points among the cells `xy` [n, 2] that hold the most of `weight` [n] within `radius_m`,
    heaviest first, each at least 1.5 radius_m from a heavier one. `lattice_m`: the cells are the centres of a
    square grid of that spacing (a description grid's), so a candidate's disc is a fixed set of grid offsets."""
    bucket_m = radius_m / _BUCKETS_PER_RADIUS
    low = np.array([xy[:, 0].min(), xy[:, 1].min()])  # per column: numpy's axis-0 reduction of [n, 2] is 20x slower
    keys = np.floor((xy - low) / bucket_m).astype(np.int64)
    reach = 2 * _BUCKETS_PER_RADIUS + 1  # buckets a refined candidate's disc can touch, each way
    width = int(keys[:, 1].max()) + 2 * reach + 1
    rows = int(keys[:, 0].max()) + 2 * reach + 1
    flat = (keys[:, 0] + reach) * width + keys[:, 1] + reach
    order = _stable_order(flat, rows * width)
    # np.take / np.compress along axis 0: numpy's fancy and boolean indexing of [n, 2] rows is some 10x slower
    flat, xy, weight = flat[order], np.take(xy, order, axis=0), weight[order]
    run_starts = np.flatnonzero(np.concatenate([[True], flat[1:] != flat[:-1]]))
    buckets = flat[run_starts]
    bucket_mass = np.add.reduceat(weight, run_starts)
    near_mass = _near_mass(buckets, bucket_mass, width, rows * width)
    pool = _heaviest_first(near_mass, _MODE_POOL)
    spread = _spread(buckets[pool].tolist(), width)
    pending = next(spread, None)
    points: list[np.ndarray] = []
    masses, counts = [], []
    separation_m = _SEPARATION_RADII * radius_m
    per_mode = float(_FIRST_BATCH_PER_MODE)
    while len(points) < max_modes and pending is not None:
        # the next buckets in turn, _FIRST_BATCH_PER_MODE per mode still wanted, and after a round where some refined
        # points fell within the separation of a heavier one (they often do again), as many per mode as that round
        # needed per mode found (at most _BATCH_PER_MODE): which buckets come next does not depend on what their
        # refinement gives, so they are refined together; each is settled only when its turn comes, and none once
        # enough modes are found (the same modes as one bucket at a time)
        chosen: list[int] = []
        wanted = math.ceil(per_mode * (max_modes - len(points)))
        while len(chosen) < wanted and pending is not None:
            chosen.append(pending)
            pending = next(spread, None)
        refined: Iterator[Refinement]
        if lattice_m is None:
            refined = (_refine(flat, xy, weight, bucket, width, radius_m) for bucket in chosen)
        else:
            refined = _refine_on_lattice(flat, xy, weight, np.array(chosen), width, radius_m, lattice_m)
        found = len(points)
        for refinement in refined:
            # the settled point lies within half a radius of the best candidate (the centroid of cells within half a
            # radius of it, or that candidate): one that near a heavier mode falls within its separation anyway
            if points and _nearest(points, refinement.best_xy) <= separation_m - radius_m / 2 - _SURELY_M:
                continue
            point, mass, count = refinement.settle()
            if points and _nearest(points, point) <= separation_m:
                continue
            points.append(point)
            masses.append(mass)
            counts.append(count)
            if len(points) == max_modes:
                break
        per_mode = min(float(_BATCH_PER_MODE), len(chosen) / max(len(points) - found, 1))
    by_mass = np.argsort(-np.array(masses), kind="stable")
    return Modes(np.array(points)[by_mass], np.array(masses)[by_mass], np.array(counts, dtype=np.int64)[by_mass])


def _spread(buckets: list[int], width: int) -> Iterator[int]:
    """The buckets (flat keys in rows of `width`, heaviest first) in turn, each skipped that lies within a radius
    of one given before (the same mode): the keys of a given bucket's stencil are taken (whole bucket numbers, and
    the keys' margin keeps a stencil from wrapping across rows)."""
    offsets = _stencil_keys(width)
    taken: set[int] = set()
    for bucket in buckets:
        if bucket not in taken:
            taken.update([bucket + offset for offset in offsets])
            yield bucket


def _heaviest_first(values: np.ndarray, count: int) -> np.ndarray:
    """np.argsort(-values, kind="stable")[:count]: the values at least as large as the count-th largest, found by
    a partition, then only those sorted (ties stay in index order, as in the stable sort)."""
    if len(values) <= count:
        return np.argsort(-values, kind="stable")
    threshold = np.partition(values, len(values) - count)[len(values) - count]
    top = np.flatnonzero(values >= threshold)
    return top[np.argsort(-values[top], kind="stable")][:count]


def _stable_order(keys: np.ndarray, size: int) -> np.ndarray:
    """np.argsort(keys, kind="stable") of non-negative keys below `size`: by two stable radix passes over 16-bit
    halves where they fit in 32 bits (numpy sorts 16-bit keys by radix, wider ones by timsort: 3-4x slower)."""
    if size > 1 << 32:
        return np.argsort(keys, kind="stable")
    if size <= 1 << 16:
        return np.argsort(keys.astype(np.uint16), kind="stable")
    order = np.argsort((keys & 0xFFFF).astype(np.uint16), kind="stable")
    return order[np.argsort((keys[order] >> 16).astype(np.uint16), kind="stable")]


def _near_mass(buckets: np.ndarray, bucket_mass: np.ndarray, width: int, size: int) -> np.ndarray:
    """[B] each bucket's stencil sum: the mass of the buckets whose centres lie within the radius of its centre,
    added in stencil order (`buckets` sorted flat keys below `size`, rows of `width`). Through a dense array of
    every bucket where that stays small (an absent bucket adds an exact 0), else by binary search."""
    offsets = _stencil_keys(width)
    near_mass = np.zeros(len(buckets))
    if size <= _DENSE_BUCKETS_PER_BUCKET * len(buckets) + _DENSE_BUCKETS_ANYWAY:
        dense = np.zeros(size)
        dense[buckets] = bucket_mass
        for offset in offsets:
            near_mass += dense[buckets + offset]
        return near_mass
    for offset in offsets:
        at = np.searchsorted(buckets, buckets + offset)
        hit = at < len(buckets)
        hit[hit] = buckets[at[hit]] == buckets[hit] + offset
        near_mass[hit] += bucket_mass[at[hit]]
    return near_mass


@lru_cache(maxsize=64)
def _stencil_keys(width: int) -> list[int]:
    """The flat-key offsets (rows of `width`) of the buckets whose centres lie within the radius of a bucket's
    centre, in stencil order: the stencil sums and the buckets a chosen one sets aside share them."""
    r = _BUCKETS_PER_RADIUS
    return [dx * width + dy for dx in range(-r, r + 1) for dy in range(-r, r + 1) if dx * dx + dy * dy <= r * r]


def _rows_around(flat: np.ndarray, buckets: np.ndarray, width: int, reach: int) -> tuple[np.ndarray, np.ndarray]:
    """(indices [L] of the (sorted) cells in the buckets within `reach` buckets of each of `buckets` each way,
    ascending per bucket, bucket after bucket; where each bucket's run of them starts [B + 1]): one run of `flat`
    per row of buckets, found by one binary search of all their bounds."""
    firsts = (np.asarray(buckets)[:, None] + np.arange(-reach, reach + 1)[None, :] * width - reach).ravel()
    lo, hi = np.searchsorted(flat, np.stack([firsts, firsts + 2 * reach + 1]))
    lengths = hi - lo
    shift = np.repeat(lo - np.concatenate([[0], np.cumsum(lengths)[:-1]]), lengths)
    per_bucket = lengths.reshape(len(buckets), 2 * reach + 1).sum(axis=1)
    return shift + np.arange(int(lengths.sum())), np.concatenate([[0], np.cumsum(per_bucket)])


def _neighbourhood(
    flat: np.ndarray, buckets: np.ndarray, width: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The cells a refinement of each bucket reads: (their indices [L], where each bucket's start [B + 1],
    whether each is a candidate (in the bucket's 3 x 3 neighbourhood), whether it may lie in a candidate's disc
    (within 1 + _BUCKETS_PER_RADIUS buckets of it))."""
    reach = 1 + _BUCKETS_PER_RADIUS + 1  # a centroid's disc: within half a radius of a candidate, plus a radius
    local, starts = _rows_around(flat, buckets, width, reach)
    owner = np.repeat(np.asarray(buckets), np.diff(starts))
    # each local cell's bucket row and column from its bucket's (both ascending: the subsets keep their order)
    row, col = np.divmod(flat[local] - owner + reach * width + reach, width)
    row, col = np.abs(row - reach), np.abs(col - reach)
    return local, starts, (row <= 1) & (col <= 1), (row <= 1 + _BUCKETS_PER_RADIUS) & (col <= 1 + _BUCKETS_PER_RADIUS)


def _refine(
    flat: np.ndarray, xy: np.ndarray, weight: np.ndarray, bucket: int, width: int, radius_m: float
) -> Refinement:
    """The refinement of a bucket (the point near it with, within _FLAT_TOP, the most exact mass within the
    radius: Refinement.settle), for cells anywhere: each candidate's discs by the distance of every pair."""
    local, _, is_candidate, in_disc = _neighbourhood(flat, np.array([bucket]), width)
    local_xy, local_weight = np.take(xy, local, axis=0), weight[local]
    candidates = np.compress(is_candidate, local_xy, axis=0)
    disc_xy, disc_weight = np.compress(in_disc, local_xy, axis=0), local_weight[in_disc]
    mass, inner = _disc_masses(candidates, disc_xy, disc_weight, radius_m)
    enough = (1.0 - _FLAT_TOP) * float(mass.max())
    best = int(np.argmax(np.where(mass >= enough, inner, -np.inf)))
    best_masses = (enough, float(mass[best]), float(inner[best]))
    return Refinement(local_xy, local_weight, disc_xy, disc_weight, candidates[best], best_masses, radius_m)


def _refine_on_lattice(
    flat: np.ndarray,
    xy: np.ndarray,
    weight: np.ndarray,
    buckets: np.ndarray,
    width: int,
    radius_m: float,
    lattice_m: float,
) -> Iterator[Refinement]:
    """_refine of several buckets at once, for cells on a square grid of spacing `lattice_m`: each bucket's disc
    cells laid on its own small dense patch (one array for all), each candidate's discs gathered at the grid
    offsets that lie within them (some 80 and 20 at 2 m), the best candidate per bucket found by segment
    reductions; the same sums, in the same order, as one bucket at a time. The buckets' refinements in order,
    each settled only if asked (Refinement.settle)."""
    local, starts, is_candidate, in_disc = _neighbourhood(flat, buckets, width)
    local_xy, local_weight = np.take(xy, local, axis=0), weight[local]
    owner = np.repeat(np.arange(len(buckets)), np.diff(starts))
    reach = int(radius_m // lattice_m) + 1
    # grid steps from the lowest cell read: whole numbers, whatever the origin (cells lie on the grid)
    low = np.array([local_xy[:, 0].min(), local_xy[:, 1].min()])  # per column: axis 0 of [n, 2] is slow
    steps = np.rint((local_xy - low) / lattice_m).astype(np.int64)
    cand_at = np.flatnonzero(is_candidate)
    cand_owner = owner[cand_at]
    cand_starts = np.searchsorted(cand_owner, np.arange(len(buckets)))
    origin = np.stack(
        [np.minimum.reduceat(steps[cand_at, 0], cand_starts), np.minimum.reduceat(steps[cand_at, 1], cand_starts)],
        axis=1,
    )
    spots = steps[cand_at] - origin[cand_owner] + reach
    side = int(spots.max()) + reach + 1
    disc_at = np.flatnonzero(in_disc)
    at = steps[disc_at] - origin[owner[disc_at]] + reach
    inside = (at[:, 0] >= 0) & (at[:, 0] < side) & (at[:, 1] >= 0) & (at[:, 1] < side)
    patch = np.zeros(len(buckets) * side * side)
    base = owner[disc_at] * side * side
    patch[(base + at[:, 0] * side + at[:, 1])[inside]] = local_weight[disc_at][inside]
    spot = cand_owner * side * side + spots[:, 0] * side + spots[:, 1]
    disc, half = _lattice_offsets(radius_m, lattice_m, reach)
    mass = np.take(patch, spot[:, None] + (disc[:, 0] * side + disc[:, 1])[None, :]).sum(axis=1)
    inner = np.take(patch, spot[:, None] + (half[:, 0] * side + half[:, 1])[None, :]).sum(axis=1)
    enough = (1.0 - _FLAT_TOP) * np.maximum.reduceat(mass, cand_starts)
    score = np.where(mass >= enough[cand_owner], inner, -np.inf)
    top = np.flatnonzero(score == np.maximum.reduceat(score, cand_starts)[cand_owner])
    best = top[np.searchsorted(cand_owner[top], np.arange(len(buckets)))]  # the first of each bucket's best
    disc_starts = np.searchsorted(owner[disc_at], np.arange(len(buckets) + 1))
    for b in range(len(buckets)):
        cells = slice(int(starts[b]), int(starts[b + 1]))
        discs = disc_at[disc_starts[b] : disc_starts[b + 1]]
        yield Refinement(
            local_xy[cells],
            local_weight[cells],
            np.take(local_xy, discs, axis=0),
            local_weight[discs],
            local_xy[cand_at[best[b]]],
            (float(enough[b]), float(mass[best[b]]), float(inner[best[b]])),
            radius_m,
        )


@dataclass(frozen=True, eq=False, repr=False)
class Refinement:
    """A bucket's best candidate `best_xy` (of those that hold within _FLAT_TOP of the most mass within the radius,
    the one with the most within half the radius: the sharpest point of a flat top, an exact match rather than a
    point 8 m beside it; `best_masses`: that share of the most, its mass within the radius and its mass within
    half of it), with the cells around it (`local_*`) and those that may lie in its discs (`disc_*`)."""

    local_xy: np.ndarray
    local_weight: np.ndarray
    disc_xy: np.ndarray
    disc_weight: np.ndarray
    best_xy: np.ndarray
    best_masses: tuple[float, float, float]
    radius_m: float

    def settle(self) -> tuple[np.ndarray, float, int]:
        """The refined point: the best candidate moved to the centroid of its inner mass where the centroid holds
        as much of both (a block of equally likely cells answers at its centre), so always within half a radius
        of it. (The point, its mass within the radius, the cells within the radius.)"""
        enough, best_mass, best_inner = self.best_masses
        radius_m, disc_xy, disc_weight = self.radius_m, self.disc_xy, self.disc_weight
        (bx, by), best_sq = _offsets(disc_xy, self.best_xy)
        near = within_radius(bx, by, radius_m / 2, best_sq)
        centroid = disc_weight[near] @ np.compress(near, disc_xy, axis=0) / disc_weight[near].sum()
        (cx, cy), centroid_sq = _offsets(self.local_xy, centroid)
        at_centroid = within_radius(cx, cy, radius_m, centroid_sq)
        centroid_mass = float(self.local_weight[at_centroid].sum())
        centroid_inner = float(self.local_weight[within_radius(cx, cy, radius_m / 2, centroid_sq)].sum())
        # the centroid's discs often hold exactly the cells of the candidate's: a tie, however the sums round
        if centroid_mass >= enough and centroid_inner >= (1.0 - _SAME_MASS) * best_inner:
            return centroid, centroid_mass, int(at_centroid.sum())
        return self.best_xy.copy(), best_mass, int(within_radius(bx, by, radius_m, best_sq).sum())


def _offsets(xy: np.ndarray, point: np.ndarray) -> tuple[tuple[np.ndarray, np.ndarray], np.ndarray]:
    """((dx, dy), dx * dx + dy * dy) of the points `xy` [n, 2] from `point`: the squares within_radius would make,
    made once for the radius and half of it."""
    offset = xy - point
    dx, dy = offset[:, 0], offset[:, 1]
    return (dx, dy), dx * dx + dy * dy


def _nearest(points: list[np.ndarray], xy: np.ndarray) -> float:
    """The distance from `xy` to the nearest of `points` (metres)."""
    return float(np.min(np.hypot(*(np.array(points) - xy).T)))


def _disc_masses(
    candidates: np.ndarray, xy: np.ndarray, weight: np.ndarray, radius_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """Each candidate's mass of `weight` within the radius and within half of it, by the distance of every pair."""
    dx = candidates[:, 0, None] - xy[None, :, 0]
    dy = candidates[:, 1, None] - xy[None, :, 1]
    squared = dx * dx + dy * dy
    mass = within_radius(dx, dy, radius_m, squared).astype(np.float64) @ weight
    inner = within_radius(dx, dy, radius_m / 2, squared).astype(np.float64) @ weight
    return mass, inner


@lru_cache(maxsize=16)
def _lattice_offsets(radius_m: float, lattice_m: float, reach: int) -> tuple[np.ndarray, np.ndarray]:
    """The grid offsets [k, 2] (x steps, y steps) within the radius and within half of it, as within_radius decides."""
    steps = np.arange(-reach, reach + 1)
    grid = np.stack(np.meshgrid(steps, steps, indexing="ij"), axis=-1).reshape(-1, 2)
    dx, dy = grid[:, 0] * lattice_m, grid[:, 1] * lattice_m
    return grid[within_radius(dx, dy, radius_m)], grid[within_radius(dx, dy, radius_m / 2)]


def within_radius(dx: np.ndarray, dy: np.ndarray, radius_m: float, squared: np.ndarray | None = None) -> np.ndarray:
    """np.hypot(dx, dy) <= radius_m, hypot evaluated only where the squared distance lies within a relative
    _UNSURE of the radius' square (elsewhere the squares decide the same: their rounding is far smaller), as a
    lattice's cells often lie exactly on the circle. `squared`: dx * dx + dy * dy, when made already."""
    if squared is None:
        squared = dx * dx + dy * dy
    radius_sq = radius_m * radius_m
    within = squared <= radius_sq
    unsure = np.flatnonzero(np.abs(squared - radius_sq) <= _UNSURE * radius_sq)  # positions: no mask passes
    if len(unsure):
        np.put(within, unsure, np.hypot(np.take(dx, unsure), np.take(dy, unsure)) <= radius_m)
    return within
