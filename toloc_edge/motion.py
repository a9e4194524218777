"""The motion model of a walk: where the walker may be after reporting a move, as a kernel over grid offsets.

Odometry or pacing says "I moved d metres on heading h"; the truth differs by a share of the distance along the
way, by a heading error across it, and by a few metres whatever the distance (a pace miscounted, where on a 2 m
cell one stands). The model is a Gaussian around the reported move with those two spreads, its axes along and
across the move, sampled at the centres of a grid's cell offsets. It knows nothing of beliefs, maps or texts:
the filter (toloc_edge.walk) shifts a belief by the kernel, the façade wires the two.

`parse_moved` reads a move said in words ("30 m east", "about 20 metres north-west and 5 m north").
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

# a reported move longer than this in one step is refused: no pacing or odometry step is a kilometre
MAX_MOVE_M = 1000.0
# the kernel keeps offsets within this many standard deviations (Mahalanobis) of the reported move
KERNEL_SIGMAS = 3.0

_COMPASS = {
    "north": (0.0, 1.0),
    "south": (0.0, -1.0),
    "east": (1.0, 0.0),
    "west": (-1.0, 0.0),
}
_MOVE = re.compile(
    r"(?:about |around |roughly |some |approximately )?(\d+(?:\.\d+)?)\s*(?:m|metres?|meters?)\s+"
    r"(?:to the |towards? (?:the )?)?((?:north|south)(?:[- ]?(?:east|west))?|east|west)\b"
)
_JOINERS = re.compile(r"^(?:\s|,|and|then|i|walked|moved|went|about|;)*$")


@dataclass(frozen=True)
class MotionNoise:
    """Standard deviations of the truth around a reported move: `distance_share` of the distance along it,
    `heading_deg` of heading error (across it), plus `base_m` in every direction."""

    distance_share: float = 0.05
    heading_deg: float = 5.0
    base_m: float = 2.0

    def __post_init__(self) -> None:
        if not (self.distance_share >= 0 and self.heading_deg >= 0 and self.base_m > 0):
            raise ValueError("motion noise needs distance_share >= 0, heading_deg >= 0 and base_m > 0")


@dataclass(frozen=True, eq=False)
class Kernel:
    """Where a cell's belief goes: grid offsets [K, 2] int64 (rows south, columns east) and their log
    probabilities [K] float64 (logsumexp 0)."""

    offsets: np.ndarray
    log_p: np.ndarray


class MotionModel:
    """The Gaussian motion model with its noise (MotionNoise's defaults: odometry or careful pacing)."""

    def __init__(self, noise: MotionNoise | None = None) -> None:
        self.noise = noise or MotionNoise()

    def covariance(self, moved_m: tuple[float, float]) -> np.ndarray:
        """[2, 2] covariance (m^2, east/north) of the true move around the reported one."""
        east, north = moved_m
        distance = math.hypot(east, north)
        along = self.noise.distance_share * distance
        across = distance * math.sin(math.radians(self.noise.heading_deg))
        base2 = self.noise.base_m**2
        if distance == 0.0:
            return np.eye(2) * base2
        u = np.array([east, north]) / distance
        v = np.array([-u[1], u[0]])
        return along**2 * np.outer(u, u) + across**2 * np.outer(v, v) + base2 * np.eye(2)

    def kernel(self, moved_m: tuple[float, float], grid_m: float) -> Kernel:
        """The move as offsets of `grid_m` cells with their probabilities (a Gaussian sampled at offset centres,
        cut at KERNEL_SIGMAS, normalised); ValueError for a move that is not finite or over MAX_MOVE_M."""
        check_move(moved_m)
        cov = self.covariance(moved_m)
        reach = KERNEL_SIGMAS * math.sqrt(float(np.linalg.eigvalsh(cov).max()))
        east, north = moved_m
        cols = np.arange(math.floor((east - reach) / grid_m), math.ceil((east + reach) / grid_m) + 1)
        rows = np.arange(math.floor((-north - reach) / grid_m), math.ceil((-north + reach) / grid_m) + 1)
        dr, dc = np.meshgrid(rows, cols, indexing="ij")
        delta = np.stack([dc.ravel() * grid_m - east, -dr.ravel() * grid_m - north], axis=1)
        maha = np.einsum("ki,ij,kj->k", delta, np.linalg.inv(cov), delta)
        keep = maha <= KERNEL_SIGMAS**2
        if not keep.any():  # a kernel narrower than a cell: the nearest offset takes it all
            keep = maha == maha.min()
        log_p = -0.5 * maha[keep]
        log_p -= log_p.max() + np.log(np.exp(log_p - log_p.max()).sum())
        offsets = np.stack([dr.ravel()[keep], dc.ravel()[keep]], axis=1).astype(np.int64)
        return Kernel(offsets, log_p)


def check_move(moved_m: tuple[float, float]) -> None:
    """ValueError unless the move is two finite numbers no longer than MAX_MOVE_M."""
    if len(moved_m) != 2 or not all(isinstance(v, int | float) and math.isfinite(v) for v in moved_m):
        raise ValueError(f"a move is two finite numbers [east, north] in metres, not {list(moved_m)!r}")
    distance = math.hypot(*moved_m)
    if distance > MAX_MOVE_M:
        raise ValueError(f"a move of {distance:.0f} m in one step is over the {MAX_MOVE_M:.0f} m limit")


def parse_moved(text: str) -> tuple[float, float]:
    """(east, north) metres of a move said in words: one or more "<number> m <compass direction>" parts
    ("30 m east", "about 20 metres north-west and 5 m north"); ValueError naming the text otherwise."""
    said = text.strip().lower()
    east = north = 0.0
    last = 0
    found = False
    for m in _MOVE.finditer(said):
        if not _JOINERS.match(said[last : m.start()]):
            break
        distance, heading = float(m.group(1)), m.group(2).replace(" ", "-")
        parts = [p for p in re.split(r"-", heading) if p] if "-" in heading else _split_compound(heading)
        vx = sum(_COMPASS[p][0] for p in parts)
        vy = sum(_COMPASS[p][1] for p in parts)
        norm = math.hypot(vx, vy)
        east += distance * vx / norm
        north += distance * vy / norm
        last, found = m.end(), True
    if not found or not _JOINERS.match(said[last:]):
        raise ValueError(f"cannot read the move {text!r} (say e.g. '30 m east' or '20 m north-west')")
    return east, north


def _split_compound(heading: str) -> list[str]:
    """'northeast' -> ['north', 'east']; a plain direction -> itself."""
    for first in ("north", "south"):
        if heading.startswith(first) and heading != first:
            return [first, heading[len(first) :]]
    return [heading]
