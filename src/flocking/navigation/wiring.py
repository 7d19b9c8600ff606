"""A flocking scenario's ``[guidance]`` table -> its grid, its checks and its guide.

Registered with :mod:`flocking.base.plugins` as ``"guidance"`` when imported: the scenario build
(:func:`flocking.scenarios.build.build_run`) and its checks
(:func:`flocking.scenarios.validate.check_runnable`) ask for it by that name.

The grid covers the start region, every sphere, and the destination (its whole track over the
run's duration when it moves), plus ``guidance.margin``; obstacles are grown by the law's
``r_prime`` (its obstacle range, ``1.2 d_prime`` by default: beyond it no obstacle term acts).

Why ``r_prime`` and not ``d_prime`` (the distance at which the beta term's push ends): grown by
``d_prime = 4.2`` m the dense field's gaps of 11 m between two circles stayed open on the grid,
corridors some 3 m wide between the two grown edges. A lattice at ``d = 7`` m does not enter
those in single file: under Olfati-Saber the agents at the front rested on the two beta terms,
the ones behind them were held there by the alpha term. Three of ten seeds did not settle; in
seed 1 seven agents stood still from 129 s to the end of the run, 600 s
(``python benchmarks/guidance_diagnose.py stuck --seed 1 --clearance 4.2``). Grown by
``r_prime``, the plan takes wider ways, where an agent on its path is in reach of no obstacle,
and all ten settle (``docs/results/guidance-traps-10seeds.md``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from flocking.algorithms.params import OlfatiSaberParams
from flocking.base.plugins import register
from flocking.model.obstacles import Obstacles
from flocking.model.world import SwarmState, World
from flocking.navigation.field import Grid, PlanError, Planner, point_clearance
from flocking.navigation.guide import GuidanceSettings, PathGuide
from flocking.scenarios.schema import Scenario, ScenarioError
from flocking.scenarios.validate import physical_memory_bytes, run_memory_bytes, scenario_param


def clearance_of(scenario: Scenario) -> float:
    """What the plan keeps from obstacles, [m]: the law's obstacle range ``params.r_prime``
    (``1.2 d_prime``, ``d_prime = 0.6 d`` by default; module doc)."""
    value = scenario_param(scenario, "r_prime")
    if value is None:  # a law without an obstacle range: the defaults' derivation of one
        value = OlfatiSaberParams(
            d=float(scenario_param(scenario, "d", 7.0)),
            d_prime=scenario_param(scenario, "d_prime"),
        ).r_prime
    return float(value)


def scenario_grid(scenario: Scenario) -> Grid:
    """The planning grid of ``scenario`` (module doc)."""
    g = scenario.guidance
    lo = [np.asarray(scenario.agents.region[0], float)]
    hi = [np.asarray(scenario.agents.region[1], float)]
    for s in scenario.spheres:
        lo.append(np.asarray(s.center) - s.radius)
        hi.append(np.asarray(s.center) + s.radius)
    if scenario.target is not None:
        q0 = np.asarray(scenario.target.position, float)
        q1 = q0 + np.asarray(scenario.target.velocity, float) * scenario.simulation.duration
        lo += [q0, q1]
        hi += [q0, q1]
    return Grid.covering(np.min(lo, axis=0) - g.margin, np.max(hi, axis=0) + g.margin, g.resolution)


def check(scenario: Scenario, source: str, memory: int | None = None) -> None:
    """Refuse guidance that cannot plan, before anything runs (one line each).

    A grid whose plan would not fit in memory (beside the run itself), or a destination in no
    free cell (within the law's clearance of an obstacle, on the grid).
    """
    if not scenario.guidance.on:
        return
    grid = scenario_grid(scenario)
    budget = physical_memory_bytes() if memory is None else memory
    need = grid.memory_bytes()
    if budget is not None and need + run_memory_bytes(scenario) > budget:
        raise ScenarioError(
            f"{source}: guidance.resolution: a grid of {grid.size:.3g} cells "
            f"({' x '.join(map(str, grid.shape))}) at {grid.h:g} m needs about {need / 1e9:.3g} "
            f"GB; this machine has {budget / 1e9:.3g} GB (raise guidance.resolution)"
        )
    assert scenario.target is not None  # the schema refuses guidance without a target
    goal = np.asarray(scenario.target.position, float)
    centre = grid.centre_of(grid.cell_of(goal[None]))
    obstacles = _obstacles(scenario)
    clear = clearance_of(scenario)
    if point_clearance(centre, obstacles)[0] <= clear:
        raise ScenarioError(
            f"{source}: target.position: {list(scenario.target.position)} is in no free cell of "
            f"the {grid.h:g} m guidance grid (within params.r_prime = {clear:g} m of an "
            "obstacle); move it or lower guidance.resolution"
        )


def _obstacles(scenario: Scenario) -> Obstacles:
    return Obstacles.from_lists(
        scenario.dim,
        [(list(s.center), s.radius) for s in scenario.spheres],
        [(list(w.point), list(w.normal)) for w in scenario.walls],
    )


def settings_of(scenario: Scenario) -> GuidanceSettings:
    """The :class:`GuidanceSettings` of the ``[guidance]`` table."""
    g = scenario.guidance
    return GuidanceSettings(
        mode=g.global_,
        lookahead=g.lookahead,
        spacing=float(scenario_param(scenario, "d", 7.0)),
        speed=float(scenario_param(scenario, "c1_gamma", 10.0))
        / float(scenario_param(scenario, "c2_gamma", 2.0 * 10.0**0.5)),
        replan_period=g.replan_period,
    )


def guide_for(scenario: Scenario, world: World, initial: SwarmState) -> PathGuide:
    """The guide of ``scenario`` in ``world``, its path starting at the agent of ``initial``
    farthest from the destination."""
    assert world.target is not None
    grid = scenario_grid(scenario)
    # the cost falls off within a cell of the grown obstacles: the clearance already keeps the
    # law's distance, and a wider cost (s = d') took the paths 5-10 m wide of the paper layout's
    # circles, longer than the law's own way round them
    planner = Planner(grid, world.obstacles, clearance_of(scenario), cost_scale=grid.h)
    try:
        return PathGuide(planner, world.target, initial.q, settings_of(scenario))
    except PlanError as exc:
        raise ScenarioError(f"guidance: {exc}") from None


@dataclass(frozen=True)
class Guidance:
    """What the scenario floor asks of the ``"guidance"`` plugin."""

    check: Any = check
    build: Any = guide_for


register("guidance", Guidance())

__all__ = ["Guidance", "check", "clearance_of", "guide_for", "scenario_grid", "settings_of"]
