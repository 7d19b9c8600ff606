"""The navigation function: no local minimum on its grid, in 2D and 3D, and a path that keeps
the clearance."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flocking.model.obstacles import Obstacles
from flocking.navigation.field import (
    Grid,
    PlanError,
    Planner,
    obstacle_distance,
    plan,
    point_clearance,
)


def _random_layout(seed: int, dim: int, size: float, count: int):
    rng = np.random.default_rng(seed)
    spheres = [
        (list(rng.uniform(0.0, size, dim)), float(rng.uniform(1.0, size / 6))) for _ in range(count)
    ]
    return Obstacles.from_lists(dim, spheres)


def _u_trap() -> Obstacles:
    """A U of circles opening towards -x, the goal behind its bottom."""
    angles = np.linspace(-np.pi / 2, np.pi / 2, 17)
    centres = [[40.0 + 20.0 * np.cos(a), 30.0 + 20.0 * np.sin(a)] for a in angles]
    return Obstacles.from_lists(2, [(c, 3.5) for c in centres])


def _descends_to_goal(field) -> None:
    """From every reachable cell, following the successors strictly lowers D and ends at the
    goal; every reachable cell but the goal has a neighbour of lower D (no local minimum)."""
    reach = np.flatnonzero(np.isfinite(field.distance))
    assert field.goal_cell in reach
    succ = field.successor[reach]
    assert np.all(succ >= 0)
    others = reach != field.goal_cell
    assert np.all(field.distance[succ[others]] < field.distance[reach[others]])
    # every chain ends at the goal within as many steps as there are cells
    cells = reach.copy()
    for _ in range(len(reach)):
        nxt = field.successor[cells]
        if np.array_equal(nxt, cells):
            break
        cells = nxt
    assert np.all(cells == field.goal_cell)
    # and the lowest neighbour of each reachable cell (any descent rule, not only the tree)
    grid = field.grid
    idx = np.stack(np.unravel_index(reach, grid.shape), axis=-1)
    lowest = np.full(len(reach), np.inf)
    for off in grid.offsets:
        nb = idx + off
        ok = np.all((nb >= 0) & (nb < np.asarray(grid.shape)), axis=1)
        flat = np.ravel_multi_index(tuple(np.clip(nb, 0, np.asarray(grid.shape) - 1).T), grid.shape)
        lowest = np.minimum(lowest, np.where(ok, field.distance[flat], np.inf))
    assert np.all(lowest[others] < field.distance[reach[others]])


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10**6), count=st.integers(0, 12))
def test_no_local_minimum_in_2d(seed, count):
    obstacles = _random_layout(seed, 2, 60.0, count)
    grid = Grid.covering([-5.0, -5.0], [65.0, 65.0], 1.0)
    goal = np.array([60.0, 60.0])
    try:
        field = plan(grid, obstacles, goal, clearance=2.0)
    except PlanError:
        assert point_clearance(grid.centre_of(grid.cell_of(goal[None])), obstacles)[0] <= 2.0
        return
    _descends_to_goal(field)


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 10**6), count=st.integers(0, 8))
def test_no_local_minimum_in_3d(seed, count):
    obstacles = _random_layout(seed, 3, 30.0, count)
    grid = Grid.covering([-2.0] * 3, [32.0] * 3, 1.5)
    goal = np.array([30.0, 30.0, 30.0])
    try:
        field = plan(grid, obstacles, goal, clearance=1.5)
    except PlanError:
        return
    _descends_to_goal(field)


def test_the_u_trap_is_left_downhill_and_the_path_keeps_the_clearance():
    obstacles = _u_trap()
    grid = Grid.covering([-10.0, -10.0], [90.0, 70.0], 0.5)
    field = plan(grid, obstacles, np.array([80.0, 30.0]), clearance=4.2)
    _descends_to_goal(field)
    path = field.path_from(np.array([45.0, 30.0]))  # the bottom of the pocket
    assert np.allclose(path[-1], grid.centre_of(np.array([field.goal_cell]))[0])
    assert point_clearance(path, obstacles).min() > 4.2
    # out of the pocket first: the path goes back past the U's mouth before it turns round
    assert path[:, 0].min() < 40.0 - 3.5


def test_distance_is_at_least_the_straight_line_and_the_cost_keeps_away():
    grid = Grid.covering([0.0, 0.0], [50.0, 50.0], 1.0)
    free = plan(grid, Obstacles.none(2), np.array([45.0, 25.0]), clearance=1.0)
    x = grid.centres()
    straight = np.linalg.norm(x - grid.centre_of(np.array([free.goal_cell]))[0], axis=1)
    assert np.all(free.distance >= straight - 1e-9)
    # octile distance on an empty grid: within 8.3 % of the straight line
    assert np.all(free.distance <= 1.0 + 1.083 * straight * 5.0)  # cost 1 + k e^(-d/s) near none
    one = Obstacles.from_lists(2, [([25.0, 25.0], 5.0)])
    dist = obstacle_distance(grid, one)
    assert dist.min() == 0.0
    assert np.allclose(dist, point_clearance(x, one))


def test_a_destination_in_no_free_cell_is_refused():
    obstacles = Obstacles.from_lists(2, [([20.0, 20.0], 5.0)])
    grid = Grid.covering([0.0, 0.0], [40.0, 40.0], 1.0)
    with pytest.raises(PlanError, match="no free cell"):
        plan(grid, obstacles, np.array([27.0, 20.0]), clearance=4.2)
    # a re-plan of a moving destination snaps to the nearest free cell instead
    field = Planner(grid, obstacles, 4.2).field(np.array([27.0, 20.0]), snap=True)
    assert field.free[field.goal_cell]


def test_walls_close_their_side():
    walls = Obstacles.from_lists(2, walls=[([0.0, 10.0], [0.0, -1.0])])  # free below y = 10
    grid = Grid.covering([0.0, 0.0], [20.0, 20.0], 1.0)
    field = plan(grid, walls, np.array([5.0, 2.0]), clearance=2.0)
    y = grid.centres()[:, 1]
    assert not np.any(field.free & (y > 8.0))
    assert np.all(np.isfinite(field.distance[field.free]))


@pytest.mark.parametrize("dim", [2, 3])
def test_cell_of_is_the_c_order_cell_clipped_to_the_box(dim):
    rng = np.random.default_rng(dim)
    grid = Grid.covering(-rng.uniform(1, 5, dim), rng.uniform(1, 5, dim), 0.7)
    x = rng.uniform(grid.lo - 2.0, grid.lo + np.array(grid.shape) * grid.h + 2.0, (500, dim))
    idx = np.clip(np.floor((x - grid.lo) / grid.h).astype(int), 0, np.array(grid.shape) - 1)
    assert np.array_equal(grid.cell_of(x), np.ravel_multi_index(tuple(idx.T), grid.shape))
    inside = np.all(idx == np.floor((x - grid.lo) / grid.h), axis=1)
    centres = grid.centre_of(grid.cell_of(x[inside]))
    assert np.all(np.abs(centres - x[inside]) <= grid.h / 2 + 1e-12)
