"""The fast path gives the plain numpy path's results: numba kernels, Verlet lists, reordering.

The reference is the numpy backend with exact neighbour search at every step and agents in the
caller's order; every speed-up is compared with it to 1e-9 over whole trajectories.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from flocking.algorithms import FMOA, FMOAParams, OlfatiSaber
from flocking.core.compiled import BackendError, numba_available, resolve_backend
from flocking.core.neighborhood import Neighborhood, VerletCache
from flocking.engine.simulation import SimConfig, make_cache, morton_order, simulate, step
from flocking.model.obstacles import Obstacles
from flocking.model.world import SwarmState, Target, World
from flocking.scenarios.placement import _uniform_separated

needs_numba = pytest.mark.skipif(not numba_available(), reason="numba is not installed")
TOL = 1e-9


def scene(dim: int, seed: int = 3) -> tuple[SwarmState, World]:
    """A jittered grid flying at spheres and between two walls, towards a target behind them."""
    rng = np.random.default_rng(seed)
    if dim == 2:
        g = np.stack(np.meshgrid(np.arange(8), np.arange(6), indexing="ij"), -1).reshape(-1, 2)
        q = g * 6.5 + rng.uniform(-0.8, 0.8, size=g.shape)
        spheres = [([62.0, 14.0], 4.0), ([66.0, 30.0], 3.0), ([58.0, 2.0], 2.5)]
        walls = [([0.0, -3.5], [0.0, 1.0]), ([0.0, 37.0], [0.0, -1.0])]
        target = Target(np.array([130.0, 16.0]), np.zeros(2))
        v = [4.0, 0.2]
    else:
        g = np.stack(np.meshgrid(*[np.arange(4)] * 3, indexing="ij"), -1).reshape(-1, 3)
        q = g * 6.5 + rng.uniform(-0.8, 0.8, size=g.shape)
        spheres = [([32.0, 10.0, 9.0], 4.0), ([36.0, 20.0, 12.0], 3.0)]
        walls = [([0.0, 0.0, -3.5], [0.0, 0.0, 1.0]), ([0.0, -3.5, 0.0], [0.0, 1.0, 0.0])]
        target = Target(np.array([110.0, 10.0, 10.0]), np.zeros(3))
        v = [4.0, 0.1, 0.0]
    jitter = 0.5 if dim == 2 else 1.5
    p = np.tile(v, (len(q), 1)) + rng.uniform(-jitter, jitter, size=q.shape)
    world = World(Obstacles.from_lists(dim, spheres, walls), target)
    return SwarmState(0.0, q, p), world


def laws(backend: str) -> list:
    return [OlfatiSaber(backend=backend), FMOA(FMOAParams(), backend=backend)]


def run(law, state, world, *, skin: float, reorder: bool, steps: int = 100, dt: float = 0.01):
    cfg = SimConfig(
        dt=dt, duration=steps * dt, record_every=1, stop_when_settled=False, skin=skin,
        reorder=reorder,
    )  # fmt: skip
    return simulate(law, state, world, cfg)


def assert_same_trajectory(a, b) -> None:
    for key in ("t", "q", "p", "path", "min_clearance_steps"):
        np.testing.assert_allclose(
            getattr(a, key), getattr(b, key), rtol=TOL, atol=TOL, err_msg=key
        )
    np.testing.assert_array_equal(a.inside_steps, b.inside_steps)
    if a.case is None:
        assert b.case is None
    else:
        np.testing.assert_array_equal(a.case, b.case)


# --- backend choice ------------------------------------------------------------------------------


def test_backend_resolution(monkeypatch):
    monkeypatch.setenv("FLOCKING_BACKEND", "numpy")
    assert resolve_backend() == "numpy"
    assert resolve_backend("numpy") == "numpy"
    monkeypatch.setenv("FLOCKING_BACKEND", "auto")
    assert resolve_backend() == ("numba" if numba_available() else "numpy")
    with pytest.raises(BackendError):
        resolve_backend("fortran")


# --- one step, term by term ----------------------------------------------------------------------


@needs_numba
@pytest.mark.parametrize("dim", [2, 3])
def test_numba_step_matches_numpy(dim):
    state, world = scene(dim)
    nbrs = Neighborhood.build(state.q, 8.8)
    for fast, ref in zip(laws("numba"), laws("numpy"), strict=True):
        u_fast = fast.control(state, world, nbrs)
        u_ref = ref.control(state, world, nbrs)
        np.testing.assert_allclose(u_fast, u_ref, rtol=TOL, atol=TOL)
        p_next = state.p + u_ref * 0.05
        pf, cf = fast.redirect(state, world, nbrs, p_next)
        pr, cr = ref.redirect(state, world, nbrs, p_next)
        np.testing.assert_allclose(pf, pr, rtol=TOL, atol=TOL)
        if cr is not None:
            np.testing.assert_array_equal(cf, cr)


@pytest.mark.parametrize("dim", [2, 3])
def test_verlet_lists_give_the_exact_pairs_result(dim):
    """A Verlet superset (and its sphere candidates) changes nothing in control or redirect."""
    state, world = scene(dim)
    for law in laws("numpy"):
        cache = make_cache(law, world, skin=2.0)
        exact = Neighborhood.build(state.q, law.r)
        verlet = cache.get(state.q, world.obstacles.centers, world.obstacles.radii)
        assert not verlet.exact and len(verlet.i) >= len(exact.i)
        np.testing.assert_allclose(
            law.control(state, world, verlet), law.control(state, world, exact), rtol=TOL, atol=TOL
        )
        p_next = state.p * 1.01
        pv, cv = law.redirect(state, world, verlet, p_next)
        pe, ce = law.redirect(state, world, exact, p_next)
        np.testing.assert_allclose(pv, pe, rtol=TOL, atol=TOL)
        if ce is not None:
            np.testing.assert_array_equal(cv, ce)


# --- whole trajectories --------------------------------------------------------------------------


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("which", [0, 1], ids=["olfati-saber", "fmoa"])
def test_verlet_and_reorder_keep_the_trajectory(dim, which):
    state, world = scene(dim)
    law = laws("numpy")[which]
    ref = run(law, state, world, skin=0.0, reorder=False)
    assert_same_trajectory(run(law, state, world, skin=1.5, reorder=False), ref)
    assert_same_trajectory(run(law, state, world, skin=0.0, reorder=True), ref)
    if which == 1:  # the scene exercises FMOA's redirect and its cases
        assert (ref.case != 0).any() and len(np.unique(ref.case)) >= 3


@needs_numba
@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("which", [0, 1], ids=["olfati-saber", "fmoa"])
def test_fast_trajectory_matches_plain_numpy(dim, which):
    """numba + Verlet lists + reordering against numpy + exact search + caller's order."""
    state, world = scene(dim)
    ref = run(laws("numpy")[which], state, world, skin=0.0, reorder=False)
    fast = run(laws("numba")[which], state, world, skin=1.0, reorder=True)
    assert_same_trajectory(fast, ref)
    if which == 1:  # the redirect itself is exercised: agents are turned by (a), (c) or (d)
        assert set(np.unique(ref.case).tolist()) & {1, 3, 4}


def test_step_with_a_cache_matches_step_without():
    state, world = scene(2)
    law = laws("numpy")[1]
    cache = make_cache(law, world, skin=1.0)
    a = b = state
    for _ in range(30):
        a, ca = step(law, a, world, 0.05, cache=cache)
        b, cb = step(law, b, world, 0.05)
        np.testing.assert_array_equal(ca, cb)
    np.testing.assert_allclose(a.q, b.q, rtol=TOL, atol=TOL)
    assert 1 <= cache.rebuilds < 30


# --- the pieces ----------------------------------------------------------------------------------


def test_verlet_cache_covers_every_pair_until_rebuilt():
    rng = np.random.default_rng(0)
    q = rng.uniform(0, 60, size=(300, 2))
    cache = VerletCache(radius=8.8, skin=2.0)
    for _ in range(40):
        nbrs = cache.get(q)
        listed = set(zip(nbrs.i.tolist(), nbrs.j.tolist(), strict=True))
        exact = Neighborhood.build(q, 8.8)
        assert set(zip(exact.i.tolist(), exact.j.tolist(), strict=True)) <= listed
        q = q + rng.uniform(-0.3, 0.3, size=q.shape)
    assert 1 < cache.rebuilds < 40


def test_morton_order_is_a_permutation_that_groups_neighbours():
    rng = np.random.default_rng(1)
    q = rng.uniform(0, 1000, size=(5000, 2))
    perm = morton_order(q, 10.0)
    assert np.array_equal(np.sort(perm), np.arange(len(q)))
    step_len = np.linalg.norm(np.diff(q[perm], axis=0), axis=1)
    assert np.median(step_len) < 0.2 * np.median(np.linalg.norm(np.diff(q, axis=0), axis=1))


def reference_uniform_separated(n, lo, hi, min_sep, rng):
    """The plain form of the placement: search all points in every round."""
    q = rng.uniform(lo, hi, size=(n, len(lo)))
    for _ in range(200):
        pairs = cKDTree(q).query_pairs(min_sep, output_type="ndarray")
        if len(pairs) == 0:
            return q
        bad = np.unique(pairs.max(axis=1))
        q[bad] = rng.uniform(lo, hi, size=(len(bad), len(lo)))
    raise AssertionError("did not converge")


@pytest.mark.parametrize(("n", "side", "sep"), [(300, 100.0, 4.0), (5000, 600.0, 4.5)])
def test_fast_placement_draws_the_same_points(n, side, sep):
    lo, hi = np.zeros(2), np.full(2, side)
    ref = reference_uniform_separated(n, lo, hi, sep, np.random.default_rng(5))
    got = _uniform_separated(n, lo, hi, sep, np.random.default_rng(5))
    np.testing.assert_array_equal(got, ref)


def random_decision_scene(dim: int, seed: int, n: int = 40, n_obs: int = 12):
    """Agents among many (overlapping, touching) danger circles, with random formed flags."""
    from flocking.algorithms.fmoa_geometry import danger_pairs

    rng = np.random.default_rng(seed)
    q = rng.uniform(0, 40, size=(n, dim))
    centers = rng.uniform(0, 40, size=(n_obs, dim))
    radii = rng.uniform(1.0, 4.0, size=n_obs)
    far = np.linalg.norm(q[:, None] - centers[None], axis=2) - radii[None] > 0.3
    q = q[far.all(axis=1)]
    p = rng.normal(0, 2.0, size=q.shape)
    p[: max(1, len(q) // 8)] = 0.0  # agents at rest
    obstacles = Obstacles(centers, radii, np.zeros((0, dim)), np.zeros((0, dim)))
    pairs = danger_pairs(q, obstacles, 2.0, 8.8)
    formed = rng.uniform(size=len(q)) < 0.3
    q_gamma = rng.uniform(0, 40, size=dim)
    return q, p, formed, pairs, q_gamma


@needs_numba
@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("goal", ["shared", "per-agent", "none"])
def test_numba_fmoa_decision_matches_numpy(dim, goal):
    from flocking.algorithms.backend import NUMBA, NUMPY
    from flocking.algorithms.fmoa_cases import Case

    seen = set()
    for seed in range(25):
        q, p, formed, pairs, q_gamma = random_decision_scene(dim, seed)
        if goal == "per-agent":
            # each agent's own destination: the shared one moved by up to 30 m
            shift = np.random.default_rng(seed + 100).uniform(-30.0, 30.0, size=q.shape)
            q_gamma = q_gamma + shift
        elif goal == "none":
            q_gamma = None
        ref = NUMPY.fmoa_decide(q, p, formed, pairs, q_gamma, 8.8)
        got = NUMBA.fmoa_decide(q, p, formed, pairs, q_gamma, 8.8)
        np.testing.assert_array_equal(got.case, ref.case)
        np.testing.assert_array_equal(got.turned, ref.turned)
        np.testing.assert_allclose(got.direction[got.turned], ref.direction[ref.turned], atol=TOL)
        np.testing.assert_allclose(got.raw[got.turned], ref.raw[ref.turned], atol=TOL)
        seen |= set(np.unique(got.case).tolist())
    expected = {Case.C, Case.FORMED} if goal == "none" else {Case.A, Case.C, Case.FORMED}
    assert expected <= seen
