"""The histogram (grid) filter of a walk: a sparse belief over the description grid's standable cells, moved by a
motion kernel and weighed by per-cell likelihoods, with a test for a text that fits nowhere near it.

The belief holds only cells with non-negligible mass, so memory and time follow the places still in play, not the
map's area. The filter knows the grid and which cells are standable (those that carry a description); it knows
nothing of texts or of the observer model (it is handed log-likelihoods) nor of odometry (it is handed a kernel,
toloc_edge.motion). The façade wires them (toloc_edge.walk_path).

Lost: with a small prior probability `kidnap_prior` that the walker is anywhere on the map rather than where the
belief says, a step is lost when the map explains the text better than the belief does:
    log(1 - kidnap_prior) + log P(text | belief)  <  log kidnap_prior + log P(text | anywhere),
P(text | anywhere) the text's mean likelihood over every standable cell. The walk then starts again from that
description alone, and says so.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from toloc_edge.likelihood_search import CONFIDENCE_RADIUS_M
from toloc_edge.motion import Kernel
from toloc_edge.place_search import CLUSTER_LINK_M, DescriptionIndex, GridGeometry, Place, place_labels
from toloc_edge.posterior import posterior_modes

# a cell whose share of the belief falls below this is dropped (at most cells x this of the mass is lost)
MIN_CELL_MASS = 1e-7
# P(the walker is not where the belief says, but anywhere) before a step's text is read
KIDNAP_PRIOR = 1e-3
# a place (cells linked within CLUSTER_LINK_M) holding at least this share of the belief is one that still fits
PLACE_MIN_SHARE = 0.01
# moves (belief cells x kernel offsets) made at once by predict
_PREDICT_MOVES = 1 << 14
# predict takes the belief's cells in bands of this many grid rows (64 m at 2 m)
_BAND_ROWS = 32


@dataclass(frozen=True, eq=False, repr=False)
class Belief:
    """A sparse belief: grid cell numbers [n] int64, ascending, and their log masses [n] float64 (logsumexp 0)."""

    cells: np.ndarray
    log_mass: np.ndarray

    @property
    def mass(self) -> np.ndarray:
        """[n] the cells' probabilities."""
        return np.exp(self.log_mass)


@dataclass(frozen=True)
class BeliefSummary:
    """What a belief says: the answer (local metres), the mass within CONFIDENCE_RADIUS_M of it, the places that
    still fit (heaviest first, shares of the belief), how many there are and their spread (box diagonal, m)."""

    position_xy: tuple[float, float]
    mass_near: float
    places: tuple[Place, ...]
    place_count: int
    spread_m: float
    cells: int


def logsumexp(values: np.ndarray) -> float:
    """log(sum(exp(values))), -inf for no values."""
    if len(values) == 0:
        return -math.inf
    top = float(values.max())
    return top + math.log(float(np.exp(values - top).sum()))


class GridFilter:
    """The filter over one description index's grid (cells numbered as GridGeometry numbers them)."""

    def __init__(self, index: DescriptionIndex, kidnap_prior: float = KIDNAP_PRIOR) -> None:
        if index.grid is None:
            raise ValueError("a walk needs a description index on a grid")
        if not 0.0 < kidnap_prior < 1.0:
            raise ValueError("kidnap_prior must lie strictly between 0 and 1")
        self.index = index
        self.grid: GridGeometry = index.grid
        self.kidnap_prior = kidnap_prior

    @cached_property
    def cell_description(self) -> np.ndarray:
        """[rows * cols] int32: each cell's description, -1 where the cell is not standable (built once)."""
        out = np.full(self.grid.rows * self.grid.cols, -1, dtype=np.int32)
        out[self.index.cells] = np.repeat(np.arange(self.index.descriptions, dtype=np.int32), self.index.cell_counts)
        return out

    @cached_property
    def standable(self) -> np.ndarray:
        """[rows * cols] bool: the cells that carry a description (built once)."""
        return self.cell_description >= 0

    def descriptions_of(self, cells: np.ndarray) -> np.ndarray:
        """[n] the description of each (standable) cell."""
        return self.cell_description[cells].astype(np.int64)

    def start(self, desc: np.ndarray, loglik: np.ndarray) -> Belief:
        """The belief from one description alone: uniform prior over standable cells, the descriptions `desc` with
        their log-likelihoods `loglik` (those within the search's cutoff: the rest are negligible)."""
        sizes = self.index.cell_counts[desc]
        lo = self.index.starts[desc]
        cells = self.index.cells[np.repeat(lo - np.cumsum(sizes) + sizes, sizes) + np.arange(int(sizes.sum()))]
        return self._normalised(cells.astype(np.int64), np.repeat(loglik, sizes))

    def predict(self, belief: Belief, kernel: Kernel) -> Belief:
        """The belief after a move: each cell's mass spread over the kernel's offsets, kept on standable cells of
        the grid (the walker stands somewhere), renormalised. A move that leaves no standable cell keeps the
        belief where it was.

        The cells go through in bands of _BAND_ROWS grid rows (ascending cells: each band a slice), each band's
        mass added into a dense window of the grid rows its moves reach; a row no later band can reach is read
        out, its standable cells that receive at least MIN_CELL_MASS of the belief kept, and dropped from the
        window. Memory stays near the window (some 40 rows of the grid) plus the moved belief, whatever the
        belief's spread: a belief over much of the map received each target from many chunks of cells, and held
        them all at once, negligible ones too."""
        cols = self.grid.cols
        rows = belief.cells // cols
        reach = (int(kernel.offsets[:, 0].min()), int(kernel.offsets[:, 0].max()))
        mass = np.exp(belief.log_mass - float(belief.log_mass.max()))
        window = _RowWindow(self.grid.rows, cols, self.standable, MIN_CELL_MASS * float(mass.sum()))
        chunk = max(1, _PREDICT_MOVES // len(kernel.log_p))
        bands = np.flatnonzero(np.diff(rows // _BAND_ROWS)) + 1
        for lo, hi in zip(np.concatenate([[0], bands]), np.concatenate([bands, [len(rows)]]), strict=True):
            window.settle_below(int(rows[lo]) + reach[0])
            window.reach(int(rows[lo]) + reach[0], int(rows[hi - 1]) + reach[1] + 1)
            for at in range(lo, hi, chunk):
                part = slice(at, min(at + chunk, hi))
                window.add(*self._spread(belief.cells[part], mass[part], kernel))
        window.settle_below(self.grid.rows)
        cells, summed = window.settled()
        if len(cells) == 0:
            return belief
        return self._normalised(cells, np.log(summed))

    def _spread(self, cells: np.ndarray, mass: np.ndarray, kernel: Kernel) -> tuple[np.ndarray, np.ndarray]:
        """(target cells, the mass each move brings there) of some cells, their masses `mass`, moved by the
        kernel: the moves that stay on the grid (a target may repeat)."""
        rows, cols = np.divmod(cells, self.grid.cols)
        r = rows[:, None] + kernel.offsets[None, :, 0]
        c = cols[:, None] + kernel.offsets[None, :, 1]
        inside = (r >= 0) & (r < self.grid.rows) & (c >= 0) & (c < self.grid.cols)
        return (r * self.grid.cols + c)[inside], (mass[:, None] * np.exp(kernel.log_p)[None, :])[inside]

    def update(self, belief: Belief, cell_loglik: np.ndarray) -> tuple[Belief, float]:
        """(the belief weighed by the cells' log-likelihoods [n] of a text, log P(text | belief))."""
        joint = belief.log_mass + cell_loglik
        return self._normalised(belief.cells, joint), logsumexp(joint)

    def map_evidence(self, desc: np.ndarray, loglik: np.ndarray) -> float:
        """log P(text | anywhere): the mean likelihood over every standable cell, from the descriptions within the
        search's cutoff (the others add under e^-cutoff of it)."""
        sizes = self.index.cell_counts[desc].astype(np.float64)
        return logsumexp(loglik + np.log(sizes)) - math.log(len(self.index.cells))

    def lost(self, evidence: float, map_evidence: float) -> bool:
        """Whether the map explains a text better than the belief (module docstring)."""
        return math.log1p(-self.kidnap_prior) + evidence < math.log(self.kidnap_prior) + map_evidence

    def summary(
        self, belief: Belief, answer_xy: tuple[float, float] | None = None, max_places: int = 5
    ) -> BeliefSummary:
        """The answer (given, or the belief's point with the most mass within CONFIDENCE_RADIUS_M), the mass near
        it, and the places that hold at least PLACE_MIN_SHARE of the belief."""
        xy = self.grid.centres_xy(belief.cells)
        mass = belief.mass
        if answer_xy is None:
            answer = posterior_modes(xy, mass, CONFIDENCE_RADIUS_M, 1, self.grid.grid_m).xy[0]
        else:
            answer = np.asarray(answer_xy, dtype=np.float64)
        mass_near = float(mass[np.hypot(*(xy - answer).T) <= CONFIDENCE_RADIUS_M].sum())
        labels = place_labels(xy, CLUSTER_LINK_M)
        shares = np.bincount(labels, weights=mass)
        fitting = np.flatnonzero(shares >= PLACE_MIN_SHARE)
        if len(fitting) == 0:
            fitting = np.array([int(np.argmax(shares))])
        fitting = fitting[np.argsort(-shares[fitting], kind="stable")]
        places = []
        for label in fitting[:max_places]:
            at = labels == label
            centre = (mass[at] @ np.compress(at, xy, axis=0)) / mass[at].sum()
            places.append(Place(float(centre[0]), float(centre[1]), int(at.sum()), float(shares[label])))
        in_play = np.compress(np.isin(labels, fitting), xy, axis=0)
        span = in_play.max(axis=0) - in_play.min(axis=0)
        return BeliefSummary(
            (float(answer[0]), float(answer[1])),
            mass_near,
            tuple(places),
            len(fitting),
            float(np.hypot(span[0], span[1])),
            len(belief.cells),
        )

    def _normalised(self, cells: np.ndarray, log_mass: np.ndarray) -> Belief:
        """Cells ascending with their log masses normalised, those under MIN_CELL_MASS dropped."""
        order = np.argsort(cells, kind="stable")
        cells, log_mass = cells[order], log_mass[order]
        log_mass = log_mass - logsumexp(log_mass)
        keep = log_mass >= math.log(MIN_CELL_MASS)
        cells, log_mass = cells[keep], log_mass[keep]
        return Belief(cells, log_mass - logsumexp(log_mass))


class _RowWindow:
    """The moved mass of a predict on the grid rows still open (a dense [rows, cols] window), and the standable
    cells of the rows already read out that received at least `least_mass` (ascending)."""

    def __init__(self, grid_rows: int, cols: int, standable: np.ndarray, least_mass: float) -> None:
        self.grid_rows, self.cols, self.standable, self.least_mass = grid_rows, cols, standable, least_mass
        self.row0 = 0
        self.mass = np.zeros((0, cols))
        self._cells: list[np.ndarray] = []
        self._mass: list[np.ndarray] = []

    def settle_below(self, row: int) -> None:
        """Read out the open rows above `row` (no later move reaches them)."""
        row = min(max(row, self.row0), self.row0 + len(self.mass))
        done = self.mass[: row - self.row0].ravel()
        at = np.flatnonzero(done >= self.least_mass)
        cells = self.row0 * self.cols + at
        keep = self.standable[cells]
        self._cells.append(cells[keep])
        self._mass.append(done[at[keep]])
        self.mass = self.mass[row - self.row0 :]
        self.row0 = row

    def reach(self, first: int, stop: int) -> None:
        """Open rows up to `stop` (clipped to the grid), from `first` where no row is open."""
        first, stop = max(first, 0), min(stop, self.grid_rows)
        if len(self.mass) == 0:
            self.row0 = max(first, self.row0)
        grow = stop - self.row0 - len(self.mass)
        if grow > 0:
            self.mass = np.concatenate([self.mass, np.zeros((grow, self.cols))])

    def add(self, targets: np.ndarray, mass: np.ndarray) -> None:
        """Add moves (target cells, mass) that land on open rows."""
        added = np.bincount(targets - self.row0 * self.cols, weights=mass, minlength=self.mass.size)
        self.mass += added.reshape(self.mass.shape)

    def settled(self) -> tuple[np.ndarray, np.ndarray]:
        """(cells, mass) read out so far, ascending."""
        return np.concatenate(self._cells), np.concatenate(self._mass)
