"""The eight symmetries of the square (4 rotations x east-west mirror), applied to map and text together.

A symmetry first mirrors east-west (when `mirror`), then turns the map `quarter_turns` times by 90 degrees
counter-clockwise (east goes to north). What lay in direction d of a position lies in direction T(d) of the
transformed position, so the hint of T(d) becomes the old hint of d with its direction word replaced; `top` is
unchanged. The generator's sector rule is exact under all eight: sector centres sit at half-degree angles, so no
sample ray lies on a sector boundary or an axis, and each one maps onto another ray of the grid.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from maps.directions import DIRECTIONS
from maps.templates import DIRECTION_TEMPLATE

_UNIT_XY = {"north": (0, 1), "south": (0, -1), "west": (-1, 0), "east": (1, 0)}
_DIRECTION_OF_XY = {xy: name for name, xy in _UNIT_XY.items()}


def _prefix(direction: str) -> str:
    return DIRECTION_TEMPLATE.split("{semantic}")[0].format(direction=direction)


@dataclass(frozen=True)
class Symmetry:
    """One element of the square's symmetry group, acting on raster windows, metre offsets and hints."""

    quarter_turns: int  # counter-clockwise turns by 90 degrees, 0..3, applied after the mirror
    mirror: bool  # east-west mirror (x -> -x)

    @property
    def index(self) -> int:
        """Position in SYMMETRIES."""
        return self.quarter_turns + 4 * int(self.mirror)

    def raster(self, window: np.ndarray) -> np.ndarray:
        """[..., rows, cols] window (row 0 north, col 0 west) -> the transformed window, about its centre."""
        out = window[..., :, ::-1] if self.mirror else window
        return np.ascontiguousarray(np.rot90(out, self.quarter_turns, axes=(-2, -1)))

    def offsets(self, xy_m: np.ndarray) -> np.ndarray:
        """[..., 2] (x east, y north) metres about the window centre -> the transformed offsets."""
        x, y = xy_m[..., 0], xy_m[..., 1]
        if self.mirror:
            x = -x
        for _ in range(self.quarter_turns):
            x, y = -y, x
        return np.stack([x, y], axis=-1)

    def direction(self, name: str) -> str:
        """Where a direction of DIRECTIONS goes: north -> west for one counter-clockwise turn; top stays."""
        if name == "top":
            return name
        moved = self.offsets(np.array(_UNIT_XY[name], dtype=np.float64))
        return _DIRECTION_OF_XY[(int(moved[0]), int(moved[1]))]

    def hints(self, five: Sequence[str]) -> list[str]:
        """Hints in DIRECTIONS order -> the hints of the transformed map, in DIRECTIONS order."""
        out = list(five)
        for d, text in enumerate(five):
            name = DIRECTIONS[d]
            if name == "top":
                continue
            target = self.direction(name)
            old, new = _prefix(name), _prefix(target)
            if not text.startswith(old):
                raise ValueError(f"hint {text!r} does not start with {old!r}")
            out[DIRECTIONS.index(target)] = new + text[len(old) :]
        return out


SYMMETRIES = tuple(Symmetry(k, m) for m in (False, True) for k in range(4))
IDENTITY = SYMMETRIES[0]
