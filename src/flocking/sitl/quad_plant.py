"""The quadrotor model of :mod:`flocking.quad` (rigid bodies under the PX4-style cascade) as
a simulated vehicle's :class:`~flocking.quad.vehicle_plant.VehiclePlant`.

Frames: both use the room frame (ENU-style, z up). flocking.quad's state names positions
``q`` and velocities ``p``; its attitude is body FLU -> room. The autopilot wants ArduPilot's
Euler angles (body FRD -> NED): roll is the same, pitch changes sign (FLU pitch is nose down),
body rates (p, q, r)_FRD = (p, -q, -r)_FLU; the heading stays in the room frame here and is
converted to NED by the fleet (:mod:`flocking.mavlink.frames`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from flocking.quad import IRIS, QuadParams, hover_state, rotation
from flocking.quad.fleet import FleetState, QuadFleet
from flocking.quad.setpoint import Setpoint
from flocking.quad.vehicle_plant import VehicleReadout


def _merge_rows(old, new, mask: np.ndarray):
    """``new`` where ``mask`` (n,) else ``old``, through nested frozen dataclasses of arrays."""
    if isinstance(old, np.ndarray):
        if old.ndim == 0 or old.shape[0] != mask.shape[0]:
            return old
        m = mask.reshape((-1,) + (1,) * (old.ndim - 1))
        return np.where(m, new, old)
    if dataclasses.is_dataclass(old):
        changes = {
            f.name: _merge_rows(getattr(old, f.name), getattr(new, f.name), mask)
            for f in dataclasses.fields(old)
            if f.init
        }
        return dataclasses.replace(old, **changes)
    return old


def euler_frd(att: np.ndarray) -> np.ndarray:
    """Roll, pitch (ArduPilot sense: nose up positive) and room heading from FLU quaternions.

    Parameters
    ----------
    att : (n, 4) ndarray, scalar-first quaternions, body FLU -> room

    Returns
    -------
    (n, 3) ndarray, [rad]
    """
    r = rotation.to_matrix(att)
    roll = np.arctan2(r[:, 2, 1], r[:, 2, 2])
    pitch = np.arcsin(np.clip(r[:, 2, 0], -1.0, 1.0))  # = -(FLU pitch about +y, nose down)
    heading = np.arctan2(r[:, 1, 0], r[:, 0, 0])
    return np.column_stack([roll, pitch, heading])


class QuadPlant:
    """Batched quadrotors under the cascade, held at rest while on the ground.

    Parameters
    ----------
    params : QuadParams
        The airframe (Iris by default, ArduCopter's SITL quad).
    **fleet_kwargs
        Passed to :class:`flocking.quad.fleet.QuadFleet` (gains, loop rates, backend).
    """

    def __init__(self, params: QuadParams = IRIS, **fleet_kwargs):
        self.params = params
        self.fleet = QuadFleet(params, **fleet_kwargs)

    def initial(self, p, yaw) -> FleetState:
        """:meth:`~flocking.quad.vehicle_plant.VehiclePlant.initial`: a
        :class:`~flocking.quad.fleet.FleetState` hovering level, rotors at hover speed."""
        return self.fleet.hover(np.asarray(p, dtype=float), np.asarray(yaw, dtype=float))

    def advance(self, state: FleetState, setpoint: Setpoint, duration: float) -> FleetState:
        """:meth:`~flocking.quad.vehicle_plant.VehiclePlant.advance`, ``duration`` rounded to
        physics ticks."""
        return self.fleet.advance(state, setpoint, duration)

    def rest(self, state: FleetState, mask) -> FleetState:
        """:meth:`~flocking.quad.vehicle_plant.VehiclePlant.rest`: where ``mask``, rotors at hover
        speed and fresh controller memory too."""
        mask = np.asarray(mask, dtype=bool)
        if not mask.any():
            return state
        v = state.vehicles
        ground = np.array(v.q)
        ground[:, 2] = 0.0
        rested = hover_state(self.params, ground, rotation.yaw_of(v.att), t=v.t)
        vehicles = _merge_rows(v, rested, mask)
        fresh = self.fleet.initial_state(vehicles).control
        control = _merge_rows(state.control, fresh, mask)
        return FleetState(vehicles, control, state.tick)

    def observe(self, state: FleetState) -> VehicleReadout:
        """:meth:`~flocking.quad.vehicle_plant.VehiclePlant.observe`: roll and pitch in the FRD
        sense and the body rates (p, q, r) FRD (the module docstring has the frames)."""
        v = state.vehicles
        w = np.asarray(v.omega)
        rates = np.column_stack([w[:, 0], -w[:, 1], -w[:, 2]])
        return VehicleReadout(v.t, np.asarray(v.q), np.asarray(v.p), euler_frd(v.att), rates)
