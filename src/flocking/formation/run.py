"""Fly a formation scenario in simulation and measure it: the result every front end consumes."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from flocking.formation.localizer import Localizer
from flocking.formation.metrics import flight_metrics, vehicle_obstacle_counts
from flocking.formation.mission import MissionLog, MissionPlan, fly_formation
from flocking.formation.scenario import FormationScenario
from flocking.formation.sim_fleet import SimFleet
from flocking.localization import builtin_layout
from flocking.obstacles import Obstacles
from flocking.quad.fleet import LoopRates, QuadFleet
from flocking.quad.params import preset
from flocking.scenarios.placement import PlacementError, place_agents
from flocking.scenarios.schema import AgentsSpec, ScenarioError
from flocking.trajectory import Trajectory


@dataclass(frozen=True)
class FormationResult:
    """A formation scenario, what the mission saw, the flight's truth and its metrics."""

    scenario: FormationScenario
    plan: MissionPlan
    log: MissionLog
    trajectory: Trajectory
    metrics: dict[str, Any]


SAFETY_ALLOWANCE = 0.3  # [m] tracking error allowed for between a reference and its vehicle


def law_defaults(body_radius: float) -> dict[str, float]:
    """Obstacle distances at a vehicle's scale: the beta term's desired distance ``d'`` and
    FMOA's margin ``r_safe`` are the body radius plus 0.2 m (the flocking defaults, ``0.6 d``
    and 2 m, would hold a vehicle off a slot near an obstacle)."""
    margin = body_radius + 0.2
    return {"d_prime": margin, "r_safe": margin}


def slot_clearance(plan: MissionPlan) -> tuple[float, str]:
    """The least distance [m] from a slot (a vehicle's centre at rest) to an obstacle surface
    at which the plan's guidance can hold a vehicle, and what sets it (the largest of):

    - the body, ``R = plan.body_radius`` (every law): the ball of radius ``R`` about the slot
      must be free;
    - the beta term's desired distance ``d'`` (``fmoa``, ``olfati-saber``): nearer than ``d'``
      the obstacle term pushes the vehicle off its slot (``phi_beta < 0`` for ``z < d_beta``);
    - the safety layer, ``d_safe / 2`` (on, every law but ``capt``): it keeps each reference
      agent that far from an obstacle surface.
    """
    r = float(plan.body_radius)
    needs = [(r, f"the body radius {r:.3g} m")]
    if plan.guidance in ("fmoa", "olfati-saber"):
        d_prime = float(plan.law_params["d_prime"])
        needs.append((d_prime, f"the obstacle distance d' = {d_prime:.3g} m of {plan.guidance}"))
    if plan.d_safe is not None and plan.guidance != "capt":
        half = 0.5 * plan.d_safe
        needs.append((half, f"the safety layer's d_safe / 2 = {half:.3g} m"))
    return max(needs)


def slot_spacing(plan: MissionPlan) -> tuple[float, str]:
    """The least distance [m] between two slots at which the plan's guidance can hold two
    vehicles, and what sets it: the body diameter ``2 R``, and ``d_safe`` with the safety
    layer on (every law but ``capt``)."""
    d = 2.0 * float(plan.body_radius)
    needs = [(d, f"the body diameter {d:.3g} m")]
    if plan.d_safe is not None and plan.guidance != "capt":
        needs.append((float(plan.d_safe), f"the safety layer's d_safe = {plan.d_safe:.3g} m"))
    return max(needs)


def mission_plan(scenario: FormationScenario) -> MissionPlan:
    """The :class:`MissionPlan` of ``scenario`` (shared by simulation and the ground station)."""
    spec = scenario.formation.spec(scenario.vehicles.count)
    g = scenario.guidance
    body = preset(scenario.vehicles.preset)
    diameter = body.diameter
    params = {**law_defaults(body.body_radius), **g.params}
    obstacles = Obstacles.from_lists(3, [(list(c), r) for c, r in scenario.spheres])
    return MissionPlan(
        slots=spec.slots(),
        layers=spec.layers(),
        assignment=scenario.assignment,
        guidance=g.law,
        law_params=params,
        guidance_hz=g.rate,
        obstacles=obstacles,
        max_speed=g.max_speed,
        max_accel=g.max_accel,
        duration=scenario.simulation.duration,
        tolerance=scenario.simulation.tolerance,
        leash=g.leash,
        d_safe=None if g.safety == "off" else (g.d_safe or diameter + SAFETY_ALLOWANCE),
        on_loss=scenario.faults.on_loss,
        lost_radius=body.body_radius,
        body_radius=body.body_radius,
        lost_travel_cap=g.lost_travel_cap or None,
    )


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


def run_formation(scenario: FormationScenario) -> FormationResult:
    """Fly ``scenario`` with simulated quadrotors.

    The starts, the ranging noise and the velocity noise come from one
    ``numpy.random.Generator`` seeded with ``scenario.seed``: the same seed gives the same flight
    for every guidance law.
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
    fleet = SimFleet(
        quads, quads.hover(starts), localizer, scenario.vehicles.velocity_noise, rng,
        sim.monitor_hz, scenario.faults.lose,
    )  # fmt: skip
    plan = mission_plan(scenario)
    log = fly_formation(fleet, plan)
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
    }
    traj = _trajectory(rec, log, localizer, plan.obstacles, params.body_radius)
    return FormationResult(scenario, plan, log, traj, metrics)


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
