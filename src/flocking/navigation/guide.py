"""Guidance from a navigation function, as the engine's navigation target (``World.guide``).

Two modes (``[guidance] global`` of a flocking scenario):

- ``"carrot"``: one navigation target for the flock, a point on the planned path whose value of
  the navigation function is ``D_c = max_i D(q_i) - L - d sqrt(n) / 2`` (``L`` the lookahead,
  the second term the radius of a lattice of the flock's size): it stays that far ahead of the
  rearmost agent and so waits for it. Once ``D_c <= 0`` the target is the
  destination itself, and the law settles there as it would without guidance.
- ``"per-agent"``: each agent steers at the farthest point of its own shortest path that is in
  line of sight (:class:`~flocking.navigation.sight.Sight`), or at the destination itself once
  that is in sight, with the destination's velocity: where the way is open each agent flies as
  it would without guidance, straight at the destination; round an obstacle it flies straight
  at the obstacle's grown edge on the side its own path takes; out of a pocket, downhill, since
  the field has no local minimum on its grid. No agent is pulled across the flock to a common
  point, as the carrot pulls them, and none follows the grid path's bends: on the open layouts
  the paths are those without guidance (``docs/results/guidance-open.md``). Nothing waits for
  the rearmost agent; the alpha term keeps the flock together as it does without guidance.

A moving destination is re-planned every ``replan_period`` seconds of mission time: the target
at ``t`` uses the plan of the destination at ``floor(t / T) T``, so the answer is a pure
function
of the state, as :class:`~flocking.model.world.GoalProvider` requires (plans are cached; the
graph is built once and only the search is re-run). In ``"per-agent"`` mode that plan is made
only if some agent's cell does not see its destination (the test of
:class:`~flocking.navigation.sight.Sight`, which needs no plan): when every one does, every
agent steers at the destination whatever the plan says, so the answer is the same without it
(a flock that has passed the obstacles of ``squeeze`` no longer plans once a second).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from flocking.model.world import SwarmState, Target
from flocking.navigation.field import NavigationField, Planner
from flocking.navigation.sight import DESTINATION, Sight, sees_goal

FloatArray = NDArray[np.float64]

MODES = ("off", "carrot", "per-agent")


@dataclass(frozen=True)
class GuidanceSettings:
    """How a :class:`PathGuide` steers.

    Attributes
    ----------
    mode : {"carrot", "per-agent"}
    lookahead : float, [m]
        ``L``: how far (in ``D``) the carrot leads the rearmost agent.
    spacing : float, [m]
        The lattice distance ``d``: the carrot leads the rearmost agent by ``L`` plus the radius
        of a lattice of the flock's size, ``d sqrt(n) / 2``, so that it stays ahead of a flock
        gathered round it (with a lead shorter than that radius it would sit inside the flock
        and never move on).
    speed : float, [m/s]
        The carrot's velocity ``p_r`` along the path (and an own goal's along its own path):
        the law's cruise speed ``c1_gamma / c2_gamma``, so that a flock centred on its carrot
        still moves (with ``p_r = 0`` the gamma terms of agents ahead of and behind the carrot
        cancel and the flock crawls); 0: a static carrot.
    replan_period : float, [s]
        Re-plan interval for a moving destination.
    own_lookahead : float, [m]
        ``"per-agent"``: an agent's target is at least this far down its own path, in sight or
        not.
    """

    mode: str = "carrot"
    lookahead: float = 20.0
    replan_period: float = 1.0
    own_lookahead: float = 10.0
    spacing: float = 0.0
    speed: float = 0.0


@dataclass
class PlanStats:
    """Wall time spent planning and steering, and the number of plans (the first included)."""

    planning_s: float = 0.0
    plans: int = 0
    steering_s: float = 0.0

    def as_metrics(self) -> dict[str, float | int]:
        """The metric keys of a run: ``planning_s``, ``replans``, ``guidance_steer_s``."""
        return {
            "planning_s": self.planning_s,
            "replans": max(self.plans - 1, 0),
            "guidance_steer_s": self.steering_s,
        }


@dataclass
class _Plan:
    field: NavigationField
    path: FloatArray  # (k, dim) cell centres from the start to the destination
    path_d: FloatArray  # (k,) D along it, decreasing
    sight: Sight | None  # per-agent: line-of-sight targets down each cell's own path
    limit: float | None  # the search's limit in D (None: the whole grid)


class PathGuide:
    """A :class:`~flocking.model.world.GoalProvider` that follows a planned path.

    Parameters
    ----------
    planner : Planner
        Grid, grown obstacles and graph of the scenario.
    target : Target
        The destination (static or moving).
    start : (n, dim) ndarray, [m]
        The flock's initial positions: the planned path starts at the one farthest from the
        destination (in ``D``).
    settings : GuidanceSettings
    """

    def __init__(
        self, planner: Planner, target: Target, start: FloatArray, settings: GuidanceSettings
    ) -> None:
        if np.ndim(target.position) != 1:
            raise ValueError("guidance needs one destination for the flock, not one per agent")
        self.planner = planner
        self.target = target
        self.start = np.atleast_2d(np.asarray(start, float))
        self.settings = settings
        self.stats = PlanStats(planning_s=planner.build_s)
        self.moving = bool(np.any(np.asarray(target.velocity) != 0))
        self._plans: dict[int, _Plan] = {}
        #: per period ``k``: whether each grid cell sees that period's destination (-1: not yet
        #: asked), (size,) int8
        self._sees: dict[int, NDArray[np.int8]] = {}
        self._last: tuple[float, FloatArray, FloatArray, FloatArray] | None = None
        self._plan(0)

    @property
    def sight_clearance(self) -> float:
        """What a segment from a cell centre keeps from every obstacle to be in sight, [m]: the
        planner's clearance plus half a cell diagonal (so that it holds from the whole cell)."""
        grid = self.planner.grid
        return self.planner.clearance + 0.5 * grid.h * math.sqrt(grid.dim)

    @property
    def path(self) -> FloatArray:
        """The first plan's path from the start to the destination, (k, dim) [m]."""
        return self._plans[min(self._plans)].path

    def _plan(self, k: int, q: FloatArray | None = None) -> _Plan:
        got = self._plans.get(k)
        if got is not None and (got.limit is None or q is None or _reached(got.field, q)):
            return got
        t0 = time.perf_counter()
        goal = self.target.at(k * self.settings.replan_period)[0]
        limit = None
        if k > 0 and q is not None and got is None and self.settings.mode == "per-agent":
            # a re-plan searches only as far as the agents are: D_k(x) <= D_j(x) + D_j(g_k) by
            # the triangle inequality of the graph's distance, from the latest plan j that
            # reached them all; else twice their farthest straight distance plus the lookahead.
            # One of them beyond the limit: searched again in full
            limit = self._bound_from_earlier(k, np.asarray(q), goal)
            if limit is None:
                far = float(np.linalg.norm(np.asarray(q) - goal, axis=1).max())
                limit = 2.0 * far + self.settings.lookahead
        f = self.planner.field(goal, snap=k > 0, limit=limit)
        if limit is not None and not _reached(f, q):
            limit = None
            f = self.planner.field(goal, snap=True)
        d0 = f.value(self.start)
        far = np.where(np.isfinite(d0), d0, -np.inf)
        path = f.path_from(self.start[int(np.argmax(far))])
        path_d = f.value(path) if len(path) > 1 else np.array([np.inf])
        sight = None
        if self.settings.mode == "per-agent":
            reach = self.sight_clearance
            # at least own_lookahead down the path: an agent among obstacles, whose sight ends a
            # cell or two ahead, is pulled on at full strength (a target that near left agents
            # resting against the dense field's circles)
            steps = max(2, math.ceil(self.settings.own_lookahead / f.grid.h))
            sight = Sight(f, self.planner.obstacles, reach, min_steps=steps)
        plan = _Plan(f, path, path_d, sight, limit)
        if len(self._plans) > 2 and k not in self._plans:  # a moving destination: the last few
            self._plans.pop(min(self._plans))
        self._plans[k] = plan
        self.stats.planning_s += time.perf_counter() - t0
        self.stats.plans += 1
        return plan

    def _bound_from_earlier(self, k: int, q: FloatArray, goal: FloatArray) -> float | None:
        """An upper bound of ``D_k`` at the cells of the agents at ``q`` (n, dim) [m], from the
        latest plan before period ``k``, whose destination is ``goal`` (dim,) [m]; None when
        there is none, or when it did not reach the agents' cells or the destination's. A cell
        of slack against rounding; a cached plan that no longer reaches the agents is made
        again in full."""
        earlier = [j for j in self._plans if j < k]
        if not earlier:
            return None
        f = self._plans[max(earlier)].field
        d_agents = f.distance[f.lookup(q)]
        d_goal = f.distance[f.lookup(goal[None])[0]]
        if not (np.isfinite(d_agents).all() and np.isfinite(d_goal)):
            return None
        return float(d_agents.max() + d_goal) + self.planner.grid.h

    def period(self, t: float) -> int:
        """The plan period ``k = floor(t / T)`` of mission time ``t`` [s] (0: a static
        destination)."""
        return int(math.floor(t / self.settings.replan_period + 1e-9)) if self.moving else 0

    def plan_at(self, t: float, q: FloatArray | None = None) -> _Plan:
        """The plan in force at mission time ``t`` [s] (for agents at ``q`` (n, dim) [m]: a
        re-plan may search only as far as they are)."""
        return self._plan(self.period(t), q)

    def all_see(self, k: int, q: FloatArray) -> bool:
        """Whether the cell of every agent at ``q`` (n, dim) [m] sees the destination of period
        ``k`` (:class:`~flocking.navigation.sight.Sight`'s test, on the cells the plans judge
        agents by): then every agent's sight target is the destination, with any plan."""
        grid = self.planner.grid
        sees = self._sees.get(k)
        if sees is None:
            if len(self._sees) > 2:
                self._sees.pop(min(self._sees))
            sees = self._sees[k] = np.full(grid.size, -1, dtype=np.int8)
        cell = self.planner.nearest_free[grid.cell_of(q)]
        unknown = sees[cell] < 0
        if unknown.any():
            todo = np.unique(cell[unknown])
            goal = self.target.at(k * self.settings.replan_period)[0]
            sees[todo] = sees_goal(grid, todo, goal, self.planner.obstacles, self.sight_clearance)
        return bool(sees[cell].all())

    def steer(self, state: SwarmState) -> tuple[FloatArray, FloatArray]:
        """``(q_r, p_r)`` each (n, dim) [m], [m/s]: the carrot, the destination or each agent's
        sight target.

        The last answer is kept: a law that asks twice in one step for the same state (FMOA's
        rule and its redirect) gets it again, copied, without a second look-up.
        """
        t0 = time.perf_counter()
        last = self._last
        if last is not None and last[0] == state.t and np.array_equal(last[1], state.q):
            out = (last[2].copy(), last[3].copy())
        else:
            out = self._steer(state)
            self._last = (state.t, np.array(state.q, copy=True), out[0].copy(), out[1].copy())
        self.stats.steering_s += time.perf_counter() - t0
        return out

    def _steer(self, state: SwarmState) -> tuple[FloatArray, FloatArray]:
        s = self.settings
        q = state.q
        n, dim = q.shape
        q_t, p_t = self.target.at(state.t)
        goal_q = np.broadcast_to(q_t, (n, dim)).copy()
        goal_p = np.broadcast_to(p_t, (n, dim)).copy()
        k = self.period(state.t)
        if s.mode == "per-agent" and k not in self._plans and self.all_see(k, q):
            return goal_q, goal_p  # what any plan of period k would answer (module doc)
        plan = self._plan(k, q)
        f = plan.field
        cell = f.lookup(q)
        d = f.distance[cell] + np.linalg.norm(q - f.grid.centre_of(cell), axis=1)
        reach = np.isfinite(d)
        if not reach.any():
            return goal_q, goal_p
        if plan.sight is not None:
            tc = plan.sight.targets(cell)
            mine = reach & (tc != DESTINATION)
            goal_q[mine] = f.grid.centre_of(tc[mine])
            return goal_q, goal_p
        flock = reach
        lead = s.lookahead + s.spacing * math.sqrt(int(flock.sum())) / 2.0
        d_c = float(d[flock].max()) - lead
        if d_c > 0 and np.isfinite(plan.path_d[0]):
            # the point of the path at level d_c (D decreases along the path)
            carrot = np.array(
                [np.interp(d_c, plan.path_d[::-1], plan.path[::-1, k]) for k in range(dim)]
            )
            # the path's direction at the carrot: towards the point one lookahead further on
            ahead = np.array(
                [np.interp(d_c - s.lookahead, plan.path_d[::-1], plan.path[::-1, k])
                 for k in range(dim)]
            )  # fmt: skip
            tangent = ahead - carrot
            tangent /= max(float(np.linalg.norm(tangent)), 1e-12)
            goal_q[reach] = carrot
            goal_p[reach] = s.speed * tangent
        return goal_q, goal_p


def _reached(f: NavigationField, q: FloatArray) -> bool:
    """Whether the search of ``f`` reached the cell of every agent at ``q`` (n, dim) [m]."""
    return bool(np.isfinite(f.distance[f.lookup(np.asarray(q))]).all())


__all__ = ["MODES", "GuidanceSettings", "PathGuide", "PlanStats"]
