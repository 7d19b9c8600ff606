"""The formation mission of the paper's Sec. 5.3, written once against the :class:`Fleet`
protocol, so that simulation and flight run the same code.

The steps, as the paper gives them: all vehicles hover; the station reads their positions (WSN
estimates); it chooses the slots (the paper's front-then-layers rule, or an optimal assignment);
it sends each vehicle its destination, and each flies there by the guidance law; the formation
is held; then (optionally) every vehicle lands.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from flocking.formation.assignment import Assignment, assign
from flocking.formation.capt import plan_capt
from flocking.formation.fleet import Fleet, FleetError
from flocking.formation.guidance import CaptGuidance, Guidance, LawGuidance, formation_law
from flocking.formation.slots import lattice_report
from flocking.obstacles import Obstacles

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class MissionPlan:
    """Everything the mission needs besides the fleet.

    Attributes
    ----------
    slots : (n, 3) ndarray, [m]
        World-frame slots (room ENU).
    layers : (n,) ndarray of int
        Layer of each slot (0 = front), for the paper's assignment rule.
    assignment : {"paper", "sum", "sumsq", "bottleneck"}
    guidance : {"fmoa", "olfati-saber", "direct", "capt"}
    law_params : dict
        Overrides of the law's parameters (``c1_gamma``, ``r_safe``, ...).
    guidance_hz : float, [Hz]
    obstacles : Obstacles
        3D spheres.
    max_speed : float, [m/s]
        Cap on commanded speeds (and CAPT's cruise speed).
    max_accel : float, [m/s^2]
        Acceleration bound of the law's reference and of CAPT.
    leash : float, [m]
        How far a law's reference may run ahead of its vehicle (see :class:`LawGuidance`).
    d_safe : float or None, [m]
        Separation the safety layer keeps between the law's reference agents; None: off.
    duration : float, [s]
        Time from the assignment to the end of the mission (transit and hold).
    tolerance : float, [m]
        Formation RMS under which the formation counts as reached.
    hold : float, [s]
        With ``stop_when_held``: how long the formation must stay reached before the mission
        ends early.
    stop_when_held : bool
    takeoff_altitude : (n,) ndarray or None, [m]
        Climb to these altitudes first (a fleet already hovering does nothing).
    takeoff_timeout, land_timeout : float, [s]
    land : bool
        Land every vehicle at the end.
    on_loss : {"hold", "land"}
        What the others do when a vehicle is lost: hold where they are, or land.
    """

    slots: FloatArray
    layers: NDArray[np.intp]
    assignment: str = "paper"
    guidance: str = "fmoa"
    law_params: dict = field(default_factory=dict)
    guidance_hz: float = 50.0
    obstacles: Obstacles = field(default_factory=lambda: Obstacles.none(3))
    max_speed: float = 2.0
    max_accel: float = 2.0
    leash: float = 0.5
    d_safe: float | None = None
    duration: float = 40.0
    tolerance: float = 0.1
    hold: float = 5.0
    stop_when_held: bool = False
    takeoff_altitude: FloatArray | None = None
    takeoff_timeout: float = 20.0
    land: bool = False
    land_timeout: float = 30.0
    on_loss: str = "hold"


@dataclass(frozen=True)
class MissionLog:
    """What the mission saw and decided, at the guidance rate.

    Attributes
    ----------
    t : (K,) ndarray, [s]
    q : (K, n, 3) ndarray, [m]
        Observed positions (WSN estimates when localization is on).
    goals : (n, 3) ndarray, [m]
        Each vehicle's slot.
    labels : (K, n) ndarray of int8 or None
        The law's labels (FMOA's cases) at each guidance step.
    assignment : Assignment
    t_start : float, [s]
        When the slots were assigned and the transit began.
    t_reached : float or None, [s]
        When the observed formation RMS fell below ``tolerance`` (with ``stop_when_held``: the
        start of the last stretch below it).
    lost : tuple of int
        Vehicles that stopped being ``ok`` during the transit (it ended there).
    """

    t: FloatArray
    q: FloatArray
    goals: FloatArray
    labels: NDArray[np.int8] | None
    assignment: Assignment
    t_start: float
    t_reached: float | None
    lost: tuple[int, ...] = ()


def make_guidance(plan: MissionPlan, q0: FloatArray, t0: float) -> tuple[Guidance, Assignment]:
    """The guidance of ``plan`` for vehicles observed at ``q0`` (n, 3) [m] at ``t0`` [s]."""
    if plan.guidance == "capt":
        capt = plan_capt(
            q0, plan.slots, plan.max_speed, plan.max_accel, t0=t0, objective=_capt_objective(plan)
        )
        return CaptGuidance(capt), capt.assignment
    chosen = assign(q0, plan.slots, plan.assignment, plan.layers)
    report = lattice_report(plan.slots)
    law = formation_law(plan.guidance, report.spacing, report.is_lattice, plan.law_params)
    goals = chosen.goals(plan.slots)
    guidance = LawGuidance(
        law, goals, plan.obstacles, 1.0 / plan.guidance_hz, plan.max_speed, plan.leash,
        plan.max_accel, plan.d_safe,
    )  # fmt: skip
    return guidance, chosen


def _capt_objective(plan: MissionPlan) -> str:
    # CAPT's guarantee holds for the sum of squares; the paper rule has no CAPT form
    return "sumsq" if plan.assignment == "paper" else plan.assignment


def formation_rms(q: FloatArray, goals: FloatArray) -> float:
    """Root mean square distance of vehicles ``q`` (n, 3) from their slots, [m]."""
    return float(np.sqrt(np.mean(np.sum((q - goals) ** 2, axis=1))))


def fly_formation(fleet: Fleet, plan: MissionPlan) -> MissionLog:
    """Fly ``plan`` with ``fleet``: take off (or hover), assign, transit, hold, land.

    The guidance runs on deadlines ``t_start + k / guidance_hz``, so a slow step on a wall-clock
    fleet does not stretch the mission. A vehicle that is not ``ok`` (lost, landed) ends the
    transit: the others hold where they are (``on_loss = "hold"``) or every vehicle lands
    (``"land"``). Whatever ends the mission, an error or Ctrl-C included, the last command is a
    position-only hold (no velocity or acceleration feed-forward left in force).
    """
    if plan.takeoff_altitude is not None:
        fleet.takeoff(plan.takeoff_altitude, plan.takeoff_timeout)
    obs = fleet.observe()
    if not obs.ok.all():
        raise FleetError(f"no position for vehicles {np.flatnonzero(~obs.ok).tolist()}")
    guidance, chosen = make_guidance(plan, obs.q, obs.t)
    goals = chosen.goals(plan.slots)
    dt = 1.0 / plan.guidance_hz
    t_start = obs.t
    steps = int(round(plan.duration * plan.guidance_hz))
    ts, qs, labels = [], [], []
    t_reached = None
    lost: list[int] = []
    try:
        for k in range(steps):
            fleet.wait_until(t_start + k * dt)
            obs = fleet.observe()
            ts.append(obs.t)
            qs.append(obs.q)
            if not obs.ok.all():
                lost = np.flatnonzero(~obs.ok).tolist()
                labels.append(labels[-1] if labels else None)
                break
            setpoint, lab = guidance.setpoints(obs.t, obs.q, obs.p)
            fleet.command(setpoint)
            labels.append(lab)
            reached = formation_rms(obs.q, goals) < plan.tolerance
            if reached and t_reached is None:
                t_reached = obs.t
            if not reached and plan.stop_when_held:
                t_reached = None
            if plan.stop_when_held and t_reached is not None and obs.t - t_reached >= plan.hold:
                break
    finally:
        fleet.hold()
    if plan.land or (lost and plan.on_loss == "land"):
        fleet.land(plan.land_timeout)
    lab_arr = None if not labels or labels[0] is None else np.stack(labels).astype(np.int8)
    return MissionLog(
        np.array(ts), np.stack(qs), goals, lab_arr, chosen, t_start, t_reached, tuple(lost)
    )
