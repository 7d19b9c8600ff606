"""Body-rate PID (PX4 ``RateControl``): rate setpoint -> normalised torque.

Per body axis, with ``e = omega_sp - omega`` [rad/s]::

    u  = K_p e + i - K_d omega_dot + K_ff omega_sp
    i <- clip(i + f K_i e dt, -i_max, i_max),  f = max(0, 1 - (e / 400 deg/s)^2)

``omega_dot`` is the finite difference of the measured rates, low-passed at
``imu_dgyro_cutoff``. ``u`` is in PX4's normalised torque units
(:func:`flocking.quad.mixer.torque_unit`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flocking.quad.gains import CascadeGains

I_FACTOR_RATE = np.radians(400.0)  # [rad/s], PX4's integrator attenuation scale


@dataclass(frozen=True, eq=False)
class RateLoopMemory:
    """Memory of the rate loop, n vehicles.

    Attributes
    ----------
    integral : (n, 3) ndarray, [-]
    last_rate : (n, 3) ndarray, [rad/s]
    rate_derivative : (n, 3) ndarray, [rad/s^2]
        Low-passed.
    """

    integral: np.ndarray
    last_rate: np.ndarray
    rate_derivative: np.ndarray

    @classmethod
    def zeros(cls, omega: np.ndarray) -> RateLoopMemory:
        """Fresh memory for vehicles turning at ``omega`` (n, 3) [rad/s]."""
        w = np.array(omega, dtype=float)
        return cls(np.zeros_like(w), w, np.zeros_like(w))


def rate_gains(gains: CascadeGains) -> np.ndarray:
    """(5, 3) rows P, I, D, FF, integrator limit for roll, pitch, yaw."""
    axes = ("roll", "pitch", "yaw")
    rows = [[getattr(gains, f"mc_{a}rate_{t}") for a in axes] for t in ("p", "i", "d", "ff")]
    rows.append([gains.mc_rr_int_lim, gains.mc_pr_int_lim, gains.mc_yr_int_lim])
    return np.array(rows)


def rate_control(
    gains: CascadeGains,
    memory: RateLoopMemory,
    omega: np.ndarray,
    omega_sp: np.ndarray,
    dt: float,
    table: np.ndarray | None = None,
) -> tuple[np.ndarray, RateLoopMemory]:
    """One tick of the rate PID (module equations).

    Parameters
    ----------
    gains : CascadeGains
    memory : RateLoopMemory
    omega, omega_sp : (n, 3) ndarray, [rad/s]
    dt : float, [s]
    table : (5, 3) ndarray, optional
        :func:`rate_gains` of ``gains``, precomputed.

    Returns
    -------
    u : (n, 3) ndarray
        Normalised torque.
    memory : RateLoopMemory
    """
    kp, ki, kd, kff, ilim = rate_gains(gains) if table is None else table
    alpha = dt / (dt + 1.0 / (2.0 * np.pi * gains.imu_dgyro_cutoff))
    deriv = memory.rate_derivative + alpha * (
        (omega - memory.last_rate) / dt - memory.rate_derivative
    )
    e = omega_sp - omega
    u = kp * e + memory.integral - kd * deriv + kff * omega_sp
    f = np.maximum(0.0, 1.0 - (e / I_FACTOR_RATE) ** 2)
    integral = np.clip(memory.integral + f * ki * e * dt, -ilim, ilim)
    return u, RateLoopMemory(integral, np.array(omega, dtype=float), deriv)


__all__ = ["RateLoopMemory", "rate_control", "rate_gains"]
