"""Numba kernels: the per-pair sums of Olfati-Saber's law, one pass over a pair list each.

Each kernel computes the same formula, term by term, as the numpy code it replaces (named in its
docstring), so the two agree to rounding. Pair lists may be supersets (Verlet lists): every
kernel tests the actual distance first. Importing this module requires numba; use
:func:`flocking.core.compiled.resolve_backend` to decide whether to.
"""

from __future__ import annotations

import math

import numpy as np

from flocking.algorithms.kernels.geometry import centre_dist, sq_dist
from flocking.core.compiled import inner_kernel, kernel


@inner_kernel
def _bump(z: float, h: float) -> float:
    """``rho_h(z)`` (Olfati-Saber eq. 10); see :func:`flocking.core.potentials.bump`."""
    if z >= 0.0 and z < h:
        return 1.0
    if z >= h and z <= 1.0:
        return 0.5 * (1.0 + math.cos(math.pi * (z - h) / (1.0 - h)))
    return 0.0


@inner_kernel
def _sigma_1(z: float) -> float:
    """``sigma_1(z) = z / sqrt(1 + z^2)``."""
    return z / math.sqrt(1.0 + z * z)


@kernel
def alpha_pairs(q, p, i, j, r, eps, r_alpha, d_alpha, h, a, b, c1, c2, out):
    """Add ``u_alpha`` of the pairs ``(i, j)`` into ``out`` (n, dim); :func:`terms.alpha_term`.

    ``f_ij = c1 phi_alpha(||q_j - q_i||_sigma) n_ij + c2 rho_h(z / r_alpha) (p_j - p_i)``,
    ``out_i += f_ij``, ``out_j -= f_ij``; pairs farther apart than ``r`` are skipped.
    """
    dim = q.shape[1]
    r2 = r * r
    c = abs(a - b) / math.sqrt(4.0 * a * b)
    diff = np.empty(dim)
    for k in range(i.shape[0]):
        ii = i[k]
        jj = j[k]
        s2 = 0.0
        for d in range(dim):
            diff[d] = q[jj, d] - q[ii, d]
            s2 += diff[d] * diff[d]
        if s2 > r2:
            continue
        root = math.sqrt(1.0 + eps * s2)
        z = (root - 1.0) / eps  # sigma-norm, eq. 8
        rho = _bump(z / r_alpha, h)
        if rho == 0.0:
            continue
        phi = 0.5 * ((a + b) * _sigma_1(z - d_alpha + c) + (a - b))  # eq. 15
        g = c1 * rho * phi / root  # c1 phi_alpha(z) times n_ij = diff / sqrt(1 + eps ||diff||^2)
        m = c2 * rho
        for d in range(dim):
            f = g * diff[d] + m * (p[jj, d] - p[ii, d])
            out[ii, d] += f
            out[jj, d] -= f


@inner_kernel
def _beta_one(q, p, ii, qh, ph, eps, d_beta, h_beta, c1, c2, out) -> float:
    """Add one beta-agent's ``c1 phi_beta(z) n_ik + c2 b_ik (p_hat - p_i)`` to ``out[ii]``;
    returns ``b_ik = rho_h(z / d_beta)``."""
    dim = q.shape[1]
    s2 = 0.0
    for d in range(dim):
        s2 += (qh[d] - q[ii, d]) ** 2
    root = math.sqrt(1.0 + eps * s2)
    z = (root - 1.0) / eps
    rho = _bump(z / d_beta, h_beta)
    g = c1 * rho * (_sigma_1(z - d_beta) - 1.0) / root  # phi_beta, eq. 56, times n_ik
    m = c2 * rho
    for d in range(dim):
        out[ii, d] += g * (qh[d] - q[ii, d])
        if c2 != 0.0:
            out[ii, d] += m * (ph[d] - p[ii, d])
    return rho


@kernel
def beta_obstacles(
    q,
    p,
    agent,
    sphere,
    centers,
    radii,
    wall_points,
    wall_normals,
    r_prime,
    eps,
    d_beta,
    h_beta,
    c1,
    c2,
    out,
    w_out,
):
    """Add ``u_beta`` into ``out`` (n, dim) (:func:`terms.beta_term` with :func:`beta_agents`)
    and, when ``w_out`` is (n,) rather than empty (0,), ``sum_k b_ik`` into it
    (:func:`terms.beta_damping` before its factor ``c2``).

    Spheres: candidate pairs ``(agent, sphere)``, kept when ``||q_i - y_k|| - R_k < r'``;
    ``mu = R / ||q_i - y||``, ``a = (q_i - y) / ||q_i - y||``, ``q_hat = mu q_i + (1 - mu) y``,
    ``p_hat = mu (p_i - a (a . p_i))`` (FMOA eq. 4). Walls, for every agent with
    ``|a . (q_i - y)| < r'``: ``q_hat = q_i - a (a . (q_i - y))``, ``p_hat = p_i - a (a . p_i)``.
    """
    n, dim = q.shape
    qh = np.empty(dim)
    ph = np.empty(dim)
    av = np.empty(dim)
    damp = w_out.shape[0] > 0
    for k in range(agent.shape[0]):
        ii = agent[k]
        s = sphere[k]
        dist = centre_dist(q, ii, centers, s)
        if not dist - radii[s] < r_prime:
            continue
        mu = radii[s] / dist
        ap = 0.0
        for d in range(dim):
            av[d] = (q[ii, d] - centers[s, d]) / dist
            ap += av[d] * p[ii, d]
        for d in range(dim):
            qh[d] = mu * q[ii, d] + (1.0 - mu) * centers[s, d]
            ph[d] = mu * (p[ii, d] - av[d] * ap)
        b = _beta_one(q, p, ii, qh, ph, eps, d_beta, h_beta, c1, c2, out)
        if damp:
            w_out[ii] += b
    for w in range(wall_normals.shape[0]):
        ny = 0.0
        for d in range(dim):
            ny += wall_normals[w, d] * wall_points[w, d]
        for ii in range(n):
            nq = 0.0
            npv = 0.0
            for d in range(dim):
                nq += wall_normals[w, d] * q[ii, d]
                npv += wall_normals[w, d] * p[ii, d]
            sd = nq - ny
            if not abs(sd) < r_prime:
                continue
            for d in range(dim):
                qh[d] = q[ii, d] - wall_normals[w, d] * sd
                ph[d] = p[ii, d] - wall_normals[w, d] * npv
            b = _beta_one(q, p, ii, qh, ph, eps, d_beta, h_beta, c1, c2, out)
            if damp:
                w_out[ii] += b


@kernel
def gamma_all(q, p, q_r, p_r, c1, c2, out):
    """Add ``u_gamma = -c1 sigma_1(q_i - q_r,i) - c2 (p_i - p_r,i)`` into ``out``; eq. 2.

    ``q_r``, ``p_r`` are (n, dim): one goal per agent (broadcast a common one before the call)."""
    n, dim = q.shape
    for ii in range(n):
        s2 = 0.0
        for d in range(dim):
            s2 += (q[ii, d] - q_r[ii, d]) ** 2
        root = math.sqrt(1.0 + s2)
        for d in range(dim):
            out[ii, d] += -c1 * ((q[ii, d] - q_r[ii, d]) / root) - c2 * (p[ii, d] - p_r[ii, d])


@kernel(inline="always")
def formed_pair(q, p, ii, jj, radius, d_lat, delta_d, delta_v) -> bool:
    """Whether agents ``ii`` and ``jj`` are within ``radius`` [m] at ``d +- delta_d`` with
    velocities within ``delta_v`` [m/s] of each other (``settle.formed_agents``'s test)."""
    dist = math.sqrt(sq_dist(q, jj, ii))
    return (
        dist <= radius and abs(dist - d_lat) <= delta_d and math.sqrt(sq_dist(p, jj, ii)) <= delta_v
    )


@kernel
def formed_pairs(q, p, i, j, radius, d_lat, delta_d, delta_v, out):
    """Mark ``out[i] = out[j] = True`` for pairs within ``radius`` with ``| ||q_j - q_i|| - d |
    <= delta_d`` and ``||p_j - p_i|| <= delta_v``; :func:`flocking.model.settle.formed_agents`."""
    for k in range(i.shape[0]):
        ii = i[k]
        jj = j[k]
        if out[ii] and out[jj]:
            continue
        if formed_pair(q, p, ii, jj, radius, d_lat, delta_d, delta_v):
            out[ii] = True
            out[jj] = True
