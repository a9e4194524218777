"""The posterior's modes: the answer is where the most mass lies within the radius, not the likeliest cell."""

from __future__ import annotations

import numpy as np
import pytest

from toloc_edge import posterior
from toloc_edge.posterior import posterior_modes


def _grid(x0: float, y0: float, side: int, step_m: float = 2.0) -> np.ndarray:
    xs, ys = np.meshgrid(np.arange(side) * step_m + x0, np.arange(side) * step_m + y0)
    return np.stack([xs.ravel(), ys.ravel()], axis=1)


def _mass_within(xy: np.ndarray, weight: np.ndarray, point: np.ndarray, radius_m: float) -> float:
    return float(weight[np.hypot(*(xy - point).T) <= radius_m].sum())


def test_a_wide_region_of_nearly_as_likely_cells_beats_a_lone_best_cell() -> None:
    region = _grid(500.0, 500.0, 6)
    xy = np.concatenate([[[0.0, 0.0]], region])
    weight = np.concatenate([[1.0], np.full(len(region), 0.2)])
    modes = posterior_modes(xy, weight, 10.0, 5)
    assert np.all(np.abs(modes.xy[0] - [505.0, 505.0]) <= 6.0)
    assert modes.mass[0] > 1.0
    np.testing.assert_allclose(modes.xy[1], [0.0, 0.0])
    assert modes.mass[1] == 1.0 and modes.cells[1] == 1


def test_modes_are_one_and_a_half_radii_apart_heaviest_first_and_their_mass_is_exact() -> None:
    rng = np.random.default_rng(7)
    xy = np.concatenate([_grid(x, y, 8) for x, y in rng.uniform(0, 400, size=(12, 2))])
    weight = rng.uniform(0.0, 1.0, len(xy))
    modes = posterior_modes(xy, weight, 10.0, 8)
    assert len(modes.mass) == 8
    assert np.all(np.diff(modes.mass) <= 0)
    for i, point in enumerate(modes.xy):
        assert np.isclose(modes.mass[i], _mass_within(xy, weight, point, 10.0))
        assert modes.cells[i] == int((np.hypot(*(xy - point).T) <= 10.0).sum())
        for other in modes.xy[:i]:
            assert np.hypot(*(other - point)) > 15.0
    best = max(_mass_within(xy, weight, p, 10.0) for p in xy)
    assert modes.mass[0] >= 0.95 * best


def test_a_single_cell_is_its_own_mode() -> None:
    modes = posterior_modes(np.array([[3.0, -4.0]]), np.array([0.5]), 10.0, 5)
    np.testing.assert_allclose(modes.xy, [[3.0, -4.0]])
    assert modes.mass.tolist() == [0.5] and modes.cells.tolist() == [1]


def test_a_flat_top_answers_at_its_sharpest_point_not_beside_it() -> None:
    # C (6 m east of the exact match A) holds 2 % more mass within 10 m than A, by two faint cells beyond it: the
    # answer stays at A, which holds nearly as much within 10 m and far more within 5 m
    xy = np.array([[0.0, 0.0], [6.0, 0.0], [14.0, 0.0], [16.0, 0.0]])
    weight = np.array([1.0, 0.01, 0.01, 0.01])
    modes = posterior_modes(xy, weight, 10.0, 1)
    np.testing.assert_allclose(modes.xy[0], [0.0, 0.0])
    assert modes.mass[0] == pytest.approx(1.01)


@pytest.mark.parametrize("seed", range(40))
def test_a_block_of_cells_that_every_disc_holds_whole_answers_at_its_weighted_centre(seed: int) -> None:
    # every point of the 4 x 2 m block holds all six cells within 5 m and 10 m, and the faint cells around lie beyond
    # both: the candidates and the block's centroid tie exactly, however the sums round, and the centroid wins
    rng = np.random.default_rng(seed)
    block = np.array([[0.0, 0.0], [2.0, 0.0], [4.0, 0.0], [0.0, 2.0], [2.0, 2.0], [4.0, 2.0]])
    around = _grid(-16.0, -16.0, 19)
    around = around[np.hypot(*(around - [2.0, 1.0]).T) > 14.0]
    xy = np.concatenate([block, around])
    weight = np.concatenate([rng.uniform(0.3, 1.0, len(block)), np.full(len(around), 1e-4)])
    modes = posterior_modes(xy, weight, 10.0, 1)
    np.testing.assert_allclose(modes.xy[0], weight[:6] @ block / weight[:6].sum(), atol=1e-9)
    assert modes.cells[0] == 6


@pytest.mark.parametrize("seed", range(12))
def test_batched_and_skipped_refinements_give_the_modes_of_one_bucket_at_a_time(
    seed: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    # blobs of cells a few radii apart, so that many refined points fall within the separation of a heavier mode
    rng = np.random.default_rng(seed)
    centres = rng.uniform(0, 120, size=(rng.integers(3, 9), 2))
    xy = np.concatenate(
        [_grid(2.0 * np.round(x / 2), 2.0 * np.round(y / 2), int(rng.integers(2, 9))) for x, y in centres]
    )
    xy = np.unique(xy, axis=0)
    weight = rng.uniform(0.0, 1.0, len(xy)) ** 4
    for lattice_m in (2.0, None):
        fast = posterior_modes(xy, weight, 10.0, 5, lattice_m)
        with monkeypatch.context() as patched:  # one bucket a round, every refinement settled
            patched.setattr(posterior, "_FIRST_BATCH_PER_MODE", 1)
            patched.setattr(posterior, "_BATCH_PER_MODE", 1)
            patched.setattr(posterior, "_SURELY_M", np.inf)
            slow = posterior_modes(xy, weight, 10.0, 5, lattice_m)
        np.testing.assert_array_equal(fast.xy, slow.xy)
        np.testing.assert_array_equal(fast.mass, slow.mass)
        np.testing.assert_array_equal(fast.cells, slow.cells)
