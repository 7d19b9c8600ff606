"""Who computes the per-step sums: plain numpy or compiled numba loops, chosen once per law.

A law holds one :class:`Backend` object, resolved when the law is built (from its ``backend``
argument, else ``FLOCKING_BACKEND``, else numba when importable): the loop, the neighbour cache
and the outputs (``metrics.json``, ``runs.jsonl``) all read ``law.backend.name``. Both backends
implement the same formulas term by term, so their results agree to rounding (well within 1e-9);
the numpy code is the reference the numba kernels are tested against.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from flocking.algorithms import terms
from flocking.algorithms.fmoa_decision import Redirect, decide
from flocking.algorithms.params import OlfatiSaberParams
from flocking.core.compiled import BACKENDS, BackendError, resolve_backend
from flocking.core.neighborhood import Neighborhood
from flocking.model.obstacles import Obstacles, sphere_pairs
from flocking.model.settle import formed_numpy
from flocking.model.world import Target

FloatArray = NDArray[np.float64]


class Backend(Protocol):
    """The kernels a law calls; every array is (n, dim) unless said otherwise."""

    @property
    def name(self) -> str:
        """``"numpy"`` or ``"numba"``: what the outputs record."""
        ...

    def alpha(self, q, p, nbrs: Neighborhood, prm) -> FloatArray:
        """``u_alpha`` [m/s^2]; see :func:`flocking.algorithms.terms.alpha_term`."""
        ...

    def beta(self, q, p, obstacles: Obstacles, nbrs: Neighborhood, prm, c2: float) -> FloatArray:
        """``u_beta`` [m/s^2]; see :func:`flocking.algorithms.terms.beta_term`."""
        ...

    def gamma(self, q, p, q_r, p_r, prm) -> FloatArray:
        """``u_gamma`` [m/s^2] toward ``q_r``, ``p_r`` ((dim,) or (n, dim))."""
        ...

    def alpha_damping(self, q, nbrs: Neighborhood, prm) -> FloatArray:
        """``c2_alpha sum_j a_ij`` (n,) [1/s] (:func:`flocking.algorithms.terms.alpha_damping`)."""
        ...

    def formed(self, q, p, nbrs: Neighborhood, d, delta_d, delta_v) -> NDArray[np.bool_]:
        """Per-agent flocking-formed status (n,); see
        :func:`flocking.model.settle.formed_agents`."""
        ...

    def fmoa_decide(self, q, p, formed, pairs, q_gamma, detect_range):
        """FMOA's decision; see :func:`flocking.algorithms.fmoa.decide`."""
        ...


@dataclass(frozen=True)
class NumpyBackend:
    """The vectorised numpy reference."""

    name: str = "numpy"

    def alpha(self, q, p, nbrs, prm):
        return terms.alpha_numpy(q, p, nbrs, prm)

    def beta(self, q, p, obstacles, nbrs, prm, c2):
        return terms.beta_numpy(q, p, obstacles, nbrs, prm, c2)

    def gamma(self, q, p, q_r, p_r, prm):
        return terms.gamma_numpy(q, p, q_r, p_r, prm)

    def alpha_damping(self, q, nbrs, prm):
        return terms.alpha_damping(q, nbrs, prm)

    def formed(self, q, p, nbrs, d, delta_d, delta_v):
        return formed_numpy(q, p, nbrs, d, delta_d, delta_v)

    def fmoa_decide(self, q, p, formed, pairs, q_gamma, detect_range):
        return decide(q, p, formed, pairs, q_gamma, detect_range)


@dataclass(frozen=True)
class NumbaBackend:
    """The compiled loops of :mod:`flocking.algorithms.kernels.pairs` (the ``fast`` extra)."""

    name: str = "numba"

    def alpha(self, q, p, nbrs, prm):
        from flocking.algorithms.kernels import pairs as kernels

        out = np.zeros(q.shape)
        kernels.alpha_pairs(
            q, p, nbrs.i, nbrs.j, prm.r, prm.eps, prm.r_alpha, prm.d_alpha, prm.h_alpha, prm.a,
            prm.b, prm.c1_alpha, prm.c2_alpha, out,
        )  # fmt: skip
        return out

    def beta(self, q, p, obstacles, nbrs, prm, c2):
        from flocking.algorithms.kernels import pairs as kernels

        out = np.zeros(q.shape)
        if obstacles.n_spheres + obstacles.n_walls == 0:
            return out
        if nbrs.has_sphere_candidates(prm.r_prime):
            agent, sphere = nbrs.sphere_agent, nbrs.sphere_index
        else:
            agent, sphere, _ = sphere_pairs(q, obstacles, prm.r_prime, nbrs.tree)
        kernels.beta_obstacles(
            q, p, agent, sphere, obstacles.centers, obstacles.radii, obstacles.wall_points,
            obstacles.wall_normals, prm.r_prime, prm.eps, prm.d_beta, prm.h_beta, prm.c1_beta,
            c2, out, np.zeros(0),
        )  # fmt: skip
        return out

    def gamma(self, q, p, q_r, p_r, prm):
        from flocking.algorithms.kernels import pairs as kernels

        out = np.zeros(q.shape)
        q_r = np.ascontiguousarray(np.broadcast_to(q_r, q.shape), dtype=np.float64)
        p_r = np.ascontiguousarray(np.broadcast_to(p_r, q.shape), dtype=np.float64)
        kernels.gamma_all(q, p, q_r, p_r, prm.c1_gamma, prm.c2_gamma, out)
        return out

    def alpha_damping(self, q, nbrs, prm):
        from flocking.algorithms.kernels.safety_kernel import alpha_damping_pairs

        w = np.zeros(len(q))
        alpha_damping_pairs(q, nbrs.i, nbrs.j, prm.r, prm.eps, prm.r_alpha, prm.h_alpha, w)
        return prm.c2_alpha * w

    def formed(self, q, p, nbrs, d, delta_d, delta_v):
        from flocking.algorithms.kernels import pairs as kernels

        out = np.zeros(len(q), dtype=bool)
        kernels.formed_pairs(q, p, nbrs.i, nbrs.j, nbrs.radius, d, delta_d, delta_v, out)
        return out

    def fmoa_decide(self, q, p, formed, pairs, q_gamma, detect_range):
        from flocking.algorithms.kernels.fmoa_kernel import fmoa_decide

        has_target = q_gamma is not None
        goal = np.zeros(q.shape) if q_gamma is None else np.broadcast_to(q_gamma, q.shape)
        return Redirect(
            *fmoa_decide(q, p, formed, pairs.agent, pairs.unit, pairs.rho, pairs.danger_radius,
                         pairs.alpha, np.require(goal, np.float64, ['C', 'W']), has_target,
                         detect_range)
        )  # fmt: skip


NUMPY = NumpyBackend()
NUMBA = NumbaBackend()


def get_backend(spec: str | Backend | None = None) -> Backend:
    """The backend object for ``spec``.

    Parameters
    ----------
    spec : {"auto", "numpy", "numba"}, Backend or None
        A backend object is returned as it is; a name is resolved by
        :func:`flocking.core.compiled.resolve_backend` (None reads ``FLOCKING_BACKEND``).

    Raises
    ------
    BackendError
        An unknown name, or numba asked for but not importable.
    """
    if spec is not None and not isinstance(spec, str):
        return spec
    name = resolve_backend(spec)
    return NUMBA if name == "numba" else NUMPY


def alpha_term(
    q: FloatArray,
    p: FloatArray,
    nbrs: Neighborhood,
    prm: OlfatiSaberParams,
    backend: Backend | str = "numpy",
) -> FloatArray:
    """Lattice term ``u_alpha``.

    ``u_i = c1_alpha sum_j phi_alpha(||q_j - q_i||_sigma) n_ij + c2_alpha sum_j a_ij (p_j - p_i)``
    with ``n_ij = sigma_grad(q_j - q_i)`` and ``a_ij = rho_h(||q_j - q_i||_sigma / r_alpha)``.

    Parameters
    ----------
    q : (n, dim) ndarray, [m]
    p : (n, dim) ndarray, [m/s]
    nbrs : Neighborhood
        Pairs within ``prm.r`` (or a superset).
    backend : Backend or {"numpy", "numba"}

    Returns
    -------
    (n, dim) ndarray, [m/s^2]
    """
    return get_backend(backend).alpha(q, p, nbrs, prm)


def beta_term(
    q: FloatArray,
    p: FloatArray,
    obstacles: Obstacles,
    nbrs: Neighborhood,
    prm: OlfatiSaberParams,
    c2_beta: float | None = None,
    backend: Backend | str = "numpy",
) -> FloatArray:
    """``u_beta`` for the beta-agents within ``r'`` (see :func:`beta_term_from_agents`).

    With the numba backend the beta-agents are formed inside the kernel, from the agent-sphere
    candidates of ``nbrs`` (or a tree search when it has none).
    """
    c2 = prm.c2_beta if c2_beta is None else c2_beta
    return get_backend(backend).beta(q, p, obstacles, nbrs, prm, c2)


def gamma_term(
    q: FloatArray,
    p: FloatArray,
    goal: tuple[FloatArray, FloatArray] | Target,
    t: float,
    prm: OlfatiSaberParams,
    backend: Backend | str = "numpy",
) -> FloatArray:
    """Navigational feedback ``u_gamma = -c1_gamma sigma_1(q_i - q_r) - c2_gamma (p_i - p_r)``.

    Parameters
    ----------
    goal : (q_r, p_r) or Target
        The navigation target: ``q_r`` [m], ``p_r`` [m/s], each (dim,) (one goal for every agent)
        or (n, dim) (one per agent); a :class:`Target` is evaluated at ``t``.
    t : float, [s]

    Returns
    -------
    (n, dim) ndarray, [m/s^2]
    """
    q_r, p_r = goal.at(t) if isinstance(goal, Target) else goal
    return get_backend(backend).gamma(q, p, q_r, p_r, prm)


__all__ = [
    "BACKENDS",
    "NUMBA",
    "NUMPY",
    "Backend",
    "BackendError",
    "alpha_term",
    "beta_term",
    "gamma_term",
    "get_backend",
]
