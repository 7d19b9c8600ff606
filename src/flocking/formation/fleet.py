"""The fleet a formation mission flies: one protocol, a simulated and a MAVLink implementation.

The mission (:mod:`flocking.formation.mission`) is written against :class:`Fleet` only, so the
same code flies the simulated quadrotors (:class:`flocking.formation.sim_fleet.SimFleet`, on a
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


@dataclass(frozen=True)
class Observation:
    """What the mission knows of the vehicles at one instant (room frame, ENU, z up).

    Attributes
    ----------
    t : float, [s]
        Mission time.
    q : (n, 3) ndarray, [m]
        Positions as the mission sees them: WSN estimates when localization is on, else what
        the vehicles report.
    p : (n, 3) ndarray, [m/s]
        Velocities as the vehicles report them.
    ok : (n,) bool ndarray
        Vehicles heard from and flying (False: lost or landed).
    """

    t: float
    q: FloatArray
    p: FloatArray
    ok: NDArray[np.bool_]


class Fleet(Protocol):
    """n vehicles the mission can observe, command and wait for."""

    @property
    def n(self) -> int: ...

    def observe(self) -> Observation:
        """The vehicles now."""
        ...

    def command(self, setpoint: Setpoint) -> None:
        """Hand every vehicle its targets (held until the next command)."""
        ...

    def wait(self, duration: float) -> None:
        """Let ``duration`` [s] of mission time pass (simulated, or the wall clock scaled)."""
        ...

    def takeoff(self, altitude: FloatArray) -> None:
        """Arm and climb each vehicle to its ``altitude`` (n,) [m]; no-op for one in the air."""
        ...

    def land(self) -> None:
        """Land every vehicle and wait until all are down."""
        ...
