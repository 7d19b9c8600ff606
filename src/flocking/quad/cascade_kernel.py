"""Numba kernel of the fast part of :meth:`flocking.quad.fleet.QuadFleet.advance`: between two
position ticks, the attitude loop, the rate loop, the mixer and the RK4 physics, vehicle by
vehicle in compiled loops. Each piece follows its numpy reference operation for operation:
:func:`flocking.quad.attitude_control.rate_setpoint`, :func:`flocking.quad.rate_control.
rate_control`, :func:`flocking.quad.mixer.mix`, :func:`flocking.quad.dynamics.rk4_step`; the
tests compare the fleets flown both ways. Importing this module requires numba.
"""

from __future__ import annotations

import math

import numpy as np

from flocking.core.compiled import inner_kernel, kernel
from flocking.quad.physics_kernel import rk4_step_one


@inner_kernel
def _qmul(a0, a1, a2, a3, b0, b1, b2, b3):
    """Hamilton product, scalar first."""
    return (
        a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
        a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
        a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
        a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0,
    )


@inner_kernel
def _body_z(w, x, y, z):
    return 2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)


@inner_kernel
def _between(ux, uy, uz, vx, vy, vz):
    """``rotation.between`` for one pair of unit vectors."""
    cx = uy * vz - uz * vy
    cy = uz * vx - ux * vz
    cz = ux * vy - uy * vx
    d = ux * vx + uy * vy + uz * vz
    w = 1.0 + d
    if w < 1e-12:  # opposite: half-turn about u x e_x (or u x e_y)
        w = 0.0
        cx, cy, cz = 0.0, uz, -uy
        if math.sqrt(cy * cy + cz * cz) < 1e-6:
            cx, cy, cz = -uz, 0.0, ux
    nq = math.sqrt(w * w + cx * cx + cy * cy + cz * cz)
    return w / nq, cx / nq, cy / nq, cz / nq


@inner_kernel
def _attitude(att, sp, kp, yaw_w, limit, out):
    """``rate_setpoint`` of one vehicle into ``out`` (3,)."""
    a0, a1, a2, a3 = att[0], att[1], att[2], att[3]
    s0, s1, s2, s3 = sp[0], sp[1], sp[2], sp[3]
    ex, ey, ez = _body_z(a0, a1, a2, a3)
    dx, dy, dz = _body_z(s0, s1, s2, s3)
    t0, t1, t2, t3 = _between(ex, ey, ez, dx, dy, dz)
    if abs(t1) > 1 - 1e-5 or abs(t2) > 1 - 1e-5:
        r0, r1, r2, r3 = s0, s1, s2, s3
    else:
        r0, r1, r2, r3 = _qmul(t0, t1, t2, t3, a0, a1, a2, a3)
    m0, m1, m2, m3 = _qmul(r0, -r1, -r2, -r3, s0, s1, s2, s3)
    if m0 < 0:
        m0, m3 = -m0, -m3
    mw = min(max(m0, -1.0), 1.0)
    mz = min(max(m3, -1.0), 1.0)
    y0 = math.cos(yaw_w * math.acos(mw))
    y3 = math.sin(yaw_w * math.asin(mz))
    d0, d1, d2, d3 = _qmul(r0, r1, r2, r3, y0, 0.0, 0.0, y3)
    e0, e1, e2, e3 = _qmul(a0, -a1, -a2, -a3, d0, d1, d2, d3)
    sgn = -1.0 if e0 < 0 else 1.0
    e = (e1, e2, e3)
    for i in range(3):
        v = kp[i] * (2.0 * sgn * e[i])
        out[i] = min(max(v, -limit[i]), limit[i])


@inner_kernel
def _rate(omega, sp, integ, last, deriv, table, alpha, dt, i_scale, u):
    """``rate_control`` of one vehicle: ``u`` (3,) out, memory arrays updated in place."""
    for i in range(3):
        d = deriv[i] + alpha * ((omega[i] - last[i]) / dt - deriv[i])
        e = sp[i] - omega[i]
        u[i] = table[0, i] * e + integ[i] - table[2, i] * d + table[3, i] * sp[i]
        f = max(0.0, 1.0 - (e / i_scale) ** 2)
        v = integ[i] + f * table[1, i] * e * dt
        integ[i] = min(max(v, -table[4, i]), table[4, i])
        deriv[i] = d
        last[i] = omega[i]


@inner_kernel
def _mix(collective, tx, ty, tz, inv, f_min, f_max, k_f, out):
    """``mix`` of one vehicle into ``out`` (4,) [rad/s]."""
    f_rp = np.empty(4)
    f_y = np.empty(4)
    for i in range(4):
        f_rp[i] = tx * inv[i, 1] + ty * inv[i, 2]
        f_y[i] = tz * inv[i, 3]
    spread = f_rp.max() - f_rp.min()
    s = min(1.0, (f_max - f_min) / max(spread, 1e-12))
    lo = -np.inf
    hi = np.inf
    for i in range(4):
        f_rp[i] *= s
        lo = max(lo, (f_min - f_rp[i]) / inv[i, 0])
        hi = min(hi, (f_max - f_rp[i]) / inv[i, 0])
    base = min(max(collective, lo), hi) if lo <= hi else 0.5 * (lo + hi)
    s_y = np.inf
    eps = 1e-12 * f_max
    for i in range(4):
        f0 = base * inv[i, 0] + f_rp[i]
        f_rp[i] = f0
        if f_y[i] > eps:
            s_y = min(s_y, (f_max - f0) / f_y[i])
        elif f_y[i] < -eps:
            s_y = min(s_y, (f_min - f0) / f_y[i])
    s_y = min(max(s_y, 0.0), 1.0)
    for i in range(4):
        f = min(max(f_rp[i] + s_y * f_y[i], f_min), f_max)
        out[i] = math.sqrt(f / k_f)


@kernel
def run_inner(
    x, w_cmd, att_sp, collective, rate_sp, rate_int, last_rate, rate_deriv,
    k0, k1, d_rate, d_att, dt,
    att_kp, yaw_w, rate_limit, rate_table, rate_alpha, i_scale, torque_unit,
    inv, f_min, f_max, c, r, spin, jmat, jinv,
):  # fmt: skip
    """Ticks ``k0 .. k1 - 1`` of every vehicle; all state arrays updated in place."""
    n = x.shape[0]
    k_1 = np.empty(17)
    k_2 = np.empty(17)
    k_3 = np.empty(17)
    k_4 = np.empty(17)
    tmp = np.empty(17)
    u = np.empty(3)
    rate_dt = d_rate * dt
    for a in range(n):
        xa = x[a]
        for k in range(k0, k1):
            if k % d_att == 0:
                _attitude(xa[6:10], att_sp[a], att_kp, yaw_w, rate_limit, rate_sp[a])
            if k % d_rate == 0:
                _rate(
                    xa[10:13],
                    rate_sp[a],
                    rate_int[a],
                    last_rate[a],
                    rate_deriv[a],
                    rate_table,
                    rate_alpha,
                    rate_dt,
                    i_scale,
                    u,
                )
                _mix(
                    collective[a],
                    u[0] * torque_unit[0],
                    u[1] * torque_unit[1],
                    u[2] * torque_unit[2],
                    inv,
                    f_min,
                    f_max,
                    c[2],
                    w_cmd[a],
                )
            rk4_step_one(xa, w_cmd[a], dt, c, r, spin, jmat, jinv, k_1, k_2, k_3, k_4, tmp)


__all__ = ["run_inner"]
