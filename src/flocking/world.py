"""State of the swarm and the world it flies in: data only, no behaviour beyond accessors."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from flocking.obstacles import Obstacles

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class SwarmState:
    """Positions and velocities of all agents at one instant.

    Attributes
    ----------
    t : float, [s]
    q : (n, dim) ndarray, [m]
    p : (n, dim) ndarray, [m/s]
    """

    t: float
    q: FloatArray
    p: FloatArray

    @property
    def n(self) -> int:
        return self.q.shape[0]

    @property
    def dim(self) -> int:
        return self.q.shape[1]


@dataclass(frozen=True)
class Target:
    """The gamma-agent: a destination moving at constant velocity, ``q_r(t) = q_r0 + p_r t``.

    Attributes
    ----------
    position : (dim,) ndarray, [m]
        ``q_r`` at ``t = 0``.
    velocity : (dim,) ndarray, [m/s]
        ``p_r``; zero for a static destination.
    """

    position: FloatArray
    velocity: FloatArray

    def at(self, t: float) -> tuple[FloatArray, FloatArray]:
        """``(q_r, p_r)`` at time ``t`` [s], each (dim,)."""
        return self.position + self.velocity * t, self.velocity


@dataclass(frozen=True)
class World:
    """Everything outside the agents: obstacles and an optional gamma-agent."""

    obstacles: Obstacles = field(default_factory=Obstacles.none)
    target: Target | None = None
