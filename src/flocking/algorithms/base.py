"""The one small interface every flocking law implements."""

from __future__ import annotations

from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from flocking.core.neighborhood import Neighborhood
from flocking.world import SwarmState, World

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int8]


class FlockingLaw(Protocol):
    """A flocking law: accelerations for all agents at once, then an optional velocity redirect.

    The simulator calls, each step, with ``nbrs`` built on ``state.q`` with radius ``self.r``::

        u = law.control(state, world, nbrs)              # (n, dim) [m/s^2]
        p_next = state.p + u * dt
        p_next, case = law.redirect(state, world, nbrs, p_next)
        q_next = state.q + p_next * dt
    """

    name: str

    @property
    def r(self) -> float:
        """Interaction range, [m]: the simulator lists neighbour pairs within it."""
        ...

    def control(self, state: SwarmState, world: World, nbrs: Neighborhood) -> FloatArray:
        """Accelerations, shape (n, dim) [m/s^2]."""
        ...

    def redirect(
        self, state: SwarmState, world: World, nbrs: Neighborhood, p_next: FloatArray
    ) -> tuple[FloatArray, IntArray | None]:
        """Velocities after the law's rule on them, (n, dim) [m/s], and a case code (n,) or None."""
        ...
