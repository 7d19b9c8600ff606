"""From a resolved scenario to the objects a run needs."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flocking.algorithms import ALGORITHMS, make_params
from flocking.algorithms.base import FlockingLaw
from flocking.engine.simulation import SimConfig
from flocking.model.obstacles import Obstacles
from flocking.model.world import SwarmState, Target, World
from flocking.scenarios.placement import PlacementError, place_agents
from flocking.scenarios.schema import Scenario, ScenarioError


@dataclass(frozen=True)
class RunSetup:
    """Everything :func:`flocking.engine.simulation.simulate` takes."""

    law: FlockingLaw
    initial: SwarmState
    world: World
    config: SimConfig


def build_world(scenario: Scenario) -> World:
    """Obstacles and target of the scenario."""
    obstacles = Obstacles.from_lists(
        scenario.dim,
        [(list(s.center), s.radius) for s in scenario.spheres],
        [(list(w.point), list(w.normal)) for w in scenario.walls],
    )
    target = None
    if scenario.target is not None:
        target = Target(
            np.asarray(scenario.target.position, dtype=float),
            np.asarray(scenario.target.velocity, dtype=float),
        )
    return World(obstacles, target)


def check_region_clear(scenario: Scenario, source: str) -> None:
    """Refuse a start region that overlaps an obstacle (an agent could start inside it)."""
    lo = np.asarray(scenario.agents.region[0])
    hi = np.asarray(scenario.agents.region[1])
    for k, s in enumerate(scenario.spheres):
        nearest = np.clip(np.asarray(s.center), lo, hi)
        if np.linalg.norm(nearest - np.asarray(s.center)) < s.radius:
            raise ScenarioError(
                f"{source}: obstacles.spheres[{k}]: overlaps agents.region, "
                "so agents could start inside the obstacle"
            )
    corners = np.array(np.meshgrid(*zip(lo, hi, strict=True), indexing="ij")).reshape(
        scenario.dim, -1
    )
    for k, w in enumerate(scenario.walls):
        nrm = np.asarray(w.normal) / np.linalg.norm(w.normal)
        if ((corners.T - np.asarray(w.point)) @ nrm).min() < 0:
            raise ScenarioError(
                f"{source}: obstacles.walls[{k}]: agents.region reaches behind the wall"
            )


def build_run(scenario: Scenario, source: str = "scenario") -> RunSetup:
    """The law, initial state, world and loop settings of ``scenario``.

    The initial state depends only on ``scenario.seed`` (a ``numpy.random.Generator`` seeded with
    it), so every algorithm sees the same start for the same seed.
    """
    check_region_clear(scenario, source)
    rng = np.random.default_rng(scenario.seed)
    try:
        q, p = place_agents(scenario.agents, rng)
    except PlacementError as exc:
        raise ScenarioError(f"{source}: agents: {exc}") from None
    prm = make_params(scenario.algorithm, scenario.params)
    law = ALGORITHMS[scenario.algorithm].build(prm)
    st = scenario.stop
    sim = scenario.simulation
    config = SimConfig(
        dt=sim.dt,
        duration=sim.duration,
        record_every=sim.record_every,
        max_speed=sim.max_speed or None,
        max_accel=sim.max_accel or None,
        integrator=sim.integrator,
        safety=sim.safety,
        d_safe=sim.d_safe,
        stop_when_settled=st.when_settled,
        settle=st.rule,
    )
    initial = SwarmState(0.0, q, p)
    world = build_world(scenario)
    if scenario.guidance.on:
        world = World(
            world.obstacles, world.target, guidance_plugin().build(scenario, world, initial)
        )
    return RunSetup(law, initial, world, config)


def guidance_plugin():
    """The ``"guidance"`` plugin (:mod:`flocking.base.plugins`; the navigation room provides it)."""
    from flocking.base.plugins import get

    plugin = get("guidance")
    if plugin is None:
        raise ScenarioError("guidance: no planner is installed (flocking.navigation)")
    return plugin
