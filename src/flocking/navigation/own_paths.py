"""Each agent its own path to its own goal: the guidance of a formation (one slot per vehicle).

One navigation function per goal on a shared :class:`~flocking.navigation.field.Planner` (the
grid, the grown obstacles and the graph are built once; one Dijkstra search per goal), and each
agent's navigation target is the farthest point of its own shortest path that is in line of
sight (:class:`~flocking.navigation.sight.Sight`), or its goal itself once that is in sight: the
law's gamma term then acts as it does without guidance. An agent that cannot reach its goal on
the grid keeps the goal.
"""

from __future__ import annotations

import math
import time

import numpy as np
from numpy.typing import NDArray

from flocking.model.world import SwarmState
from flocking.navigation.field import NavigationField, Planner
from flocking.navigation.guide import PlanStats
from flocking.navigation.sight import DESTINATION, Sight

FloatArray = NDArray[np.float64]


class OwnPathGuide:
    """A :class:`~flocking.model.world.GoalProvider`: agent ``i`` follows its own path to
    ``goals[i]``.

    Parameters
    ----------
    planner : Planner
    goals : (n, dim) ndarray, [m]
        Each agent's goal (static).
    snap : bool
        Plan to the nearest free cell of a goal whose own cell is not free, instead of refusing.

    Raises
    ------
    PlanError
        A goal in no free cell (``snap`` false).
    """

    def __init__(self, planner: Planner, goals: FloatArray, snap: bool = False) -> None:
        t0 = time.perf_counter()
        self.planner = planner
        self.goals = np.atleast_2d(np.asarray(goals, float))
        grid = planner.grid
        reach = planner.clearance + 0.5 * grid.h * math.sqrt(grid.dim)
        self.fields: list[NavigationField] = []
        self.sights: list[Sight] = []
        for g in self.goals:  # one search per goal (a formation's few slots)
            f = planner.field(g, snap=snap)
            self.fields.append(f)
            self.sights.append(Sight(f, planner.obstacles, reach))
        self.stats = PlanStats(
            planning_s=planner.build_s + time.perf_counter() - t0, plans=len(self.goals)
        )

    def paths_from(self, q: FloatArray) -> list[FloatArray]:
        """Each agent's planned path from ``q`` (n, dim) [m]: cell centres to its goal, (k, dim)."""
        return [f.path_from(x) for f, x in zip(self.fields, np.asarray(q, float), strict=True)]

    def steer(self, state: SwarmState) -> tuple[FloatArray, FloatArray]:
        """``(q_r, p_r)`` (n, dim) [m], [m/s]: each agent's sight target, or its goal."""
        t0 = time.perf_counter()
        q = state.q
        out = self.goals.copy()
        for i, (f, sight) in enumerate(zip(self.fields, self.sights, strict=True)):
            cell = f.lookup(q[i : i + 1])
            if not np.isfinite(f.distance[cell[0]]):
                continue
            tc = int(sight.targets(cell)[0])
            if tc != DESTINATION:
                out[i] = f.grid.centre_of(np.array(tc))
        self.stats.steering_s += time.perf_counter() - t0
        return out, np.zeros_like(out)


__all__ = ["OwnPathGuide"]
