"""Attitude setpoint from a thrust vector and yaw, and the attitude loop (PX4 ``AttitudeControl``).

Attitude setpoint (PX4 ``bodyzToAttitude``): ``b3 = F / |F|``, ``c = (-sin psi, cos psi, 0)``,
``b1 = (c x b3) / |c x b3|``, ``b2 = b3 x b1``, ``R_sp = [b1 b2 b3]``; collective thrust ``|F|``.

Attitude loop, quaternions ``a`` (current) and ``a_sp``::

    a_red = between(b3(a), b3(a_sp)) (x) a          reduced setpoint: tilt only
    m     = conj(a_red) (x) a_sp  (w >= 0)           the remaining yaw rotation
    a_d   = a_red (x) (cos(k acos m_w), 0, 0, sin(k asin m_z)),  k = mc_yaw_weight
    e     = 2 sgn(w_e) vec(q_e),   q_e = conj(a) (x) a_d
    omega_sp = clip(K e, -omega_max, omega_max),  K = (roll_p, pitch_p, yaw_p / k)

(the yaw gain divided by the yaw weight, as PX4 does, so that small yaw errors see ``yaw_p``).
"""

from __future__ import annotations

import numpy as np

from flocking.quad import rotation
from flocking.quad.gains import CascadeGains

E_Z = np.array([0.0, 0.0, 1.0])


def attitude_setpoint(thrust: np.ndarray, yaw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Attitude and collective thrust realising a world thrust vector at a heading.

    Parameters
    ----------
    thrust : (n, 3) ndarray, [N]
        World-frame thrust vector (``z`` component positive).
    yaw : (n,) ndarray, [rad]

    Returns
    -------
    att_sp : (n, 4) ndarray
        Unit quaternions (w, x, y, z).
    collective : (n,) ndarray, [N]
    """
    collective = np.linalg.norm(thrust, axis=1)
    b3 = np.where(collective[:, None] > 1e-9, thrust / np.maximum(collective, 1e-12)[:, None], E_Z)
    c = np.stack([-np.sin(yaw), np.cos(yaw), np.zeros_like(yaw)], axis=1)
    b1 = rotation.cross(c, b3)
    b1 /= np.linalg.norm(b1, axis=1, keepdims=True)
    b2 = rotation.cross(b3, b1)
    rot = np.stack([b1, b2, b3], axis=2)  # columns b1, b2, b3
    return rotation.from_matrix(rot), collective


def rate_setpoint(gains: CascadeGains, att: np.ndarray, att_sp: np.ndarray) -> np.ndarray:
    """Body-rate setpoint (n, 3) [rad/s] of the attitude loop (module equations).

    Parameters
    ----------
    gains : CascadeGains
    att, att_sp : (n, 4) ndarray
        Current and desired attitudes.
    """
    e_z = rotation.body_z(att)
    e_z_d = rotation.body_z(att_sp)
    tilt = rotation.between(e_z, e_z_d)
    degenerate = (np.abs(tilt[:, 1]) > 1 - 1e-5) | (np.abs(tilt[:, 2]) > 1 - 1e-5)
    a_red = np.where(degenerate[:, None], att_sp, rotation.multiply(tilt, att))
    mix = rotation.multiply(rotation.conjugate(a_red), att_sp)
    mix *= np.where(mix[:, :1] < 0, -1.0, 1.0)
    k = float(np.clip(gains.mc_yaw_weight, 0.0, 1.0))
    mw = np.clip(mix[:, 0], -1.0, 1.0)
    mz = np.clip(mix[:, 3], -1.0, 1.0)
    zero = np.zeros_like(mw)
    yaw_part = np.stack([np.cos(k * np.arccos(mw)), zero, zero, np.sin(k * np.arcsin(mz))], 1)
    a_d = rotation.multiply(a_red, yaw_part)
    q_e = rotation.multiply(rotation.conjugate(att), a_d)
    e = 2.0 * np.where(q_e[:, :1] < 0, -1.0, 1.0) * q_e[:, 1:]
    yaw_p = gains.mc_yaw_p / k if k > 1e-4 else gains.mc_yaw_p
    kp = np.array([gains.mc_roll_p, gains.mc_pitch_p, yaw_p])
    limit = np.radians([gains.mc_rollrate_max, gains.mc_pitchrate_max, gains.mc_yawrate_max])
    return np.clip(kp * e, -limit, limit)


__all__ = ["attitude_setpoint", "rate_setpoint"]
