"""Walks: the motion model, the grid filter and Localizer.track on the shipped bundle (its description grid)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from maps.taxonomy import ALL_CLASSES
from maps.templates import sentence
from toloc_edge.errors import UsageError
from toloc_edge.motion import MAX_MOVE_M, MotionModel, check_move, parse_moved
from toloc_edge.runtime import Localizer
from toloc_edge.walk import MIN_CELL_MASS, Belief, GridFilter
from toloc_edge.walk_path import Step


@pytest.fixture(scope="module")
def shipped() -> Localizer:
    return Localizer.open()


def text_at(localizer: Localizer, cell: int) -> str:
    """The bundle's own description of a grid cell, in the templates."""
    desc = GridFilter(localizer.index()).descriptions_of(np.array([cell]))
    codes = localizer.index().description_codes(desc)[0]
    pairs = zip(localizer.reader.directions, codes, strict=True)
    return " ".join(sentence(d, [ALL_CLASSES[c - 1] for c in row if c]) for d, row in pairs)


def straight_walk(localizer: Localizer, steps: int, step_cells: int) -> list[int]:
    """Cells of a walk due east, every `step_cells` cells, all standable, from the first such run in the grid."""
    grid_filter = GridFilter(localizer.index())
    cols = grid_filter.grid.cols
    standable = (grid_filter.cell_description >= 0).reshape(-1, cols)
    span = (steps - 1) * step_cells
    for row in range(standable.shape[0] // 2, standable.shape[0]):
        for col in range(0, cols - span, 7):
            cells = [row * cols + col + k * step_cells for k in range(steps)]
            if all(standable[row, col + k * step_cells] for k in range(steps)):
                return cells
    raise AssertionError("no straight standable walk in the grid")


def test_the_motion_kernel_is_a_distribution_around_the_move_that_widens_with_distance() -> None:
    model = MotionModel()
    short, long = model.kernel((10.0, 0.0), 2.0), model.kernel((0.0, 200.0), 2.0)
    for kernel in (short, long):
        assert math.isclose(float(np.exp(kernel.log_p).sum()), 1.0, rel_tol=1e-9)
    mean = np.exp(short.log_p) @ short.offsets
    assert np.allclose(mean, [0.0, 5.0], atol=0.25)  # rows grow south, columns east: 10 m east is 5 columns
    assert np.allclose(np.exp(long.log_p) @ long.offsets, [-100.0, 0.0], atol=0.25)
    assert len(long.offsets) > len(short.offsets)


def test_moves_said_in_words_read_as_metres_east_and_north() -> None:
    assert parse_moved("30 m east") == (30.0, 0.0)
    assert np.allclose(parse_moved("about 20 metres north-west"), (-20 / math.sqrt(2), 20 / math.sqrt(2)))
    assert np.allclose(parse_moved("10 m north and 5 m west"), (-5.0, 10.0))
    assert np.allclose(parse_moved("12 m southeast"), (12 / math.sqrt(2), -12 / math.sqrt(2)))
    for bad in ("east", "30 m", "walked a bit", "30 m east of the bank"):
        with pytest.raises(ValueError):
            parse_moved(bad)


@pytest.mark.parametrize("moved", [(MAX_MOVE_M + 1.0, 0.0), (math.nan, 0.0), (0.0, math.inf)])
def test_absurd_moves_are_refused(moved: tuple[float, float]) -> None:
    with pytest.raises(ValueError):
        check_move(moved)


def test_the_predicted_belief_stays_normalised_on_standable_cells(shipped: Localizer) -> None:
    grid_filter = GridFilter(shipped.index())
    statement = shipped.search_path.statement(shipped.reader.read("The pose is on top of road and tree."))
    desc, loglik = shipped.search_path.scorer().log_likelihoods(statement)
    belief = grid_filter.predict(grid_filter.start(desc, loglik), MotionModel().kernel((25.0, -10.0), 2.0))
    assert math.isclose(float(belief.mass.sum()), 1.0, rel_tol=1e-9)
    assert np.all(grid_filter.cell_description[belief.cells] >= 0)
    assert np.all(np.diff(belief.cells) > 0)


@pytest.mark.parametrize("moved", [(25.0, -10.0), (-30.0, 40.0), (0.0, 0.0)])
def test_a_belief_spread_over_the_map_moves_as_each_cell_moved_alone(
    shipped: Localizer, moved: tuple[float, float]
) -> None:
    # the reference: every cell's mass moved offset by offset, summed per standable target cell, cells receiving
    # under MIN_CELL_MASS of the mass before the move dropped, renormalised
    grid_filter = GridFilter(shipped.index())
    rng = np.random.default_rng(7)
    standable = np.flatnonzero(grid_filter.standable)
    cells = np.sort(rng.choice(standable, 3000, replace=False))  # scattered over every row band of the grid
    log_mass = rng.normal(0.0, 3.0, len(cells))
    log_mass -= np.log(np.exp(log_mass).sum())
    kernel = MotionModel().kernel(moved, grid_filter.grid.grid_m)
    moved_belief = grid_filter.predict(Belief(cells, log_mass), kernel)
    rows, cols = np.divmod(cells, grid_filter.grid.cols)
    r = (rows[:, None] + kernel.offsets[None, :, 0]).ravel()
    c = (cols[:, None] + kernel.offsets[None, :, 1]).ravel()
    mass = (np.exp(log_mass)[:, None] * np.exp(kernel.log_p)[None, :]).ravel()
    on_grid = (r >= 0) & (r < grid_filter.grid.rows) & (c >= 0) & (c < grid_filter.grid.cols)
    target = (r * grid_filter.grid.cols + c)[on_grid]
    summed = np.bincount(target, weights=mass[on_grid], minlength=grid_filter.grid.rows * grid_filter.grid.cols)
    kept = np.flatnonzero(grid_filter.standable & (summed >= MIN_CELL_MASS))
    assert np.array_equal(moved_belief.cells, kept)
    assert np.allclose(moved_belief.mass, summed[kept] / summed[kept].sum(), rtol=1e-9, atol=0.0)


def test_scoring_given_descriptions_equals_the_search_scores(shipped: Localizer) -> None:
    scorer = shipped.search_path.scorer()
    statement = shipped.search_path.statement(
        shipped.reader.read(
            "The pose is on top of road. The pose is north of building and tree. The pose is west of None."
        )
    )
    desc, loglik = scorer.log_likelihoods(statement)
    pick = desc[:: max(1, len(desc) // 300)]
    assert np.allclose(scorer.score(statement, pick), loglik[:: max(1, len(desc) // 300)], atol=1e-9)


def test_the_first_step_answers_as_the_single_query(shipped: Localizer) -> None:
    text = text_at(shipped, straight_walk(shipped, 1, 1)[0])
    first = next(iter(shipped.track([{"text": text}])))
    single = shipped.localize(text)
    assert (first.x_m, first.y_m) == pytest.approx((single.x_m, single.y_m), abs=1e-9)
    assert single.confidence_10m is not None and first.confidence_10m == single.confidence_10m
    assert first.started and not first.lost


def test_a_walk_narrows_the_places_and_ends_on_its_true_cell(shipped: Localizer) -> None:
    cells = straight_walk(shipped, 5, 10)
    centres = shipped.index().grid.centres_xy(np.array(cells))
    steps = [Step(text_at(shipped, c), None if k == 0 else (20.0, 0.0)) for k, c in enumerate(cells)]
    answers = list(shipped.track(steps))
    assert [a.step for a in answers] == [1, 2, 3, 4, 5]
    last = answers[-1]
    assert math.hypot(last.x_m - centres[-1, 0], last.y_m - centres[-1, 1]) <= 10.0
    assert last.place_count <= answers[0].place_count
    assert last.confidence_10m >= 0.5
    assert not any(a.lost for a in answers)


def test_a_text_from_elsewhere_is_flagged_lost_and_the_walk_starts_again_from_it(shipped: Localizer) -> None:
    cells = straight_walk(shipped, 3, 10)
    index = shipped.index()
    unique = np.flatnonzero(np.diff(index.starts) == 1)
    far_cells = index.cells[index.starts[unique]]
    start_xy = index.grid.centres_xy(np.array(cells[:1]))[0]
    distance = np.hypot(*(index.grid.centres_xy(far_cells) - start_xy).T)
    elsewhere = int(far_cells[int(np.argmax(distance))])
    steps = [Step(text_at(shipped, c), None if k == 0 else (20.0, 0.0)) for k, c in enumerate(cells)]
    steps.append(Step(text_at(shipped, elsewhere), (20.0, 0.0)))
    answers = list(shipped.track(steps))
    assert answers[-1].lost and answers[-1].started and answers[-1].map_checked
    single = shipped.localize(steps[-1].text)
    assert (answers[-1].x_m, answers[-1].y_m) == (single.x_m, single.y_m)


@pytest.mark.parametrize(
    ("step", "message"),
    [
        ({"moved_m": [1, 2]}, '"text"'),
        ({"text": "The pose is on top of road.", "moved_m": [5000, 0]}, "limit"),
        ({"text": "The pose is on top of road.", "moved_m": "east"}, "moved_m"),
        ({"text": "The pose is on top of road.", "moved": "a bit north"}, "cannot read the move"),
        ({"text": "The pose is on top of road.", "speed": 3}, "unknown step field"),
    ],
)
def test_a_step_that_cannot_be_read_is_refused_naming_its_number(
    shipped: Localizer, step: dict[str, object], message: str
) -> None:
    walk = shipped.track([{"text": "The pose is on top of road."}, step])
    assert next(walk).step == 1
    with pytest.raises(UsageError, match=message) as err:
        next(walk)
    assert str(err.value).startswith("step 2:")
