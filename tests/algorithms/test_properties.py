"""Symmetries of the laws (hypothesis): permutation, translation and rotation.

Hypothesis draws the structure of each example (size, dimension, permutation, shift, rotation) and
a seed for the positions and velocities, which are continuous random values: that keeps the
examples away from the measure-zero boundaries (a pair at exactly ``r``, a velocity exactly on a
tangent) where a rounding error may legitimately flip a discrete decision.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flocking.algorithms import FMOA, FMOAParams, OlfatiSaber, OlfatiSaberParams
from flocking.core.neighborhood import Neighborhood
from flocking.model.obstacles import Obstacles
from flocking.model.world import SwarmState, Target, World

# every test here runs on each backend: each law is built with ``backend=each_backend``

TOL = {"rtol": 1e-9, "atol": 1e-9}
SETTINGS = settings(max_examples=120, deadline=None)


def make_setup(seed: int, n: int, dim: int, spheres: bool, walls: bool, target: bool):
    """A random swarm with obstacles among the agents (none inside one) and a target."""
    rng = np.random.default_rng(seed)
    side = 6.0 * n ** (1.0 / dim) + 5.0
    q = rng.uniform(0.0, side, size=(n, dim))
    sph = []
    if spheres:
        for _ in range(int(rng.integers(1, 4))):
            c = rng.uniform(0.0, side, size=dim)
            radius = float(rng.uniform(1.0, 4.0))
            sph.append((c, radius))
            rel = q - c
            dist = np.linalg.norm(rel, axis=1)
            inside = dist < radius + 0.2
            rel[inside] *= ((radius + rng.uniform(0.3, 3.0, inside.sum())) / dist[inside])[:, None]
            q = c + rel
    # no agent inside any sphere after the later ones moved them: drop those that are
    for c, radius in sph:
        q = q[np.linalg.norm(q - c, axis=1) > radius + 0.1]
    if len(q) == 0:
        q = np.full((1, dim), -50.0)
    wl = []
    if walls:
        normal = rng.normal(size=dim)
        normal /= np.linalg.norm(normal)
        wl.append((q[np.argmin(q @ normal)] - 2.0 * normal, normal))
    n = len(q)
    p = rng.normal(0.0, 2.0, size=(n, dim))
    p_next = p + rng.normal(0.0, 0.5, size=(n, dim))
    tgt = None
    if target:
        tgt = Target(rng.uniform(-20.0, side + 60.0, size=dim), rng.normal(0.0, 1.0, size=dim))
    obstacles = Obstacles.from_lists(
        dim, [(list(c), r) for c, r in sph], [(list(pt), list(nv)) for pt, nv in wl]
    )
    t = float(rng.uniform(0.0, 10.0))
    return SwarmState(t, q, p), World(obstacles, tgt), p_next


def transform_world(world: World, rot: np.ndarray, shift: np.ndarray) -> World:
    """Apply x -> rot x + shift to every position and rot to every direction/velocity."""
    obs = world.obstacles
    moved = Obstacles(
        obs.centers @ rot.T + shift,
        obs.radii.copy(),
        obs.wall_points @ rot.T + shift,
        obs.wall_normals @ rot.T,
    )
    tgt = None
    if world.target is not None:
        tgt = Target(world.target.position @ rot.T + shift, world.target.velocity @ rot.T)
    return World(moved, tgt)


def rotation(dim: int, angles: tuple[float, float, float]) -> np.ndarray:
    a, b, c = angles
    if dim == 2:
        return np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    rz = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    ry = np.array([[math.cos(b), 0, math.sin(b)], [0, 1, 0], [-math.sin(b), 0, math.cos(b)]])
    rx = np.array([[1, 0, 0], [0, math.cos(c), -math.sin(c)], [0, math.sin(c), math.cos(c)]])
    return rz @ ry @ rx


def control(law, state: SwarmState, world: World) -> np.ndarray:
    return law.control(state, world, Neighborhood.build(state.q, law.r))


def redirect(law, state: SwarmState, world: World, p_next: np.ndarray):
    return law.redirect(state, world, Neighborhood.build(state.q, law.r), p_next.copy())


LAWS = st.sampled_from(["olfati-saber", "fmoa"])
seeds = st.integers(0, 2**32 - 1)
angle = st.floats(-math.pi, math.pi, allow_nan=False)


def build_law(name: str, backend: str):
    if name == "fmoa":
        return FMOA(FMOAParams(), backend=backend)
    return OlfatiSaber(OlfatiSaberParams(), backend=backend)


# --- permutation ---------------------------------------------------------------------------------


@SETTINGS
@given(
    seed=seeds,
    n=st.integers(2, 30),
    dim=st.sampled_from([2, 3]),
    law_name=LAWS,
    perm_seed=seeds,
)
def test_control_is_permutation_equivariant(seed, n, dim, law_name, perm_seed, each_backend):
    law = build_law(law_name, each_backend)
    state, world, _ = make_setup(seed, n, dim, spheres=True, walls=True, target=True)
    perm = np.random.default_rng(perm_seed).permutation(state.n)
    u = control(law, state, world)
    u_perm = control(law, SwarmState(state.t, state.q[perm], state.p[perm]), world)
    np.testing.assert_allclose(u_perm, u[perm], **TOL)


@SETTINGS
@given(
    seed=seeds,
    n=st.integers(2, 30),
    dim=st.sampled_from([2, 3]),
    target=st.booleans(),
    perm_seed=seeds,
)
def test_fmoa_redirect_is_permutation_equivariant(seed, n, dim, target, perm_seed, each_backend):
    law = FMOA(FMOAParams(), backend=each_backend)
    state, world, p_next = make_setup(seed, n, dim, spheres=True, walls=False, target=target)
    perm = np.random.default_rng(perm_seed).permutation(state.n)
    v, case = redirect(law, state, world, p_next)
    permuted = SwarmState(state.t, state.q[perm], state.p[perm])
    v_perm, case_perm = redirect(law, permuted, world, p_next[perm])
    np.testing.assert_array_equal(case_perm, case[perm])
    np.testing.assert_allclose(v_perm, v[perm], **TOL)


def test_fmoa_redirect_examples_are_not_trivial(each_backend):
    """The generator used above does make FMOA turn agents (else the property is vacuous)."""
    law = FMOA(FMOAParams(), backend=each_backend)
    turned = 0
    cases = set()
    for seed in range(20):
        state, world, p_next = make_setup(seed, 25, 2, spheres=True, walls=False, target=True)
        v, case = redirect(law, state, world, p_next)
        turned += int(np.any(np.abs(v - p_next) > 1e-9, axis=1).sum())
        cases |= set(case.tolist())
    assert turned >= 20
    assert len(cases) >= 3


# --- translation ---------------------------------------------------------------------------------

shift_coord = st.floats(-100.0, 100.0, allow_nan=False)


@SETTINGS
@given(
    seed=seeds,
    n=st.integers(1, 30),
    dim=st.sampled_from([2, 3]),
    law_name=LAWS,
    shift=st.tuples(shift_coord, shift_coord, shift_coord),
)
def test_control_is_translation_invariant(seed, n, dim, law_name, shift, each_backend):
    law = build_law(law_name, each_backend)
    state, world, _ = make_setup(seed, n, dim, spheres=True, walls=True, target=True)
    s = np.array(shift[:dim])
    u = control(law, state, world)
    moved = transform_world(world, np.eye(dim), s)
    u_moved = control(law, SwarmState(state.t, state.q + s, state.p), moved)
    np.testing.assert_allclose(u_moved, u, rtol=1e-7, atol=1e-7)


@SETTINGS
@given(
    seed=seeds,
    n=st.integers(1, 30),
    shift=st.tuples(shift_coord, shift_coord),
    target=st.booleans(),
)
def test_fmoa_redirect_is_translation_invariant(seed, n, shift, target, each_backend):
    law = FMOA(FMOAParams(), backend=each_backend)
    state, world, p_next = make_setup(seed, n, 2, spheres=True, walls=False, target=target)
    s = np.array(shift)
    v, case = redirect(law, state, world, p_next)
    moved = transform_world(world, np.eye(2), s)
    v_m, case_m = redirect(law, SwarmState(state.t, state.q + s, state.p), moved, p_next)
    np.testing.assert_array_equal(case_m, case)
    np.testing.assert_allclose(v_m, v, rtol=1e-7, atol=1e-7)


# --- rotation ------------------------------------------------------------------------------------

#: what each rotation example turns: the law, then spheres and walls in the world
ROTATIONS = {
    "olfati-saber-control": ("olfati-saber", False, False),
    "olfati-saber-control-obstacles": ("olfati-saber", True, True),
    "fmoa-redirect": ("fmoa", True, False),
}


@pytest.mark.parametrize("kind", sorted(ROTATIONS))
@SETTINGS
@given(
    seed=seeds,
    n=st.integers(1, 30),
    dim=st.sampled_from([2, 3]),
    angles=st.tuples(angle, angle, angle),
    target=st.booleans(),
)
def test_law_is_rotation_equivariant(kind, seed, n, dim, angles, target, each_backend):
    """Olfati-Saber's control, FMOA's redirected velocities and its case labels turn with the
    world (2D: the first angle only)."""
    law_name, spheres, walls = ROTATIONS[kind]
    law = build_law(law_name, each_backend)
    state, world, p_next = make_setup(seed, n, dim, spheres=spheres, walls=walls, target=target)
    rot = rotation(dim, angles)
    turned = SwarmState(state.t, state.q @ rot.T, state.p @ rot.T)
    turned_world = transform_world(world, rot, np.zeros(dim))
    if law_name == "fmoa":
        v, case = redirect(law, state, world, p_next)
        v_rot, case_rot = redirect(law, turned, turned_world, p_next @ rot.T)
        np.testing.assert_array_equal(case_rot, case)
    else:
        v = control(law, state, world)
        v_rot = control(law, turned, turned_world)
    np.testing.assert_allclose(v_rot, v @ rot.T, rtol=1e-8, atol=1e-8)
