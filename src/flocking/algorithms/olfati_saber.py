"""Olfati-Saber (IEEE TAC 2006): Algorithm 1 (alpha-lattice), Algorithm 3 (alpha, beta, gamma)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from flocking.algorithms.params import OlfatiSaberParams
from flocking.algorithms.terms import alpha_term, beta_term, gamma_term
from flocking.core.neighborhood import Neighborhood
from flocking.fast import resolve_backend
from flocking.world import SwarmState, World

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
        Include ``u_gamma`` when the world has a target.
    backend : {"auto", "numpy", "numba"} or None
        Who computes the sums (see :func:`flocking.fast.resolve_backend`); None reads
        ``FLOCKING_BACKEND``. Every backend gives the same results to rounding.
    """

    params: OlfatiSaberParams = field(default_factory=OlfatiSaberParams)
    obstacle_term: bool = True
    navigation_term: bool = True
    name: str = "olfati-saber"
    backend: str | None = None

    @property
    def r(self) -> float:
        return self.params.r

    @property
    def obstacle_reach(self) -> float:
        """Largest distance to a sphere's surface at which the law looks at it, [m]."""
        return self.params.r_prime if self.obstacle_term else 0.0

    def control(self, state: SwarmState, world: World, nbrs: Neighborhood) -> FloatArray:
        """Accelerations (n, dim) [m/s^2] for all agents."""
        be = resolve_backend(self.backend)
        u = alpha_term(state.q, state.p, nbrs, self.params, backend=be)
        if self.obstacle_term:
            u += beta_term(state.q, state.p, world.obstacles, nbrs, self.params, backend=be)
        if self.navigation_term and world.target is not None:
            u += gamma_term(state.q, state.p, world.target, state.t, self.params, backend=be)
        return u

    def redirect(
        self, state: SwarmState, world: World, nbrs: Neighborhood, p_next: FloatArray
    ) -> tuple[FloatArray, None]:
        """Olfati-Saber does not redirect velocities."""
        return p_next, None
