"""Line of sight down a navigation function: depths and jumps agree with walking the
successors, targets keep the clearance and are the farthest cell in sight."""

from __future__ import annotations

import numpy as np
import pytest

from flocking.model.obstacles import Obstacles
from flocking.navigation.field import Grid, Planner, segment_clearance
from flocking.navigation.sight import DESTINATION, Sight


def _field(seed: int):
    rng = np.random.default_rng(seed)
    spheres = [(list(rng.uniform(5, 55, 2)), float(rng.uniform(1, 4))) for _ in range(12)]
    obstacles = Obstacles.from_lists(2, spheres)
    planner = Planner(Grid.covering([0.0, 0.0], [60.0, 60.0], 1.0), obstacles, 1.5)
    goal = np.array([58.0, 58.0])
    if not planner.free[planner.grid.cell_of(goal[None])[0]]:
        pytest.skip("goal covered")
    return planner.field(goal), obstacles


@pytest.mark.parametrize("seed", range(4))
def test_depth_and_jumps_agree_with_walking_the_successors(seed):
    f, obstacles = _field(seed)
    s = Sight(f, obstacles, 2.0)
    cells = np.flatnonzero(np.isfinite(f.distance))
    u = cells[np.random.default_rng(seed).integers(0, len(cells), 30)]
    for c in u:
        walked, k = int(c), 0
        while walked != f.goal_cell:
            walked = int(f.successor[walked])
            k += 1
        assert s.depth[c] == k
        for j in (0, 1, k // 2, k, k + 5):
            w = int(c)
            for _ in range(min(j, k)):
                w = int(f.successor[w])
            assert int(s.ahead(np.array([c]), np.array([j]))[0]) == w


@pytest.mark.parametrize("seed", range(4))
def test_targets_are_in_sight_and_the_next_cell_is_not(seed):
    f, obstacles = _field(seed)
    s = Sight(f, obstacles, 2.0, min_steps=2)
    cells = np.flatnonzero(np.isfinite(f.distance) & f.free)
    t = s.targets(cells)
    x0 = f.grid.centre_of(cells)
    dest = t == DESTINATION
    goal = np.broadcast_to(f.goal, x0[dest].shape)
    assert (segment_clearance(x0[dest], goal, obstacles) > 2.0).all()
    k = s.depth[cells] - s.depth[np.where(dest, f.goal_cell, t)]
    seen = ~dest & (k > s.min_steps)  # found in sight (a few first cells are taken as seen)
    tc = t[seen]
    assert seen.sum() > 100
    assert (segment_clearance(x0[seen], f.grid.centre_of(tc), obstacles) > 2.0).all()
    assert (f.distance[tc] < f.distance[cells[seen]]).all()  # down the path
    # the farthest in sight: the next cell down the path is not (short of the destination)
    short = seen & (t != f.goal_cell)
    nxt = f.grid.centre_of(f.successor[t[short]])
    assert (segment_clearance(x0[short], nxt, obstacles) <= 2.0).all()
