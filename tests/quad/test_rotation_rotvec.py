"""Rotation vectors <-> quaternions (``flocking.quad.rotation.from_rotvec`` / ``to_rotvec``),
held against scipy's ``Rotation`` (scalar last there, first here)."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from flocking.quad import rotation

# rotation vectors of angle below pi (the shorter way: log is unique there)
ROTVECS = arrays(np.float64, (5, 3), elements=st.floats(-1.8, 1.8)).filter(
    lambda r: (np.linalg.norm(r, axis=1) < 3.1).all()
)


@given(ROTVECS)
def test_from_rotvec_is_scipys_and_to_rotvec_inverts_it(r):
    q = rotation.from_rotvec(r)
    ref = Rotation.from_rotvec(r).as_quat()[:, [3, 0, 1, 2]]
    ref *= np.where(ref[:, :1] < 0, -1.0, 1.0)  # the same sign as ours (w >= 0 below pi)
    assert np.allclose(q, ref, atol=1e-12)
    assert np.allclose(rotation.to_rotvec(q), r, atol=1e-9)
    assert np.allclose(rotation.to_rotvec(-q), r, atol=1e-9)  # -q is the same rotation


def test_small_and_zero_angles_and_one_vector():
    for r in (np.zeros(3), np.array([1e-14, 0.0, -2e-14]), np.array([0.0, 3e-7, 0.0])):
        q = rotation.from_rotvec(r)
        assert q.shape == (4,) and np.isclose(np.linalg.norm(q), 1.0)
        assert np.allclose(q, Rotation.from_rotvec(r).as_quat()[[3, 0, 1, 2]], atol=1e-15)
        assert np.allclose(rotation.to_rotvec(q), r, atol=1e-15)
    half_turn = rotation.from_axis_angle(np.array([0.0, 0.0, 1.0]), np.array(np.pi))
    assert np.allclose(np.abs(rotation.to_rotvec(half_turn)), [0.0, 0.0, np.pi])
