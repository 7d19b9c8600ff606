"""Position and velocity loops (PX4 ``PositionControl``, in SI thrust): targets -> thrust vector.

For each vehicle, world ENU, ``K`` diagonal gain matrices (xy, xy, z)::

    v_sp  = K_p (r_sp - r) + v_ff,   clipped: |v_sp,xy| <= v_xy,max, -v_dn <= v_sp,z <= v_up
    e     = v_sp - v
    a_sp  = K_v e + i - K_d a_meas + a_ff
    F     = m (a_sp + g e_z), tilted at most tilt_max from e_z,
            T_min <= |F|,  F_z <= sqrt(T_max^2 - min(|F_xy|, T_marg)^2),
            |F_xy| <= sqrt(T_max^2 - F_z^2)
    i    += K_i e' dt

with ``a_meas`` the low-passed finite difference of ``v``, ``e'`` the error after PX4's anti-windup
(vertical: zeroed while the thrust is saturated in the direction of the error; horizontal:
tracking anti-windup, ``e'_xy = e_xy - (2 / K_v,xy) (a_sp,xy - a_limited,xy)``), and the thrust
limits ``T_min = mpc_thr_min T_total``, ``T_max = mpc_thr_max T_total``, ``T_marg =
mpc_thr_xy_marg T_total``, ``T_total = 4 k_f w_max^2``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flocking.quad.gains import CascadeGains
from flocking.quad.params import QuadParams


@dataclass(frozen=True, eq=False)
class VelocityLoopMemory:
    """Memory of the velocity loop, n vehicles.

    Attributes
    ----------
    integral : (n, 3) ndarray, [m/s^2]
    last_velocity : (n, 3) ndarray, [m/s]
        Velocity at the previous tick, for the measured acceleration.
    acceleration : (n, 3) ndarray, [m/s^2]
        Low-passed measured acceleration.
    """

    integral: np.ndarray
    last_velocity: np.ndarray
    acceleration: np.ndarray

    @classmethod
    def zeros(cls, velocity: np.ndarray) -> VelocityLoopMemory:
        """Fresh memory for vehicles moving at ``velocity`` (n, 3) [m/s]."""
        v = np.array(velocity, dtype=float)
        return cls(np.zeros_like(v), v, np.zeros_like(v))


def _axis_gains(xy: float, z: float) -> np.ndarray:
    return np.array([xy, xy, z])


def velocity_setpoint(
    gains: CascadeGains, position: np.ndarray, pos_sp: np.ndarray, vel_ff: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Position P loop with speed limits.

    Parameters
    ----------
    gains : CascadeGains
    position : (n, 3) ndarray, [m]
    pos_sp, vel_ff : (n, 3) ndarray, [m], [m/s]
        Targets, NaN where ignored.

    Returns
    -------
    v_sp : (n, 3) ndarray, [m/s]
        Zero on axes without a target.
    controlled : (n, 3) bool ndarray
        Axes with a position or a velocity target.
    """
    kp = _axis_gains(gains.mpc_xy_p, gains.mpc_z_p)
    has_pos = np.isfinite(pos_sp)
    has_vel = np.isfinite(vel_ff)
    v_sp = np.where(has_pos, kp * (np.where(has_pos, pos_sp, 0.0) - position), 0.0)
    v_sp += np.where(has_vel, vel_ff, 0.0)
    # |v_xy| <= v_xy,max (direction kept); v_z in [-v_dn, v_up]
    speed_xy = np.hypot(v_sp[:, 0], v_sp[:, 1])
    scale = np.minimum(1.0, gains.mpc_xy_vel_max / np.maximum(speed_xy, 1e-12))
    v_sp[:, :2] *= scale[:, None]
    v_sp[:, 2] = np.clip(v_sp[:, 2], -gains.mpc_z_vel_max_dn, gains.mpc_z_vel_max_up)
    return v_sp, has_pos | has_vel


def thrust_limits(gains: CascadeGains, params: QuadParams) -> tuple[float, float, float]:
    """``(T_min, T_max, T_marg)`` [N] of the module equations."""
    total = 4.0 * params.rotor_thrust_max
    return gains.mpc_thr_min * total, gains.mpc_thr_max * total, gains.mpc_thr_xy_marg * total


def limit_tilt(direction: np.ndarray, tilt_max: float) -> np.ndarray:
    """Unit vectors (n, 3) rotated toward ``e_z`` so that their angle to it is <= ``tilt_max``.

    ``direction`` must be unit vectors; ``tilt_max`` [rad].
    """
    cos_t = np.clip(direction[:, 2], -1.0, 1.0)
    too_far = cos_t < np.cos(tilt_max)
    if not np.any(too_far):
        return direction
    horiz = direction[:, :2]
    h = np.linalg.norm(horiz, axis=1, keepdims=True)
    h_dir = np.where(h > 1e-12, horiz / np.maximum(h, 1e-12), np.array([1.0, 0.0]))
    limited = np.concatenate(
        [np.sin(tilt_max) * h_dir, np.full((direction.shape[0], 1), np.cos(tilt_max))], axis=1
    )
    return np.where(too_far[:, None], limited, direction)


def velocity_control(
    gains: CascadeGains,
    params: QuadParams,
    memory: VelocityLoopMemory,
    velocity: np.ndarray,
    v_sp: np.ndarray,
    controlled: np.ndarray,
    acc_ff: np.ndarray,
    dt: float,
) -> tuple[np.ndarray, VelocityLoopMemory]:
    """Velocity PID and thrust-vector limits (module equations), one tick of length ``dt``.

    Parameters
    ----------
    gains : CascadeGains
    params : QuadParams
    memory : VelocityLoopMemory
    velocity : (n, 3) ndarray, [m/s]
    v_sp : (n, 3) ndarray, [m/s]
    controlled : (n, 3) bool ndarray
        Axes whose velocity is controlled (:func:`velocity_setpoint`).
    acc_ff : (n, 3) ndarray, [m/s^2]
        Feed-forward, NaN where ignored.
    dt : float, [s]

    Returns
    -------
    thrust : (n, 3) ndarray, [N]
        Thrust vector setpoint, world frame.
    memory : VelocityLoopMemory
    """
    kv = _axis_gains(gains.mpc_xy_vel_p_acc, gains.mpc_z_vel_p_acc)
    ki = _axis_gains(gains.mpc_xy_vel_i_acc, gains.mpc_z_vel_i_acc)
    kd = _axis_gains(gains.mpc_xy_vel_d_acc, gains.mpc_z_vel_d_acc)
    # a_meas <- a_meas + alpha (dv/dt - a_meas), alpha = dt / (dt + 1 / (2 pi f_c))
    alpha = dt / (dt + 1.0 / (2.0 * np.pi * gains.mpc_veld_lp))
    acc_meas = memory.acceleration + alpha * (
        (velocity - memory.last_velocity) / dt - memory.acceleration
    )
    err = np.where(controlled, v_sp - velocity, 0.0)
    acc_sp = np.where(controlled, kv * err + memory.integral - kd * acc_meas, 0.0)
    acc_sp += np.where(np.isfinite(acc_ff), acc_ff, 0.0)

    t_min, t_max, t_marg = thrust_limits(gains, params)
    m, g = params.mass, params.gravity
    # direction of m (a_sp + g e_z), tilt-limited; collective = vertical demand / cos(tilt)
    demand = acc_sp + np.array([0.0, 0.0, g])
    body_z = demand / np.maximum(np.linalg.norm(demand, axis=1, keepdims=True), 1e-12)
    body_z = np.where(demand[:, 2:3] > 0, body_z, np.array([0.0, 0.0, 1.0]))
    body_z = limit_tilt(body_z, np.radians(gains.mpc_tiltmax_air))
    collective = np.maximum(m * demand[:, 2] / body_z[:, 2], t_min)
    thrust = body_z * collective[:, None]

    # anti-windup, vertical: no integration while saturated in the direction of the error
    err_z = err[:, 2]
    sat = ((thrust[:, 2] <= t_min) & (err_z <= 0)) | ((thrust[:, 2] >= t_max) & (err_z >= 0))
    err[:, 2] = np.where(sat, 0.0, err_z)
    # vertical priority with a horizontal margin
    f_xy = np.hypot(thrust[:, 0], thrust[:, 1])
    fz_max = np.sqrt(np.maximum(t_max**2 - np.minimum(f_xy, t_marg) ** 2, 0.0))
    thrust[:, 2] = np.minimum(thrust[:, 2], fz_max)
    fxy_max = np.sqrt(np.maximum(t_max**2 - thrust[:, 2] ** 2, 0.0))
    shrink = np.where(f_xy > fxy_max, fxy_max / np.maximum(f_xy, 1e-12), 1.0)
    thrust[:, :2] *= shrink[:, None]
    # tracking anti-windup, horizontal
    acc_prod = thrust[:, :2] / m
    acc_xy = acc_sp[:, :2]
    over = np.sum(acc_xy**2, axis=1) > np.sum(acc_prod**2, axis=1)
    acc_lim = np.where(over[:, None], acc_prod, acc_xy)
    err[:, :2] -= (2.0 / kv[0]) * (acc_xy - acc_lim)
    err = np.where(controlled, err, 0.0)
    integral = memory.integral + ki * err * dt
    return thrust, VelocityLoopMemory(integral, np.array(velocity, dtype=float), acc_meas)


__all__ = [
    "VelocityLoopMemory",
    "limit_tilt",
    "thrust_limits",
    "velocity_control",
    "velocity_setpoint",
]
