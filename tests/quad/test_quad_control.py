"""Pieces of the cascade: mixer, setpoint masks, attitude setpoint and loop, fleet batching."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flocking.quad import rotation
from flocking.quad.attitude_control import attitude_setpoint, rate_setpoint
from flocking.quad.fleet import LoopRates, QuadFleet
from flocking.quad.gains import PX4_DEFAULTS, arducopter_gains
from flocking.quad.mixer import mix, torque_unit
from flocking.quad.params import CF2X, IRIS, preset
from flocking.quad.position_control import limit_tilt, velocity_setpoint
from flocking.quad.setpoint import Setpoint
from flocking.quad.state import QuadState


def _wrench(params, w_cmd):
    return (params.k_f * w_cmd**2) @ params.allocation.T  # (n, 4): T, tau_x, tau_y, tau_z


def test_presets_and_units():
    assert preset("IRIS") is IRIS and preset("cf2x") is CF2X
    with pytest.raises(KeyError, match="known presets: iris, cf2x"):
        preset("x500")
    np.testing.assert_allclose(CF2X.k_f, 3.16e-10 * (60 / (2 * np.pi)) ** 2)
    hover_rpm = np.sqrt(0.027 * 9.81 / (4 * 3.16e-10))  # gym-pybullet-drones HOVER_RPM, g 9.81
    np.testing.assert_allclose(CF2X.hover_rotor_speed * 60 / (2 * np.pi), hover_rpm)
    np.testing.assert_allclose(IRIS.k_m / IRIS.k_f, 0.06)
    np.testing.assert_allclose(IRIS.hover_rotor_speed, np.sqrt(1.5 * 9.81 / (4 * 5.84e-6)))
    np.testing.assert_allclose(np.linalg.norm(CF2X.rotor_positions[:, :2], axis=1), 0.0397)
    np.testing.assert_allclose(IRIS.allocation @ IRIS.allocation_inverse, np.eye(4), atol=1e-12)
    with pytest.raises(ValueError):
        IRIS.with_(inertia=-np.eye(3))


@settings(max_examples=30, deadline=None)
@given(
    st.sampled_from(["iris", "cf2x"]),
    st.floats(0.6, 1.4),
    st.tuples(*[st.floats(-0.05, 0.05)] * 3),
)
def test_mixer_realises_feasible_wrenches_exactly(name, thrust_frac, torque_frac):
    params = preset(name)
    collective = np.array([thrust_frac * params.weight])
    unit = torque_unit(params)
    torque = np.array(torque_frac)[None, :] * unit
    w = mix(params, collective, torque)
    got = _wrench(params, w)
    np.testing.assert_allclose(got[0, 0], collective[0], rtol=1e-9)
    np.testing.assert_allclose(got[0, 1:], torque[0], atol=1e-9 * params.weight)


def test_mixer_saturation_keeps_roll_before_yaw_and_limits():
    params = IRIS
    unit = torque_unit(params)
    collective = np.array([params.weight] * 3)
    torque = np.array([[0.9, 0.0, 0.0], [0.3, 0.0, 5.0], [0.0, 0.0, 0.0]]) * unit
    collective[2] = 100.0  # more than the rotors can give
    w = mix(params, collective, torque)
    assert np.all(w <= params.rotor_speed_max + 1e-9) and np.all(w >= params.rotor_speed_min)
    got = _wrench(params, w)
    # big roll demand: kept in sign, as large as the rotors allow
    assert got[0, 1] > 0.5 * torque[0, 0]
    # roll plus an impossible yaw: the roll is realised exactly, the yaw is cut
    np.testing.assert_allclose(got[1, 1], torque[1, 0], rtol=1e-9)
    assert 0 < got[1, 3] < torque[1, 2]
    # too much thrust: all rotors at full speed
    np.testing.assert_allclose(w[2], params.rotor_speed_max)


def test_setpoint_masks():
    pos = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]])
    pos_sp = np.array([[1.0, np.nan, np.nan], [np.nan, np.nan, 2.0]])
    vel_ff = np.array([[np.nan, 0.5, np.nan], [np.nan, np.nan, np.nan]])
    v_sp, controlled = velocity_setpoint(PX4_DEFAULTS, pos, pos_sp, vel_ff)
    np.testing.assert_allclose(v_sp, [[0.95, 0.5, 0.0], [0.0, 0.0, 1.0]])
    np.testing.assert_array_equal(controlled, [[True, True, False], [False, False, True]])
    sp = Setpoint(velocity=np.zeros((2, 3)))
    p, v, a, yaw = sp.expand(2)
    assert np.all(np.isnan(p)) and np.all(v == 0) and np.all(np.isnan(a)) and np.isnan(yaw).all()
    with pytest.raises(ValueError):
        Setpoint(position=np.zeros((2, 3)), velocity=np.zeros((3, 3)))


def test_speed_limits():
    far = np.array([[100.0, 100.0, 100.0], [0.0, 0.0, -100.0]])
    v_sp, _ = velocity_setpoint(PX4_DEFAULTS, np.zeros((2, 3)), far, np.full((2, 3), np.nan))
    np.testing.assert_allclose(np.hypot(v_sp[0, 0], v_sp[0, 1]), 12.0)
    np.testing.assert_allclose(v_sp[0, 2], 3.0)
    np.testing.assert_allclose(v_sp[1, 2], -1.5)


def test_tilt_limit():
    d = np.array([[1.0, 0.0, 0.0], [0.0, 0.6, 0.8], [0.0, 0.0, 1.0]])
    out = limit_tilt(d, np.radians(30))
    np.testing.assert_allclose(np.degrees(np.arccos(out[:, 2])), [30.0, 30.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(out[1, 0], 0.0)


@settings(max_examples=30, deadline=None)
@given(st.floats(-3.0, 3.0), st.floats(-3.0, 3.0), st.floats(-np.pi, np.pi))
def test_attitude_setpoint_points_thrust_and_heading(ax, ay, yaw):
    thrust = np.array([[ax, ay, 9.81]])
    att, coll = attitude_setpoint(thrust, np.array([yaw]))
    np.testing.assert_allclose(coll, np.linalg.norm(thrust))
    np.testing.assert_allclose(rotation.body_z(att), thrust / coll, atol=1e-12)
    # body x lies in the vertical plane of the heading
    bx = rotation.to_matrix(att)[0, :, 0]
    np.testing.assert_allclose(np.dot(bx, [-np.sin(yaw), np.cos(yaw), 0.0]), 0.0, atol=1e-12)
    assert np.dot(bx, [np.cos(yaw), np.sin(yaw), 0.0]) > 0


def test_attitude_loop_signs():
    level = np.array([[1.0, 0.0, 0.0, 0.0]])
    assert np.allclose(rate_setpoint(PX4_DEFAULTS, level, level), 0.0)
    roll = rotation.from_axis_angle(np.array([[1.0, 0.0, 0.0]]), np.array([0.1]))
    rates = rate_setpoint(PX4_DEFAULTS, level, roll)
    np.testing.assert_allclose(rates[0], [6.5 * 2 * np.sin(0.05), 0.0, 0.0], atol=1e-12)
    yawed = rotation.from_yaw(np.array([0.1]))
    rates = rate_setpoint(PX4_DEFAULTS, level, yawed)
    assert rates[0, 2] > 0 and abs(rates[0, 0]) < 1e-12
    # small yaw errors see MC_YAW_P (the yaw weight is compensated)
    np.testing.assert_allclose(rates[0, 2], 2.8 * 0.1, rtol=0.02)


def test_loop_rates_must_nest():
    with pytest.raises(ValueError):
        LoopRates(physics_hz=1000, rate_hz=300)
    assert LoopRates().divisors() == (2, 4, 20)


def _mixed_fleet_state(fleet, n):
    rng = np.random.default_rng(2)
    s = fleet.hover(rng.normal(size=(n, 3)), rng.uniform(-1, 1, size=n))
    return fleet.initial_state(s.vehicles.replace(p=rng.normal(size=(n, 3)) * 0.5))


@pytest.mark.parametrize("gains", [PX4_DEFAULTS, arducopter_gains()], ids=["px4", "arducopter"])
def test_fleet_batch_equals_vehicles_alone(gains):
    fleet = QuadFleet(IRIS, gains)
    s = _mixed_fleet_state(fleet, 3)
    target = np.array([[1.0, 0.0, 1.0], [np.nan, np.nan, 2.0], [0.0, -1.0, 0.0]])
    vel = np.array([[np.nan] * 3, [0.5, 0.0, np.nan], [np.nan] * 3])
    sp = Setpoint(position=target, velocity=vel, yaw=np.array([0.0, np.nan, 1.0]))
    batch = fleet.advance(s, sp, 0.5)
    for i in range(3):
        one_state = fleet.initial_state(
            QuadState(
                s.t,
                s.q[i : i + 1],
                s.p[i : i + 1],
                s.att[i : i + 1],
                s.omega[i : i + 1],
                s.rotor[i : i + 1],
            )
        )
        one_sp = Setpoint(
            position=target[i : i + 1], velocity=vel[i : i + 1], yaw=sp.yaw[i : i + 1]
        )
        one = fleet.advance(one_state, one_sp, 0.5)
        np.testing.assert_allclose(one.q[0], batch.q[i], atol=1e-12)
        np.testing.assert_allclose(one.att[0], batch.att[i], atol=1e-12)


def test_advance_in_pieces_equals_one_call():
    fleet = QuadFleet(IRIS)
    s = _mixed_fleet_state(fleet, 2)
    sp = Setpoint(position=np.array([[1.0, 2.0, 3.0], [0.0, 0.0, 1.0]]))
    whole = fleet.advance(s, sp, 0.3)
    piece = s
    for d in (0.013, 0.1, 0.087, 0.1):  # not multiples of the loop periods
        piece = fleet.advance(piece, sp, d)
    assert whole.tick == piece.tick == 300
    np.testing.assert_allclose(piece.q, whole.q, atol=1e-12)
    np.testing.assert_allclose(piece.control.velocity.integral, whole.control.velocity.integral)
    assert piece.t == pytest.approx(0.3)


@pytest.mark.parametrize("params", [IRIS, CF2X], ids=["iris", "cf2x"])
def test_numpy_and_numba_fleets_agree(params):
    """The compiled inner loops (attitude, rate, mixer, physics) fly as the numpy references,
    through saturation (a 2 m/s^2 climb feed-forward and a big tilt) and partial segments."""
    pytest.importorskip("numba")
    from flocking.quad.tuning import gains_for

    gains = gains_for(params)
    a = QuadFleet(params, gains, backend="numpy")
    b = QuadFleet(params, gains, backend="numba")
    s = _mixed_fleet_state(a, 3)
    tilt = rotation.from_axis_angle(
        np.array([[1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0, 1.0, 0]]), np.radians([40.0, -20.0, 10.0])
    )
    s = a.initial_state(
        s.vehicles.replace(att=tilt, omega=[[1.0, 0, 0], [0, -1.0, 0.5], [0, 0, 2.0]])
    )
    sp = Setpoint(
        position=np.array([[1.0, 0.0, 0.5], [0.0, 1.0, np.nan], [5.0, 5.0, 5.0]]),
        acceleration=np.array([[0, 0, 0], [0, 0, 2.0], [0, 0, 0]]),
        yaw=np.array([np.nan, 1.0, -2.0]),
    )
    sa, sb = s, s
    saturated = False
    for d in (0.013, 0.1, 0.4, 0.987):
        sa, sb = a.advance(sa, sp, d), b.advance(sb, sp, d)
        w = sa.control.w_cmd
        saturated |= bool(np.any(w >= params.rotor_speed_max - 1e-9) or np.any(w <= 1e-9))
    for name in ("q", "p", "att", "omega"):
        np.testing.assert_allclose(getattr(sa, name), getattr(sb, name), rtol=0, atol=1e-8)
    np.testing.assert_allclose(sa.rotor, sb.rotor, rtol=1e-9)
    np.testing.assert_allclose(sa.control.rate.integral, sb.control.rate.integral, atol=1e-9)
    np.testing.assert_allclose(sa.control.w_cmd, sb.control.w_cmd, rtol=1e-9)
    assert saturated  # the mixer's limits were met on the way
