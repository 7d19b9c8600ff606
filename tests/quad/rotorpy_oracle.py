"""RotorPy 3.0.0's ``Multirotor`` configured with a :class:`QuadParams` (test helper)."""

from __future__ import annotations

import numpy as np

from flocking.quad.params import QuadParams

TIGHT = {"method": "RK45", "rtol": 1e-10, "atol": 1e-12}


def rotorpy_params(params: QuadParams, tau_m: float) -> dict:
    """RotorPy's ``quad_params`` dict: same body, rotors and rotor drag, a symmetric motor lag.

    RotorPy's yaw moment is ``rotor_directions_i k_m w_i^2``; ours ``-spin_i k_m w_i^2``. Its
    rotor drag ``-w_i diag(k_d, k_d, k_z) (v_b + omega x r_i)`` is our ``H_i``; parasitic drag,
    translational lift and flapping are set to zero.
    """
    j = params.inertia
    return {
        "mass": params.mass,
        "Ixx": j[0, 0],
        "Iyy": j[1, 1],
        "Izz": j[2, 2],
        "Ixy": j[0, 1],
        "Ixz": j[0, 2],
        "Iyz": j[1, 2],
        "num_rotors": 4,
        "rotor_pos": {f"r{i + 1}": np.array(params.rotor_positions[i]) for i in range(4)},
        "rotor_directions": -np.array(params.rotor_spin),
        "rI": np.zeros(3),
        "c_Dx": 0.0,
        "c_Dy": 0.0,
        "c_Dz": 0.0,
        "k_eta": params.k_f,
        "k_m": params.k_m,
        "k_d": params.rotor_drag_xy,
        "k_z": params.rotor_drag_z,
        "k_h": 0.0,
        "k_flap": 0.0,
        "tau_m": tau_m,
        "rotor_speed_min": params.rotor_speed_min,
        "rotor_speed_max": params.rotor_speed_max,
        "motor_noise_std": 0.0,
    }


def make_multirotor(params: QuadParams, tau_m: float):
    """A RotorPy ``Multirotor`` (aero on, so that rotor drag counts; no ground) at tight tol."""
    from rotorpy.vehicles.multirotor import Multirotor

    return Multirotor(
        rotorpy_params(params, tau_m),
        control_abstraction="cmd_motor_speeds",
        aero=True,
        enable_ground=False,
        integrator_kwargs=dict(TIGHT),
    )


def rotorpy_state(q, p, att_wxyz, omega, rotor) -> dict:
    """RotorPy's state dict for one vehicle; its quaternion is scalar last ``[x, y, z, w]``."""
    att = np.asarray(att_wxyz, dtype=float)
    return {
        "x": np.array(q, dtype=float),
        "v": np.array(p, dtype=float),
        "q": np.array([att[1], att[2], att[3], att[0]]),
        "w": np.array(omega, dtype=float),
        "wind": np.zeros(3),
        "rotor_speeds": np.array(rotor, dtype=float),
    }


def wxyz(rotorpy_q) -> np.ndarray:
    """RotorPy's ``[x, y, z, w]`` as ``(w, x, y, z)``."""
    q = np.asarray(rotorpy_q)
    return np.array([q[3], q[0], q[1], q[2]])
