"""What every registered law must do, checked for every law and backend alike: a new law added to
the registry is checked here for free.

The contract is :class:`flocking.algorithms.base.FlockingLaw`: output shapes, labels named by the
law, a neighbour superset gives the same result (Verlet lists), agents may be relabelled or the
world shifted without changing anything, one goal per agent equal to the shared goal is the same
as the shared goal, and the backends agree to rounding.
"""

from __future__ import annotations

import numpy as np
import pytest

from flocking.algorithms import ALGORITHMS, make_law
from flocking.algorithms.base import FlockingLaw
from flocking.core.compiled import numba_available
from flocking.core.neighborhood import Neighborhood
from flocking.engine.stepper import make_cache
from flocking.model.obstacles import Obstacles
from flocking.model.world import SwarmState, Target, World

LAWS = sorted(ALGORITHMS)
BACKENDS = ["numpy"] + (["numba"] if numba_available() else [])
TOL = 1e-9


def scene(seed: int, dim: int, n: int = 40):
    """Agents near two obstacles and a wall, heading for a destination: every term is active."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(0.0, 30.0, size=(n, dim))
    p = rng.normal(0.0, 1.5, size=(n, dim))
    centers = [[15.0] + [15.0] * (dim - 1), [36.0] + [5.0] * (dim - 1)]
    obstacles = Obstacles.from_lists(
        dim, [(c, 3.0) for c in centers], [([-4.0] + [0.0] * (dim - 1), [1.0] + [0.0] * (dim - 1))]
    )
    q = q[obstacles.clearance(q) > 0.5]
    p = p[: len(q)]
    target = Target(np.array([60.0] + [10.0] * (dim - 1)), np.zeros(dim))
    return SwarmState(0.7, q, p), World(obstacles, target)


def evaluate(law: FlockingLaw, state: SwarmState, world: World, nbrs: Neighborhood):
    """One explicit step's parts: the control, the damping, the velocity after the redirect and
    the after-rule accelerations (so every test below covers all four), and the labels."""
    u = law.control(state, world, nbrs)
    w = law.damping(state, world, nbrs)
    p_next, labels = law.redirect(state, world, nbrs, state.p + u * 0.01)
    a = law.after_rule(state, world, nbrs)
    if a is not None:
        assert a.shape == state.q.shape and np.isfinite(a).all()
        p_next = p_next + a * 0.01
    return u, w, p_next, labels


@pytest.fixture(
    params=[(law, be) for law in LAWS for be in BACKENDS], ids=lambda x: f"{x[0]}-{x[1]}"
)
def law(request) -> FlockingLaw:
    name, backend = request.param
    entry = ALGORITHMS[name]
    law = entry.build(entry.params_class())
    return type(law)(**{**law.__dict__, "backend": backend})


@pytest.mark.parametrize("dim", [2, 3])
def test_shapes_labels_and_contract(law, dim):
    assert isinstance(law, FlockingLaw)
    assert law.backend.name in BACKENDS
    assert law.obstacle_reach >= 0 and law.r > 0
    state, world = scene(0, dim)
    nbrs = Neighborhood.build(state.q, law.r)
    u, w, p_next, labels = evaluate(law, state, world, nbrs)
    n = state.n
    assert u.shape == (n, dim) and p_next.shape == (n, dim) and w.shape == (n,)
    assert np.isfinite(u).all() and np.isfinite(p_next).all() and (w >= 0).all()
    if labels is not None:
        assert labels.shape == (n,)
        assert set(np.unique(labels).tolist()) <= set(law.label_names)


@pytest.mark.parametrize("seed", range(3))
def test_a_neighbour_superset_changes_nothing(law, seed):
    """Verlet lists list pairs out to r + skin: the law must ignore the extra pairs."""
    state, world = scene(seed, 2)
    exact = evaluate(law, state, world, Neighborhood.build(state.q, law.r))
    cache = make_cache(law, world, skin=3.0)
    nbrs = cache.get(state.q, world.obstacles.centers, world.obstacles.radii)
    assert len(nbrs.i) > len(Neighborhood.build(state.q, law.r).i)
    loose = evaluate(law, state, world, nbrs)
    for a, b in zip(exact, loose, strict=True):
        if a is not None:
            np.testing.assert_allclose(a, b, rtol=TOL, atol=TOL)


@pytest.mark.parametrize("seed", range(3))
def test_relabelling_agents_relabels_the_output(law, seed):
    state, world = scene(seed, 3)
    perm = np.random.default_rng(seed).permutation(state.n)
    base = evaluate(law, state, world, Neighborhood.build(state.q, law.r))
    s2 = SwarmState(state.t, state.q[perm], state.p[perm])
    moved = evaluate(law, s2, world, Neighborhood.build(s2.q, law.r))
    for a, b in zip(base, moved, strict=True):
        if a is not None:
            np.testing.assert_allclose(a[perm], b, rtol=TOL, atol=TOL)


def test_shifting_the_world_changes_nothing(law):
    state, world = scene(1, 2)
    shift = np.array([123.4, -56.7])
    obs = world.obstacles
    moved_world = World(
        Obstacles(obs.centers + shift, obs.radii, obs.wall_points + shift, obs.wall_normals),
        Target(world.target.position + shift, world.target.velocity),
    )
    s2 = SwarmState(state.t, state.q + shift, state.p)
    a = evaluate(law, state, world, Neighborhood.build(state.q, law.r))
    b = evaluate(law, s2, moved_world, Neighborhood.build(s2.q, law.r))
    for x, y in zip(a, b, strict=True):
        if x is not None:
            np.testing.assert_allclose(x, y, rtol=1e-7, atol=1e-7)


def test_one_goal_per_agent_equal_to_the_shared_goal_is_the_shared_goal(law):
    state, world = scene(2, 3)
    per_agent = Target(
        np.tile(world.target.position, (state.n, 1)), np.tile(world.target.velocity, (state.n, 1))
    )
    nbrs = Neighborhood.build(state.q, law.r)
    a = evaluate(law, state, world, nbrs)
    b = evaluate(law, state, World(world.obstacles, per_agent), nbrs)
    for x, y in zip(a, b, strict=True):
        if x is not None:
            np.testing.assert_array_equal(x, y)


def test_each_agent_steers_to_its_own_goal(law):
    """Far from everything, the gamma pull of each agent points at its own goal."""
    if not law.__dict__.get("navigation_term", True):
        pytest.skip("law without navigation term")
    q = np.array([[0.0, 0.0], [100.0, 0.0], [0.0, 100.0]])
    goals = np.array([[0.0, 50.0], [50.0, 0.0], [40.0, 130.0]])
    state = SwarmState(0.0, q, np.zeros_like(q))
    world = World(target=Target(goals, np.zeros_like(goals)))
    u = law.control(state, world, Neighborhood.build(q, law.r))
    cos = np.einsum("ij,ij->i", u, goals - q) / (
        np.linalg.norm(u, axis=1) * np.linalg.norm(goals - q, axis=1)
    )
    np.testing.assert_allclose(cos, 1.0, atol=1e-12)


@pytest.mark.skipif(not numba_available(), reason="numba is not installed")
@pytest.mark.parametrize("name", LAWS)
@pytest.mark.parametrize("per_agent", [False, True])
def test_backends_agree(name, per_agent):
    state, world = scene(4, 2, n=80)
    if per_agent:
        goals = state.q + np.random.default_rng(0).uniform(-20, 20, size=state.q.shape)
        world = World(world.obstacles, Target(goals, np.zeros_like(goals)))
    nbrs = Neighborhood.build(state.q, ALGORITHMS[name].params_class().r)
    laws = [make_law(name) for _ in range(2)]
    laws = [type(x)(**{**x.__dict__, "backend": be}) for x, be in zip(laws, BACKENDS, strict=True)]
    a, b = (evaluate(x, state, world, nbrs) for x in laws)
    for x, y in zip(a, b, strict=True):
        if x is not None:
            np.testing.assert_allclose(x, y, rtol=TOL, atol=TOL)


def test_damping_is_the_velocity_stiffness_of_the_control(law):
    """``damping`` is the diagonal of ``-du_i/dp_i`` (finite differences), except Olfati-Saber's
    beta term, whose virtual agents move with ``p_i``: there it bounds the diagonal from above."""
    state, world = scene(5, 2, n=30)
    nbrs = Neighborhood.build(state.q, law.r)
    w = law.damping(state, world, nbrs)
    h = 1e-6
    fd = np.zeros(state.n)
    for i in range(state.n):  # one agent at a time: a common shift leaves consensus unchanged
        for c in range(2):
            dp = np.zeros_like(state.p)
            dp[i, c] = h
            up = law.control(SwarmState(state.t, state.q, state.p + dp), world, nbrs)
            down = law.control(SwarmState(state.t, state.q, state.p - dp), world, nbrs)
            fd[i] += -(up[i, c] - down[i, c]) / (2 * h) / 2
    beta_agents = law.__dict__.get("obstacle_term") and law.params.c2_beta > 0
    if beta_agents:
        assert (fd <= w + 1e-6).all()
        near = world.obstacles.clearance(state.q) > law.params.r_prime
        np.testing.assert_allclose(fd[near], w[near], rtol=1e-6, atol=1e-6)
    else:
        np.testing.assert_allclose(fd, w, rtol=1e-6, atol=1e-6)
    assert w.max() > 0
