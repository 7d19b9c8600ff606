"""State of the swarm and the world it flies in: data only, no behaviour beyond accessors.

Two goals are kept apart:

- the *destination* (``World.target``): where the run is judged to have arrived (the settle test
  and the metrics use it);
- the *navigation target* (``World.navigation``): what the gamma term steers to. By default it is
  the destination itself; a planner's carrot or a formation's slots may move it with the flock's
  state (``World.guide``), and a formation gives every agent its own goal (``(n, dim)``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from flocking.model.obstacles import Obstacles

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
        """Number of agents n."""
        return self.q.shape[0]

    @property
    def dim(self) -> int:
        """Space dimension (2 or 3)."""
        return self.q.shape[1]


@dataclass(frozen=True)
class Target:
    """A gamma-agent moving at constant velocity, ``q_r(t) = q_r0 + p_r t``.

    Attributes
    ----------
    position : (dim,) or (n, dim) ndarray, [m]
        ``q_r`` at ``t = 0``: one goal for every agent, or one goal per agent.
    velocity : (dim,) or (n, dim) ndarray, [m/s]
        ``p_r``; zero for a static destination.
    """

    position: FloatArray
    velocity: FloatArray

    @property
    def per_agent(self) -> bool:
        """Whether the target gives each agent its own goal."""
        return np.ndim(self.position) == 2 or np.ndim(self.velocity) == 2

    def at(self, t: float) -> tuple[FloatArray, FloatArray]:
        """``(q_r, p_r)`` at time ``t`` [s], each (dim,) or (n, dim)."""
        return self.position + self.velocity * t, self.velocity

    def steer(self, state: SwarmState) -> tuple[FloatArray, FloatArray]:
        """As a :class:`GoalProvider`: the target does not depend on the agents."""
        return self.at(state.t)


class GoalProvider(Protocol):
    """What the gamma term steers to, which may depend on the flock's state (a planner's carrot,
    a formation's slots)."""

    def steer(self, state: SwarmState) -> tuple[FloatArray, FloatArray]:
        """``(q_r, p_r)`` for the agents of ``state``: each (dim,) or (n, dim), [m], [m/s].

        It must be a pure function of ``state``: the loop may ask more than once per step.
        """
        ...


@dataclass(frozen=True)
class World:
    """Everything outside the agents: obstacles, the destination and the navigation target.

    Attributes
    ----------
    obstacles : Obstacles
    target : Target or None
        The destination, judged by the settle test and the metrics.
    guide : GoalProvider or None
        What the gamma term steers to; None steers to ``target``.
    """

    obstacles: Obstacles = field(default_factory=Obstacles.none)
    target: Target | None = None
    guide: GoalProvider | None = None

    @property
    def per_agent_goals(self) -> bool:
        """Whether the agents may each have their own goal (a guide, or a per-agent target)."""
        return self.guide is not None or (self.target is not None and self.target.per_agent)

    @property
    def steers(self) -> bool:
        """Whether there is a navigation target at all."""
        return self.guide is not None or self.target is not None

    def navigation(self, state: SwarmState) -> tuple[FloatArray, FloatArray] | None:
        """The navigation target ``(q_r, p_r)`` for ``state`` (each (dim,) or (n, dim)), or
        None when the world has neither a guide nor a destination."""
        if self.guide is not None:
            return self.guide.steer(state)
        if self.target is not None:
            return self.target.at(state.t)
        return None
