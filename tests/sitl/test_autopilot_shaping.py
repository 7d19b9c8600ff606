"""The autopilot's kinematic target: within ArduCopter's speed and acceleration limits, it
reaches the goal and never passes it."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

pytest.importorskip("pymavlink")
from flocking.sitl.target_shaping import shape_towards  # noqa: E402

coord = st.floats(-20.0, 20.0, allow_nan=False)
LIMITS = (10.0, 2.5, 2.5, 1.5, 1.0)  # ArduCopter defaults: WPNAV_SPEED/ACCEL/_UP/_DN/ACCEL_Z
DT = 0.02


@settings(max_examples=60, deadline=None)
@given(goal=st.tuples(coord, coord, coord))
def test_target_reaches_goal_within_limits_without_passing_it(goal):
    goal = np.array(goal)
    q, v = np.zeros(3), np.zeros(3)
    v_xy, a_xy, v_up, v_dn, a_z = LIMITS
    start_dist = np.linalg.norm(goal)
    for _ in range(5000):
        q_new, v_new, a = shape_towards(q, v, goal, LIMITS, DT)
        assert np.hypot(v_new[0], v_new[1]) <= v_xy + 1e-9
        assert -v_up - 1e-9 <= v_new[2] <= v_dn + 1e-9  # NED: up is negative
        # within the acceleration limits, except the last step onto the goal, which stops
        # from at most two steps' worth of braking
        if np.array_equal(q_new[:2], goal[:2]) and not v_new[:2].any():
            assert np.hypot(v[0], v[1]) <= 2 * a_xy * DT + 1e-9
        else:
            assert np.hypot(a[0], a[1]) <= a_xy + 1e-6
        if q_new[2] == goal[2] and v_new[2] == 0.0:
            assert abs(v[2]) <= 2 * a_z * DT + 1e-9
        else:
            assert abs(a[2]) <= a_z + 1e-6
        # never beyond the goal along the way it came from
        assert np.dot(goal - q_new, goal) >= -1e-9 * max(start_dist, 1.0)
        if np.array_equal(q_new, goal) and not v_new.any():
            break
        q, v = q_new, v_new
    else:
        raise AssertionError("target never reached the goal")


def test_a_vertical_climb_takes_the_time_its_limits_imply():
    """2 m up at 2.5 m/s with 1 m/s^2: accelerate, then brake: about 2 sqrt(d / a) = 2.8 s."""
    q, v = np.zeros(3), np.zeros(3)
    goal = np.array([0.0, 0.0, -2.0])
    steps = 0
    while not (np.array_equal(q, goal) and not v.any()):
        q, v, _ = shape_towards(q, v, goal, LIMITS, DT)
        steps += 1
    assert 2.8 <= steps * DT <= 3.4
