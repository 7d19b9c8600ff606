"""Properties of the rigid-body model: equilibria, invariants, convergence, batching."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from flocking.quad import dynamics, rotation
from flocking.quad.params import CF2X, IRIS, QuadParams
from flocking.quad.state import QuadState, hover_state

finite = st.floats(-5.0, 5.0, allow_nan=False)


def _quat(rng: np.random.Generator, n: int) -> np.ndarray:
    return rotation.normalize(rng.normal(size=(n, 4)))


def _random_x(params: QuadParams, rng: np.random.Generator, n: int) -> np.ndarray:
    x = np.empty((n, dynamics.NX))
    x[:, 0:3] = rng.normal(size=(n, 3))
    x[:, 3:6] = rng.normal(size=(n, 3))
    x[:, 6:10] = _quat(rng, n)
    x[:, 10:13] = rng.normal(size=(n, 3))
    x[:, 13:17] = params.hover_rotor_speed * rng.uniform(0.8, 1.2, size=(n, 4))
    return x


@settings(max_examples=10, deadline=None)
@given(
    st.sampled_from(["iris", "cf2x"]),
    st.lists(st.tuples(finite, finite, finite), min_size=1, max_size=5),
    st.floats(-np.pi, np.pi),
)
def test_hover_is_an_equilibrium(name, positions, yaw):
    params = {"iris": IRIS, "cf2x": CF2X}[name]
    s0 = hover_state(params, np.array(positions), yaw)
    s1 = dynamics.advance_open_loop(params, s0, s0.rotor, 0.2, backend="numpy")
    # Iris's arms differ front/rear (0.22 / 0.20 m) but the torques still cancel at equal speeds
    assert np.max(np.abs(s1.q - s0.q)) < 1e-9
    assert np.max(np.abs(s1.p)) < 1e-9
    assert np.max(np.abs(s1.att - s0.att)) < 1e-12
    x0 = dynamics.pack(s0)
    dx = dynamics.derivative(params, x0, x0[:, 13:17])
    assert np.max(np.abs(dx[:, 5])) < 1e-12  # vertical acceleration


def test_hover_stays_put_for_two_seconds():
    params = IRIS
    s0 = hover_state(params, [[1.0, 2.0, 3.0], [0.0, 0.0, 0.0]], [0.3, -1.0])
    s1 = dynamics.advance_open_loop(params, s0, s0.rotor, 2.0)
    assert np.max(np.abs(s1.q - s0.q)) < 1e-9
    assert np.max(np.abs(s1.att - s0.att)) < 1e-12
    assert np.max(np.abs(s1.omega)) < 1e-12


def test_free_fall_is_ballistic():
    s0 = QuadState(
        0.0, [[0, 0, 10.0]], [[1.0, 0, 2.0]], [[1.0, 0, 0, 0]], [[0, 0, 0.0]], [[0, 0, 0, 0.0]]
    )
    s1 = dynamics.advance_open_loop(IRIS, s0, np.zeros((1, 4)), 1.0)
    g = IRIS.gravity
    np.testing.assert_allclose(s1.q[0], [1.0, 0.0, 10.0 + 2.0 - 0.5 * g], atol=1e-12)
    np.testing.assert_allclose(s1.p[0], [1.0, 0.0, 2.0 - g], atol=1e-12)


@settings(max_examples=10, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_quaternion_stays_unit(seed):
    rng = np.random.default_rng(seed)
    x = _random_x(IRIS, rng, 4)
    cmd = IRIS.hover_rotor_speed * rng.uniform(0.5, 1.3, size=(4, 4))
    out = dynamics.integrate(IRIS, x, cmd, 1e-3, 200, backend="numpy")
    np.testing.assert_allclose(np.linalg.norm(out[:, 6:10], axis=1), 1.0, atol=1e-14)


@settings(max_examples=10, deadline=None)
@given(
    st.tuples(st.floats(0.5, 3.0), st.floats(0.5, 3.0), st.floats(0.5, 3.0)),
    st.integers(0, 2**32 - 1),
)
def test_angular_momentum_and_energy_conserved_without_torque(diag, seed):
    """Rotors stopped: the world-frame angular momentum R J omega and omega.J omega are constant
    (an asymmetric, rotated inertia tensor; torque-free tumbling)."""
    rng = np.random.default_rng(seed)
    basis = Rotation.random(random_state=seed).as_matrix()
    j = 1e-2 * basis @ np.diag(diag) @ basis.T
    params = IRIS.with_(inertia=j)
    x = _random_x(params, rng, 3)
    x[:, 13:17] = 0.0
    x[:, 10:13] = 3.0 * rng.normal(size=(3, 3))

    def momentum(x):
        return np.einsum("nij,jk,nk->ni", rotation.to_matrix(x[:, 6:10]), j, x[:, 10:13])

    def energy(x):
        return np.einsum("ni,ij,nj->n", x[:, 10:13], j, x[:, 10:13])

    out = dynamics.integrate(params, x, np.zeros((3, 4)), 1e-3, 1000)
    scale = np.linalg.norm(momentum(x), axis=1, keepdims=True)
    assert np.max(np.abs(momentum(out) - momentum(x)) / scale) < 1e-7
    assert np.max(np.abs(energy(out) - energy(x)) / energy(x)) < 1e-7
    assert np.max(np.abs(out[:, 6:10] - x[:, 6:10])) > 1e-3  # it did turn


@pytest.mark.parametrize("params", [IRIS, CF2X], ids=["iris", "cf2x"])
def test_rk4_converges_with_order_four(params):
    rng = np.random.default_rng(7)
    params = params.with_(tau_down=params.tau_up)  # smooth right-hand side
    x = _random_x(params, rng, 2)
    x[:, 10:13] *= 5.0
    cmd = params.hover_rotor_speed * np.array([[1.1, 0.9, 1.05, 0.95], [0.9, 1.2, 1.0, 1.1]])
    duration = 0.4
    finals = [
        dynamics.integrate(params, x, cmd, duration / k, k, backend="numpy")
        for k in (80, 160, 320, 640)
    ]
    errs = [np.max(np.abs(finals[i][:, :13] - finals[i + 1][:, :13])) for i in range(3)]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(orders > 3.7) and np.all(orders < 4.3), orders


def test_batch_equals_one_vehicle_at_a_time():
    rng = np.random.default_rng(3)
    x = _random_x(IRIS, rng, 5)
    cmd = IRIS.hover_rotor_speed * rng.uniform(0.7, 1.3, size=(5, 4))
    batch = dynamics.integrate(IRIS, x, cmd, 1e-3, 100, backend="numpy")
    for i in range(5):
        one = dynamics.integrate(IRIS, x[i : i + 1], cmd[i : i + 1], 1e-3, 100, backend="numpy")
        np.testing.assert_allclose(batch[i], one[0], rtol=0, atol=1e-12)


def test_numba_kernel_matches_numpy_reference():
    pytest.importorskip("numba")
    rng = np.random.default_rng(11)
    params = IRIS.with_(
        inertia=np.array([[0.03, 0.001, -0.002], [0.001, 0.028, 0.0005], [-0.002, 0.0005, 0.055]]),
        rotor_drag_z=1e-4,
    )
    x = _random_x(params, rng, 7)
    cmd = params.hover_rotor_speed * rng.uniform(0.5, 1.4, size=(7, 4))
    a = dynamics.integrate(params, x, cmd, 1e-3, 300, backend="numpy")
    b = dynamics.integrate(params, x, cmd, 1e-3, 300, backend="numba")
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)


def test_commands_are_clipped_and_motor_lag_is_asymmetric():
    s0 = hover_state(IRIS, [[0, 0, 0]])
    w0 = IRIS.hover_rotor_speed
    up = dynamics.advance_open_loop(IRIS, s0, [[5000.0] * 4], 0.0125, dt=1e-4)
    expected_up = IRIS.rotor_speed_max + (w0 - IRIS.rotor_speed_max) * np.exp(-1.0)
    np.testing.assert_allclose(up.rotor[0], expected_up, rtol=1e-6)
    down = dynamics.advance_open_loop(IRIS, s0, [[-10.0] * 4], 0.025, dt=1e-4)
    np.testing.assert_allclose(down.rotor[0], w0 * np.exp(-1.0), rtol=1e-6)


def test_rotation_helpers_agree_with_scipy():
    rng = np.random.default_rng(5)
    a, b = _quat(rng, 50), _quat(rng, 50)
    ra = Rotation.from_quat(np.roll(a, -1, axis=1))  # scipy: scalar last
    rb = Rotation.from_quat(np.roll(b, -1, axis=1))
    np.testing.assert_allclose(rotation.to_matrix(a), ra.as_matrix(), atol=1e-14)
    np.testing.assert_allclose(
        rotation.to_matrix(rotation.multiply(a, b)), (ra * rb).as_matrix(), atol=1e-13
    )
    back = rotation.from_matrix(ra.as_matrix())
    np.testing.assert_allclose(np.abs(np.sum(back * a, axis=1)), 1.0, atol=1e-12)
    np.testing.assert_allclose(rotation.yaw_of(a), ra.as_euler("ZYX")[:, 0], atol=1e-12)
    u = rng.normal(size=(50, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = rng.normal(size=(50, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    q = rotation.between(u, v)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", rotation.to_matrix(q), u), v, atol=1e-12)
    q = rotation.between(u, -u)
    np.testing.assert_allclose(np.einsum("nij,nj->ni", rotation.to_matrix(q), u), -u, atol=1e-9)
