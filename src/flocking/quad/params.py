"""Physical parameters of a quadrotor, and two presets (PX4's Iris, the Crazyflie 2.x).

Frames and signs used throughout :mod:`flocking.quad`:

- world frame ENU (x east, y north, z up), gravity ``-g e_z``;
- body frame FLU (x forward, y left, z up), rotor thrust along body ``+z``;
- rotor order as PX4's quad-x (and the Iris SDF): 0 front-right, 1 rear-left, 2 front-left,
  3 rear-right;
- ``rotor_spin[i] = +1`` when rotor ``i`` turns counter-clockwise seen from above (angular
  velocity along body ``+z``); its reaction (drag) moment on the body is then
  ``-spin_i k_m w_i^2 e_z``.

Rotor model (per rotor ``i``, speed ``w_i`` [rad/s], position ``r_i`` in the body frame)::

    T_i = k_f w_i^2 e_z                                   thrust [N]
    H_i = -w_i diag(c_xy, c_xy, c_z) (v_b + omega x r_i)   rotor drag ("H force") [N]
    M_i = r_i x (T_i + H_i) - spin_i k_m w_i^2 e_z         moment about the centre of mass [N m]

with ``v_b`` the body-frame velocity (no wind). Motor lag, first order with asymmetric time
constants: ``dw_i/dt = (w_cmd,i - w_i) / tau``, ``tau = tau_up`` if ``w_cmd,i > w_i`` else
``tau_down``, commands clipped to ``[rotor_speed_min, rotor_speed_max]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import cached_property

import numpy as np

GRAVITY = 9.81  # [m/s^2], as in RotorPy
RPM_TO_RAD_S = 2.0 * math.pi / 60.0


def _frozen_array(x, shape: tuple[int, ...], name: str) -> np.ndarray:
    a = np.array(x, dtype=float)
    if a.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class QuadParams:
    """One quadrotor's rigid-body, rotor and motor constants (SI units, frames as in the module).

    Parameters
    ----------
    name : str
    mass : float, [kg]
    inertia : (3, 3) array_like, [kg m^2]
        Inertia tensor about the centre of mass, body axes.
    rotor_positions : (4, 3) array_like, [m]
        Rotor hubs relative to the centre of mass, body FLU, PX4 quad-x order.
    rotor_spin : (4,) array_like of +1/-1
        +1 counter-clockwise seen from above.
    k_f : float, [N/(rad/s)^2]
        Thrust coefficient, ``T = k_f w^2``.
    k_m : float, [N m/(rad/s)^2]
        Yaw (drag) moment coefficient, ``Q = k_m w^2``.
    tau_up, tau_down : float, [s]
        Motor time constants when speeding up / slowing down.
    rotor_speed_min, rotor_speed_max : float, [rad/s]
        Limits of the commanded rotor speed.
    rotor_drag_xy, rotor_drag_z : float, [N/((rad/s)(m/s))]
        Rotor-drag coefficients (``H_i`` above); 0 switches drag off.
    prop_radius : float, [m]
        Propeller radius, for the vehicle's size.
    gravity : float, [m/s^2]
    source : str
        Where the numbers come from.
    """

    name: str
    mass: float
    inertia: np.ndarray
    rotor_positions: np.ndarray
    rotor_spin: np.ndarray
    k_f: float
    k_m: float
    tau_up: float
    tau_down: float
    rotor_speed_min: float
    rotor_speed_max: float
    rotor_drag_xy: float = 0.0
    rotor_drag_z: float = 0.0
    prop_radius: float = 0.0
    gravity: float = GRAVITY
    source: str = field(default="", repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "inertia", _frozen_array(self.inertia, (3, 3), "inertia"))
        object.__setattr__(
            self, "rotor_positions", _frozen_array(self.rotor_positions, (4, 3), "rotor_positions")
        )
        object.__setattr__(self, "rotor_spin", _frozen_array(self.rotor_spin, (4,), "rotor_spin"))
        if self.mass <= 0 or self.k_f <= 0 or self.k_m < 0:
            raise ValueError("mass and k_f must be positive, k_m non-negative")
        if self.tau_up <= 0 or self.tau_down <= 0:
            raise ValueError("motor time constants must be positive")
        if not 0 <= self.rotor_speed_min < self.rotor_speed_max:
            raise ValueError("need 0 <= rotor_speed_min < rotor_speed_max")
        if not np.allclose(self.inertia, self.inertia.T):
            raise ValueError("inertia must be symmetric")
        if np.any(np.linalg.eigvalsh(self.inertia) <= 0):
            raise ValueError("inertia must be positive definite")

    # --- derived quantities -----------------------------------------------------------------

    @property
    def weight(self) -> float:
        """``m g`` [N]."""
        return self.mass * self.gravity

    @property
    def hover_rotor_speed(self) -> float:
        """Rotor speed at which four rotors carry the weight, ``sqrt(m g / (4 k_f))`` [rad/s]."""
        return math.sqrt(self.weight / (4.0 * self.k_f))

    @property
    def rotor_thrust_max(self) -> float:
        """``k_f w_max^2`` [N], one rotor."""
        return self.k_f * self.rotor_speed_max**2

    @property
    def rotor_thrust_min(self) -> float:
        """``k_f w_min^2`` [N], one rotor."""
        return self.k_f * self.rotor_speed_min**2

    @property
    def thrust_to_weight(self) -> float:
        """Maximum total thrust over weight."""
        return 4.0 * self.rotor_thrust_max / self.weight

    @property
    def body_radius(self) -> float:
        """Radius of the ball that holds the vehicle, ``max_i |r_i,xy| + prop_radius`` [m]: the
        arm span (centre of mass to the farthest rotor hub, in the rotor plane) plus a
        propeller. Every clearance, collision and inside count of a formation uses it (the
        body a ball of this radius about the centre, in 3D)."""
        arm = float(np.max(np.hypot(self.rotor_positions[:, 0], self.rotor_positions[:, 1])))
        return arm + self.prop_radius

    @property
    def diameter(self) -> float:
        """Tip-to-tip size, ``2 body_radius`` [m]: two vehicles closer than it have collided."""
        return 2.0 * self.body_radius

    @cached_property
    def inertia_inverse(self) -> np.ndarray:
        """(3, 3) ``J^-1`` [1/(kg m^2)]."""
        inv = np.linalg.inv(self.inertia)
        inv.setflags(write=False)
        return inv

    @cached_property
    def allocation(self) -> np.ndarray:
        """(4, 4) matrix ``A`` with ``[T, tau_x, tau_y, tau_z] = A f``, f the rotor thrusts [N].

        Rows: ``T = sum f_i``; ``tau_x = sum y_i f_i``; ``tau_y = -sum x_i f_i``;
        ``tau_z = -sum spin_i (k_m / k_f) f_i`` (thrust moments ``r_i x f_i e_z``, drag moments).
        """
        r = self.rotor_positions
        a = np.vstack([np.ones(4), r[:, 1], -r[:, 0], -self.rotor_spin * (self.k_m / self.k_f)])
        a.setflags(write=False)
        return a

    @cached_property
    def allocation_inverse(self) -> np.ndarray:
        """(4, 4) ``A^-1``: rotor thrusts [N] from ``[T, tau_x, tau_y, tau_z]``."""
        inv = np.linalg.inv(self.allocation)
        inv.setflags(write=False)
        return inv

    def with_(self, **changes) -> QuadParams:
        """A copy with some fields changed (``dataclasses.replace``)."""
        return replace(self, **changes)


def _x_layout(dx_front: float, dy_front: float, dx_rear: float, dy_rear: float, z: float):
    """Rotor hubs in PX4 quad-x order (FR, RL, FL, RR) in body FLU [m]."""
    return [
        [dx_front, -dy_front, z],
        [-dx_rear, dy_rear, z],
        [dx_front, dy_front, z],
        [-dx_rear, -dy_rear, z],
    ]


_QUAD_X_SPIN = np.array([1.0, 1.0, -1.0, -1.0])  # FR and RL counter-clockwise, FL and RR clockwise

IRIS = QuadParams(
    name="iris",
    mass=1.5,
    inertia=np.diag([0.029125, 0.029125, 0.055225]),
    rotor_positions=_x_layout(0.13, 0.22, 0.13, 0.20, 0.023),
    rotor_spin=_QUAD_X_SPIN,
    k_f=5.84e-6,
    k_m=0.06 * 5.84e-6,
    tau_up=0.0125,
    tau_down=0.025,
    rotor_speed_min=0.0,
    rotor_speed_max=1100.0,
    rotor_drag_xy=1.75e-4,
    rotor_drag_z=0.0,
    prop_radius=0.128,
    source=(
        "PX4-SITL_gazebo-classic models/iris/iris.sdf.jinja: base_link mass 1.5 kg (the four "
        "5 g rotor links left out), inertia diag(0.029125, 0.029125, 0.055225) kg m^2, rotor "
        "poses (0.13, -0.22, 0.023), (-0.13, 0.2, 0.023), (0.13, 0.22, 0.023), "
        "(-0.13, -0.2, 0.023) m with turning directions ccw, ccw, cw, cw; gazebo_motor_model: "
        "motorConstant 5.84e-6 N/(rad/s)^2, momentConstant 0.06 m (k_m = 0.06 k_f), "
        "timeConstantUp 0.0125 s, timeConstantDown 0.025 s, maxRotVelocity 1100 rad/s, "
        "rotorDragCoefficient 1.75e-4 (in-plane drag only, so rotor_drag_z = 0); propeller "
        "radius 0.128 m from the rotor visual. The rolling-moment coefficient (1e-6) is not "
        "modelled."
    ),
)

_CF2X_KF = 3.16e-10 / RPM_TO_RAD_S**2  # 3.16e-10 N/rpm^2 -> 2.8815e-8 N/(rad/s)^2
_CF2X_KM = 7.94e-12 / RPM_TO_RAD_S**2  # 7.94e-12 N m/rpm^2 -> 7.2402e-10 N m/(rad/s)^2
_CF2X_MASS = 0.027
_CF2X_THRUST2WEIGHT = 2.25
_CF2X_ARM = 0.0397
_CF2X_D = _CF2X_ARM / math.sqrt(2.0)

CF2X = QuadParams(
    name="cf2x",
    mass=_CF2X_MASS,
    inertia=np.diag([1.4e-5, 1.4e-5, 2.17e-5]),
    rotor_positions=_x_layout(_CF2X_D, _CF2X_D, _CF2X_D, _CF2X_D, 0.0),
    rotor_spin=_QUAD_X_SPIN,
    k_f=_CF2X_KF,
    k_m=_CF2X_KM,
    tau_up=0.072,
    tau_down=0.072,
    rotor_speed_min=0.0,
    rotor_speed_max=math.sqrt(_CF2X_THRUST2WEIGHT * _CF2X_MASS * GRAVITY / (4.0 * _CF2X_KF)),
    rotor_drag_xy=9.1785e-7,
    rotor_drag_z=10.311e-7,
    prop_radius=2.31348e-2,
    source=(
        "gym-pybullet-drones assets/cf2x.urdf: mass 0.027 kg, arm 0.0397 m (rotors on the "
        "diagonals, X frame), kf 3.16e-10 N/rpm^2 and km 7.94e-12 N m/rpm^2 (converted with "
        "1 rpm = 2 pi/60 rad/s), inertia diag(1.4, 1.4, 2.17)e-5 kg m^2, thrust2weight 2.25 "
        "(sets rotor_speed_max = sqrt(2.25 m g / (4 k_f))), prop_radius 2.31348e-2 m, "
        "drag_coeff_xy 9.1785e-7 and drag_coeff_z 10.311e-7 N/((rad/s)(m/s)) (applied per rotor "
        "here). Rotor order and spin mapped to PX4 quad-x (its z_torque signs: props 0 and 2 "
        "counter-clockwise). Motor time constant 0.072 s (symmetric) from RotorPy 3.0.0 "
        "vehicles/crazyflie_params.py (tau_m); the URDF has none."
    ),
)

PRESETS: dict[str, QuadParams] = {"iris": IRIS, "cf2x": CF2X}


def preset(name: str) -> QuadParams:
    """The preset called ``name`` (case-insensitive): ``"iris"`` or ``"cf2x"``.

    Raises
    ------
    KeyError
        With the list of known presets, for any other name.
    """
    key = str(name).strip().lower()
    if key not in PRESETS:
        raise KeyError(f"unknown quadrotor preset {name!r}; known presets: {', '.join(PRESETS)}")
    return PRESETS[key]


__all__ = ["CF2X", "GRAVITY", "IRIS", "PRESETS", "QuadParams", "preset"]
