"""Gains for another airframe: PX4's defaults rescaled by the rate loop's authority.

PX4's rate gains act on normalised torque, whose size in angular acceleration differs between
airframes: ``alpha_unit = torque_unit / diag(J)`` [rad/s^2] (:func:`flocking.quad.mixer.
torque_unit`). Scaling each axis's rate P/I/D/FF by ``alpha_unit(reference) / alpha_unit(params)``
gives the new airframe the reference's rate-loop dynamics (up to motor lag); the outer loops are
in SI units and stay as they are.
"""

from __future__ import annotations

import numpy as np

from flocking.quad.gains import PX4_DEFAULTS, CascadeGains
from flocking.quad.mixer import torque_unit
from flocking.quad.params import IRIS, QuadParams


def angular_authority(params: QuadParams) -> np.ndarray:
    """(3,) angular acceleration [rad/s^2] of a unit normalised torque, roll/pitch/yaw."""
    return torque_unit(params) / np.diag(params.inertia)


def gains_for(
    params: QuadParams, base: CascadeGains = PX4_DEFAULTS, reference: QuadParams = IRIS
) -> CascadeGains:
    """``base`` with its rate-loop gains rescaled from ``reference`` to ``params`` (module doc)."""
    ratio = angular_authority(reference) / angular_authority(params)
    changes = {}
    for axis, r in zip(("roll", "pitch", "yaw"), ratio, strict=True):
        for term in ("p", "i", "d", "ff"):
            name = f"mc_{axis}rate_{term}"
            changes[name] = getattr(base, name) * float(r)
    return base.with_(**changes)


__all__ = ["angular_authority", "gains_for"]
