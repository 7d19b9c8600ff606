"""Unit tests of ``flocking.model.settle`` and ``flocking.model.metrics`` on hand-made states and
runs."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flocking.algorithms.base import LawDefaults
from flocking.core.neighborhood import Neighborhood
from flocking.engine.simulation import SimConfig, simulate
from flocking.model.metrics import frame_metrics, summary
from flocking.model.obstacles import Obstacles
from flocking.model.settle import (
    SettleRule,
    formed_agents,
    largest_component_share,
    settle_index,
    settled_frame,
)
from flocking.model.trajectory import Trajectory
from flocking.model.world import SwarmState, Target, World

D = 7.0
R = 8.8


def triangular_lattice(rows: int, cols: int, d: float = D, origin=(0.0, 0.0)) -> np.ndarray:
    pts = [
        (origin[0] + c * d + (r % 2) * d / 2.0, origin[1] + r * d * math.sqrt(3.0) / 2.0)
        for r in range(rows)
        for c in range(cols)
    ]
    return np.array(pts)


def hexagon(center=(0.0, 0.0), d: float = D) -> np.ndarray:
    ang = np.arange(6) * np.pi / 3.0
    ring = np.stack([np.cos(ang), np.sin(ang)], axis=1) * d
    return np.vstack([np.asarray(center), np.asarray(center) + ring])


def one_frame(q: np.ndarray, p: np.ndarray) -> Trajectory:
    n = len(q)
    return Trajectory(
        t=np.array([0.0]),
        q=q[None],
        p=p[None],
        path=np.zeros((1, n)),
        labels=None,
        target_q=None,
        target_p=None,
        stop_reason="duration",
        dt=0.02,
        min_clearance_steps=np.full(n, np.inf),
        inside_steps=np.zeros(n, dtype=np.int64),
    )


# --- formed_agents -------------------------------------------------------------------------------


def test_formed_agents_needs_a_neighbour_at_d_with_the_same_velocity():
    q = np.array([[0.0, 0.0], [7.0, 0.0], [14.0, 0.0], [50.0, 50.0]])
    p = np.array([[1.0, 0.0], [1.0, 0.0], [2.0, 0.0], [1.0, 0.0]])
    nb = Neighborhood.build(q, R)
    out = formed_agents(q, p, nb, D, 1.0, 0.5)
    # 0-1 formed; 2 is at d from 1 but 1 m/s faster; 3 has no neighbour
    np.testing.assert_array_equal(out, [True, True, False, False])


@pytest.mark.parametrize(
    ("dist", "dv", "expected"),
    [(7.9, 0.0, True), (8.1, 0.0, False), (6.1, 0.0, True), (5.9, 0.0, False),
     (7.0, 0.49, True), (7.0, 0.51, False)],
)  # fmt: skip
def test_formed_agents_tolerances(dist, dv, expected):
    q = np.array([[0.0, 0.0], [dist, 0.0]])
    p = np.array([[0.0, 1.0], [0.0, 1.0 + dv]])
    out = formed_agents(q, p, Neighborhood.build(q, R), D, 1.0, 0.5)
    assert out.tolist() == [expected, expected]


# --- settle_index --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("settled", "hold", "expected"),
    [
        ([0, 1, 1, 0, 1, 1, 1], 2.0, 4),  # the last run (t = 4..6) lasts 2 s
        ([0, 1, 1, 0, 1, 1, 1], 2.5, None),  # too short
        ([1, 1, 1, 1, 1, 1, 1], 6.0, 0),  # settled from the start
        ([1, 1, 1, 1, 1, 1, 0], 1.0, None),  # a long run that does not reach the end
        ([0, 0, 0, 0, 0, 0, 0], 0.0, None),
        ([0, 0, 0, 0, 0, 0, 1], 0.0, 6),  # the last frame alone, hold 0
        ([1, 1, 1, 0, 0, 1, 1], 1.0, 5),  # not the first run: the last one
    ],
)
def test_settle_index_is_the_last_unbroken_run_reaching_the_end(settled, hold, expected):
    t = np.arange(7, dtype=float)
    assert settle_index(np.array(settled, dtype=bool), t, hold) == expected


def test_settle_index_uneven_times_and_empty():
    t = np.array([0.0, 0.5, 2.0, 2.25, 7.0])
    s = np.array([False, False, True, True, True])
    assert settle_index(s, t, 5.0) == 2
    assert settle_index(s, t, 5.01) is None
    assert settle_index(np.zeros(0, dtype=bool), np.zeros(0), 1.0) is None


# --- settled_frame -------------------------------------------------------------------------------


def test_settled_frame_conditions():
    rule = SettleRule(d=D, r=R, delta_d=1.0, delta_v=0.5, speed_tol=0.5, radius=7.0, hold=5.0)
    q = hexagon((100.0, 0.0))
    p = np.tile([3.0, 0.0], (len(q), 1))
    p_r = np.array([3.0, 0.0])
    assert settled_frame(q, p, np.array([100.0, 0.0]), p_r, rule)
    # the destination too far from the flock's centre
    assert not settled_frame(q, p, np.array([107.5, 0.0]), p_r, rule)
    # one agent too fast relative to the destination (and its neighbours)
    p_fast = p.copy()
    p_fast[3] += [0.0, 0.6]
    assert not settled_frame(q, p_fast, np.array([100.0, 0.0]), p_r, rule)
    # two groups: formed each, but not one component
    q2 = np.vstack([hexagon((95.0, 0.0)), hexagon((130.0, 0.0))])
    p2 = np.tile([3.0, 0.0], (len(q2), 1))
    assert not settled_frame(q2, p2, None, None, rule)
    assert settled_frame(q, p, None, None, rule)


def test_largest_component_share():
    q = np.vstack([triangular_lattice(2, 3), triangular_lattice(2, 3, origin=(100.0, 0.0))])
    assert largest_component_share(len(q), Neighborhood.build(q, R)) == 0.5


# --- frame metrics -------------------------------------------------------------------------------


@pytest.mark.parametrize("shape", [(4, 5), (3, 7)])
def test_perfect_lattice_has_zero_deviation_energy_and_full_connectivity(shape):
    q = triangular_lattice(*shape)
    p = np.tile([1.0, -0.5], (len(q), 1))
    fm = frame_metrics(one_frame(q, p), Obstacles.none(2), SettleRule(d=D, r=R))
    assert fm.deviation_energy[0] == pytest.approx(0.0, abs=1e-20)
    assert fm.relative_connectivity[0] == 1.0
    assert fm.largest_component[0] == 1.0
    assert fm.order[0] == pytest.approx(1.0, abs=1e-12)
    assert fm.velocity_mismatch[0] == pytest.approx(0.0, abs=1e-20)
    assert fm.min_distance[0] == pytest.approx(D, rel=1e-12)
    assert fm.formed_share[0] == 1.0
    assert fm.min_clearance[0] == math.inf


def test_hexagon_lattice_cohesion_radius():
    q = hexagon((3.0, 4.0))
    fm = frame_metrics(one_frame(q, np.zeros_like(q)), Obstacles.none(2), SettleRule(d=D, r=R))
    assert fm.deviation_energy[0] == pytest.approx(0.0, abs=1e-20)
    assert fm.cohesion_radius[0] == pytest.approx(D, rel=1e-12)


def test_deviation_energy_and_velocity_mismatch_by_hand():
    # edges 0-1 (6 m) and 1-2 (8 m); 0-2 is 14 m, beyond r
    q = np.array([[0.0, 0.0], [6.0, 0.0], [14.0, 0.0]])
    p = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 2.0]])
    fm = frame_metrics(one_frame(q, p), Obstacles.none(2), SettleRule(d=D, r=R))
    assert fm.deviation_energy[0] == pytest.approx((1.0 + 1.0) / (2 + 1) / D**2, rel=1e-12)
    mean = p.mean(axis=0)
    k = 0.5 * sum(float((pi - mean) @ (pi - mean)) for pi in p)
    assert fm.velocity_mismatch[0] == pytest.approx(k / 3, rel=1e-12)
    # order: mean cosine over the edges: (1,0).(0,1) = 0; (0,1).(-1,2)/sqrt5 = 2/sqrt5
    assert fm.order[0] == pytest.approx((0.0 + 2.0 / math.sqrt(5.0)) / 2.0, rel=1e-12)


def test_two_separated_groups():
    q = np.vstack([triangular_lattice(2, 4), triangular_lattice(2, 4, origin=(200.0, 0.0))])
    n = len(q)
    fm = frame_metrics(one_frame(q, np.zeros_like(q)), Obstacles.none(2), SettleRule(d=D, r=R))
    assert fm.largest_component[0] == 0.5
    assert fm.relative_connectivity[0] == pytest.approx((n - 2) / (n - 1))
    assert fm.deviation_energy[0] == pytest.approx(0.0, abs=1e-20)


def test_min_clearance_from_obstacles():
    q = hexagon((0.0, 0.0))
    obstacles = Obstacles.from_lists(2, [([20.0, 0.0], 3.0)], [([0.0, -10.0], [0.0, 1.0])])
    fm = frame_metrics(one_frame(q, np.zeros_like(q)), obstacles, SettleRule(d=D, r=R))
    # nearest to the sphere: (7, 0), 13 - 3 = 10; nearest to the wall y = -10: y = -6.06
    wall = 10.0 - D * math.sqrt(3.0) / 2.0
    assert fm.min_clearance[0] == pytest.approx(min(10.0, wall), rel=1e-12)


# --- path lengths through the simulator ----------------------------------------------------------


@dataclass(frozen=True)
class Coast(LawDefaults):
    """A law with no control: every agent keeps its velocity."""

    name: str = "coast"

    @property
    def r(self) -> float:
        return R

    def control(self, state, world, nbrs):
        return np.zeros_like(state.q)


def coast_run(duration: float, target_offset: float, stop: bool = False, speed: float = 0.4):
    q = hexagon((0.0, 0.0))
    p = np.tile([speed, 0.0], (len(q), 1))
    world = World(target=Target(np.array([target_offset, 0.0]), np.zeros(2)))
    rule = SettleRule(d=D, r=R, delta_d=1.0, delta_v=0.5, speed_tol=0.5, radius=7.0, hold=5.0)
    config = SimConfig(
        dt=0.02, duration=duration, record_every=25, stop_when_settled=stop, settle=rule
    )
    traj = simulate(Coast(), SwarmState(0.0, q, p), world, config)
    return traj, summary(traj, world.obstacles, rule)


def test_straight_line_path_length_is_speed_times_time_times_n():
    traj, m = coast_run(20.0, 1000.0, speed=1.5)
    n = traj.n
    assert traj.t[-1] == pytest.approx(20.0)
    np.testing.assert_allclose(traj.path[-1], 1.5 * 20.0, rtol=1e-9)
    assert m["path_length_total"] == pytest.approx(1.5 * 20.0 * n, rel=1e-9)
    assert m["path_length_mean"] == pytest.approx(30.0, rel=1e-9)
    # the path at each frame is speed * t
    np.testing.assert_allclose(traj.path, 1.5 * traj.t[:, None] * np.ones(n), rtol=1e-9, atol=1e-9)
    # and the positions moved by the same amount
    np.testing.assert_allclose(traj.q[-1] - traj.q[0], np.tile([30.0, 0.0], (n, 1)), atol=1e-9)


def test_flocking_path_length_is_the_distance_until_settled():
    """The flock's centre comes within 7 m of the static destination at t = 32.75 s; the first
    recorded frame after that is t = 33 s, and the flock stays settled to the end (60 s)."""
    traj, m = coast_run(60.0, 20.1)
    assert m["settled"]
    assert m["t_settled"] == pytest.approx(33.0)
    assert m["flocking_path_length"] == pytest.approx(7 * 0.4 * 33.0, rel=1e-9)
    assert m["path_length_total"] == pytest.approx(7 * 0.4 * 60.0, rel=1e-9)


def test_stop_when_settled_ends_the_run_after_hold():
    traj, m = coast_run(60.0, 20.1, stop=True)
    assert traj.stop_reason == "settled"
    assert traj.t[-1] == pytest.approx(38.0)
    assert m["t_settled"] == pytest.approx(33.0)


@pytest.mark.parametrize("duration", [30.0, 80.0])
def test_flocking_path_length_is_nan_when_never_settled(duration):
    # 30 s: never near the destination; 80 s: it passed through and left (t > 67.75 s)
    traj, m = coast_run(duration, 20.1)
    assert not m["settled"]
    assert math.isnan(m["flocking_path_length"])
    assert math.isnan(m["t_settled"])
    assert m["path_length_total"] == pytest.approx(7 * 0.4 * duration, rel=1e-9)


def _components_by_search(n: int, i, j) -> list[frozenset[int]]:
    """The components of the pairs' graph by a plain search, agent by agent (the reference)."""
    adj: list[set[int]] = [set() for _ in range(n)]
    for a, b in zip(i.tolist(), j.tolist(), strict=True):
        adj[a].add(b)
        adj[b].add(a)
    seen, parts = set(), []
    for start in range(n):
        if start in seen:
            continue
        stack, part = [start], set()
        while stack:
            a = stack.pop()
            if a in part:
                continue
            part.add(a)
            stack.extend(adj[a] - part)
        seen |= part
        parts.append(frozenset(part))
    return parts


@given(
    n=st.integers(1, 40),
    seed=st.integers(0, 2**31 - 1),
    spread=st.floats(1.0, 80.0),
    radius=st.floats(0.5, 20.0),
)
@settings(max_examples=150, deadline=None)
def test_component_labels_are_the_components_a_plain_search_finds(n, seed, spread, radius):
    from flocking.model.settle import component_labels

    q = np.random.default_rng(seed).uniform(0.0, spread, size=(n, 2))
    nb = Neighborhood.build(q, radius)
    count, labels = component_labels(n, nb)
    want = _components_by_search(n, nb.i, nb.j)
    got = [frozenset(np.flatnonzero(labels == c).tolist()) for c in range(count)]
    assert count == len(want) and set(got) == set(want)
