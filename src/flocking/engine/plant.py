"""What the law's output moves: the plant protocol, and the double integrator of the paper.

A plant takes the state, the law's output and a step, and returns the state one step later, at
its own internal rate. The loop (:class:`flocking.engine.stepper.Stepper`) only reads ``t``, ``q``
and
``p`` of a plant's state; anything else (attitude, rotor speeds, controller memory) is the
plant's own business, reported through :meth:`Plant.channels` for recording.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from flocking.algorithms.base import FlockingLaw
from flocking.core.neighborhood import Neighborhood
from flocking.model.world import SwarmState, World

FloatArray = NDArray[np.float64]

INTEGRATORS = ("explicit", "implicit-damping")


class PlantState(Protocol):
    """The part of a plant's state the loop reads: time [s], positions and velocities (n, dim)."""

    t: float
    q: FloatArray
    p: FloatArray


class Plant(Protocol):
    """Moves the agents one step under a law."""

    def advance(
        self,
        state: Any,
        law: FlockingLaw,
        world: World,
        nbrs: Neighborhood,
        dt: float,
        t_next: float,
    ) -> tuple[Any, NDArray[np.int8] | None]:
        """The state at ``t_next = t + dt`` [s], and the law's labels (n,) or None.

        ``nbrs`` lists the pairs within ``law.r`` at ``state.q`` (a superset is allowed). The
        given state must not be changed (the loop records it afterwards): return a new one.
        """
        ...

    def view(self, state: Any) -> SwarmState:
        """The kinematic view ``(t, q, p)`` of ``state`` that laws and observers see."""
        ...

    def channels(self, state: Any) -> dict[str, np.ndarray]:
        """Extra per-agent arrays to record at a frame (may be empty)."""
        ...


@dataclass(frozen=True)
class DoubleIntegrator:
    """Point agents ``q' = p``, ``p' = u`` (the FMOA paper's model), semi-implicit Euler.

    ``explicit``: ``p+ = p + u dt``; ``implicit-damping``: the velocity stiffness ``w_i`` the law
    reports (:meth:`FlockingLaw.damping`) is taken implicitly,
    ``p+ = (p + u dt + w p dt) / (1 + w dt)``, which keeps the consensus update a convex
    combination of velocities at any neighbour count (explicit Euler is unstable once
    ``w dt > 2``). Then the law's redirect, the optional actuator limits (``max_accel`` on
    ``||p+ - p|| / dt``, then ``max_speed`` on ``||p+||``), the optional ``velocity_filter`` (the
    safety layer, which has the last word: a filter that must brake may exceed ``max_accel``),
    and ``q+ = q + p+ dt``.

    Attributes
    ----------
    max_speed : float or None, [m/s]
        Cap on ``||p_i||`` after each step.
    integrator : {"explicit", "implicit-damping"}
    velocity_filter : callable or None
        ``f(state, p_next, nbrs, world, dt) -> p_next``, applied last (after the limits).
    max_accel : float or None, [m/s^2]
        Cap on ``||p_i+ - p_i|| / dt``.
    """

    max_speed: float | None = None
    integrator: str = "explicit"
    velocity_filter: Any = None
    max_accel: float | None = None

    def __post_init__(self) -> None:
        if self.integrator not in INTEGRATORS:
            raise ValueError(f"integrator must be one of {INTEGRATORS}, got {self.integrator!r}")
        for name in ("max_speed", "max_accel"):
            v = getattr(self, name)
            if v is not None and not v > 0:
                raise ValueError(f"{name} must be > 0, got {v}")

    def advance(
        self,
        state: SwarmState,
        law: FlockingLaw,
        world: World,
        nbrs: Neighborhood,
        dt: float,
        t_next: float,
    ) -> tuple[SwarmState, NDArray[np.int8] | None]:
        """One semi-implicit Euler step under ``law`` (see the class docstring for the order).

        Parameters
        ----------
        state : SwarmState
            Time [s], positions ``q`` (n, dim) [m] and velocities ``p`` (n, dim) [m/s]; not changed.
        law : FlockingLaw
        world : World
        nbrs : Neighborhood
            Pairs within ``law.r`` at ``state.q`` (a superset is allowed).
        dt : float, [s]
        t_next : float, [s]
            Time of the new state, ``state.t + dt``.

        Returns
        -------
        state : SwarmState
            At ``t_next``: ``q+ = q + p+ dt`` (n, dim) [m] and ``p+`` (n, dim) [m/s].
        labels : (n,) int8 ndarray or None
            The law's labels from ``redirect``.
        """
        u = law.control(state, world, nbrs)
        implicit = self.integrator == "implicit-damping"
        if implicit:
            w = law.damping(state, world, nbrs)[:, None]
            # (p+ - p) / dt = u + w p - w p+
            p_next = (state.p + u * dt + w * state.p * dt) / (1.0 + w * dt)
        else:
            p_next = state.p + u * dt
        p_next, labels = law.redirect(state, world, nbrs, p_next)
        after = law.after_rule(state, world, nbrs)
        if after is not None:
            # accelerations the rule does not judge, with the same implicit damping
            p_next = p_next + (after * dt / (1.0 + w * dt) if implicit else after * dt)
        if self.max_accel is not None:
            # ||p+ - p|| <= max_accel dt, direction of the change kept
            dv = p_next - state.p
            size = np.linalg.norm(dv, axis=1, keepdims=True)
            limit = self.max_accel * dt
            p_next = np.where(
                size > limit, state.p + dv * (limit / np.maximum(size, 1e-300)), p_next
            )
        if self.max_speed is not None:
            speed = np.linalg.norm(p_next, axis=1, keepdims=True)
            p_next = np.where(
                speed > self.max_speed,
                p_next * (self.max_speed / np.maximum(speed, 1e-300)),
                p_next,
            )
        if self.velocity_filter is not None:
            p_next = self.velocity_filter(state, p_next, nbrs, world, dt)
        return SwarmState(t_next, state.q + p_next * dt, p_next), labels

    def view(self, state: SwarmState) -> SwarmState:
        """The state itself: a double integrator's state is its kinematic view."""
        return state

    def channels(self, state: SwarmState) -> dict[str, np.ndarray]:
        """No extra channels: an empty mapping."""
        return {}
