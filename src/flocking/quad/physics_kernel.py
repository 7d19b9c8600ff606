"""Numba kernel of :func:`flocking.quad.dynamics.integrate_numpy`: the same RK4 steps of the
same equations, vehicle by vehicle in compiled loops (no temporaries), agreeing with the numpy
reference to rounding. Importing this module requires numba.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from flocking.core.compiled import inner_kernel, kernel
from flocking.quad.params import QuadParams


@inner_kernel
def _deriv(x, cmd, c, r, spin, jmat, jinv, out):
    """``dx/dt`` of one vehicle (17,) into ``out``; constants ``c`` as packed by ``constants``."""
    mass, g, kf, km, tau_up, tau_down, dxy, dz = c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7]
    vx, vy, vz = x[3], x[4], x[5]
    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    ox, oy, oz = x[10], x[11], x[12]
    # R(a), body -> world
    r00 = 1.0 - 2.0 * (qy * qy + qz * qz)
    r01 = 2.0 * (qx * qy - qw * qz)
    r02 = 2.0 * (qx * qz + qw * qy)
    r10 = 2.0 * (qx * qy + qw * qz)
    r11 = 1.0 - 2.0 * (qx * qx + qz * qz)
    r12 = 2.0 * (qy * qz - qw * qx)
    r20 = 2.0 * (qx * qz - qw * qy)
    r21 = 2.0 * (qy * qz + qw * qx)
    r22 = 1.0 - 2.0 * (qx * qx + qy * qy)
    # v_b = R^T v
    bx = r00 * vx + r10 * vy + r20 * vz
    by = r01 * vx + r11 * vy + r21 * vz
    bz = r02 * vx + r12 * vy + r22 * vz
    fx = 0.0
    fy = 0.0
    fz = 0.0
    mx = 0.0
    my = 0.0
    mz = 0.0
    for i in range(4):
        w = x[13 + i]
        px, py, pz = r[i, 0], r[i, 1], r[i, 2]
        # local airspeed v_b + omega x r_i
        lx = bx + oy * pz - oz * py
        ly = by + oz * px - ox * pz
        lz = bz + ox * py - oy * px
        hx = -w * dxy * lx
        hy = -w * dxy * ly
        hz = kf * w * w - w * dz * lz  # thrust plus axial drag
        fx += hx
        fy += hy
        fz += hz
        mx += py * hz - pz * hy
        my += pz * hx - px * hz
        mz += px * hy - py * hx - spin[i] * km * w * w
    out[0] = vx
    out[1] = vy
    out[2] = vz
    out[3] = (r00 * fx + r01 * fy + r02 * fz) / mass
    out[4] = (r10 * fx + r11 * fy + r12 * fz) / mass
    out[5] = (r20 * fx + r21 * fy + r22 * fz) / mass - g
    # 1/2 a (x) (0, omega)
    out[6] = 0.5 * (-qx * ox - qy * oy - qz * oz)
    out[7] = 0.5 * (qw * ox + qy * oz - qz * oy)
    out[8] = 0.5 * (qw * oy - qx * oz + qz * ox)
    out[9] = 0.5 * (qw * oz + qx * oy - qy * ox)
    # J^-1 (M - omega x J omega)
    jx = jmat[0, 0] * ox + jmat[0, 1] * oy + jmat[0, 2] * oz
    jy = jmat[1, 0] * ox + jmat[1, 1] * oy + jmat[1, 2] * oz
    jz = jmat[2, 0] * ox + jmat[2, 1] * oy + jmat[2, 2] * oz
    ex = mx - (oy * jz - oz * jy)
    ey = my - (oz * jx - ox * jz)
    ez = mz - (ox * jy - oy * jx)
    out[10] = jinv[0, 0] * ex + jinv[0, 1] * ey + jinv[0, 2] * ez
    out[11] = jinv[1, 0] * ex + jinv[1, 1] * ey + jinv[1, 2] * ez
    out[12] = jinv[2, 0] * ex + jinv[2, 1] * ey + jinv[2, 2] * ez
    for i in range(4):
        w = x[13 + i]
        tau = tau_up if cmd[i] > w else tau_down
        out[13 + i] = (cmd[i] - w) / tau


@inner_kernel
def rk4_step_one(xa, ca, dt, c, r, spin, jmat, jinv, k1, k2, k3, k4, tmp):
    """One RK4 step of one vehicle, ``xa`` (17,) updated in place; ``k1..tmp`` scratch (17,)."""
    _deriv(xa, ca, c, r, spin, jmat, jinv, k1)
    for k in range(17):
        tmp[k] = xa[k] + 0.5 * dt * k1[k]
    _deriv(tmp, ca, c, r, spin, jmat, jinv, k2)
    for k in range(17):
        tmp[k] = xa[k] + 0.5 * dt * k2[k]
    _deriv(tmp, ca, c, r, spin, jmat, jinv, k3)
    for k in range(17):
        tmp[k] = xa[k] + dt * k3[k]
    _deriv(tmp, ca, c, r, spin, jmat, jinv, k4)
    for k in range(17):
        xa[k] = xa[k] + (dt / 6.0) * (k1[k] + 2.0 * k2[k] + 2.0 * k3[k] + k4[k])
    nq = math.sqrt(xa[6] ** 2 + xa[7] ** 2 + xa[8] ** 2 + xa[9] ** 2)
    for k in range(6, 10):
        xa[k] /= nq


@kernel
def _integrate(x, cmd, dt, steps, c, r, spin, jmat, jinv):
    n = x.shape[0]
    out = x.copy()
    k1 = np.empty(17)
    k2 = np.empty(17)
    k3 = np.empty(17)
    k4 = np.empty(17)
    tmp = np.empty(17)
    for a in range(n):
        for _ in range(steps):
            rk4_step_one(out[a], cmd[a], dt, c, r, spin, jmat, jinv, k1, k2, k3, k4, tmp)
    return out


@lru_cache(maxsize=32)  # QuadParams hash by identity; the arrays are read-only
def constants(params: QuadParams):
    """The kernels' constants of ``params``: (c, r, spin, J, J^-1) arrays."""
    c = np.array(
        [
            params.mass,
            params.gravity,
            params.k_f,
            params.k_m,
            params.tau_up,
            params.tau_down,
            params.rotor_drag_xy,
            params.rotor_drag_z,
        ]
    )
    j = np.ascontiguousarray(params.inertia, dtype=float)
    return (
        c,
        np.ascontiguousarray(params.rotor_positions, dtype=float),
        np.ascontiguousarray(params.rotor_spin, dtype=float),
        j,
        np.linalg.inv(j),
    )


def integrate_numba(
    params: QuadParams, x: np.ndarray, w_cmd: np.ndarray, dt: float, steps: int
) -> np.ndarray:
    """``steps`` RK4 steps of ``dt`` [s]; ``x`` (n, 17), ``w_cmd`` (n, 4) already clipped."""
    x = np.ascontiguousarray(x, dtype=float)
    w_cmd = np.ascontiguousarray(w_cmd, dtype=float)
    return _integrate(x, w_cmd, float(dt), int(steps), *constants(params))


__all__ = ["constants", "integrate_numba", "rk4_step_one"]
