"""The safety filter: a slow per-pair reference, property tests in 2D and 3D, behaviour."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flocking.core.compiled import numba_available
from flocking.core.neighborhood import Neighborhood, VerletCache
from flocking.engine.safety import (
    TOL,
    SafetyFilter,
    candidates,
    filter_velocities,
    make_safety_filter,
    might_bind,
)
from flocking.model.obstacles import Obstacles

D_SAFE = 1.0


def reference_filter(q, p_next, obstacles, dt, d_safe, rate, sweeps, max_speed=None):
    """Per-pair loops over every pair of agents (no neighbour lists): the same constraints,
    averaged projections, speed cap, exact check and freezing as ``filter_velocities``."""
    n, dim = q.shape
    gamma = min(1.0, rate * dt)

    def vmax_of(p):
        return max(float(np.sqrt(v @ v)) for v in p)

    def rows(vmax):
        pairs, obs = [], []
        for i, j in itertools.combinations(range(n), 2):
            diff = q[i] - q[j]
            reach = d_safe * (1 + TOL) + 2 * vmax * dt
            if diff @ diff < reach * reach:
                dist = float(np.sqrt(diff @ diff))
                unit = diff / dist if dist > 0 else np.eye(dim)[0]
                pairs.append((i, j, dist, unit))
        m = 0.5 * d_safe
        for a in range(n):
            for k in range(obstacles.n_spheres):
                v = q[a] - obstacles.centers[k]
                dist = float(np.linalg.norm(v))
                if dist - obstacles.radii[k] < m + vmax * dt + TOL * d_safe:
                    obs.append((a, k, dist - obstacles.radii[k] - m, v / dist))
            for w in range(obstacles.n_walls):
                nrm = obstacles.wall_normals[w]
                h = float((q[a] - obstacles.wall_points[w]) @ nrm) - m
                if h < vmax * dt + TOL * d_safe:
                    obs.append((a, obstacles.n_spheres + w, h, nrm))
        return pairs, obs

    pairs, obs = rows(vmax_of(p_next))
    p = p_next.copy()
    for _ in range(sweeps):
        corr = np.zeros_like(p)
        count = np.zeros(n)
        for i, j, dist, unit in pairs:
            s = -gamma * (dist - d_safe * (1 + TOL)) / dt - unit @ (p[i] - p[j])
            if s > 0:
                corr[i] += 0.5 * s * unit
                corr[j] -= 0.5 * s * unit
                count[i] += 1
                count[j] += 1
        for a, _, h, unit in obs:
            s = -gamma * (h - TOL * d_safe) / dt - unit @ p[a]
            if s > 0:
                corr[a] += s * unit
                count[a] += 1
        if not count.any():
            break
        p = p + corr / np.maximum(count, 1)[:, None]
    if max_speed is not None:  # on the agents the projections moved
        for a in range(n):
            s = np.linalg.norm(p[a])
            if s > max_speed and np.any(p[a] != p_next[a]):
                p[a] *= max_speed / s
    if vmax_of(p) > vmax_of(p_next):
        pairs, obs = rows(vmax_of(p))
    frozen = np.zeros(n, dtype=bool)
    while True:
        qn = q + p * dt
        bad = False
        for i, j, dist, _ in pairs:
            if np.linalg.norm(qn[i] - qn[j]) < min(d_safe, dist):
                frozen[i] = frozen[j] = bad = True
        for a, k, h, unit in obs:
            if k < obstacles.n_spheres:
                c = np.linalg.norm(qn[a] - obstacles.centers[k]) - obstacles.radii[k]
            else:
                c = (qn[a] - obstacles.wall_points[k - obstacles.n_spheres]) @ unit
            if c - 0.5 * d_safe < min(0.0, h):
                frozen[a] = bad = True
        if not bad:
            return p
        p[frozen] = 0.0


def separated(rng, n, dim, side, sep):
    """Up to ``n`` points in a box of ``side`` [m], pairwise at least ``sep`` apart."""
    pts = []
    for _ in range(50 * n):
        x = rng.uniform(0, side, dim)
        if all(np.linalg.norm(x - y) >= sep for y in pts):
            pts.append(x)
        if len(pts) == n:
            break
    return np.array(pts)


def crowd(seed, dim, n=40, side=8.0, speed=20.0, obstacles=None):
    rng = np.random.default_rng(seed)
    q = separated(rng, n, dim, side, D_SAFE)
    if obstacles is not None:
        keep = obstacles.clearance(q) >= 0.5 * D_SAFE
        q = q[keep]
    p = rng.uniform(-speed, speed, q.shape)
    return q, p


def obstacles_for(dim):
    c = np.full(dim, 4.0)
    normal = np.zeros(dim)
    normal[0] = 1.0
    return Obstacles.from_lists(dim, [(list(c), 1.5)], [([0.0] * dim, list(normal))])


def all_pair_distances(q):
    i, j = np.triu_indices(len(q), 1)
    return np.linalg.norm(q[i] - q[j], axis=1)


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("with_obstacles", [False, True])
def test_vectorised_filter_matches_the_per_pair_reference(dim, seed, with_obstacles):
    obstacles = obstacles_for(dim) if with_obstacles else Obstacles.none(dim)
    q, p = crowd(seed, dim, obstacles=obstacles if with_obstacles else None)
    dt = 0.05
    nbrs = Neighborhood.build(q, 8.8)
    fast, _, _ = filter_velocities(q, p, nbrs, obstacles, dt, D_SAFE, 2.0, 30)
    slow = reference_filter(q, p, obstacles, dt, D_SAFE, 2.0, 30)
    assert not np.array_equal(fast, p)  # the case is not trivial
    np.testing.assert_allclose(fast, slow, rtol=0, atol=1e-9)


@pytest.mark.parametrize("dim", [2, 3])
def test_reference_agrees_through_the_speed_cap_and_few_sweeps(dim):
    q, p = crowd(7, dim, speed=40.0)
    nbrs = Neighborhood.build(q, 8.8)
    fast, _, frozen = filter_velocities(q, p, nbrs, Obstacles.none(dim), 0.05, D_SAFE, 2.0, 2, 25.0)
    slow = reference_filter(q, p, Obstacles.none(dim), 0.05, D_SAFE, 2.0, 2, 25.0)
    assert frozen > 0  # two sweeps leave violations: the fallback is exercised
    np.testing.assert_allclose(fast, slow, rtol=0, atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    dim=st.sampled_from([2, 3]),
    n=st.integers(2, 40),
    side=st.floats(1.5, 12.0),
    speed=st.floats(0.0, 200.0),
    dt=st.floats(0.001, 0.1),
    sweeps=st.integers(0, 10),
    d_safe=st.floats(0.2, 2.0),
    with_obstacles=st.booleans(),
)
def test_no_pair_ever_ends_closer_than_d_safe(
    seed, dim, n, side, speed, dt, sweeps, d_safe, with_obstacles
):
    rng = np.random.default_rng(seed)
    q = separated(rng, n, dim, side * d_safe, d_safe)
    obstacles = Obstacles.none(dim)
    if with_obstacles:
        obstacles = Obstacles.from_lists(
            dim, [(list(rng.uniform(0, side * d_safe, dim)), d_safe)], []
        )
        q = q[obstacles.clearance(q) >= 0.5 * d_safe]
    p = rng.uniform(-speed, speed, q.shape)
    cache = VerletCache(8.8 * d_safe, 1.0, 10.0)
    nbrs = cache.get(q, obstacles.centers, obstacles.radii) if with_obstacles else cache.get(q)
    out, _, _ = filter_velocities(q, p, nbrs, obstacles, dt, d_safe, 2.0, sweeps)
    qn = q + out * dt
    if len(q) > 1:
        assert all_pair_distances(qn).min() >= d_safe
    assert (obstacles.clearance(qn) >= 0.5 * d_safe).all()


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), dim=st.sampled_from([2, 3]), dt=st.floats(0.001, 0.1))
def test_starts_closer_than_d_safe_never_get_closer(seed, dim, dt):
    rng = np.random.default_rng(seed)
    q = rng.uniform(0, 2.0, (15, dim))  # many pairs already inside d_safe
    q[1] = q[0]  # and two agents at the same place
    p = rng.uniform(-30, 30, q.shape)
    nbrs = Neighborhood.build(q, 8.8)
    out, _, _ = filter_velocities(q, p, nbrs, Obstacles.none(dim), dt, D_SAFE, 2.0, 10)
    before = all_pair_distances(q)
    after = all_pair_distances(q + out * dt)
    assert (after >= np.minimum(before, D_SAFE)).all()


@pytest.mark.parametrize("dim", [2, 3])
def test_far_apart_agents_keep_their_velocities_exactly(dim):
    rng = np.random.default_rng(3)
    q = separated(rng, 20, dim, 100.0, 5.0)
    p = rng.uniform(-2, 2, q.shape)
    out, corrected, frozen = filter_velocities(
        q, p, Neighborhood.build(q, 8.8), Obstacles.none(dim), 0.01, D_SAFE
    )
    assert np.array_equal(out, p)
    assert (corrected, frozen) == (0, 0)


def test_head_on_pair_stops_at_the_barrier_and_slides_past():
    """Two agents flying at each other slightly off-axis: they never come closer than d_safe."""
    q = np.array([[0.0, 0.0], [10.0, 0.1]])
    p0 = np.array([[2.0, 0.0], [-2.0, 0.0]])
    q_, p = q.copy(), p0.copy()
    closest = np.inf
    for _ in range(800):
        out, _, _ = filter_velocities(
            q_, p, Neighborhood.build(q_, 8.8), Obstacles.none(2), 0.01, D_SAFE
        )
        q_ = q_ + out * 0.01
        closest = min(closest, np.linalg.norm(q_[0] - q_[1]))
    assert D_SAFE <= closest < 1.05 * D_SAFE  # it came to the barrier, not far from it


def test_make_safety_filter_modes():
    assert make_safety_filter("off", 1.0) is None
    assert isinstance(make_safety_filter("on", 2.0), SafetyFilter)
    with pytest.raises(ValueError):
        make_safety_filter("maybe", 1.0)
    with pytest.raises(ValueError):
        SafetyFilter(d_safe=0.0)


@pytest.mark.skipif(not numba_available(), reason="numba not installed")
@settings(max_examples=80, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    dim=st.sampled_from([2, 3]),
    spacing=st.floats(0.9, 4.0),
    speed=st.floats(0.0, 60.0),
    dt=st.floats(0.001, 0.05),
    walls=st.booleans(),
)
def test_compiled_screen_never_misses_a_candidate(seed, dim, spacing, speed, dt, walls):
    """might_bind False implies the numpy candidate lists are empty."""
    rng = np.random.default_rng(seed)
    q = separated(rng, 30, dim, 6.0 * spacing, spacing)
    p = rng.uniform(-speed, speed, q.shape)
    normal = np.zeros(dim)
    normal[0] = 1.0
    obstacles = Obstacles.from_lists(
        dim,
        [(list(rng.uniform(0, 6 * spacing, dim)), 1.0)],
        [([-rng.uniform(0, 3), *([0.0] * (dim - 1))], list(normal))] if walls else [],
    )
    cache = VerletCache(8.8, 1.0, 10.0)
    nbrs = cache.get(q, obstacles.centers, obstacles.radii)
    vmax = float(np.linalg.norm(p, axis=1).max())
    if not might_bind(q, vmax, nbrs, obstacles, dt, D_SAFE):
        cand = candidates(q, vmax, nbrs, obstacles, dt, D_SAFE)
        assert len(cand.i) == 0 and len(cand.agent) == 0


@pytest.mark.parametrize("dim", [2, 3])
def test_the_screen_prunes_a_spread_slow_flock_and_flags_a_closing_pair(dim):
    """might_bind is the cheap screen that lets a step skip the filter: it must say False for a
    lattice at 7 m moving at 1 m/s far from any obstacle (else it prunes nothing), and True as
    soon as one pair can reach ``d_safe`` within the step, or an agent an obstacle."""
    side = 5
    axes = np.meshgrid(*[np.arange(side) * 7.0] * dim, indexing="ij")
    q = np.stack([a.ravel() for a in axes], axis=1)
    far = Obstacles.from_lists(dim, [([500.0] * dim, 2.0)])
    cache = VerletCache(8.8, 1.0, 10.0)
    dt = 0.01
    assert not might_bind(q, 1.0, cache.get(q, far.centers, far.radii), far, dt, D_SAFE)
    close = q.copy()
    close[1] = close[0] + np.r_[D_SAFE * 1.001, np.zeros(dim - 1)]
    cache = VerletCache(8.8, 1.0, 10.0)
    assert might_bind(close, 1.0, cache.get(close, far.centers, far.radii), far, dt, D_SAFE)
    near = Obstacles.from_lists(dim, [(list(q[0] + np.r_[2.0 + 0.501, np.zeros(dim - 1)]), 2.0)])
    cache = VerletCache(8.8, 1.0, 10.0)
    assert might_bind(q, 1.0, cache.get(q, near.centers, near.radii), near, dt, D_SAFE)
