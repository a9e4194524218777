"""Grid layouts: every allowed stride nests the default 25 m layout, whose tiles the description grid covers."""

from __future__ import annotations

import numpy as np
import pytest

from maps.tiles import DEFAULT_GRID_STRIDE_M, grid_centres, on_default_grid
from toloc_edge.geo import RasterGrid

GRID = RasterGrid(x_min_m=-301.0, y_max_m=207.5, px_per_m=4.0, rows=1601, cols=2399)


def _keys(xy: np.ndarray) -> set[tuple[int, int]]:
    return {(round(x * 4), round(y * 4)) for x, y in xy}


@pytest.mark.parametrize("stride_m", [12.5, 6.25, 5.0])
def test_a_denser_grid_holds_every_default_centre(stride_m: float) -> None:
    default, dense = grid_centres(GRID, DEFAULT_GRID_STRIDE_M), grid_centres(GRID, stride_m)
    assert _keys(default) <= _keys(dense)
    assert _keys(dense[on_default_grid(GRID, dense)]) == _keys(default)
    assert np.allclose(np.diff(np.unique(dense[:, 0])), stride_m)


def test_the_default_grid_starts_half_a_stride_in_from_the_north_west_corner() -> None:
    centres = grid_centres(GRID, DEFAULT_GRID_STRIDE_M)
    assert centres[:, 0].min() == GRID.x_min_m + 12.5 and centres[:, 1].max() == GRID.y_max_m - 12.5
    assert on_default_grid(GRID, centres).all()
    assert not on_default_grid(GRID, centres + np.array([0.25, 0.0])).any()
