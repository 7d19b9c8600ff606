"""What a simulated vehicle flies: a batched vehicle model behind a small protocol.

The simulated ArduCopter logic (:mod:`flocking.sitl.autopilot`) turns MAVLink targets into a
room-frame :class:`Setpoint` per vehicle; a :class:`Plant` advances all vehicles at once.
A quadrotor model with a control cascade plugs in through an adapter with the same three
methods; :class:`PointMassPlant` is the stand-in used until then and for protocol tests.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np

GRAVITY = 9.80665  # [m/s^2]


@dataclass(frozen=True)
class Setpoint:
    """Room-frame targets for n vehicles (position, velocity and acceleration feed-forward).

    Attributes
    ----------
    p : (n, 3) ndarray, [m]
    v : (n, 3) ndarray, [m/s]
    a : (n, 3) ndarray, [m/s^2]
    yaw : (n,) ndarray, [rad], room heading (counter-clockwise from the room's x-axis)
    """

    p: np.ndarray
    v: np.ndarray
    a: np.ndarray
    yaw: np.ndarray


@dataclass(frozen=True)
class PlantState:
    """The fields a simulated autopilot reads from any plant state.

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


class Plant(Protocol):
    """A batch of vehicles: start them, advance them, hold some at rest on the ground."""

    def initial(self, p: np.ndarray, yaw: np.ndarray):
        """State of vehicles at rest at room positions ``p`` (n, 3) with headings ``yaw`` (n,)."""

    def advance(self, state, setpoint: Setpoint, duration: float):
        """Advance every vehicle by ``duration`` [s] towards ``setpoint``."""

    def rest(self, state, mask: np.ndarray):
        """Put the vehicles where ``mask`` (n,) is true at rest on the ground below them."""

    def observe(self, state) -> PlantState:
        """The autopilot's view of ``state``."""


@dataclass(frozen=True)
class PointState:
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
        """Vehicles at rest at ``t = 0``.

        Parameters
        ----------
        p : (n, 3) array_like, room [m]
        yaw : (n,) array_like, [rad]
            Room headings.

        Returns
        -------
        PointState
        """
        p = np.asarray(p, dtype=float).copy()
        n = len(p)
        return PointState(
            0.0, p, np.zeros((n, 3)), np.asarray(yaw, dtype=float).copy(), np.zeros((n, 2))
        )

    def _accel(self, p, v, sp: Setpoint) -> np.ndarray:
        a = sp.a + self.kv * (sp.v - v) + self.kp * (sp.p - p)
        a_h = a[:, :2]
        lim = GRAVITY * np.tan(self.max_tilt)
        norm = np.linalg.norm(a_h, axis=1, keepdims=True)
        a_h = np.where(norm > lim, a_h * lim / np.maximum(norm, 1e-12), a_h)
        a_z = np.clip(a[:, 2], -GRAVITY * 0.8, self.max_climb_accel)
        return np.column_stack([a_h, a_z])

    def advance(self, state, setpoint, duration):
        """The state ``duration`` [s] later under ``setpoint`` held (steps of at most ``dt``).

        Parameters
        ----------
        state : PointState
        setpoint : Setpoint
            Room-frame targets, (n, 3) [m], [m/s], [m/s^2], and headings (n,) [rad].
        duration : float, [s]

        Returns
        -------
        PointState
        """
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
        return PointState(state.t + duration, p, v, yaw, tilt)

    def rest(self, state, mask):
        """Set the vehicles of ``mask`` on the ground below them, still and level.

        Parameters
        ----------
        state : PointState
        mask : (n,) array_like of bool

        Returns
        -------
        PointState
            ``z = 0``, zero velocity and tilt where ``mask``; the others unchanged.
        """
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

    def observe(self, state) -> PlantState:
        """The autopilot's view of ``state``.

        Parameters
        ----------
        state : PointState

        Returns
        -------
        PlantState
            Room positions (n, 3) [m] and velocities (n, 3) [m/s], Euler angles (n, 3) [rad]
            from the tilt and heading, zero body rates.
        """
        n = len(state.p)
        euler = np.column_stack([state.tilt, state.yaw])
        return PlantState(state.t, state.p, state.v, euler, np.zeros((n, 3)))
