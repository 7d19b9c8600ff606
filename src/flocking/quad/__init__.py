"""Quadrotors: parameters (Iris, CF2X presets), batched rigid-body dynamics, PX4-style cascade.

Frames: world ENU, body FLU, quaternions scalar first (:mod:`flocking.quad.rotation`).

The plant a simulation loop drives is :class:`QuadFleet`::

    fleet = QuadFleet(IRIS)                      # PX4 default gains
    state = fleet.hover(positions)               # (n, 3) [m]
    state = fleet.advance(state, Setpoint(position=targets), 0.1)
    state.t, state.q, state.p, state.att, state.omega, state.rotor
"""

from flocking.quad.fleet import FleetState, LoopRates, QuadFleet
from flocking.quad.gains import PX4_DEFAULTS, CascadeGains, arducopter_gains
from flocking.quad.params import CF2X, IRIS, PRESETS, QuadParams, preset
from flocking.quad.setpoint import Setpoint
from flocking.quad.state import QuadState, hover_state
from flocking.quad.step_response import StepResponse, step_response
from flocking.quad.tuning import gains_for

__all__ = [
    "CF2X",
    "IRIS",
    "PRESETS",
    "PX4_DEFAULTS",
    "CascadeGains",
    "FleetState",
    "LoopRates",
    "QuadFleet",
    "QuadParams",
    "QuadState",
    "Setpoint",
    "StepResponse",
    "arducopter_gains",
    "gains_for",
    "hover_state",
    "preset",
    "step_response",
]
