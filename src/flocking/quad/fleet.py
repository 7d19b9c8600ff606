"""n quadrotors under the PX4-style cascade, each loop at its own rate: the simulated plant.

One physics tick is ``dt = 1 / physics_hz``. At tick ``k`` (counted from the start of the
simulation, so that loop phases survive successive calls), in this order:

- ``k % (physics_hz / position_hz) == 0``: position and velocity loops
  (:mod:`flocking.quad.position_control`) -> thrust vector; with the yaw target -> attitude
  setpoint and collective thrust (:func:`flocking.quad.attitude_control.attitude_setpoint`);
- ``k % (physics_hz / attitude_hz) == 0``: attitude loop -> rate setpoint;
- ``k % (physics_hz / rate_hz) == 0``: rate loop -> torque ``u * torque_unit``; mixer -> rotor
  speed commands;
- one RK4 step of the rigid bodies with the commands held (:mod:`flocking.quad.dynamics`).

The loops read the true state (no estimator, no sensor noise).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from flocking.quad import dynamics, rotation
from flocking.quad.attitude_control import attitude_setpoint, rate_setpoint
from flocking.quad.gains import PX4_DEFAULTS, CascadeGains
from flocking.quad.mixer import mix, torque_unit
from flocking.quad.params import QuadParams
from flocking.quad.position_control import (
    VelocityLoopMemory,
    velocity_control,
    velocity_setpoint,
)
from flocking.quad.rate_control import I_FACTOR_RATE, RateLoopMemory, rate_control, rate_gains
from flocking.quad.setpoint import Setpoint
from flocking.quad.state import QuadState, hover_state


@dataclass(frozen=True)
class LoopRates:
    """Rates [Hz] of the physics and of each loop; each must divide the one above it."""

    physics_hz: int = 1000
    rate_hz: int = 500
    attitude_hz: int = 250
    position_hz: int = 50

    def __post_init__(self) -> None:
        chain = [self.physics_hz, self.rate_hz, self.attitude_hz, self.position_hz]
        if any(int(r) != r or r <= 0 for r in chain):
            raise ValueError(f"loop rates must be positive integers, got {chain}")
        for fast, slow in zip(chain, chain[1:], strict=False):
            if fast % slow:
                raise ValueError(f"loop rate {slow} Hz does not divide {fast} Hz")

    @property
    def dt(self) -> float:
        """Physics step [s]."""
        return 1.0 / self.physics_hz

    def divisors(self) -> tuple[int, int, int]:
        """Physics ticks per rate, attitude and position tick."""
        return (
            self.physics_hz // self.rate_hz,
            self.physics_hz // self.attitude_hz,
            self.physics_hz // self.position_hz,
        )


@dataclass(frozen=True, eq=False)
class ControllerMemory:
    """Everything the cascade remembers between ticks, n vehicles.

    Attributes
    ----------
    velocity : VelocityLoopMemory
    rate : RateLoopMemory
    att_sp : (n, 4) ndarray
        Attitude setpoint of the last position tick.
    collective : (n,) ndarray, [N]
        Collective thrust setpoint of the last position tick.
    rate_sp : (n, 3) ndarray, [rad/s]
        Rate setpoint of the last attitude tick.
    w_cmd : (n, 4) ndarray, [rad/s]
        Rotor commands of the last rate tick.
    """

    velocity: VelocityLoopMemory
    rate: RateLoopMemory
    att_sp: np.ndarray
    collective: np.ndarray
    rate_sp: np.ndarray
    w_cmd: np.ndarray


@dataclass(frozen=True, eq=False)
class FleetState:
    """Vehicles plus controller memory at physics tick ``tick``.

    ``t``, ``q`` (n, 3) [m], ``p`` (n, 3) [m/s], ``att`` (n, 4), ``omega`` (n, 3) [rad/s] and
    ``rotor`` (n, 4) [rad/s] are those of :attr:`vehicles` (:class:`QuadState`).
    """

    vehicles: QuadState
    control: ControllerMemory
    tick: int

    @property
    def t(self) -> float:
        """Time [s] of the vehicles' state."""
        return self.vehicles.t

    @property
    def q(self) -> np.ndarray:
        """Positions (n, 3) [m], world ENU."""
        return self.vehicles.q

    @property
    def p(self) -> np.ndarray:
        """Velocities (n, 3) [m/s], world ENU."""
        return self.vehicles.p

    @property
    def att(self) -> np.ndarray:
        """Attitude quaternions (n, 4), scalar first, body FLU -> world ENU."""
        return self.vehicles.att

    @property
    def omega(self) -> np.ndarray:
        """Body rates (n, 3) [rad/s], body frame."""
        return self.vehicles.omega

    @property
    def rotor(self) -> np.ndarray:
        """Rotor speeds (n, 4) [rad/s], PX4 quad-x order."""
        return self.vehicles.rotor

    @property
    def n(self) -> int:
        """Number of vehicles n."""
        return self.vehicles.n


class QuadFleet:
    """Advance n identical quadrotors under the cascade.

    Parameters
    ----------
    params : QuadParams
    gains : CascadeGains
    rates : LoopRates
    backend : {"auto", "numpy", "numba"} or None
        ``"numba"`` runs everything between two position ticks (attitude, rate, mixer, physics)
        in :mod:`flocking.quad.cascade_kernel`; ``"numpy"`` runs the numpy references.
    """

    def __init__(
        self,
        params: QuadParams,
        gains: CascadeGains = PX4_DEFAULTS,
        rates: LoopRates | None = None,
        backend: str | None = None,
    ) -> None:
        self.params = params
        self.gains = gains
        self.rates = rates if rates is not None else LoopRates()
        from flocking.core.compiled import resolve_backend

        self.backend = resolve_backend(backend)
        self._torque_unit = torque_unit(params)
        self._rate_table = rate_gains(gains)
        self._kernel_args: tuple[Any, ...] | None = None

    def _run_compiled(self, x, w_cmd, att_sp, collective, rate_sp, rate_arrays, k0, k1) -> None:
        """Ticks ``k0 .. k1 - 1`` (no position tick among them but ``k0``) in the numba kernel,
        updating ``x``, ``w_cmd``, ``rate_sp`` and the rate-loop arrays in place."""
        from flocking.quad.cascade_kernel import run_inner
        from flocking.quad.physics_kernel import constants

        g, p, rates = self.gains, self.params, self.rates
        d_rate, d_att, _ = rates.divisors()
        if self._kernel_args is None:
            yaw_w = float(np.clip(g.mc_yaw_weight, 0.0, 1.0))
            yaw_p = g.mc_yaw_p / yaw_w if yaw_w > 1e-4 else g.mc_yaw_p
            rate_dt = d_rate * rates.dt
            self._kernel_args = (
                np.array([g.mc_roll_p, g.mc_pitch_p, yaw_p]),
                yaw_w,
                np.radians([g.mc_rollrate_max, g.mc_pitchrate_max, g.mc_yawrate_max]),
                np.ascontiguousarray(self._rate_table),
                rate_dt / (rate_dt + 1.0 / (2.0 * np.pi * g.imu_dgyro_cutoff)),
                float(I_FACTOR_RATE),
                np.ascontiguousarray(self._torque_unit),
                np.ascontiguousarray(p.allocation_inverse),
                p.rotor_thrust_min,
                p.rotor_thrust_max,
                *constants(p),
            )
        run_inner(
            x,
            w_cmd,
            np.ascontiguousarray(att_sp),
            np.ascontiguousarray(collective),
            rate_sp,
            *rate_arrays,
            k0,
            k1,
            d_rate,
            d_att,
            rates.dt,
            *self._kernel_args,
        )

    def initial_state(self, vehicles: QuadState) -> FleetState:
        """Fresh controller memory for ``vehicles``: setpoints = the current attitude and rotor
        speeds, integrators zero; tick ``round(t * physics_hz)``."""
        n = vehicles.n
        memory = ControllerMemory(
            velocity=VelocityLoopMemory.zeros(vehicles.p),
            rate=RateLoopMemory.zeros(vehicles.omega),
            att_sp=np.array(vehicles.att),
            collective=np.full(n, self.params.weight),
            rate_sp=np.zeros((n, 3)),
            w_cmd=np.array(vehicles.rotor),
        )
        return FleetState(vehicles, memory, round(vehicles.t * self.rates.physics_hz))

    def hover(self, positions: np.ndarray, yaw: np.ndarray | float = 0.0) -> FleetState:
        """Vehicles hovering level at ``positions`` (n, 3) [m], heading ``yaw`` [rad], t = 0."""
        return self.initial_state(hover_state(self.params, positions, yaw))

    def advance(self, state: FleetState, setpoint: Setpoint, duration: float) -> FleetState:
        """The fleet ``duration`` [s] later, the setpoint held (module docstring).

        ``duration`` is rounded to whole physics ticks.
        """
        rates = self.rates
        dt = rates.dt
        d_rate, d_att, d_pos = rates.divisors()
        steps = round(duration * rates.physics_hz)
        if steps < 0:
            raise ValueError("duration must be non-negative")
        n = state.n
        pos_sp, vel_ff, acc_ff, yaw_sp = setpoint.expand(n)
        mem = state.control
        vel_mem, rate_mem = mem.velocity, mem.rate
        att_sp, collective = mem.att_sp, mem.collective
        rate_sp, w_cmd = mem.rate_sp, mem.w_cmd
        x = dynamics.pack(state.vehicles)
        k, k_end = state.tick, state.tick + steps
        compiled = self.backend == "numba"
        if compiled:  # the kernel updates these in place
            w_cmd, rate_sp = np.array(w_cmd), np.array(rate_sp)
            rate_arrays = [
                np.array(a)
                for a in (rate_mem.integral, rate_mem.last_rate, rate_mem.rate_derivative)
            ]
        while k < k_end:
            if k % d_pos == 0:
                v_sp, controlled = velocity_setpoint(self.gains, x[:, 0:3], pos_sp, vel_ff)
                thrust, vel_mem = velocity_control(
                    self.gains,
                    self.params,
                    vel_mem,
                    x[:, 3:6],
                    v_sp,
                    controlled,
                    acc_ff,
                    d_pos * dt,
                )
                yaw = np.where(np.isfinite(yaw_sp), yaw_sp, rotation.yaw_of(x[:, 6:10]))
                att_sp, collective = attitude_setpoint(thrust, yaw)
            seg_end = min(k_end, (k // d_pos + 1) * d_pos)
            if compiled:
                self._run_compiled(x, w_cmd, att_sp, collective, rate_sp, rate_arrays, k, seg_end)
                k = seg_end
                continue
            while k < seg_end:
                if k % d_att == 0:
                    rate_sp = rate_setpoint(self.gains, x[:, 6:10], att_sp)
                if k % d_rate == 0:
                    u, rate_mem = rate_control(
                        self.gains,
                        rate_mem,
                        x[:, 10:13],
                        rate_sp,
                        d_rate * dt,
                        self._rate_table,
                    )
                    w_cmd = mix(self.params, collective, u * self._torque_unit)
                nxt = min(seg_end, (k // d_rate + 1) * d_rate)
                x = dynamics.integrate(self.params, x, w_cmd, dt, nxt - k, "numpy")
                k = nxt
        if compiled:
            rate_mem = RateLoopMemory(*rate_arrays)
        vehicles = dynamics.unpack(x, k * dt)
        memory = ControllerMemory(vel_mem, rate_mem, att_sp, collective, rate_sp, w_cmd)
        return FleetState(vehicles, memory, k)


__all__ = ["ControllerMemory", "FleetState", "LoopRates", "QuadFleet"]
