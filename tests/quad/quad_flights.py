"""Recorded closed-loop flights for the behaviour tests (test helper)."""

from __future__ import annotations

import numpy as np

from flocking.quad.fleet import FleetState, QuadFleet
from flocking.quad.setpoint import Setpoint

SAMPLE = 0.01  # [s]


def fly(fleet: QuadFleet, start: FleetState, setpoint: Setpoint, duration: float):
    """Times (m,) [s] from the start and positions (m, n, 3) [m], sampled every 10 ms, the
    start included."""
    t, q = [0.0], [start.q.copy()]
    s = start
    for _ in range(round(duration / SAMPLE)):
        s = fleet.advance(s, setpoint, SAMPLE)
        t.append(s.t - start.t)
        q.append(s.q.copy())
    return np.array(t), np.array(q)


def step_flight(fleet: QuadFleet, axis: int, duration: float, size: float = 1.0):
    """One vehicle hovering at (0, 0, 1) m told to go ``size`` m along ``axis``, yaw 0."""
    start = fleet.hover([[0.0, 0.0, 1.0]])
    target = np.array([[0.0, 0.0, 1.0]])
    target[0, axis] += size
    t, q = fly(fleet, start, Setpoint(position=target, yaw=np.zeros(1)), duration)
    return t, q[:, 0, :] - [0.0, 0.0, 1.0]
