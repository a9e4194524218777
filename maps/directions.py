"""The direction rule of the paper's Eq. (direction): `top` within sigma, else four 90-degree sectors.

phi is measured counter-clockwise from east, in degrees: east [315, 360) and [0, 45), north [45, 135),
west [135, 225), south [225, 315). One rule for the text generator and the model's region masks.
"""

from __future__ import annotations

import numpy as np

DIRECTIONS = ("top", "north", "south", "west", "east")
TOP, NORTH, SOUTH, WEST, EAST = range(5)
SIGMA_M = 3.0


def direction_index(r_m: np.ndarray, phi_deg: np.ndarray, sigma_m: float = SIGMA_M) -> np.ndarray:
    """Index into DIRECTIONS of polar offsets (r metres, phi degrees counter-clockwise from east)."""
    r = np.asarray(r_m, dtype=np.float64)
    phi = np.mod(np.asarray(phi_deg, dtype=np.float64), 360.0)
    sector = np.select(
        [(phi >= 45.0) & (phi < 135.0), (phi >= 135.0) & (phi < 225.0), (phi >= 225.0) & (phi < 315.0)],
        [NORTH, WEST, SOUTH],
        default=EAST,
    )
    return np.where(r <= sigma_m, TOP, sector).astype(np.int64)


def direction_of_offset(dx_m: np.ndarray, dy_m: np.ndarray, sigma_m: float = SIGMA_M) -> np.ndarray:
    """Index into DIRECTIONS of Cartesian offsets (dx east, dy north, metres) from the query position."""
    dx = np.asarray(dx_m, dtype=np.float64)
    dy = np.asarray(dy_m, dtype=np.float64)
    return direction_index(np.hypot(dx, dy), np.degrees(np.arctan2(dy, dx)), sigma_m)
