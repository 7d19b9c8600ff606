"""Mixer: collective thrust and torque -> rotor speed commands, saturating with priorities.

Rotor thrusts ``f = A^-1 [T, tau]`` (:attr:`QuadParams.allocation_inverse`), split into the
parts of thrust, roll/pitch and yaw: ``f = f_T + f_rp + f_y``. Within ``[f_min, f_max]``:

1. roll/pitch scaled by ``s = min(1, (f_max - f_min) / spread(f_rp))``;
2. the collective ``T`` shifted as little as possible so that ``T A^-1[:, 0] + s f_rp`` fits
   (torque before thrust, as PX4's airmode does for roll and pitch);
3. yaw scaled by the largest ``s_y`` in [0, 1] that still fits (yaw has the lowest priority);
4. ``w_cmd = sqrt(clip(f, f_min, f_max) / k_f)``.

Normalised torque (PX4's units): for the actuator effectiveness ``B = A T_max`` (actuators in
[0, 1]) and ``M = B^-1``, roll and pitch share the scale ``s_rp = max over roll, pitch of
sqrt(|M_col|^2 / (n_nonzero / 2))`` and yaw has ``s_y = max(M_col,yaw)``, as in PX4's
``ControlAllocationPseudoInverse``; a normalised torque ``u`` is the torque ``u / s``.
"""

from __future__ import annotations

import numpy as np

from flocking.quad.params import QuadParams


def torque_unit(params: QuadParams) -> np.ndarray:
    """(3,) torque [N m] of a unit normalised torque on roll, pitch, yaw (module docstring)."""
    b = params.allocation * params.rotor_thrust_max
    m = np.linalg.inv(b)  # rows actuators, columns [T, tau_x, tau_y, tau_z]
    scales = []
    for col in (1, 2):
        c = m[:, col]
        nnz = int(np.sum(np.abs(c) > 1e-3 * np.max(np.abs(c))))
        scales.append(np.sqrt(np.sum(c**2) / (nnz / 2.0)))
    s_rp = max(scales)
    s_y = float(np.max(m[:, 3]))
    return 1.0 / np.array([s_rp, s_rp, s_y])


def mix(params: QuadParams, collective: np.ndarray, torque: np.ndarray) -> np.ndarray:
    """Rotor speed commands for a collective thrust and a body torque (module docstring).

    Parameters
    ----------
    params : QuadParams
    collective : (n,) ndarray, [N]
    torque : (n, 3) ndarray, [N m]

    Returns
    -------
    w_cmd : (n, 4) ndarray, [rad/s]
    """
    inv = params.allocation_inverse  # (4, 4)
    f_min, f_max = params.rotor_thrust_min, params.rotor_thrust_max
    f_rp = torque[:, 0:1] * inv[:, 1] + torque[:, 1:2] * inv[:, 2]
    f_y = torque[:, 2:3] * inv[:, 3]
    spread = f_rp.max(axis=1) - f_rp.min(axis=1)
    s = np.minimum(1.0, (f_max - f_min) / np.maximum(spread, 1e-12))
    f_rp *= s[:, None]
    # collective c along u_T = A^-1[:, 0] (a pure thrust), shifted into the range where
    # f_min <= c u_T + f_rp <= f_max for every rotor
    u_t = inv[:, 0]
    lo = np.max((f_min - f_rp) / u_t, axis=1)
    hi = np.min((f_max - f_rp) / u_t, axis=1)
    base = np.where(lo <= hi, np.clip(collective, lo, hi), 0.5 * (lo + hi))
    f0 = base[:, None] * u_t + f_rp
    eps = 1e-12 * f_max  # [N] yaw parts below this take no room
    room = np.where(f_y > eps, f_max - f0, np.where(f_y < -eps, f_min - f0, np.inf))
    ratio = np.where(np.abs(f_y) > eps, room / np.where(np.abs(f_y) > eps, f_y, 1.0), np.inf)
    s_y = np.clip(ratio.min(axis=1), 0.0, 1.0)
    f = np.clip(f0 + s_y[:, None] * f_y, f_min, f_max)
    return np.sqrt(f / params.k_f)


__all__ = ["mix", "torque_unit"]
