"""The quadrotor adapter: Euler angles in ArduPilot's sense, ground rest of some vehicles only,
and the cascade's own advance underneath."""

from __future__ import annotations

import numpy as np

# the project's own packages: an import error fails the test (no importorskip); neither module
# needs pymavlink
from flocking.quad import rotation
from flocking.quad.setpoint import Setpoint
from flocking.sitl.quad_plant import QuadPlant, euler_frd


def _sp(position, n):
    return Setpoint(
        position=position, velocity=np.zeros((n, 3)), acceleration=np.zeros((n, 3)),
        yaw=np.zeros(n),
    )  # fmt: skip


def test_euler_signs_match_ardupilot():
    # heading only
    e = euler_frd(rotation.from_yaw(np.array([0.3])))
    np.testing.assert_allclose(e[0], [0.0, 0.0, 0.3], atol=1e-12)
    # FLU rotation about +y (the left axis) by +0.2 tips the nose down: ArduPilot pitch -0.2
    q = rotation.from_axis_angle(np.array([[0.0, 1.0, 0.0]]), np.array([0.2]))
    np.testing.assert_allclose(euler_frd(q)[0], [0.0, -0.2, 0.0], atol=1e-12)
    # about +x (forward) by +0.1: the left side up, right wing down: ArduPilot roll +0.1
    q = rotation.from_axis_angle(np.array([[1.0, 0.0, 0.0]]), np.array([0.1]))
    np.testing.assert_allclose(euler_frd(q)[0], [0.1, 0.0, 0.0], atol=1e-12)


def test_forward_acceleration_pitches_nose_down():
    plant = QuadPlant()
    s = plant.initial(np.array([[0.0, 0.0, 2.0]]), np.array([0.0]))  # heading room +x
    sp = _sp(np.array([[5.0, 0.0, 2.0]]), 1)
    s = plant.advance(s, sp, 0.3)
    obs = plant.observe(s)
    assert obs.v[0, 0] > 0.1
    assert obs.euler[0, 1] < -0.05  # nose down to accelerate forward


def test_rest_resets_only_the_masked_vehicles():
    plant = QuadPlant()
    p0 = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    s = plant.initial(p0, np.zeros(2))
    up = _sp(p0 + [0.0, 0.0, 1.0], 2)
    s = plant.advance(s, up, 0.5)
    flying = plant.observe(s).p.copy()
    assert (flying[:, 2] > 0.05).all()
    r = plant.rest(s, np.array([True, False]))
    obs = plant.observe(r)
    np.testing.assert_allclose(obs.p[0], [flying[0, 0], flying[0, 1], 0.0])
    np.testing.assert_allclose(obs.v[0], 0.0)
    np.testing.assert_array_equal(obs.p[1], flying[1])
    np.testing.assert_array_equal(r.control.velocity.integral[1], s.control.velocity.integral[1])
    assert not r.control.velocity.integral[0].any()


def test_the_point_mass_stand_in_takes_the_same_setpoint():
    from flocking.quad.vehicle_plant import PointMassPlant, VehicleReadout

    plant = PointMassPlant()
    s = plant.advance(plant.initial(np.zeros((1, 3)), np.zeros(1)), _sp([[1.0, 0.0, 0.0]], 1), 0.1)
    obs = plant.observe(s)
    assert isinstance(obs, VehicleReadout)
    assert obs.v[0, 0] > 0.1 and obs.euler[0, 1] < 0.0  # nose down towards +x


def test_advance_is_the_cascade_itself():
    plant = QuadPlant()
    s = plant.initial(np.array([[0.0, 0.0, 1.0]]), np.array([0.0]))
    sp = _sp(np.array([[1.0, 2.0, 1.5]]), 1)
    ours = plant.advance(s, sp, 0.1)
    direct = plant.fleet.advance(s, sp, 0.1)
    np.testing.assert_array_equal(ours.q, direct.q)
