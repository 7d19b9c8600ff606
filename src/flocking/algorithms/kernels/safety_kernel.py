"""Numba kernels of the safety layer's screening (is any pair or obstacle close enough to bind?)
and of the implicit integrator's damping.

Most steps of most runs have no pair near ``d_safe``; these loops answer that in one pass so the
filter can return at once. Each mirrors the numpy test in :mod:`flocking.engine.safety` (named in
its docstring) with a threshold at least as large, so a "no" here is a "no" there. Importing this
module requires numba.
"""

from __future__ import annotations

import math

from flocking.algorithms.kernels.geometry import centre_dist, sq_dist, wall_height
from flocking.algorithms.kernels.pairs import _bump
from flocking.core.compiled import kernel


@kernel
def max_speed(p) -> float:
    """``max_i ||p_i||`` [m/s] of ``p`` (n, dim)."""
    best = 0.0
    for a in range(p.shape[0]):
        s = 0.0
        for d in range(p.shape[1]):
            s += p[a, d] * p[a, d]
        if s > best:
            best = s
    return math.sqrt(best)


@kernel
def any_pair_within(q, i, j, reach) -> bool:
    """Whether some listed pair is closer than ``reach`` [m] (``safety.close_pairs``)."""
    r2 = reach * reach
    for k in range(i.shape[0]):  # noqa: SIM110 (a loop, not any() of a generator: numba)
        if sq_dist(q, i[k], j[k]) < r2:
            return True
    return False


@kernel
def any_sphere_within(q, agent, sphere, centers, radii, reach) -> bool:
    """Whether some listed agent-sphere pair has a surface gap below ``reach`` [m]
    (``obstacles.sphere_pairs``)."""
    for k in range(agent.shape[0]):
        if centre_dist(q, agent[k], centers, sphere[k]) - radii[sphere[k]] < reach:
            return True
    return False


@kernel
def any_wall_within(q, points, normals, reach) -> bool:
    """Whether some agent is closer than ``reach`` [m] to a wall's plane, or behind it."""
    for w in range(points.shape[0]):
        for a in range(q.shape[0]):
            if wall_height(q, a, points, normals, w) < reach:
                return True
    return False


@kernel
def alpha_damping_pairs(q, i, j, r, eps, r_alpha, h, out):
    """Add ``sum_j a_ij`` of the pairs into ``out`` (n,) (``terms.alpha_damping`` before its
    factor ``c2_alpha``); ``a_ij = rho_h(||q_j - q_i||_sigma / r_alpha)`` is 0 beyond ``r``, where
    pairs are skipped."""
    r2 = r * r
    for k in range(i.shape[0]):
        s2 = sq_dist(q, j[k], i[k])
        if s2 > r2:
            continue
        z = (math.sqrt(1.0 + eps * s2) - 1.0) / eps
        rho = _bump(z / r_alpha, h)
        if rho != 0.0:
            out[i[k]] += rho
            out[j[k]] += rho
