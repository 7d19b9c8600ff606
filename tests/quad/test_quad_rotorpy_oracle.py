"""The RK4 model against RotorPy 3.0.0's ``Multirotor`` (an independent implementation).

RotorPy has one motor time constant; the asymmetric lag is checked with commands that only
rise (RotorPy at ``tau_up``) and only fall (at ``tau_down``), the rest with a symmetric variant.
Both sides hold each command for 10 ms; RotorPy integrates with RK45 at rtol 1e-10, atol 1e-12.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

from flocking.quad import dynamics
from flocking.quad.params import CF2X, IRIS
from flocking.quad.state import QuadState

pytest.importorskip("rotorpy")

from rotorpy_oracle import make_multirotor, rotorpy_state, wxyz  # noqa: E402

HOLD = 0.01  # [s]
DT = 1e-3  # [s]
DURATION = 2.0  # [s]


def _commands(kind: str, hover: float, n_hold: int) -> np.ndarray:
    """(n_hold, 4) rotor commands [rad/s] of a profile around hover."""
    t = np.arange(n_hold) * HOLD
    phase = np.arange(4)
    freq = np.array([1.0, 1.3, 1.7, 2.1])
    if kind == "wavy":
        return hover * (1.0 + 0.05 * np.sin(2 * np.pi * freq * t[:, None] + phase))
    # monotone staircases, a different slope per rotor so that the body turns
    ramp = np.array([0.02, 0.05, 0.03, 0.04])[None, :] * t[:, None] / DURATION
    wiggle = 0.004 * np.sin(np.pi * t[:, None] / DURATION + phase) ** 2
    profile = np.maximum.accumulate(ramp + wiggle, axis=0)
    return hover * (1.0 + profile) if kind == "rising" else hover * (1.0 - profile)


def _rotorpy(params, tau_m, start: QuadState, commands: np.ndarray) -> dict:
    mr = make_multirotor(params, tau_m)
    st = rotorpy_state(start.q[0], start.p[0], start.att[0], start.omega[0], start.rotor[0])
    for cmd in commands:
        st = mr.step(st, {"cmd_motor_speeds": cmd}, HOLD)
    return st


def _ours(params, start: QuadState, commands: np.ndarray, backend: str) -> np.ndarray:
    x = dynamics.pack(start)
    per_hold = round(HOLD / DT)
    for cmd in commands:
        x = dynamics.integrate(params, x, cmd[None, :], DT, per_hold, backend)
    return x[0]


def _compare(params, tau_m, start: QuadState, commands: np.ndarray, backend: str):
    return _ours(params, start, commands, backend), _rotorpy(params, tau_m, start, commands)


@functools.cache
def _case(name: str, kind: str, motor: str):
    """Parameters, commands, start and RotorPy's final state of a case (computed once)."""
    params = {"iris": IRIS, "cf2x": CF2X}[name]
    if motor == "symmetric":
        params = params.with_(tau_down=params.tau_up)
    tau_m = params.tau_down if kind == "falling" else params.tau_up
    # rising commands start above the rotors, falling ones below: the lag never switches
    scale = {"wavy": 1.0, "rising": 0.97, "falling": 1.03}[kind]
    commands = _commands(kind, params.hover_rotor_speed, round(DURATION / HOLD))
    start = _start(params, scale)
    return params, commands, start, _rotorpy(params, tau_m, start, commands)


def _start(params, rotor_scale: float) -> QuadState:
    att = np.array([0.99, 0.05, -0.08, 0.1])
    return QuadState(
        t=0.0,
        q=[[0.3, -0.2, 1.0]],
        p=[[0.5, -0.3, 0.2]],
        att=[att / np.linalg.norm(att)],
        omega=[[0.2, -0.1, 0.3]],
        rotor=[[params.hover_rotor_speed * rotor_scale] * 4],
    )


CASES = [
    # (preset, command profile, motor model used by both sides)
    ("iris", "wavy", "symmetric"),
    ("cf2x", "wavy", "symmetric"),
    ("iris", "rising", "preset"),
    ("iris", "falling", "preset"),
    ("cf2x", "rising", "preset"),
]


@pytest.mark.parametrize(("name", "kind", "motor"), CASES)
@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_matches_rotorpy_over_two_seconds(name, kind, motor, backend):
    if backend == "numba":
        pytest.importorskip("numba")
    params, commands, start, st = _case(name, kind, motor)
    x = _ours(params, start, commands, backend)
    if kind == "rising":
        assert np.all(st["rotor_speeds"] < commands[-1])  # still below: only tau_up acted
    moved = np.linalg.norm(x[0:3] - [0.3, -0.2, 1.0])
    assert moved > 0.5  # a real flight, not a resting body
    assert np.max(np.abs(x[0:3] - st["x"])) < 1e-5
    assert np.max(np.abs(x[3:6] - st["v"])) < 1e-5
    assert np.max(np.abs(x[6:10] - wxyz(st["q"]))) < 1e-6
    assert np.max(np.abs(x[10:13] - st["w"])) < 1e-5
    assert np.max(np.abs(x[13:17] - st["rotor_speeds"])) < 1e-4 * params.hover_rotor_speed


def test_rotor_drag_is_compared():
    """The comparison would see a missing rotor-drag term: switching it off moves the result."""
    params = IRIS.with_(tau_down=IRIS.tau_up)
    commands = _commands("wavy", params.hover_rotor_speed, 50)
    x_drag, _ = _compare(params, params.tau_up, _start(params, 1.0), commands, "numpy")
    x_none, st = _compare(
        params.with_(rotor_drag_xy=0.0), params.tau_up, _start(params, 1.0), commands, "numpy"
    )
    assert np.max(np.abs(x_none[0:3] - st["x"])) < 1e-6
    assert np.max(np.abs(x_drag[0:3] - x_none[0:3])) > 1e-3
