"""Olfati-Saber's control law against a slow reference written straight from the equations.

The reference below is written from the FMOA paper's eqs. (1)-(4) and Olfati-Saber (2006),
eqs. (8), (10), (15), (56) and (60), one agent and one neighbour at a time, with scalar ``math``
and small vectors. It does not call anything of the package except to build the inputs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from flocking.algorithms import FMOA, FMOAParams, OlfatiSaber, OlfatiSaberParams
from flocking.core.neighborhood import Neighborhood
from flocking.model.obstacles import Obstacles
from flocking.model.world import SwarmState, Target, World

# the laws' tests run on each backend: each law is built with ``backend=each_backend``

RTOL = 1e-9
ATOL = 1e-9


# --- the reference, scalar by scalar ---------------------------------------------------------


def _dot(u, v) -> float:
    return float(sum(a * b for a, b in zip(u, v, strict=True)))


def _norm(u) -> float:
    return math.sqrt(_dot(u, u))


def _sig_norm(z, eps: float) -> float:
    """||z||_sigma = (sqrt(1 + eps ||z||^2) - 1) / eps."""
    return (math.sqrt(1.0 + eps * _dot(z, z)) - 1.0) / eps


def _sig_norm_len(s: float, eps: float) -> float:
    return (math.sqrt(1.0 + eps * s * s) - 1.0) / eps


def _rho_h(z: float, h: float) -> float:
    """Bump function: 1 on [0, h), half-cosine on [h, 1], 0 elsewhere."""
    if 0.0 <= z < h:
        return 1.0
    if h <= z <= 1.0:
        return 0.5 * (1.0 + math.cos(math.pi * (z - h) / (1.0 - h)))
    return 0.0


def _s1(x: float) -> float:
    return x / math.sqrt(1.0 + x * x)


def _phi(z: float, a: float, b: float) -> float:
    c = abs(a - b) / math.sqrt(4.0 * a * b)
    return 0.5 * ((a + b) * _s1(z + c) + (a - b))


@dataclass
class RefParams:
    d: float
    r: float
    eps: float
    a: float
    b: float
    h_alpha: float
    h_beta: float
    d_prime: float
    r_prime: float
    c1_alpha: float
    c2_alpha: float
    c1_beta: float
    c2_beta: float
    c1_gamma: float
    c2_gamma: float


def reference_control(
    q: np.ndarray,
    p: np.ndarray,
    t: float,
    spheres: list[tuple[np.ndarray, float]],
    walls: list[tuple[np.ndarray, np.ndarray]],
    target: tuple[np.ndarray, np.ndarray] | None,
    k: RefParams,
    use_beta: bool = True,
    use_gamma: bool = True,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(u_alpha, u_beta, u_gamma), each (n, dim), by loops over agents, neighbours, obstacles."""
    n, dim = q.shape
    r_alpha = _sig_norm_len(k.r, k.eps)
    d_alpha = _sig_norm_len(k.d, k.eps)
    d_beta = _sig_norm_len(k.d_prime, k.eps)
    u_a = np.zeros((n, dim))
    u_b = np.zeros((n, dim))
    u_g = np.zeros((n, dim))
    for i in range(n):
        qi = [float(x) for x in q[i]]
        pi = [float(x) for x in p[i]]
        # alpha: neighbours j with ||q_j - q_i|| < r
        for j in range(n):
            if j == i:
                continue
            diff = [float(q[j][c]) - qi[c] for c in range(dim)]
            if _norm(diff) >= k.r:
                continue
            z = _sig_norm(diff, k.eps)
            phi_a = _rho_h(z / r_alpha, k.h_alpha) * _phi(z - d_alpha, k.a, k.b)
            n_ij_den = math.sqrt(1.0 + k.eps * _dot(diff, diff))
            a_ij = _rho_h(z / r_alpha, k.h_alpha)
            for c in range(dim):
                u_a[i, c] += k.c1_alpha * phi_a * diff[c] / n_ij_den
                u_a[i, c] += k.c2_alpha * a_ij * (float(p[j][c]) - pi[c])
        # beta-agents of the obstacles
        if use_beta:
            hats = []
            for y, radius in spheres:
                yv = [float(x) for x in y]
                qy = [qi[c] - yv[c] for c in range(dim)]
                dist = _norm(qy)
                mu = radius / dist
                a_k = [x / dist for x in qy]
                a_dot_p = _dot(a_k, pi)
                q_hat = [mu * qi[c] + (1.0 - mu) * yv[c] for c in range(dim)]
                p_hat = [mu * (pi[c] - a_k[c] * a_dot_p) for c in range(dim)]
                hats.append((q_hat, p_hat))
            for y, normal in walls:
                yv = [float(x) for x in y]
                nrm = _norm(normal)
                a_k = [float(x) / nrm for x in normal]
                # P = I - a a^T; q_hat = P q + (I - P) y; p_hat = P p
                a_dot_q = _dot(a_k, qi)
                a_dot_y = _dot(a_k, yv)
                a_dot_p = _dot(a_k, pi)
                q_hat = [qi[c] - a_k[c] * a_dot_q + a_k[c] * a_dot_y for c in range(dim)]
                p_hat = [pi[c] - a_k[c] * a_dot_p for c in range(dim)]
                hats.append((q_hat, p_hat))
            for q_hat, p_hat in hats:
                diff = [q_hat[c] - qi[c] for c in range(dim)]
                if _norm(diff) >= k.r_prime:
                    continue
                z = _sig_norm(diff, k.eps)
                phi_b = _rho_h(z / d_beta, k.h_beta) * (_s1(z - d_beta) - 1.0)
                den = math.sqrt(1.0 + k.eps * _dot(diff, diff))
                b_ik = _rho_h(z / d_beta, k.h_beta)
                for c in range(dim):
                    u_b[i, c] += k.c1_beta * phi_b * diff[c] / den
                    u_b[i, c] += k.c2_beta * b_ik * (p_hat[c] - pi[c])
        # gamma: -c1 sigma_1(q - q_r) - c2 (p - p_r)
        if use_gamma and target is not None:
            q_r = [float(target[0][c]) + float(target[1][c]) * t for c in range(dim)]
            p_r = [float(target[1][c]) for c in range(dim)]
            e = [qi[c] - q_r[c] for c in range(dim)]
            den = math.sqrt(1.0 + _dot(e, e))
            for c in range(dim):
                u_g[i, c] = -k.c1_gamma * e[c] / den - k.c2_gamma * (pi[c] - p_r[c])
    return u_a, u_b, u_g


# --- random inputs ---------------------------------------------------------------------------


def random_params(rng: np.random.Generator) -> RefParams:
    d = rng.uniform(3.0, 10.0)
    a = rng.uniform(1.0, 6.0)
    c1 = rng.uniform(0.5, 8.0, size=3)
    d_prime = rng.uniform(0.4, 0.9) * d
    return RefParams(
        d=d,
        r=d * rng.uniform(1.1, 1.7),
        eps=rng.uniform(0.03, 0.5),
        a=a,
        b=a * rng.uniform(1.0, 3.0),
        h_alpha=rng.uniform(0.1, 0.5),
        h_beta=rng.uniform(0.5, 0.95),
        d_prime=d_prime,
        r_prime=d_prime * rng.uniform(1.05, 1.5),
        c1_alpha=c1[0],
        c2_alpha=rng.uniform(0.2, 5.0),
        c1_beta=c1[1] * 10.0,
        c2_beta=rng.uniform(0.2, 8.0),
        c1_gamma=c1[2],
        c2_gamma=rng.uniform(0.2, 5.0),
    )


def package_params(k: RefParams, cls=OlfatiSaberParams, **extra):
    return cls(
        d=k.d,
        r=k.r,
        eps=k.eps,
        a=k.a,
        b=k.b,
        h_alpha=k.h_alpha,
        h_beta=k.h_beta,
        d_prime=k.d_prime,
        r_prime=k.r_prime,
        c1_alpha=k.c1_alpha,
        c2_alpha=k.c2_alpha,
        c1_beta=k.c1_beta,
        c2_beta=k.c2_beta,
        c1_gamma=k.c1_gamma,
        c2_gamma=k.c2_gamma,
        **extra,
    )


@dataclass
class Case:
    q: np.ndarray
    p: np.ndarray
    t: float
    spheres: list[tuple[np.ndarray, float]]
    walls: list[tuple[np.ndarray, np.ndarray]]
    target: tuple[np.ndarray, np.ndarray] | None

    def world(self) -> World:
        dim = self.q.shape[1]
        obstacles = Obstacles.from_lists(
            dim,
            [(list(c), r) for c, r in self.spheres],
            [(list(pt), list(nv)) for pt, nv in self.walls],
        )
        tgt = None if self.target is None else Target(self.target[0], self.target[1])
        return World(obstacles, tgt)


def random_case(
    rng: np.random.Generator,
    k: RefParams,
    dim: int,
    n: int,
    with_spheres: bool,
    with_walls: bool,
    with_target: bool,
) -> Case:
    side = k.d * n ** (1.0 / dim) * 0.9
    q = rng.uniform(0.0, side, size=(n, dim))
    spheres: list[tuple[np.ndarray, float]] = []
    if with_spheres:
        for _ in range(3):
            spheres.append((rng.uniform(0.0, side, size=dim), float(rng.uniform(1.0, 4.0))))
        # no agent inside a sphere (or touching it)
        for c, radius in spheres:
            rel = q - c
            dist = np.linalg.norm(rel, axis=1)
            inside = dist < radius + 0.05
            rel[inside] = rel[inside] / dist[inside, None] * (radius + rng.uniform(0.1, 2.0))
            q = c + rel
        # make sure a few agents feel the repulsion: one just off each sphere
        for s, (c, radius) in enumerate(spheres):
            u = rng.normal(size=dim)
            u /= np.linalg.norm(u)
            q[s] = c + u * (radius + rng.uniform(0.2, 0.9) * k.d_prime)
    walls: list[tuple[np.ndarray, np.ndarray]] = []
    if with_walls:
        for _ in range(2):
            normal = rng.normal(size=dim)
            normal /= np.linalg.norm(normal)
            # the wall lies just behind the agent with the smallest projection on the normal
            proj = q @ normal
            i_min = int(np.argmin(proj))
            offset = rng.uniform(0.2, 0.9) * k.d_prime
            along = rng.normal(size=dim)
            along -= (along @ normal) * normal  # any point of the plane, not the foot point
            point = q[i_min] - normal * offset + 5.0 * along
            walls.append((point, normal))
    p = rng.normal(0.0, 1.5, size=(n, dim))
    target = None
    if with_target:
        target = (rng.uniform(-50.0, 150.0, size=dim), rng.normal(0.0, 2.0, size=dim))
    return Case(q, p, float(rng.uniform(0.0, 20.0)), spheres, walls, target)


def _control(law, case: Case) -> np.ndarray:
    state = SwarmState(case.t, case.q.copy(), case.p.copy())
    return law.control(state, case.world(), Neighborhood.build(case.q, law.r))


def _after_rule(law, case: Case) -> np.ndarray | None:
    state = SwarmState(case.t, case.q.copy(), case.p.copy())
    return law.after_rule(state, case.world(), Neighborhood.build(case.q, law.r))


CONFIGS = [
    # dim, spheres, walls, target
    (2, False, False, False),
    (2, True, False, True),
    (2, False, True, True),
    (2, True, True, False),
    (3, True, False, False),
    (3, False, True, True),
    (3, True, True, True),
]


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
@pytest.mark.parametrize(("dim", "spheres", "walls", "target"), CONFIGS)
def test_olfati_saber_matches_reference(seed, dim, spheres, walls, target, each_backend):
    rng = np.random.default_rng(1000 * seed + 10 * dim + 4 * spheres + 2 * walls + target)
    k = random_params(rng)
    case = random_case(
        rng, k, dim, n=22, with_spheres=spheres, with_walls=walls, with_target=target
    )
    u_a, u_b, u_g = reference_control(
        case.q, case.p, case.t, case.spheres, case.walls, case.target, k
    )
    # the inputs exercise every term they claim to
    assert np.abs(u_a).max() > 1e-3
    if spheres or walls:
        assert np.abs(u_b).max() > 1e-3
    if target:
        assert np.abs(u_g).max() > 1e-3
    u = _control(OlfatiSaber(package_params(k), backend=each_backend), case)
    np.testing.assert_allclose(u, u_a + u_b + u_g, rtol=RTOL, atol=ATOL)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("dim", [2, 3])
def test_beta_velocity_matching_is_in_the_law(seed, dim, each_backend):
    """The c2_beta term of Olfati-Saber is present: changing c2_beta changes u by exactly it."""
    rng = np.random.default_rng(77 + seed + 10 * dim)
    k = random_params(rng)
    case = random_case(rng, k, dim, 18, with_spheres=True, with_walls=True, with_target=False)
    u1 = _control(OlfatiSaber(package_params(k), backend=each_backend), case)
    k0 = RefParams(**{**k.__dict__, "c2_beta": 0.0})
    u0 = _control(OlfatiSaber(package_params(k0), backend=each_backend), case)
    _, ub1, _ = reference_control(case.q, case.p, case.t, case.spheres, case.walls, None, k)
    _, ub0, _ = reference_control(case.q, case.p, case.t, case.spheres, case.walls, None, k0)
    assert np.abs(ub1 - ub0).max() > 1e-3
    np.testing.assert_allclose(u1 - u0, ub1 - ub0, rtol=1e-7, atol=1e-8)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("dim", [2, 3])
def test_alpha_only_law_is_the_alpha_term(seed, dim, each_backend):
    """``olfati-saber-alpha`` (Algorithm 1) is u_alpha alone, even in a world with obstacles."""
    rng = np.random.default_rng(500 + seed + 10 * dim)
    k = random_params(rng)
    case = random_case(rng, k, dim, 22, with_spheres=True, with_walls=False, with_target=True)
    law = OlfatiSaber(
        package_params(k), obstacle_term=False, navigation_term=False, backend=each_backend
    )
    u_a, _, _ = reference_control(
        case.q, case.p, case.t, case.spheres, case.walls, case.target, k, False, False
    )
    np.testing.assert_allclose(_control(law, case), u_a, rtol=RTOL, atol=ATOL)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
@pytest.mark.parametrize(("dim", "spheres", "walls", "target"), CONFIGS)
def test_fmoa_control_matches_reference_without_beta_velocity_matching(
    seed, dim, spheres, walls, target, each_backend
):
    """FMOA's acceleration: alpha + gamma judged by the rule, then beta with c2_beta = 0 (the
    paper's flaw (b)) after it; with ``beta = "judged"`` all three in the judged part."""
    rng = np.random.default_rng(2000 * seed + 10 * dim + 4 * spheres + 2 * walls + target + 7)
    k = random_params(rng)
    case = random_case(rng, k, dim, 22, with_spheres=spheres, with_walls=walls, with_target=target)
    k_ref = RefParams(**{**k.__dict__, "c2_beta": 0.0})
    u_a, u_b, u_g = reference_control(
        case.q, case.p, case.t, case.spheres, case.walls, case.target, k_ref
    )
    # FMOA's own c2_beta is set non-zero on purpose: FMOA must not use it
    r_safe = float(rng.uniform(0.5, 3.0))
    law = FMOA(package_params(k, FMOAParams, r_safe=r_safe), backend=each_backend)
    np.testing.assert_allclose(_control(law, case), u_a + u_g, rtol=RTOL, atol=ATOL)
    np.testing.assert_allclose(_after_rule(law, case), u_b, rtol=RTOL, atol=ATOL)
    judged = FMOA(package_params(k, FMOAParams, r_safe=r_safe, beta="judged"), backend=each_backend)
    np.testing.assert_allclose(_control(judged, case), u_a + u_b + u_g, rtol=RTOL, atol=ATOL)
    assert _after_rule(judged, case) is None


def test_reference_sanity_two_agents_at_lattice_distance():
    """The reference itself: two agents at distance d with equal velocity feel no force."""
    k = RefParams(7.0, 8.8, 0.1, 5.0, 5.0, 0.2, 0.9, 4.2, 5.04, 5.0, 1.0, 100.0, 1.0, 10.0, 1.0)
    q = np.array([[0.0, 0.0], [7.0, 0.0]])
    p = np.array([[1.0, 2.0], [1.0, 2.0]])
    u_a, u_b, u_g = reference_control(q, p, 0.0, [], [], None, k)
    np.testing.assert_allclose(u_a, 0.0, atol=1e-12)
    # closer than d: repelled along the line joining them
    q[1, 0] = 5.0
    u_a, _, _ = reference_control(q, p, 0.0, [], [], None, k)
    assert u_a[0, 0] < 0 < u_a[1, 0]
    np.testing.assert_allclose(u_a[0], -u_a[1], atol=1e-12)
