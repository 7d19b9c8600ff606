"""The kinematic target an ArduCopter-like position controller flies: one step towards a goal
under its speed and acceleration limits, able to stop on the goal (pure functions, no state)."""

from __future__ import annotations

import math

import numpy as np


def _shaped_speed(dist: float, v_max: float, accel: float, dt: float) -> float:
    """Speed towards a goal ``dist`` away: at most v_max, and slow enough to stop on it when
    braking at ``accel`` in steps of ``dt``: ``v = -a dt / 2 + sqrt((a dt / 2)^2 + 2 a d)``
    (the discrete form of sqrt(2 a d)), and at most ``d / dt``."""
    h = 0.5 * accel * dt
    return min(v_max, -h + math.sqrt(h * h + 2.0 * accel * dist), dist / dt)


def shape_towards(
    q: np.ndarray, v: np.ndarray, goal: np.ndarray, limits: tuple, dt: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One step of a kinematic target moving to ``goal`` (NED) under ArduCopter-like limits.

    Horizontal and vertical velocities each move towards the speed that still stops at the
    goal (:func:`_shaped_speed`), changing by at most ``accel * dt`` per step.

    Parameters
    ----------
    q, v : (3,) ndarray, NED [m], [m/s]
        The target's position and velocity.
    goal : (3,) ndarray, NED [m]
    limits : (v_xy, a_xy, v_up, v_down, a_z), [m/s], [m/s^2]
    dt : float, [s]

    Returns
    -------
    q, v, a : (3,) ndarray, the target's new position, velocity and acceleration
    """
    v_xy, a_xy, v_up, v_dn, a_z = limits
    d = goal - q
    dist_h = float(np.hypot(d[0], d[1]))
    want = np.zeros(3)
    if dist_h > 1e-9:
        want[:2] = d[:2] / dist_h * _shaped_speed(dist_h, v_xy, a_xy, dt)
    if abs(d[2]) > 1e-9:  # NED: negative z is up
        want[2] = math.copysign(_shaped_speed(abs(d[2]), v_dn if d[2] > 0 else v_up, a_z, dt), d[2])
    dv = want - v
    dv_h = dv[:2]
    n = float(np.hypot(*dv_h))
    if n > a_xy * dt:
        dv_h = dv_h * (a_xy * dt / n)
    dv_z = float(np.clip(dv[2], -a_z * dt, a_z * dt))
    v_new = v + np.array([dv_h[0], dv_h[1], dv_z])
    q_new = q + v_new * dt
    # never past the goal: a step that would cross it (horizontally or vertically) ends on it
    if np.dot(goal[:2] - q_new[:2], d[:2]) < 0.0:
        q_new[:2], v_new[:2] = goal[:2], 0.0
    if (goal[2] - q_new[2]) * d[2] < 0.0:
        q_new[2], v_new[2] = goal[2], 0.0
    if np.linalg.norm(goal - q_new) < 1e-4 and np.linalg.norm(v_new) < a_z * dt:
        return goal.copy(), np.zeros(3), (np.zeros(3) - v) / dt
    return q_new, v_new, (v_new - v) / dt
