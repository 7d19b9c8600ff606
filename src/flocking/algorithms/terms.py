"""The three interaction terms of Olfati-Saber's law, vectorised over all agents (eq. 2 of the
FMOA paper; Olfati-Saber 2006, eqs. 23, 59 and 67).

Each term has two implementations with the same results (to rounding), behind a
:class:`~flocking.algorithms.backend.Backend` (whose
:func:`~flocking.algorithms.backend.alpha_term`,
``beta_term`` and ``gamma_term`` dispatch to one): the vectorised numpy code below (``*_numpy``, the
reference, plain numpy that never calls back into a backend) and the compiled loops of
:mod:`flocking.algorithms.kernels.pairs`. Pair lists may be supersets
(Verlet lists): pairs beyond ``r`` add exactly zero (``rho_h`` vanishes there) in the numpy code
and are skipped by the kernels.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from flocking.algorithms.params import OlfatiSaberParams
from flocking.core.neighborhood import Neighborhood, scatter_add, scatter_antisymmetric
from flocking.core.potentials import bump, phi_alpha, phi_beta, sigma_1_vec, sigma_grad, sigma_norm
from flocking.model.obstacles import BetaAgents, Obstacles, beta_agents

FloatArray = NDArray[np.float64]


def alpha_numpy(
    q: FloatArray, p: FloatArray, nbrs: Neighborhood, prm: OlfatiSaberParams
) -> FloatArray:
    """The numpy reference of :func:`alpha_term`."""
    i, j = nbrs.i, nbrs.j
    diff = q[j] - q[i]
    z = sigma_norm(diff, prm.eps)
    grad = phi_alpha(z, prm.r_alpha, prm.d_alpha, prm.h_alpha, prm.a, prm.b)[:, None] * sigma_grad(
        diff, prm.eps
    )
    a_ij = bump(z / prm.r_alpha, prm.h_alpha)
    f = prm.c1_alpha * grad + prm.c2_alpha * a_ij[:, None] * (p[j] - p[i])
    return scatter_antisymmetric(i, j, f, len(q))


def alpha_damping(q: FloatArray, nbrs: Neighborhood, prm: OlfatiSaberParams) -> FloatArray:
    """Diagonal of the alpha term's velocity stiffness, ``c2_alpha sum_j a_ij`` (n,) [1/s]:
    ``-d u_alpha,i / d p_i``, which the implicit-damping integrator treats implicitly."""
    i, j = nbrs.i, nbrs.j
    z = sigma_norm(q[j] - q[i], prm.eps)
    a_ij = bump(z / prm.r_alpha, prm.h_alpha)
    n = len(q)
    return prm.c2_alpha * (
        np.bincount(i, weights=a_ij, minlength=n) + np.bincount(j, weights=a_ij, minlength=n)
    )


def beta_term_from_agents(
    q: FloatArray,
    p: FloatArray,
    beta: BetaAgents,
    prm: OlfatiSaberParams,
    c2_beta: float,
) -> FloatArray:
    """Obstacle term ``u_beta`` from beta-agents already computed.

    ``u_i = c1_beta sum_k phi_beta(||q_hat_ik - q_i||_sigma) n_hat_ik
    + c2_beta sum_k b_ik (p_hat_ik - p_i)``, ``b_ik = rho_h(||q_hat_ik - q_i||_sigma / d_beta)``.

    Parameters
    ----------
    c2_beta : float, [1/s]
        Velocity-matching gain; FMOA passes 0 (the paper's flaw (b)).

    Returns
    -------
    (n, dim) ndarray, [m/s^2]
    """
    i = beta.agent
    if len(i) == 0:
        return np.zeros_like(q)
    diff = beta.q_hat - q[i]
    z = sigma_norm(diff, prm.eps)
    f = prm.c1_beta * phi_beta(z, prm.d_beta, prm.h_beta)[:, None] * sigma_grad(diff, prm.eps)
    if c2_beta:
        b_ik = bump(z / prm.d_beta, prm.h_beta)
        f = f + c2_beta * b_ik[:, None] * (beta.p_hat - p[i])
    return scatter_add(i, f, len(q))


def beta_numpy(
    q: FloatArray,
    p: FloatArray,
    obstacles: Obstacles,
    nbrs: Neighborhood,
    prm: OlfatiSaberParams,
    c2: float,
) -> FloatArray:
    """The numpy reference of :func:`beta_term`."""
    beta = beta_agents(q, p, obstacles, prm.r_prime, nbrs=nbrs)
    return beta_term_from_agents(q, p, beta, prm, c2)


def gamma_numpy(
    q: FloatArray, p: FloatArray, q_r: FloatArray, p_r: FloatArray, prm: OlfatiSaberParams
) -> FloatArray:
    """The numpy reference of :func:`gamma_term`."""
    return -prm.c1_gamma * sigma_1_vec(q - q_r) - prm.c2_gamma * (p - p_r)


def beta_damping(
    q: FloatArray, obstacles: Obstacles, nbrs: Neighborhood, prm: OlfatiSaberParams, c2: float
) -> FloatArray:
    """Diagonal of the beta term's velocity stiffness, ``c2 sum_k b_ik`` (n,) [1/s]."""
    out = np.zeros(len(q))
    if not c2 or obstacles.n_spheres + obstacles.n_walls == 0:
        return out
    beta = beta_agents(q, np.zeros_like(q), obstacles, prm.r_prime, nbrs=nbrs)
    if len(beta.agent):
        z = sigma_norm(beta.q_hat - q[beta.agent], prm.eps)
        out += c2 * np.bincount(
            beta.agent, weights=bump(z / prm.d_beta, prm.h_beta), minlength=len(q)
        )
    return out
