"""Room ENU <-> vehicle NED: known vectors, both ways, round trips."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flocking.mavlink.frames import RoomFrame, wrap_angle

finite = st.floats(-1e4, 1e4, allow_nan=False)
angles = st.floats(-10.0, 10.0, allow_nan=False)


def test_aligned_room_is_true_enu():
    f = RoomFrame(yaw=0.0)
    np.testing.assert_allclose(f.pos_to_ned([1.0, 0.0, 0.0]), [0.0, 1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(f.pos_to_ned([0.0, 1.0, 0.0]), [1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(f.pos_to_ned([0.0, 0.0, 2.0]), [0.0, 0.0, -2.0], atol=1e-12)
    # facing the room's x-axis (East) is compass heading 90 degrees
    assert f.yaw_to_ned(0.0) == pytest.approx(np.pi / 2)
    assert f.yaw_to_room(0.0) == pytest.approx(np.pi / 2)  # facing North


def test_room_turned_to_face_north():
    f = RoomFrame(yaw=np.pi / 2)  # room x points North, room y points West
    np.testing.assert_allclose(f.pos_to_ned([1.0, 0.0, 0.0]), [1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(f.pos_to_ned([0.0, 1.0, 0.0]), [0.0, -1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(f.vec_to_room([0.0, 1.0, 0.0]), [0.0, -1.0, 0.0], atol=1e-12)
    assert f.yaw_to_ned(0.0) == pytest.approx(0.0, abs=1e-12)
    assert f.yaw_to_ned(np.pi / 2) == pytest.approx(-np.pi / 2)  # facing West


def test_origin_offset_applies_to_positions_not_velocities():
    f = RoomFrame(yaw=0.3, origin_ned=(5.0, -2.0, 1.0))
    np.testing.assert_allclose(f.pos_to_ned([0.0, 0.0, 0.0]), [5.0, -2.0, 1.0])
    np.testing.assert_allclose(f.vec_to_ned([0.0, 0.0, 0.0]), [0.0, 0.0, 0.0])
    np.testing.assert_allclose(f.pos_to_room([5.0, -2.0, 1.0]), [0.0, 0.0, 0.0], atol=1e-12)


def test_batched_shapes():
    f = RoomFrame(yaw=1.0)
    p = np.arange(18.0).reshape(6, 3)
    assert f.pos_to_ned(p).shape == (6, 3)
    np.testing.assert_allclose(f.pos_to_ned(p)[4], f.pos_to_ned(p[4]))
    assert f.yaw_to_ned(np.zeros(6)).shape == (6,)


@settings(max_examples=200, deadline=None)
@given(yaw=angles, x=finite, y=finite, z=finite, o=st.tuples(finite, finite, finite))
def test_round_trips_both_ways(yaw, x, y, z, o):
    f = RoomFrame(yaw=yaw, origin_ned=o)
    p = np.array([x, y, z])
    np.testing.assert_allclose(f.pos_to_room(f.pos_to_ned(p)), p, atol=1e-7)
    np.testing.assert_allclose(f.pos_to_ned(f.pos_to_room(p)), p, atol=1e-7)
    np.testing.assert_allclose(f.vec_to_room(f.vec_to_ned(p)), p, atol=1e-7)


@settings(max_examples=200, deadline=None)
@given(yaw=angles, x=finite, y=finite, z=finite)
def test_rotation_keeps_lengths_and_height(yaw, x, y, z):
    f = RoomFrame(yaw=yaw)
    v = f.vec_to_ned([x, y, z])
    assert np.linalg.norm(v) == pytest.approx(np.linalg.norm([x, y, z]), rel=1e-9, abs=1e-9)
    assert v[2] == -z


@settings(max_examples=200, deadline=None)
@given(yaw=angles, psi=angles)
def test_heading_round_trip_and_direction(yaw, psi):
    f = RoomFrame(yaw=yaw)
    back = f.yaw_to_room(f.yaw_to_ned(psi))
    assert abs(wrap_angle(back - psi)) < 1e-9
    # the heading's unit vector, rotated into NED, points at the NED yaw
    n, e, _ = f.vec_to_ned([np.cos(psi), np.sin(psi), 0.0])
    assert abs(wrap_angle(np.arctan2(e, n) - f.yaw_to_ned(psi))) < 1e-9
