"""The fleet a formation mission flies: one protocol, a simulated and a MAVLink implementation.

The mission (:mod:`flocking.formation.mission`) is written against :class:`Fleet` only, so the
same code flies the simulated quadrotors (:class:`flocking.formation.model_fleet.ModelFleet`, on a
simulated clock) and real or simulated ArduCopters over MAVLink (``flocking.gcs``, on the wall
clock): the Crazyswarm2 design point.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from flocking.quad.setpoint import Setpoint

FloatArray = NDArray[np.float64]


class FleetError(RuntimeError):
    """A fleet could not do what the mission asked (a takeoff or landing that timed out)."""


@dataclass(frozen=True)
class Observation:
    """What the mission knows of the vehicles at one instant (room frame, ENU, z up).

    Attributes
    ----------
    t : float, [s]
        Mission time.
    q : (n, 3) ndarray, [m]
        Positions as the mission sees them: WSN estimates when localization is on, else what
        the vehicles report; the last known position of a vehicle not heard from.
    p : (n, 3) ndarray, [m/s]
        Velocities as the vehicles report them.
    age : (n,) ndarray, [s]
        Time since each vehicle's position was last updated.
    ok : (n,) bool ndarray
        Vehicles heard from recently and flying (False: lost, landed or without a position).
    """

    t: float
    q: FloatArray
    p: FloatArray
    age: FloatArray
    ok: NDArray[np.bool_]


class Fleet(Protocol):
    """n vehicles the mission can observe, command and wait for."""

    @property
    def n(self) -> int:
        """Number of vehicles n."""
        ...

    def clock(self) -> float:
        """Mission time now, [s]."""
        ...

    def observe(self) -> Observation:
        """The vehicles now."""
        ...

    def command(self, setpoint: Setpoint) -> None:
        """Hand every vehicle its targets (held until the next command); rows of vehicles that
        are not ``ok`` are ignored."""
        ...

    def wait_until(self, t: float) -> None:
        """Return at mission time ``t`` [s] (simulated time, or the wall clock scaled)."""
        ...

    def takeoff(self, altitude: FloatArray, timeout: float) -> None:
        """Arm and climb each vehicle to its ``altitude`` (n,) [m]; a vehicle already in the air
        climbs or descends to it. Raises :class:`FleetError` after ``timeout`` [s]."""
        ...

    def hold(self) -> None:
        """Hold every vehicle where it is: a position-only target, no feed-forward."""
        ...

    def show_goals(self, goals: FloatArray) -> None:
        """Each vehicle's goal (n, 3) [m] from now on (NaN rows: in no formation), for status
        displays; told after a re-assignment. Nothing is flown from it."""
        ...

    def land(self, timeout: float) -> None:
        """Land every vehicle and wait until all are down (:class:`FleetError` after
        ``timeout`` [s])."""
        ...
