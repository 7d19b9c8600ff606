"""Guidance: from what the vehicles report to the setpoints a GUIDED-mode autopilot takes.

A formation is this project's flocking laws with per-agent goals, not a new law: each vehicle's
gamma-agent is its own slot (``Target`` of shape ``(n, 3)``), the alpha term keeps the group
apart and together, and FMOA turns vehicles round obstacles (3D spheres). Guidance runs at its
own rate, on the positions and velocities the mission observes (WSN estimates when localization
is on), and hands the cascade a :class:`~flocking.quad.setpoint.Setpoint`:

- the law (eq. 1 with per-agent goals, then FMOA's redirect) flies a reference of
  double-integrator agents, one per vehicle (:class:`LawGuidance`), whose position, velocity and
  acceleration are the targets (MAVLink's ``type_mask`` 3520 plus acceleration);
- ``capt``: the synchronised straight lines of CAPT (Turpin, Michael & Kumar 2014) sampled at
  the mission's clock, open loop, the guaranteed collision-free reference (no obstacles).

Laws (``[guidance] law``):

- ``fmoa`` and ``olfati-saber``: the registered laws, 3D, with the alpha lattice distance ``d``
  set to the slot table's nearest spacing. When the table is not an alpha-lattice (the literal
  table, layered tables) the alpha term is made repulsive-only by setting ``r = d``: with
  ``r_alpha = d_alpha`` the bump cuts ``phi_alpha`` off exactly where it would turn attractive
  (Olfati-Saber 2006, eq. 15), so it only keeps vehicles apart.
- ``direct``: the gamma term alone (``c1_alpha = c2_alpha = 0``, no beta term): straight to the
  slot.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from flocking.algorithms import FMOA, FMOAParams, OlfatiSaber, OlfatiSaberParams
from flocking.algorithms.base import FlockingLaw
from flocking.engine.plant import DoubleIntegrator
from flocking.engine.safety import SafetyFilter
from flocking.engine.stepper import Stepper
from flocking.formation.capt import CaptPlan
from flocking.formation.room import with_walls
from flocking.model.obstacles import Obstacles
from flocking.model.world import GoalProvider, SwarmState, Target, World
from flocking.quad.setpoint import Setpoint

FloatArray = NDArray[np.float64]

LAWS = ("fmoa", "olfati-saber", "direct", "capt")
# the reference's limits: their one definition (MissionPlan and the scenario's [guidance] read
# these)
MAX_SPEED = 2.0  # [m/s] WPNAV_SPEED
MAX_ACCEL = 3.0  # [m/s^2] WPNAV_ACCEL
LEASH = 0.5  # [m]


class Guidance(Protocol):
    """Setpoints for all vehicles from their observed state."""

    def setpoints(self, t: float, q: FloatArray, p: FloatArray) -> tuple[Setpoint, NDArray | None]:
        """The setpoint at mission time ``t`` [s] for vehicles observed at ``q``, ``p`` (n, 3),
        and the law's labels (n,) or None."""
        ...


class LawGuidance:
    """A flocking law with one goal per vehicle (its slot), flying a reference at the guidance
    rate that the vehicles track.

    The law acts on a *reference*: double-integrator agents (the paper's model) stepped by
    :class:`~flocking.engine.stepper.Stepper` at the guidance period, started at the vehicles'
    observed
    positions and velocities. Each vehicle gets its reference's position, velocity and
    acceleration as targets. Feeding the law's accelerations to the vehicles directly does not
    work: its velocity feedback (``c2_alpha``, ``c2_gamma``, several per second) closed through
    the cascade's lag oscillates (measured: 1 m/s swings on the Iris preset). A reference that
    runs away from its vehicle is pulled back to within ``leash`` of the observed position, so
    the law never steers agents that are not where the vehicles are.

    Parameters
    ----------
    law : FlockingLaw
    goals : (n, 3) ndarray, [m]
        Each vehicle's slot.
    obstacles : Obstacles
        3D spheres.
    dt : float, [s]
        Guidance period.
    max_speed : float, [m/s]
        Cap on the reference speed (the autopilot's WPNAV_SPEED / MPC_XY_VEL_MAX).
    leash : float, [m]
        Largest distance between a reference agent and its vehicle's observed position.
    max_accel : float or None, [m/s^2]
        Cap on the reference's acceleration (the autopilot's WPNAV_ACCEL), so the vehicles are
        asked for what they can fly.
    d_safe : float or None, [m]
        The safety layer on the reference (:mod:`flocking.engine.safety`): no two reference agents
        closer than ``d_safe``, none closer than ``d_safe / 2`` to an obstacle; None: off.
    guide : GoalProvider or None
        Global guidance (``World.guide``): each reference agent's navigation target instead of
        its slot (:class:`~flocking.navigation.own_paths.OwnPathGuide`); None: the slots.
    room : Obstacles or None
        The room's floor and ceiling as walls (:mod:`flocking.formation.room`), kept clear of
        as the obstacles are (the beta term, the safety layer), and added to every set of
        obstacles :meth:`set_obstacles` is given (the cameras report spheres only); None: no
        room.
    """

    def __init__(
        self,
        law: FlockingLaw,
        goals: FloatArray,
        obstacles: Obstacles,
        dt: float,
        max_speed: float = MAX_SPEED,
        leash: float = LEASH,
        max_accel: float | None = None,
        d_safe: float | None = None,
        guide: GoalProvider | None = None,
        room: Obstacles | None = None,
    ) -> None:
        self.law = law
        self.goals = np.asarray(goals, dtype=float)
        self.guide = guide
        self.room = Obstacles.none(3) if room is None else room
        self.world = World(
            with_walls(obstacles, self.room), Target(self.goals, np.zeros_like(self.goals)), guide
        )
        self.dt = float(dt)
        safety = None if d_safe is None else SafetyFilter(d_safe=d_safe, max_speed=max_speed)
        self.plant = DoubleIntegrator(
            max_speed=max_speed,
            integrator="implicit-damping",
            velocity_filter=safety,
            max_accel=max_accel,
        )
        self.leash = float(leash)
        self.stepper: Stepper | None = None

    def set_obstacles(self, obstacles: Obstacles) -> None:
        """Fly among ``obstacles`` (3D spheres) from the next step on: obstacles that change
        over time, such as a lost vehicle's growing sphere. The beta term and the safety layer
        see them at once; a reference agent already inside one is pushed out (the safety
        layer's barrier never lets its clearance shrink). The same obstacles again change
        nothing (the neighbour lists stay valid). The room's walls are added to them."""
        obstacles = with_walls(obstacles, self.room)
        if obstacles.same_as(self.world.obstacles):
            return
        self.world = World(obstacles, self.world.target, self.guide)
        if self.stepper is not None:
            self.stepper.replace_world(self.world)

    def setpoints(self, t: float, q: FloatArray, p: FloatArray) -> tuple[Setpoint, NDArray | None]:
        """Step the reference to one guidance period past ``t``; its state is the setpoint.

        Parameters
        ----------
        t : float, [s]
            Mission time.
        q : (n, 3) ndarray, [m]
            Observed positions; a reference agent farther than ``leash`` is pulled back.
        p : (n, 3) ndarray, [m/s]
            Observed velocities (used when the reference starts).

        Returns
        -------
        setpoint : Setpoint
            The reference's position (n, 3) [m], velocity (n, 3) [m/s] and mean acceleration over
            the steps (n, 3) [m/s^2].
        labels : (n,) int8 ndarray or None
            The law's labels at the last step.
        """
        if self.stepper is None:
            start = SwarmState(t, np.array(q, dtype=float), np.array(p, dtype=float))
            self.stepper = Stepper(self.law, self.plant, self.world, start, self.dt)
        st = self.stepper
        ref = st.state
        gap = ref.q - q
        dist = np.linalg.norm(gap, axis=1, keepdims=True)
        if (dist > self.leash).any():
            pulled = np.where(
                dist > self.leash, q + gap * (self.leash / np.maximum(dist, 1e-300)), ref.q
            )
            st.reset(SwarmState(ref.t, pulled, ref.p))
            ref = st.state
        # the reference keeps one guidance step ahead of mission time: t_ref = t + dt after the
        # call, whatever the time between calls
        steps = max(1, int(round((t + self.dt - ref.t) / self.dt)))
        for _ in range(steps):
            st.step()
        nxt = st.state
        acc = (nxt.p - ref.p) / (steps * self.dt)
        return Setpoint(position=nxt.q, velocity=nxt.p, acceleration=acc), st.labels


@dataclass(frozen=True)
class CaptGuidance:
    """CAPT's synchronised straight lines, sampled at mission time (open loop).

    Attributes
    ----------
    plan : CaptPlan
        Starting at mission time ``plan.t0``.
    """

    plan: CaptPlan

    def setpoints(self, t: float, q: FloatArray, p: FloatArray) -> tuple[Setpoint, None]:
        """The plan's state at mission time ``t``, open loop.

        Parameters
        ----------
        t : float, [s]
        q, p : (n, 3) ndarray, [m], [m/s]
            Observed state; not used.

        Returns
        -------
        setpoint : Setpoint
            Positions (n, 3) [m], velocities (n, 3) [m/s], accelerations (n, 3) [m/s^2].
        labels : None
        """
        pos, vel, acc = self.plan.state(t)
        return Setpoint(position=pos, velocity=vel, acceleration=acc), None


def formation_law(
    name: str, spacing: float, lattice: bool, overrides: dict | None = None
) -> FlockingLaw:
    """The registered law ``name`` set up for a slot table of nearest spacing ``spacing`` [m].

    Parameters
    ----------
    name : {"fmoa", "olfati-saber", "direct"}
    spacing : float, [m]
        The slot table's nearest-neighbour distance: the lattice distance ``d``.
    lattice : bool
        Whether the slot table is an alpha-lattice at ``d``; when not, ``r = d`` (repulsive-only).
    overrides : dict, optional
        Parameters of the law (``c1_gamma``, ``r_safe``, ...) that replace these defaults.
    """
    values = {"d": spacing, "r": 1.2 * spacing if lattice else spacing}
    values.update(overrides or {})
    if name not in ("fmoa", "olfati-saber", "direct"):
        raise ValueError(f"unknown guidance law {name!r}; choose from {', '.join(LAWS)}")
    cls = FMOAParams if name == "fmoa" else OlfatiSaberParams
    own = {f.name for f in fields(cls)}
    # parameters of the other laws (FMOA's r_safe for olfati-saber) do not apply
    values = {k: v for k, v in values.items() if k in own}
    if name == "direct":
        values.update(c1_alpha=0.0, c2_alpha=0.0)
        return OlfatiSaber(OlfatiSaberParams(**values), obstacle_term=False)
    return FMOA(FMOAParams(**values)) if name == "fmoa" else OlfatiSaber(cls(**values))
