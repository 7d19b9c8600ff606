"""Rigid-body dynamics of n quadrotors, integrated with fixed-step RK4 (numpy reference).

The state of all vehicles is packed in one (n, 17) array ``x`` (:func:`pack`):
``x[:, 0:3]`` position ``r`` [m] and ``x[:, 3:6]`` velocity ``v`` [m/s] (world ENU),
``x[:, 6:10]`` attitude ``a`` (unit quaternion, scalar first, body FLU -> world),
``x[:, 10:13]`` body rates ``omega`` [rad/s], ``x[:, 13:17]`` rotor speeds ``w`` [rad/s].

Equations (rotor terms as in :mod:`flocking.quad.params`; ``R = R(a)``, ``v_b = R^T v``)::

    dr/dt     = v
    dv/dt     = R F_b / m - g e_z,        F_b = sum_i (T_i + H_i)
    da/dt     = 1/2 a (x) (0, omega)
    domega/dt = J^-1 (M_b - omega x J omega),   M_b = sum_i M_i
    dw_i/dt   = (w_cmd,i - w_i) / tau_i,  tau_i = tau_up if w_cmd,i > w_i else tau_down

The commands are held constant over a step and clipped to the rotor speed limits. After each
RK4 step the quaternion is renormalised. No ground contact, no wind.

:func:`integrate` dispatches to a compiled kernel (:mod:`flocking.quad.physics_kernel`) when
numba is there; :func:`rk4_step` is the numpy reference it is tested against.
"""

from __future__ import annotations

import numpy as np

from flocking.quad import rotation
from flocking.quad.params import QuadParams
from flocking.quad.state import QuadState

NX = 17
POS, VEL, ATT, OMEGA, ROTOR = slice(0, 3), slice(3, 6), slice(6, 10), slice(10, 13), slice(13, 17)


def pack(state: QuadState) -> np.ndarray:
    """(n, 17) array of a state (a new array)."""
    return np.concatenate([state.q, state.p, state.att, state.omega, state.rotor], axis=1)


def unpack(x: np.ndarray, t: float) -> QuadState:
    """A :class:`QuadState` at time ``t`` [s] from an (n, 17) array (copied)."""
    return QuadState(
        t=t, q=x[:, POS], p=x[:, VEL], att=x[:, ATT], omega=x[:, OMEGA], rotor=x[:, ROTOR]
    )


def clip_command(params: QuadParams, w_cmd: np.ndarray) -> np.ndarray:
    """Rotor speed commands clipped to ``[rotor_speed_min, rotor_speed_max]``; (n, 4) [rad/s]."""
    return np.clip(np.asarray(w_cmd, dtype=float), params.rotor_speed_min, params.rotor_speed_max)


def body_wrench(
    params: QuadParams, v_body: np.ndarray, omega: np.ndarray, w: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Total rotor force and moment in the body frame.

    Parameters
    ----------
    params : QuadParams
    v_body : (n, 3) ndarray, [m/s]
        Velocity in body axes.
    omega : (n, 3) ndarray, [rad/s]
    w : (n, 4) ndarray, [rad/s]
        Rotor speeds.

    Returns
    -------
    force : (n, 3) ndarray, [N]
        ``sum_i (T_i + H_i)``.
    moment : (n, 3) ndarray, [N m]
        ``sum_i r_i x (T_i + H_i) - spin_i k_m w_i^2 e_z``.
    """
    rx, ry, rz = params.rotor_positions.T  # (4,) each
    w2 = w * w
    thrust = params.k_f * w2  # (n, 4)
    fz = thrust
    fx = fy = None
    if params.rotor_drag_xy or params.rotor_drag_z:
        ox, oy, oz = omega[:, 0:1], omega[:, 1:2], omega[:, 2:3]
        # local airspeed of each rotor, v_b + omega x r_i, components (n, 4)
        lx = v_body[:, 0:1] + oy * rz - oz * ry
        ly = v_body[:, 1:2] + oz * rx - ox * rz
        lz = v_body[:, 2:3] + ox * ry - oy * rx
        fx = -params.rotor_drag_xy * w * lx
        fy = -params.rotor_drag_xy * w * ly
        fz = thrust - params.rotor_drag_z * w * lz
    n = w.shape[0]
    force = np.zeros((n, 3))
    moment = np.empty((n, 3))
    force[:, 2] = fz.sum(axis=1)
    # sum_i r_i x (fx_i, fy_i, fz_i)
    moment[:, 0] = fz @ ry
    moment[:, 1] = -(fz @ rx)
    moment[:, 2] = -params.k_m * (w2 @ params.rotor_spin)
    if fx is not None and fy is not None:  # both set, or neither
        force[:, 0] = fx.sum(axis=1)
        force[:, 1] = fy.sum(axis=1)
        moment[:, 0] -= fy @ rz
        moment[:, 1] += fx @ rz
        moment[:, 2] += fy @ rx - fx @ ry
    return force, moment


def derivative(params: QuadParams, x: np.ndarray, w_cmd: np.ndarray) -> np.ndarray:
    """``dx/dt`` of the packed state (module equations).

    Parameters
    ----------
    params : QuadParams
    x : (n, 17) ndarray
    w_cmd : (n, 4) ndarray, [rad/s]
        Commanded rotor speeds (already clipped).

    Returns
    -------
    (n, 17) ndarray
    """
    att, omega, w = x[:, ATT], x[:, OMEGA], x[:, ROTOR]
    rot = rotation.to_matrix(att)
    v_body = np.einsum("nji,nj->ni", rot, x[:, VEL])
    force, moment = body_wrench(params, v_body, omega, w)
    dx = np.empty_like(x)
    dx[:, POS] = x[:, VEL]
    dx[:, VEL] = np.einsum("nij,nj->ni", rot, force) / params.mass
    dx[:, 5] -= params.gravity
    dx[:, ATT] = 0.5 * rotation.multiply(att, np.concatenate([np.zeros((x.shape[0], 1)), omega], 1))
    j = params.inertia
    gyro = rotation.cross(omega, omega @ j.T)  # omega x J omega
    dx[:, OMEGA] = (moment - gyro) @ params.inertia_inverse.T
    tau = np.where(w_cmd > w, params.tau_up, params.tau_down)
    dx[:, ROTOR] = (w_cmd - w) / tau
    return dx


def rk4_step(params: QuadParams, x: np.ndarray, w_cmd: np.ndarray, dt: float) -> np.ndarray:
    """One classical RK4 step of length ``dt`` [s] with ``w_cmd`` (n, 4) held; returns (n, 17).

    ``x+ = x + dt/6 (k1 + 2 k2 + 2 k3 + k4)``, then ``a+ <- a+ / |a+|``.
    """
    k1 = derivative(params, x, w_cmd)
    k2 = derivative(params, x + 0.5 * dt * k1, w_cmd)
    k3 = derivative(params, x + 0.5 * dt * k2, w_cmd)
    k4 = derivative(params, x + dt * k3, w_cmd)
    out = x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    out[:, ATT] /= np.linalg.norm(out[:, ATT], axis=1, keepdims=True)
    return out


def integrate_numpy(
    params: QuadParams, x: np.ndarray, w_cmd: np.ndarray, dt: float, steps: int
) -> np.ndarray:
    """``steps`` RK4 steps of ``dt`` [s] with the clipped command held; numpy; returns (n, 17)."""
    w_cmd = clip_command(params, w_cmd)
    for _ in range(int(steps)):
        x = rk4_step(params, x, w_cmd, dt)
    return x


def integrate(
    params: QuadParams,
    x: np.ndarray,
    w_cmd: np.ndarray,
    dt: float,
    steps: int,
    backend: str | None = None,
) -> np.ndarray:
    """``steps`` RK4 steps of ``dt`` [s] with the clipped command held; returns a new (n, 17).

    Parameters
    ----------
    params : QuadParams
    x : (n, 17) ndarray
    w_cmd : (n, 4) ndarray, [rad/s]
    dt : float, [s]
    steps : int
    backend : {"auto", "numpy", "numba"} or None
        See :func:`flocking.core.compiled.resolve_backend`.
    """
    from flocking.core.compiled import resolve_backend

    if resolve_backend(backend) == "numba":
        from flocking.quad.physics_kernel import integrate_numba

        return integrate_numba(params, x, clip_command(params, w_cmd), dt, steps)
    return integrate_numpy(params, x, w_cmd, dt, steps)


def advance_open_loop(
    params: QuadParams,
    state: QuadState,
    w_cmd: np.ndarray,
    duration: float,
    dt: float = 1e-3,
    backend: str | None = None,
) -> QuadState:
    """The state after ``duration`` [s] (a multiple of ``dt``) with rotor commands held.

    Parameters
    ----------
    params : QuadParams
    state : QuadState
    w_cmd : (n, 4) array_like, [rad/s]
    duration, dt : float, [s]
    backend : {"auto", "numpy", "numba"} or None
    """
    steps = round(duration / dt)
    if steps < 0 or abs(steps * dt - duration) > 1e-9 * max(1.0, duration):
        raise ValueError(f"duration {duration} s is not a non-negative multiple of dt {dt} s")
    x = integrate(params, pack(state), np.asarray(w_cmd, dtype=float), dt, steps, backend)
    return unpack(x, state.t + steps * dt)


__all__ = [
    "NX",
    "advance_open_loop",
    "body_wrench",
    "clip_command",
    "derivative",
    "integrate",
    "integrate_numpy",
    "pack",
    "rk4_step",
    "unpack",
]
