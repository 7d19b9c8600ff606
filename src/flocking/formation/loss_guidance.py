"""What the others fly after a vehicle is lost (the ``hold`` and ``reassign`` policies of
:func:`flocking.formation.mission.fly_formation`): their guidance, the lost vehicles' spheres
as the guidance sees them, and a setpoint for the remaining vehicles widened to the fleet."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from flocking.formation.assignment import Assignment
from flocking.formation.guidance import LawGuidance
from flocking.formation.link_loss import (
    LostSpheres,
    lost_spheres,
    remaining_slots,
    slot_clearance,
)
from flocking.formation.plan import MissionPlan, law_guidance
from flocking.quad.setpoint import Setpoint

FloatArray = NDArray[np.float64]


def after_loss_law(plan: MissionPlan) -> str:
    """The law the remaining vehicles fly after a loss: the plan's, FMOA for ``capt``."""
    return "fmoa" if plan.guidance == "capt" else plan.guidance


def hold_guidance(plan: MissionPlan, hold_at: FloatArray) -> LawGuidance:
    """The others' guidance after a ``"hold"`` loss: goals where they are, alpha term off."""
    return law_guidance(
        plan, hold_at, after_loss_law(plan), False, {"c1_alpha": 0.0, "c2_alpha": 0.0}
    )


def reassign_guidance(
    plan: MissionPlan, q: FloatArray, spheres: LostSpheres
) -> tuple[LawGuidance, NDArray[np.intp], Assignment]:
    """New slots and guidance for the remaining vehicles observed at ``q`` (m, 3) [m]; slots
    the lost ``spheres`` cover at full size are left out while others remain."""
    keep_off = max(
        plan.law_params.get("d_prime", 0.0), 0.5 * (plan.d_safe or 0.0), plan.lost_radius
    )
    clear = slot_clearance(plan.slots, spheres, keep_off)
    slot_of, chosen = remaining_slots(q, plan.slots, plan.layers, plan.assignment, clear)
    guidance = law_guidance(plan, plan.slots[slot_of], after_loss_law(plan), starts=q)
    return guidance, slot_of, chosen


def spheres_of(
    plan: MissionPlan, gone: NDArray[np.bool_], obs, cmd_v: FloatArray, lead: float = 0.0
) -> LostSpheres:
    """The lost vehicles' spheres, each bounding where it can be by now plus ``lead`` [s].

    Parameters
    ----------
    plan : MissionPlan
    gone : (n,) bool ndarray
        The lost vehicles.
    obs : Observation
        Their last positions (n, 3) [m], velocities (n, 3) [m/s] and ages (n,) [s].
    cmd_v : (n, 3) ndarray, [m/s]
        The velocities last commanded: a lost vehicle flies on at the faster of it and its reported
        velocity.
    lead : float, [s]
        How far ahead the spheres are grown (see :func:`sphere_lead`).

    Returns
    -------
    LostSpheres
    """
    # a lost vehicle flies on at its last commanded velocity (GUID_TIMEOUT), which exceeds its
    # reported one while it accelerates: the bound takes the faster of the two
    faster = np.linalg.norm(cmd_v, axis=1) > np.nan_to_num(np.linalg.norm(obs.p, axis=1))
    p = np.where(faster[:, None], cmd_v, obs.p)
    return lost_spheres(
        gone, obs.q, p, obs.age + lead, plan.lost_radius, plan.max_speed, plan.max_accel,
        plan.lost_travel_cap, plan.leash, plan.lost_coast,
    )  # fmt: skip


def sphere_lead(plan: MissionPlan) -> float:
    """How far ahead [s] the guidance sees a lost vehicle's sphere:
    ``max_speed / max_accel + leash / max_speed``, the time another vehicle needs to reach full
    speed away from it plus the time to make up the lag of up to ``leash`` behind its
    reference. Without the second term a holding vehicle's body was measured inside a sphere
    growing over it (by up to 9 cm, formation-same-height, 3 m cap, seeds 0-2)."""
    return plan.max_speed / plan.max_accel + plan.leash / plan.max_speed


def widen_setpoint(sp: Setpoint, rows: NDArray[np.intp], q: FloatArray) -> Setpoint:
    """The setpoint of the vehicles ``rows`` as one for all n; the others get a position-only
    hold at ``q`` (ignored while they are not ``ok``)."""
    n = len(q)
    pos, vel, acc = np.array(q, dtype=float), np.full((n, 3), np.nan), np.full((n, 3), np.nan)
    pos[rows] = sp.position
    if sp.velocity is not None:
        vel[rows] = sp.velocity
    if sp.acceleration is not None:
        acc[rows] = sp.acceleration
    return Setpoint(position=pos, velocity=vel, acceleration=acc)
