"""The plan of a formation mission (:class:`MissionPlan`: everything the mission needs besides
the fleet) and the guidance it builds, shared by the mission (:mod:`flocking.formation.mission`)
and the guidance after a loss (:mod:`flocking.formation.loss_guidance`)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from flocking.formation.assignment import Assignment, assign
from flocking.formation.capt import plan_capt
from flocking.formation.errors import FormationError
from flocking.formation.guidance import (
    LEASH,
    MAX_ACCEL,
    MAX_SPEED,
    CaptGuidance,
    Guidance,
    LawGuidance,
    formation_law,
)
from flocking.formation.link_loss import check_on_loss
from flocking.formation.nav import GLOBAL_MODES, nav_clearance, own_path_guide
from flocking.formation.room import with_walls
from flocking.formation.slots import lattice_report
from flocking.model.obstacles import Obstacles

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
        3D spheres (the truth the flight is judged on).
    room : Obstacles
        The room's floor and ceiling as walls (:mod:`flocking.formation.room`; none: free
        space): every law's guidance keeps clear of them as of the obstacles, with the cameras
        too (they report spheres only); never judged as obstacles. CAPT's open-loop lines
        ignore them, as they ignore the spheres.
    max_speed : float, [m/s]
        Cap on commanded speeds (and CAPT's cruise speed).
    max_accel : float, [m/s^2]
        Acceleration bound of the law's reference and of CAPT.
    leash : float, [m]
        How far a law's reference may run ahead of its vehicle (see :class:`LawGuidance`).
    d_safe : float or None, [m]
        Separation the safety layer keeps between the law's reference agents; None: off (the
        one encoding of "safety off" in the formation wing; a file's ``safety = "off"`` becomes
        it in :meth:`~flocking.formation.scenario.GuidanceTable.safety_distance`).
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
    on_loss : {"hold", "land", "reassign"}
        What the others do when a vehicle is lost: hold where they are, land, or take new
        slots and fly on (see the module docstring).
    loss_hold : float or None, [s]
        With ``"hold"``: how long the others hold after a loss before the mission ends (it may
        run past ``duration``); None: to the end of ``duration``.
    lost_radius : float, [m]
        A lost vehicle's sphere at the instant it was last seen: the vehicle's radius.
    lost_travel_cap : float or None, [m]
        Largest growth of a lost vehicle's sphere; None: ``s0 lost_coast + s0^2 / (2
        max_accel) + leash`` for its last reported speed ``s0``
        (:func:`~flocking.formation.link_loss.default_travel_cap`).
    lost_coast : float, [s]
        How long a lost vehicle may fly on at its last velocity before it brakes (an
        ArduCopter: GUID_TIMEOUT; the simulated formation's vehicles: 0).
    body_radius : float, [m]
        The vehicles' body radius (``QuadParams.body_radius``), for the log's clearances.
    perceive : bool
        The guidance avoids only the obstacles the fleet's cameras report
        (``fleet.perceived_obstacles()``, read at every guidance step); ``obstacles`` are then
        the truth the flight is judged on, never given to the guidance.
    global_guidance : {"off", "per-agent"}
        ``"per-agent"``: each vehicle's law steers at its own path to its slot, planned in 3D
        round ``obstacles`` (:mod:`flocking.formation.nav`); ``"off"``: straight at the slot.
    nav_resolution : float, [m]
        Cell side of that plan's grid.
    nav_margin : float, [m]
        The grid reaches this far beyond the starts, the slots and the spheres.
    """

    slots: FloatArray
    layers: NDArray[np.intp]
    assignment: str = "paper"
    guidance: str = "fmoa"
    law_params: dict = field(default_factory=dict)
    guidance_hz: float = 50.0
    obstacles: Obstacles = field(default_factory=lambda: Obstacles.none(3))
    room: Obstacles = field(default_factory=lambda: Obstacles.none(3))
    max_speed: float = MAX_SPEED
    max_accel: float = MAX_ACCEL
    leash: float = LEASH
    d_safe: float | None = None
    duration: float = 30.0
    tolerance: float = 0.1
    hold: float = 5.0
    stop_when_held: bool = False
    takeoff_altitude: FloatArray | None = None
    takeoff_timeout: float = 20.0
    land: bool = False
    land_timeout: float = 30.0
    on_loss: str = "hold"
    loss_hold: float | None = None
    lost_radius: float = 0.25
    lost_travel_cap: float | None = None
    lost_coast: float = 0.0
    body_radius: float = 0.0
    perceive: bool = False
    global_guidance: str = "off"
    nav_resolution: float = 0.2
    nav_margin: float = 1.0

    def __post_init__(self) -> None:
        check_on_loss(self.on_loss, "on_loss")
        if self.global_guidance not in GLOBAL_MODES:
            raise FormationError(
                f"global_guidance: must be one of {', '.join(GLOBAL_MODES)}, "
                f"got {self.global_guidance!r}"
            )
        if self.global_guidance != "off" and self.perceive:
            raise FormationError(
                "global_guidance: plans round the obstacles it is given; with perceive the "
                "guidance is given none at the start (use one or the other)"
            )
        for name in ("nav_resolution", "nav_margin"):
            v = getattr(self, name)
            if not (np.isfinite(v) and (v > 0 if name == "nav_resolution" else v >= 0)):
                raise FormationError(f"{name}: must be a finite length > 0 [m], got {v!r}")
        for name in ("loss_hold", "lost_travel_cap", "lost_coast"):
            v = getattr(self, name)
            if v is not None and not (np.isfinite(v) and v >= 0):
                raise FormationError(f"{name}: must be a finite time/length >= 0, got {v!r}")
        if not (np.isfinite(self.lost_radius) and self.lost_radius >= 0):
            raise FormationError(f"lost_radius: must be >= 0 [m], got {self.lost_radius!r}")


def law_guidance(
    plan: MissionPlan,
    goals: FloatArray,
    law: str,
    lattice: bool = True,
    overrides=None,
    starts: FloatArray | None = None,
) -> LawGuidance:
    """The guidance of law ``law`` towards ``goals`` (m, 3) [m], with the plan's bounds.

    ``lattice`` False turns off the lattice test of the slots (the hold after a loss);
    ``overrides`` go over the plan's ``law_params``. With ``plan.global_guidance`` on and the
    vehicles' ``starts`` (m, 3) [m] given, each vehicle follows its own planned path to its
    goal (:func:`flocking.formation.nav.own_path_guide`).
    """
    report = lattice_report(plan.slots)
    params = {**plan.law_params, **(overrides or {})}
    built = formation_law(law, report.spacing, lattice and report.is_lattice, params)
    guide = None
    if plan.global_guidance != "off" and starts is not None:
        clear = nav_clearance(plan.body_radius, params, plan.d_safe)
        guide = own_path_guide(
            starts, goals, with_walls(plan.obstacles, plan.room), clear, plan.nav_resolution,
            plan.nav_margin,
        )  # fmt: skip
    return LawGuidance(
        built, goals, plan.obstacles, 1.0 / plan.guidance_hz, plan.max_speed, plan.leash,
        plan.max_accel, plan.d_safe, guide, plan.room,
    )  # fmt: skip


def make_guidance(plan: MissionPlan, q0: FloatArray, t0: float) -> tuple[Guidance, Assignment]:
    """The guidance of ``plan`` for vehicles observed at ``q0`` (n, 3) [m] at ``t0`` [s]."""
    if plan.guidance == "capt":
        capt = plan_capt(
            q0, plan.slots, plan.max_speed, plan.max_accel, t0=t0, objective=_capt_objective(plan)
        )
        return CaptGuidance(capt), capt.assignment
    chosen = assign(q0, plan.slots, plan.assignment, plan.layers)
    return law_guidance(plan, chosen.goals(plan.slots), plan.guidance, starts=q0), chosen


def _capt_objective(plan: MissionPlan) -> str:
    # CAPT's guarantee holds for the sum of squares; the paper rule has no CAPT form
    return "sumsq" if plan.assignment == "paper" else plan.assignment


__all__ = ["MissionPlan", "law_guidance", "make_guidance"]
