"""Olfati-Saber (IEEE TAC 2006): Algorithm 1 (alpha-lattice), Algorithm 3 (alpha, beta, gamma)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from flocking.algorithms.backend import Backend, alpha_term, beta_term, gamma_term, get_backend
from flocking.algorithms.params import OlfatiSaberParams
from flocking.algorithms.terms import beta_damping
from flocking.core.neighborhood import Neighborhood
from flocking.model.world import SwarmState, World

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class OlfatiSaber:
    """``u = u_alpha + u_beta + u_gamma`` (FMOA paper eq. 1).

    Attributes
    ----------
    params : OlfatiSaberParams
    obstacle_term : bool
        Include ``u_beta`` (Algorithm 3); False gives Algorithm 1 when there is no target.
    navigation_term : bool
        Include ``u_gamma`` when the world has a navigation target (one goal, or one per agent).
    backend : Backend, {"auto", "numpy", "numba"} or None
        Who computes the sums, resolved once when the law is built (see
        :func:`flocking.algorithms.backend.get_backend`); None reads ``FLOCKING_BACKEND``. Every
        backend gives the same results to rounding.
    """

    params: OlfatiSaberParams = field(default_factory=OlfatiSaberParams)
    obstacle_term: bool = True
    navigation_term: bool = True
    name: str = "olfati-saber"
    # a name or None is accepted and resolved to a Backend in __post_init__
    backend: Backend = None  # type: ignore[assignment]  # see get_backend

    def __post_init__(self) -> None:
        object.__setattr__(self, "backend", get_backend(self.backend))

    @property
    def r(self) -> float:
        """Interaction range ``params.r``, [m]."""
        return self.params.r

    @property
    def obstacle_reach(self) -> float:
        """Largest distance to a sphere's surface at which the law looks at it, [m]."""
        return self.params.r_prime if self.obstacle_term else 0.0

    @property
    def label_names(self) -> dict[int, str]:
        """No labels: Olfati-Saber does not redirect."""
        return {}

    def control(self, state: SwarmState, world: World, nbrs: Neighborhood) -> FloatArray:
        """Accelerations (n, dim) [m/s^2] for all agents."""
        be = self.backend
        u = alpha_term(state.q, state.p, nbrs, self.params, backend=be)
        if self.obstacle_term:
            u += beta_term(state.q, state.p, world.obstacles, nbrs, self.params, backend=be)
        goal = world.navigation(state) if self.navigation_term else None
        if goal is not None:
            u += gamma_term(state.q, state.p, goal, state.t, self.params, backend=be)
        return u

    def damping(self, state: SwarmState, world: World, nbrs: Neighborhood) -> FloatArray:
        """``c2_alpha sum_j a_ij + c2_beta sum_k b_ik + c2_gamma`` (n,) [1/s]."""
        prm = self.params
        w = self.backend.alpha_damping(state.q, nbrs, prm)
        if self.obstacle_term:
            w += beta_damping(state.q, world.obstacles, nbrs, prm, prm.c2_beta)
        if self.navigation_term and world.steers:
            w += prm.c2_gamma
        return w

    def redirect(
        self, state: SwarmState, world: World, nbrs: Neighborhood, p_next: FloatArray
    ) -> tuple[FloatArray, None]:
        """Olfati-Saber does not redirect velocities."""
        return p_next, None

    def after_rule(self, state: SwarmState, world: World, nbrs: Neighborhood) -> FloatArray | None:
        """Every term is in :meth:`control`."""
        return None
