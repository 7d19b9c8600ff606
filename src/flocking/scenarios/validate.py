"""Checks that a valid scenario can also run, made before any work starts.

The schema (:mod:`flocking.scenarios.schema`) checks each value on its own; these checks look at
combinations the engine would otherwise accept and then crash on, run forever, or never finish
sensibly. Every refusal is a one-line :class:`~flocking.scenarios.schema.ScenarioError`
``SOURCE: KEY: PROBLEM``.

Decisions (each refused, not warned about):

- ``simulation.duration`` shorter than one step of ``simulation.dt`` (nothing to simulate), or
  more than :data:`MAX_STEPS` steps;
- ``params.d >= params.r``: no neighbour is ever at the lattice distance, so no lattice forms;
- a static target inside an obstacle sphere or behind a wall: the flock can never settle there;
- a coordinate, radius or speed beyond :data:`MAX_COORDINATE` (``1e9`` m or m/s): float64 steps
  of a centimetre are meaningless out there;
- a run whose recorded frames and working arrays would not fit in this machine's physical memory
  (:func:`run_memory_bytes`); the 50-step million-agent example is estimated at 1.7 GB;
- a start region that overlaps an obstacle (as :func:`flocking.scenarios.build.build_run` does);
- with ``[guidance]`` on, a planning grid that would not fit in memory or a destination in no
  free cell of it (the ``"guidance"`` plugin's check, :mod:`flocking.navigation.wiring`).
"""

from __future__ import annotations

import math
import os

import numpy as np

from flocking.scenarios.schema import Scenario, ScenarioError

MAX_STEPS = 10**10
MAX_COORDINATE = 1e9
#: Working memory per agent besides the recording (state, neighbour pairs, law terms), [bytes].
#: Measured: a 400 000-agent, 50-step grid run (4 neighbours each) peaks 208 MB above a
#: 1000-agent one, 520 B per agent of which 330 B are its recorded frames; denser flocks have
#: more neighbour pairs, so the estimate allows 1400 B.
WORK_BYTES_PER_AGENT = 1400


def scenario_param(scenario: Scenario, name: str, default=None):
    """A law parameter of ``scenario``, whether its params are a mapping or a typed object."""
    params = scenario.params
    if isinstance(params, dict):
        return params.get(name, default)
    return getattr(params, name, default)


def physical_memory_bytes() -> int | None:
    """Total physical memory of this machine, or None when the OS does not say."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE")) * int(os.sysconf("SC_PHYS_PAGES"))
    except (AttributeError, OSError, ValueError):
        return None


def n_steps(scenario: Scenario) -> float:
    """Steps of the run, ``duration / dt`` (a float: it may be astronomically large)."""
    return scenario.simulation.duration / scenario.simulation.dt


def run_memory_bytes(scenario: Scenario) -> float:
    """Estimated peak memory of one run, [bytes].

    Recorded frames (positions, velocities, path length, case: ``n (2 dim 8 + 9)`` bytes each,
    ``steps / record_every + 2`` of them, held twice while they are stacked into arrays) plus
    :data:`WORK_BYTES_PER_AGENT` per agent.
    """
    n = float(scenario.agents.count)
    frames = math.floor(round(n_steps(scenario)) / scenario.simulation.record_every) + 2
    per_frame = n * (2 * scenario.dim * 8 + 9)
    return 2.0 * frames * per_frame + n * WORK_BYTES_PER_AGENT


def _gb(x: float) -> str:
    return f"{x / 1e9:.3g} GB"


def _check_magnitudes(s: Scenario, source: str) -> None:
    vectors = [("agents.region[0]", s.agents.region[0]), ("agents.region[1]", s.agents.region[1])]
    vectors.append(("agents.velocity", s.agents.velocity))
    for k, sp in enumerate(s.spheres):
        vectors.append((f"obstacles.spheres[{k}].center", sp.center))
        vectors.append((f"obstacles.spheres[{k}].radius", (sp.radius,)))
    for k, w in enumerate(s.walls):
        vectors.append((f"obstacles.walls[{k}].point", w.point))
    if s.target is not None:
        vectors.append(("target.position", s.target.position))
        vectors.append(("target.velocity", s.target.velocity))
    vectors.append(("agents.velocity_jitter", (s.agents.velocity_jitter,)))
    vectors.append(("simulation.max_speed", (s.simulation.max_speed,)))
    for key, v in vectors:
        if max(abs(float(x)) for x in v) > MAX_COORDINATE:
            raise ScenarioError(
                f"{source}: {key}: beyond {MAX_COORDINATE:.0e} (m or m/s), got {list(v)}"
            )


def _check_target(s: Scenario, source: str) -> None:
    if s.target is None or any(v != 0.0 for v in s.target.velocity):
        return  # a moving target may pass an obstacle; only a static one can be unreachable
    q = np.asarray(s.target.position)
    for k, sp in enumerate(s.spheres):
        if np.linalg.norm(q - np.asarray(sp.center)) < sp.radius:
            raise ScenarioError(
                f"{source}: target.position: {list(s.target.position)} is inside "
                f"obstacles.spheres[{k}] (radius {sp.radius:g} m); the flock can never settle there"
            )
    for k, w in enumerate(s.walls):
        nrm = np.asarray(w.normal) / np.linalg.norm(w.normal)
        if float((q - np.asarray(w.point)) @ nrm) < 0:
            raise ScenarioError(
                f"{source}: target.position: {list(s.target.position)} is behind "
                f"obstacles.walls[{k}]; the flock can never settle there"
            )


def check_runnable(scenario: Scenario, source: str, memory: int | None = None) -> None:
    """Refuse a scenario that validates but cannot run sensibly (see the module doc).

    Parameters
    ----------
    scenario : Scenario
    source : str
        Named in the error.
    memory : int, optional
        Memory budget [bytes]; default the machine's physical memory.

    Raises
    ------
    ScenarioError
    """
    sim = scenario.simulation
    steps = n_steps(scenario)
    if not math.isfinite(steps) or round(steps) < 1:
        raise ScenarioError(
            f"{source}: simulation.duration: shorter than one step of simulation.dt = "
            f"{sim.dt:g} s, got {sim.duration:g}"
        )
    if steps > MAX_STEPS:
        raise ScenarioError(
            f"{source}: simulation.duration: {steps:.3g} steps of simulation.dt = {sim.dt:g} s; "
            f"at most {MAX_STEPS:.0e}"
        )
    d, r = scenario_param(scenario, "d"), scenario_param(scenario, "r")
    if d is not None and r is not None and d >= r:
        raise ScenarioError(
            f"{source}: params.d: the lattice distance must be below the interaction range "
            f"params.r = {r:g} m (no neighbour is ever at distance d), got {d:g}"
        )
    _check_magnitudes(scenario, source)
    _check_target(scenario, source)
    budget = physical_memory_bytes() if memory is None else memory
    need = run_memory_bytes(scenario)
    if budget is not None and need > budget:
        fits = int(budget / (need / scenario.agents.count))
        raise ScenarioError(
            f"{source}: agents.count: {scenario.agents.count} agents over "
            f"{math.floor(round(steps) / sim.record_every) + 2} recorded frames need about "
            f"{_gb(need)}; this machine has {_gb(budget)}, enough for about {fits} agents "
            "with this recording (lower agents.count or raise simulation.record_every)"
        )
    from flocking.scenarios.build import check_region_clear, guidance_plugin

    check_region_clear(scenario, source)
    if scenario.guidance.on:
        guidance_plugin().check(scenario, source, memory)
