"""Fly a formation scenario in simulation and measure it: the result every front end consumes."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from flocking.formation.localizer import Localizer
from flocking.formation.metrics import flight_metrics, vehicle_obstacle_counts
from flocking.formation.mission import MissionLog, MissionPlan, fly_formation
from flocking.formation.model_fleet import ModelFleet
from flocking.formation.room import room_clearance
from flocking.formation.scenario import FormationScenario
from flocking.formation.scenario_plan import mission_plan
from flocking.localization import builtin_layout
from flocking.model.obstacles import Obstacles
from flocking.model.trajectory import Trajectory
from flocking.quad.fleet import LoopRates, QuadFleet
from flocking.quad.params import preset
from flocking.scenarios.placement import PlacementError, place_agents
from flocking.scenarios.schema import AgentsSpec, ScenarioError


@dataclass(frozen=True)
class FormationResult:
    """A formation scenario, what the mission saw, the flight's truth and its metrics."""

    scenario: FormationScenario
    plan: MissionPlan
    log: MissionLog
    trajectory: Trajectory
    metrics: dict[str, Any]
    perception: Any = None  # PerceptionLog with [perception] camera = "on"


def start_positions(scenario: FormationScenario, rng: np.random.Generator) -> np.ndarray:
    """Hover positions (n, 3) [m], uniform in the start region at the minimum separation."""
    v = scenario.vehicles
    spec = AgentsSpec(
        count=v.count, region=v.region, min_separation=v.min_separation, velocity=(0.0,) * 3
    )
    try:
        q, _ = place_agents(spec, rng)
    except PlacementError as exc:
        msg = str(exc).replace("agents.", "vehicles.")  # the formation file's key names
        raise ScenarioError(f"{scenario.name}: vehicles: {msg}") from None
    return q


def run_formation(scenario: FormationScenario, observer=None) -> FormationResult:
    """Fly ``scenario`` with simulated quadrotors.

    The starts, the ranging noise and the velocity noise come from one
    ``numpy.random.Generator`` seeded with ``scenario.seed``: the same seed gives the same flight
    for every guidance law.

    ``observer`` (a live page, :class:`flocking.ui.sim_live.SimFeed`): ``flying(fleet, plan)``
    once the fleet exists returns the fleet to fly (it must only watch: the flight is the same
    with or without it), ``stopped()`` at the end.
    """
    rng = np.random.default_rng(scenario.seed)
    starts = start_positions(scenario, rng)
    params = preset(scenario.vehicles.preset)
    sim = scenario.simulation
    quads = QuadFleet(params, rates=_rates(sim.physics_hz))
    loc = scenario.localization
    localizer = None
    if loc.enabled:
        layout = builtin_layout(loc.layout).with_sigma(loc.sigma)
        localizer = Localizer(layout, loc.estimator, loc.rate, rng)
    cameras = _cameras(scenario)
    fleet = ModelFleet(
        quads, quads.hover(starts), localizer, scenario.vehicles.velocity_noise, rng,
        sim.monitor_hz, scenario.faults.lose, cameras,
    )  # fmt: skip
    plan = mission_plan(scenario)
    flown = fleet if observer is None else observer.flying(fleet, plan)
    try:
        log = fly_formation(flown, plan)
    finally:
        if observer is not None:
            observer.stopped()
    rec = fleet.record.arrays()
    keep = rec["t"] >= log.t_start - 1e-9  # the mission, from the assignment on
    rec = {k: v[keep] for k, v in rec.items()}
    metrics = flight_metrics(
        rec["t"], rec["q"], rec["p"], rec["att"], log.goals_at(rec["t"]), plan.obstacles,
        params.diameter, plan.tolerance, rec["q_est"] if localizer is not None else None,
    )  # fmt: skip
    metrics = {
        "scenario": scenario.name,
        "guidance": plan.guidance,
        "seed": scenario.seed,
        "preset": scenario.vehicles.preset,
        "assignment_objective": log.assignment.objective,
        "assignment_value": float(log.assignment.value),
        **assignment_loss(starts, log, plan.slots, localizer is not None),
        "time_reached_observed": log.t_reached,
        "localization": loc.enabled,
        **metrics,
        "on_loss": plan.on_loss,
        **log.loss_metrics(rec["t"], rec["q"], plan.tolerance),
        "perception_camera": scenario.perception.camera,
        "room": scenario.room,
        "room_min_clearance": room_clearance(rec["q"], plan.room, params.body_radius),
        "global_guidance": plan.global_guidance,
        **log.planning_metrics(),
    }
    if cameras is not None:
        from flocking.perception.loop_metrics import perception_metrics

        metrics.update(perception_metrics(cameras.log, plan.obstacles, log.t_start))
        metrics["perception_delay"] = cameras.delay
    traj = _trajectory(rec, log, localizer, plan.obstacles, params.body_radius)
    return FormationResult(
        scenario, plan, log, traj, metrics, None if cameras is None else cameras.log
    )


def _cameras(scenario: FormationScenario):
    """One camera per vehicle in the paper room with the scenario's spheres, or None
    (``[perception] camera = "off"``). Their noise has its own generator, seeded by the
    scenario's seed, so the flight's own stream is that of the same seed without cameras."""
    pt = scenario.perception
    if pt.camera != "on":
        return None
    from flocking.perception.fleet import CameraFleet
    from flocking.perception.scene import Scene

    scene = Scene.room(spheres=[(tuple(c), r) for c, r in scenario.spheres])
    rng = np.random.default_rng([scenario.seed, 19])
    return CameraFleet(
        pt.spec, scene, scenario.vehicles.count, rng, delay=pt.delay, margin=pt.margin
    )


def assignment_loss(
    starts: np.ndarray, log: MissionLog, slots: np.ndarray, estimated: bool
) -> dict[str, float]:
    """The chosen assignment's total distance against the least any assignment could fly,
    both from the true starts (so ``assignment_loss >= 1``).

    With ``estimated`` (WSN positions in the loop) also the assignment's own loss on the
    positions the mission saw (``*_estimated``): what it lost by its rule, apart from what
    the estimates cost.

    Parameters
    ----------
    starts : (n, 3) ndarray, [m]
        True hover positions.
    log : MissionLog
        ``log.assignment`` (the permutation) and ``log.q_assigned`` (what it was chosen from).
    slots : (n, 3) ndarray, [m]
    estimated : bool
    """
    from flocking.formation.assignment import optimal_assignment

    perm = log.assignment.permutation
    out = {}
    variants = [("", starts)]
    if estimated and log.q_assigned is not None:
        variants.append(("_estimated", log.q_assigned))
    for suffix, q0 in variants:
        total = float(np.linalg.norm(q0 - slots[perm], axis=1).sum())
        best = optimal_assignment(q0, slots, "sum").total
        out[f"assignment_total_distance{suffix}"] = total
        out[f"assignment_optimal_total{suffix}"] = float(best)
        out[f"assignment_loss{suffix}"] = total / best if best > 0 else 1.0
    return out


def _rates(physics_hz: int) -> LoopRates:
    default = LoopRates()
    if physics_hz == default.physics_hz:
        return default
    return LoopRates(physics_hz, default.rate_hz, default.attitude_hz, default.position_hz)


def _trajectory(
    rec: dict, log: MissionLog, localizer: Localizer | None, obstacles: Obstacles, body: float
) -> Trajectory:
    t, q, p = rec["t"], rec["q"], rec["p"]
    min_clearance, inside = vehicle_obstacle_counts(q, obstacles, body)
    step_len = np.linalg.norm(np.diff(q, axis=0), axis=2)
    path = np.concatenate([np.zeros((1, q.shape[1])), np.cumsum(step_len, axis=0)])
    channels = {
        "goal_q": log.goals_at(t),
        "att": rec["att"],
        "rotor": rec["rotor"],
        "ok": rec["ok"],
    }
    if localizer is not None:
        channels["q_est"] = rec["q_est"]
    return Trajectory(
        t=t, q=q, p=p, path=path, labels=None, target_q=None, target_p=None,
        stop_reason="duration", dt=float(t[1] - t[0]) if len(t) > 1 else 0.0,
        min_clearance_steps=min_clearance, inside_steps=inside, channels=channels,
    )  # fmt: skip
