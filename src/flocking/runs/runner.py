"""Run a resolved scenario and measure it: the result object every front end consumes."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from flocking.engine.simulation import ProgressFn, simulate
from flocking.model.metrics import FrameMetrics, frame_metrics, summary
from flocking.model.trajectory import Trajectory
from flocking.model.world import World
from flocking.scenarios import Scenario, build_run


@dataclass(frozen=True)
class RunResult:
    """A scenario, its trajectory and its metrics."""

    scenario: Scenario
    world: World
    trajectory: Trajectory
    frames: FrameMetrics
    metrics: dict[str, Any]


def run_scenario(
    scenario: Scenario, progress: ProgressFn | None = None, source: str = "scenario"
) -> RunResult:
    """Simulate ``scenario`` and compute its metrics."""
    setup = build_run(scenario, source)
    traj = simulate(setup.law, setup.initial, setup.world, setup.config, progress)
    frames = frame_metrics(traj, setup.world.obstacles, setup.config.settle)
    metrics = summary(traj, setup.world.obstacles, setup.config.settle, frames)
    sim = scenario.simulation
    metrics = {
        "scenario": scenario.name,
        "algorithm": scenario.algorithm,
        "seed": scenario.seed,
        "safety": sim.safety,
        "d_safe": sim.d_safe,
        "integrator": sim.integrator,
        **metrics,
    }
    stats = getattr(setup.world.guide, "stats", None)
    if stats is not None and hasattr(stats, "as_metrics"):
        metrics.update(stats.as_metrics())  # planning wall time and re-plans of a guided run
    return RunResult(scenario, setup.world, traj, frames, metrics)
