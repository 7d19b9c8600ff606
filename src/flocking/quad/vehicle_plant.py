"""The one vehicle-plant protocol: a batched vehicle model that a simulated autopilot flies.

The simulated ArduCopter logic (:mod:`flocking.sitl.autopilot`) turns MAVLink targets into a
room-frame :class:`~flocking.quad.setpoint.Setpoint` per vehicle (every field given); a
:class:`VehiclePlant` advances all vehicles at once and reports a :class:`VehicleReadout`.
The quadrotor cascade plugs in through :class:`flocking.sitl.quad_plant.QuadPlant`;
:class:`PointMassPlant` is the stand-in for protocol tests.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np

from flocking.quad.params import GRAVITY
from flocking.quad.setpoint import Setpoint


@dataclass(frozen=True)
class VehicleReadout:
    """The fields a simulated autopilot reads from any vehicle plant's state.

    Attributes
    ----------
    t : float, [s]
    p : (n, 3) ndarray, room frame [m] (z up, ground at z = 0)
    v : (n, 3) ndarray, [m/s]
    euler : (n, 3) ndarray, [rad], roll, pitch, room heading
    rates : (n, 3) ndarray, [rad/s], body roll, pitch, yaw rates
    """

    t: float
    p: np.ndarray
    v: np.ndarray
    euler: np.ndarray
    rates: np.ndarray


class VehiclePlant(Protocol):
    """A batch of vehicles: start them, advance them, hold some at rest on the ground.

    Implemented by :class:`PointMassPlant` and :class:`flocking.sitl.quad_plant.QuadPlant`;
    their methods document only what they add to the ones here. ``state`` is the plant's own
    (immutable) state of n vehicles.
    """

    def initial(self, p: np.ndarray, yaw: np.ndarray):
        """The state of vehicles still (hovering or standing) at ``p``, at ``t = 0``.

        Parameters
        ----------
        p : (n, 3) array_like, room [m]
        yaw : (n,) array_like, [rad]
            Room headings.

        Returns
        -------
        state
        """

    def advance(self, state, setpoint: Setpoint, duration: float):
        """The state ``duration`` [s] later under ``setpoint`` held.

        Parameters
        ----------
        state
        setpoint : Setpoint
            Room-frame targets, (n, 3) [m], [m/s], [m/s^2], and headings (n,) [rad].
        duration : float, [s]

        Returns
        -------
        state
        """

    def rest(self, state, mask: np.ndarray):
        """Set the vehicles of ``mask`` on the ground below them, still and level.

        Parameters
        ----------
        state
        mask : (n,) array_like of bool

        Returns
        -------
        state
            ``z = 0`` and at rest where ``mask``; the others unchanged.
        """

    def observe(self, state) -> VehicleReadout:
        """The autopilot's view of ``state``.

        Parameters
        ----------
        state

        Returns
        -------
        VehicleReadout
            Room positions (n, 3) [m] and velocities (n, 3) [m/s], roll, pitch and room
            heading (n, 3) [rad], body rates (n, 3) [rad/s].
        """


@dataclass(frozen=True)
class PointMassState:
    """State of the point-mass stand-in, n vehicles.

    Attributes
    ----------
    t : float, [s]
    p : (n, 3) ndarray, room [m]
    v : (n, 3) ndarray, room [m/s]
    yaw : (n,) ndarray, [rad], room heading
    tilt : (n, 2) ndarray, [rad], roll and pitch
    """

    t: float
    p: np.ndarray
    v: np.ndarray
    yaw: np.ndarray
    tilt: np.ndarray  # (n, 2) roll, pitch [rad]


@dataclass(frozen=True)
class PointMassPlant:
    """Stand-in plant: a point mass under a PD position loop with tilt and rate limits.

    ``a = a_ff + kv (v_sp - v) + kp (p_sp - p)``, horizontal part clipped to
    ``g tan(max_tilt)``, vertical to ``max_climb_accel``; semi-implicit Euler at ``dt``; heading
    slews at ``yaw_rate`` towards the target. Roll and pitch are the tilt that produces the
    horizontal acceleration. No rotor dynamics: protocol tests only.

    Parameters
    ----------
    kp : float, [1/s^2]
    kv : float, [1/s]
    max_tilt : float, [rad]
    max_climb_accel : float, [m/s^2]
    yaw_rate : float, [rad/s]
    dt : float, [s]
    """

    kp: float = 4.0
    kv: float = 4.0
    max_tilt: float = np.radians(30.0)
    max_climb_accel: float = 5.0
    yaw_rate: float = np.radians(90.0)
    dt: float = 0.005

    def initial(self, p, yaw):
        """:meth:`VehiclePlant.initial`: a :class:`PointMassState`, still and level."""
        p = np.asarray(p, dtype=float).copy()
        n = len(p)
        return PointMassState(
            0.0, p, np.zeros((n, 3)), np.asarray(yaw, dtype=float).copy(), np.zeros((n, 2))
        )

    def _accel(self, p, v, sp: Setpoint) -> np.ndarray:
        a = sp.acceleration + self.kv * (sp.velocity - v) + self.kp * (sp.position - p)
        a_h = a[:, :2]
        lim = GRAVITY * np.tan(self.max_tilt)
        norm = np.linalg.norm(a_h, axis=1, keepdims=True)
        a_h = np.where(norm > lim, a_h * lim / np.maximum(norm, 1e-12), a_h)
        a_z = np.clip(a[:, 2], -GRAVITY * 0.8, self.max_climb_accel)
        return np.column_stack([a_h, a_z])

    def advance(self, state, setpoint, duration):
        """:meth:`VehiclePlant.advance` in steps of at most ``dt``."""
        steps = max(1, int(round(duration / self.dt)))
        h = duration / steps
        p, v, yaw = state.p, state.v, state.yaw
        for _ in range(steps):
            a = self._accel(p, v, setpoint)
            v = v + h * a
            p = p + h * v
            dyaw = (setpoint.yaw - yaw + np.pi) % (2 * np.pi) - np.pi
            yaw = yaw + np.clip(dyaw, -self.yaw_rate * h, self.yaw_rate * h)
        # tilt producing the horizontal acceleration, in the body's heading frame
        c, s = np.cos(yaw), np.sin(yaw)
        fwd = c * a[:, 0] + s * a[:, 1]
        left = -s * a[:, 0] + c * a[:, 1]
        # roll right-wing-down accelerates right; pitch nose-down accelerates forward
        tilt = np.column_stack([np.arctan2(-left, GRAVITY), np.arctan2(-fwd, GRAVITY)])
        return PointMassState(state.t + duration, p, v, yaw, tilt)

    def rest(self, state, mask):
        """:meth:`VehiclePlant.rest`: zero velocity and tilt where ``mask``."""
        mask = np.asarray(mask, dtype=bool)
        if not mask.any():
            return state
        p = state.p.copy()
        p[mask, 2] = 0.0
        v = state.v.copy()
        v[mask] = 0.0
        tilt = state.tilt.copy()
        tilt[mask] = 0.0
        return replace(state, p=p, v=v, tilt=tilt)

    def observe(self, state) -> VehicleReadout:
        """:meth:`VehiclePlant.observe`: the Euler angles from the tilt and heading, zero body
        rates."""
        n = len(state.p)
        euler = np.column_stack([state.tilt, state.yaw])
        return VehicleReadout(state.t, state.p, state.v, euler, np.zeros((n, 3)))


__all__ = ["PointMassPlant", "PointMassState", "VehiclePlant", "VehicleReadout"]
