"""The one small interface every flocking law implements, and what the loop reads from it."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from flocking.algorithms.backend import Backend
from flocking.core.neighborhood import Neighborhood
from flocking.model.world import SwarmState, World

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int8]


@runtime_checkable
class FlockingLaw(Protocol):
    """A flocking law: accelerations for all agents at once, then an optional velocity redirect.

    The loop (:class:`flocking.engine.stepper.Stepper`) calls, each step, with ``nbrs`` listing the
    pairs within ``self.r`` at ``state.q``::

        u = law.control(state, world, nbrs)              # (n, dim) [m/s^2]
        p_next = state.p + u * dt                         # (the plant's velocity update)
        p_next, labels = law.redirect(state, world, nbrs, p_next)
        a = law.after_rule(state, world, nbrs)           # None, or (n, dim) [m/s^2]
        if a is not None:
            p_next = p_next + a * dt
        q_next = state.q + p_next * dt

    The contract the loop relies on:

    - ``nbrs`` may be a *superset* of the true neighbours (Verlet lists cover ``r + skin``): a law
      must give exactly the same result for any superset, i.e. ignore pairs beyond ``r``.
    - ``obstacle_reach`` is the largest distance from an obstacle's surface at which the law looks
      at it; the neighbour cache lists agent-sphere candidates that far.
    - ``labels`` (when not None) is one small integer per agent, named by ``label_names`` (FMOA's
      cases are one labelling); the trajectory records it.
    - ``backend`` is the kernel set the law computes with, chosen once when the law is built.
    - ``damping(state, world, nbrs)`` is the diagonal of ``-du_i/dp_i`` (n,) [1/s], the part of
      the control that the implicit-damping integrator treats implicitly.
    """

    @property
    def name(self) -> str:
        """The law's registry name (``"fmoa"``, ``"olfati-saber"``, ...)."""
        ...

    @property
    def r(self) -> float:
        """Interaction range, [m]: the loop lists neighbour pairs within it."""
        ...

    @property
    def obstacle_reach(self) -> float:
        """Largest distance from an obstacle's surface at which the law looks at it, [m]."""
        ...

    @property
    def backend(self) -> Backend:
        """The kernel set the law computes with, chosen once when the law is built."""
        ...

    @property
    def label_names(self) -> dict[int, str]:
        """Names of the label codes ``redirect`` returns (empty when it returns None)."""
        ...

    def control(self, state: SwarmState, world: World, nbrs: Neighborhood) -> FloatArray:
        """Accelerations, shape (n, dim) [m/s^2]."""
        ...

    def damping(self, state: SwarmState, world: World, nbrs: Neighborhood) -> FloatArray:
        """Diagonal velocity stiffness of ``control``, (n,) [1/s]."""
        ...

    def redirect(
        self, state: SwarmState, world: World, nbrs: Neighborhood, p_next: FloatArray
    ) -> tuple[FloatArray, IntArray | None]:
        """Velocities after the law's rule on them, (n, dim) [m/s], and labels (n,) or None."""
        ...

    def after_rule(self, state: SwarmState, world: World, nbrs: Neighborhood) -> FloatArray | None:
        """Accelerations (n, dim) [m/s^2] added after ``redirect`` (which must not turn them),
        or None."""
        ...


class LawDefaults:
    """Defaults of the optional parts of :class:`FlockingLaw`, for a law written from scratch:
    no obstacles looked at, the numpy backend, no labels, no implicit damping, no redirect.
    A new law subclasses it and defines ``name``, ``r`` and ``control``."""

    @property
    def obstacle_reach(self) -> float:
        """No obstacle is looked at: 0.0 [m]."""
        return 0.0

    @property
    def backend(self) -> Backend:
        """The numpy backend."""
        from flocking.algorithms.backend import NUMPY

        return NUMPY

    @property
    def label_names(self) -> dict[int, str]:
        """No labels: an empty mapping."""
        return {}

    def damping(self, state: SwarmState, world: World, nbrs: Neighborhood) -> FloatArray:
        """No implicit damping.

        Parameters
        ----------
        state : SwarmState
            Positions and velocities of the n agents.
        world : World
        nbrs : Neighborhood

        Returns
        -------
        (n,) ndarray, [1/s]
            Zeros.
        """
        return np.zeros(state.n)

    def redirect(
        self, state: SwarmState, world: World, nbrs: Neighborhood, p_next: FloatArray
    ) -> tuple[FloatArray, IntArray | None]:
        """No redirect: the velocities are returned unchanged.

        Parameters
        ----------
        state : SwarmState
        world : World
        nbrs : Neighborhood
        p_next : (n, dim) ndarray, [m/s]
            Velocities after the plant's update.

        Returns
        -------
        p_next : (n, dim) ndarray, [m/s]
            The same array.
        labels : None
        """
        return p_next, None

    def after_rule(self, state: SwarmState, world: World, nbrs: Neighborhood) -> FloatArray | None:
        """No acceleration after the rule: None."""
        return None
