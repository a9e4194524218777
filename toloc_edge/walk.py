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
# belief cells moved at once by predict
_PREDICT_CHUNK = 1024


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
        belief where it was. Cells go through in chunks, so memory stays near a chunk times the kernel."""
        top = float(belief.log_mass.max())
        parts = [
            self._spread(
                belief.cells[lo : lo + _PREDICT_CHUNK], belief.log_mass[lo : lo + _PREDICT_CHUNK] - top, kernel
            )
            for lo in range(0, len(belief.cells), _PREDICT_CHUNK)
        ]
        target = np.concatenate([p[0] for p in parts])
        if len(target) == 0:
            return belief
        cells, inverse = np.unique(target, return_inverse=True)
        summed = np.bincount(inverse, weights=np.concatenate([p[1] for p in parts]), minlength=len(cells))
        return self._normalised(cells, np.log(summed))

    def _spread(self, cells: np.ndarray, log_mass: np.ndarray, kernel: Kernel) -> tuple[np.ndarray, np.ndarray]:
        """(distinct standable target cells, the mass each receives) of some cells moved by the kernel."""
        rows, cols = np.divmod(cells, self.grid.cols)
        r = rows[:, None] + kernel.offsets[None, :, 0]
        c = cols[:, None] + kernel.offsets[None, :, 1]
        inside = (r >= 0) & (r < self.grid.rows) & (c >= 0) & (c < self.grid.cols)
        target = (r * self.grid.cols + c)[inside]
        mass = np.exp(log_mass[:, None] + kernel.log_p[None, :])[inside]
        keep = self.cell_description[target] >= 0
        target, inverse = np.unique(target[keep], return_inverse=True)
        return target, np.bincount(inverse, weights=mass[keep], minlength=len(target))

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
