"""Closed-loop behaviour a user would recognise: 1 m steps and hover recovery, Iris and CF2X.

Iris flies PX4's default gains; the CF2X flies them with the rate gains rescaled by its rate-loop
authority (:func:`flocking.quad.tuning.gains_for`).
"""

from __future__ import annotations

import numpy as np
import pytest
from quad_flights import fly, step_flight

from flocking.quad import rotation
from flocking.quad.fleet import QuadFleet
from flocking.quad.gains import PX4_DEFAULTS, arducopter_gains
from flocking.quad.params import CF2X, IRIS
from flocking.quad.setpoint import Setpoint
from flocking.quad.state import hover_state
from flocking.quad.step_response import step_response
from flocking.quad.tuning import gains_for

FLEETS = {
    "iris": lambda: QuadFleet(IRIS, PX4_DEFAULTS),
    "cf2x": lambda: QuadFleet(CF2X, gains_for(CF2X)),
}


@pytest.mark.parametrize("name", ["iris", "cf2x"])
def test_horizontal_step(name):
    t, q = step_flight(FLEETS[name](), axis=0, duration=8.0)
    r = step_response(t, q[:, 0], 0.0, 1.0)
    assert r.overshoot <= 0.20
    assert r.rise_time <= 2.0
    assert r.settling_time <= 5.0
    assert r.final_error < 0.02
    assert np.max(np.abs(q[:, 1:])) <= 0.02  # off-axis: y and z


@pytest.mark.parametrize("name", ["iris", "cf2x"])
def test_vertical_step(name):
    t, q = step_flight(FLEETS[name](), axis=2, duration=6.0)
    r = step_response(t, q[:, 2], 0.0, 1.0)
    assert r.overshoot <= 0.05
    assert r.settling_time <= 3.0
    assert np.max(np.abs(q[:, :2])) <= 0.02


@pytest.mark.parametrize("name", ["iris", "cf2x"])
def test_hover_recovers_from_tilted_offset_start(name):
    """0.5 m off, tilted 15 deg (the first vehicle's thrust pointing away from its target),
    yawed; within 5 cm of the target from 5 s on. (Tilted 30 deg the way back takes 5.2-5.8 s
    with these gains: the velocity integrator winds up on the way.)"""
    fleet = FLEETS[name]()
    target = np.array([[0.0, 0.0, 2.0], [3.0, -1.0, 1.5]])
    away = np.array([[1.0, 0.0, 0.0], [0.6, -0.6, 0.5]])
    away /= np.linalg.norm(away, axis=1, keepdims=True)
    vehicles = hover_state(fleet.params, target + 0.5 * away)
    tilt = rotation.from_axis_angle(
        np.array([[0.0, 1.0, 0.0], [1.0, 1.0, 0.0]]), np.radians([15.0, 15.0])
    )
    vehicles = vehicles.replace(
        att=rotation.multiply(rotation.from_yaw([0.5, -2.0]), tilt),
        omega=[[0.3, -0.2, 0.1], [-0.2, 0.3, 0.0]],
    )
    sp = Setpoint(position=target, yaw=np.array([0.0, 1.0]))
    t, q = fly(fleet, fleet.initial_state(vehicles), sp, 6.0)
    err = np.linalg.norm(q - target, axis=2)
    assert np.all(err[0] > 0.45)
    assert np.all(err[t >= 5.0] < 0.05)


def test_velocity_setpoint_is_tracked():
    fleet = FLEETS["iris"]()
    start = fleet.hover([[0.0, 0.0, 1.0]])
    vel = np.array([[1.0, -0.5, np.nan]])
    pos = np.array([[np.nan, np.nan, 1.0]])  # hold altitude, fly a velocity
    t, q = fly(fleet, start, Setpoint(position=pos, velocity=vel), 12.0)
    v = np.diff(q[:, 0, :], axis=0) / np.diff(t)[:, None]
    # rotor drag is taken out by the velocity integrator (I = 0.4 /s^2: seconds)
    np.testing.assert_allclose(v[-100:, :2].mean(axis=0), [1.0, -0.5], atol=0.01)
    assert np.max(np.abs(q[:, 0, 2] - 1.0)) < 0.05


def test_yaw_setpoint_is_reached():
    fleet = FLEETS["iris"]()
    start = fleet.hover([[0.0, 0.0, 1.0]])
    sp = Setpoint(position=np.array([[0.0, 0.0, 1.0]]), yaw=np.array([1.5]))
    s = fleet.advance(start, sp, 4.0)
    np.testing.assert_allclose(s.vehicles.yaw, 1.5, atol=0.01)
    assert np.linalg.norm(s.q[0] - [0.0, 0.0, 1.0]) < 0.02


def test_arducopter_gain_set_flies_the_step():
    t, q = step_flight(QuadFleet(IRIS, arducopter_gains()), axis=0, duration=10.0)
    r = step_response(t, q[:, 0], 0.0, 1.0)
    assert r.overshoot <= 0.25 and r.final_error < 0.02
