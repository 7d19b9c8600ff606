"""From a formation scenario to its mission plan, and the clearances its slots need.

Kept apart from :mod:`flocking.formation.scenario` (which checks a scenario's slots with
:func:`slot_clearance` and :func:`slot_spacing` while it reads the file) and from
:mod:`flocking.formation.run` (which flies it), so that neither imports the other.
"""

from __future__ import annotations

from typing import Any

from flocking.formation.plan import MissionPlan
from flocking.formation.room import room_walls
from flocking.model.obstacles import Obstacles
from flocking.quad.params import preset

SAFETY_ALLOWANCE = 0.3  # [m] tracking error allowed for between a reference and its vehicle


def law_defaults(body_radius: float) -> dict[str, float]:
    """Obstacle distances at a vehicle's scale: the beta term's desired distance ``d'`` and
    FMOA's margin ``r_safe`` are the body radius plus 0.2 m (the flocking defaults, ``0.6 d``
    and 2 m, would hold a vehicle off a slot near an obstacle)."""
    margin = body_radius + 0.2
    return {"d_prime": margin, "r_safe": margin}


def slot_clearance(plan: MissionPlan) -> tuple[float, str]:
    """The least distance [m] from a slot to an obstacle surface that the guidance can hold.

    The slot is a vehicle's centre at rest; returns the distance and what sets it (the largest
    of):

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


def mission_plan(scenario: Any) -> MissionPlan:
    """The :class:`MissionPlan` of ``scenario``, a
    :class:`~flocking.formation.scenario.FormationScenario` (shared by simulation and the ground
    station)."""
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
        room=room_walls(scenario.room),
        max_speed=g.max_speed,
        max_accel=g.max_accel,
        duration=scenario.simulation.duration,
        tolerance=scenario.simulation.tolerance,
        leash=g.leash,
        d_safe=g.safety_distance(diameter, SAFETY_ALLOWANCE),
        on_loss=scenario.faults.on_loss,
        lost_radius=body.body_radius,
        body_radius=body.body_radius,
        lost_travel_cap=g.travel_cap(),
        perceive=scenario.perception.camera == "on",
        global_guidance=g.global_,
        nav_resolution=g.resolution,
        nav_margin=g.margin,
    )


__all__ = ["SAFETY_ALLOWANCE", "law_defaults", "mission_plan", "slot_clearance", "slot_spacing"]
