"""One step at a time: a law, a plant and a neighbour cache, with the per-step bookkeeping.

:class:`Stepper` is the public loop body. :func:`flocking.engine.simulation.simulate` drives it
for a fixed duration with a recorder and a stop rule; a loop in wall-clock time (a ground
station) or anything that must act between steps drives it itself::

    stepper = Stepper(law, DoubleIntegrator(), world, initial, dt=0.01)
    while flying:
        stepper.step()
        send(stepper.state)            # (t, q, p) in the caller's agent order

Observers see every step (:class:`StepObserver`); the obstacle and collision monitors are
observers that the stepper always runs, so a run's safety counts cover every integration step,
not only the recorded frames.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from flocking.algorithms.base import FlockingLaw
from flocking.core.neighborhood import Neighborhood, VerletCache
from flocking.engine.plant import DoubleIntegrator, Plant
from flocking.engine.safety import D_SAFE
from flocking.model.obstacles import near_clearance
from flocking.model.world import SwarmState, World

FloatArray = NDArray[np.float64]

SAFETY_REACH = 10.0  # [m] clearances beyond this are not tracked per step
REORDER_MIN = 1024  # agents from which reorder=None reorders


def make_cache(law: FlockingLaw, world: World, skin: float = 1.0) -> VerletCache:
    """A :class:`VerletCache` for ``law`` in ``world``: pairs within ``law.r``, and agent-sphere
    candidates as far as the law (and the loop's safety bookkeeping) look at obstacles."""
    reach = max(float(law.obstacle_reach), SAFETY_REACH)
    return VerletCache(
        law.r,
        skin,
        reach if world.obstacles.n_spheres else 0.0,
        compiled=law.backend.name == "numba",
    )


def cached_neighborhood(cache: VerletCache, q: FloatArray, world: World) -> Neighborhood:
    """The Verlet lists of ``cache`` valid at ``q`` (n, dim) [m], with the world's spheres."""
    obs = world.obstacles
    if obs.n_spheres:
        return cache.get(q, obs.centers, obs.radii)
    return cache.get(q)


def morton_order(q: FloatArray, cell: float) -> NDArray[np.intp]:
    """A permutation of agents ``q`` (n, dim) [m] along the Z-order curve of cells of ``cell`` [m].

    Agents close in space get close indices, so the pair loops touch memory mostly in order.
    """
    n, dim = q.shape
    if n == 0:
        return np.empty(0, dtype=np.intp)
    bits = 63 // dim
    c = np.floor((q - q.min(axis=0)) / cell).astype(np.int64)
    c = np.minimum(c, (1 << bits) - 1).astype(np.uint64)
    key = np.zeros(n, dtype=np.uint64)
    for b in range(bits):
        for d in range(dim):
            key |= ((c[:, d] >> np.uint64(b)) & np.uint64(1)) << np.uint64(b * dim + d)
        if not (c >> np.uint64(b + 1)).any():
            break
    return np.argsort(key, kind="stable").astype(np.intp)


class StepObserver(Protocol):
    """Sees the state before every step, with the pairs valid there (internal agent order)."""

    def before_step(self, state: SwarmState, nbrs: Neighborhood) -> None:
        """Look at ``state`` before it is stepped; ``nbrs`` lists its pairs within ``law.r``."""
        ...


class ObstacleMonitor:
    """Each agent's smallest clearance to an obstacle surface, and its steps inside one.

    Attributes
    ----------
    clearance : (n,) ndarray, [m]
        ``inf`` when the agent never came within :data:`SAFETY_REACH` of an obstacle.
    inside_steps : (n,) ndarray of int
    """

    def __init__(self, world: World, n: int) -> None:
        self.obstacles = world.obstacles
        self.active = self.obstacles.n_spheres + self.obstacles.n_walls > 0
        self.clearance = np.full(n, np.inf)
        self.inside_steps = np.zeros(n, dtype=np.int64)

    def before_step(self, state: SwarmState, nbrs: Neighborhood) -> None:
        """Fold the clearances at ``state.q`` (n, dim) [m] into ``clearance`` and ``inside_steps``.

        Parameters
        ----------
        state : SwarmState
        nbrs : Neighborhood
            Supplies the agent-sphere candidates of the Verlet lists.
        """
        if self.active:
            c = near_clearance(state.q, self.obstacles, SAFETY_REACH, nbrs=nbrs)
            np.minimum(self.clearance, c, out=self.clearance)
            self.inside_steps[c < 0] += 1


class CollisionMonitor:
    """Agent pairs closer than ``d_safe`` at each step, and the smallest distance seen.

    Attributes
    ----------
    d_safe : float, [m]
    collision_steps : int
        Sum over steps of the number of pairs closer than ``d_safe``.
    min_distance : float, [m]
        Smallest pair distance over the steps; ``inf`` while no pair came within the listed
        range (``nbrs.radius``).
    """

    def __init__(self, d_safe: float) -> None:
        self.d_safe = float(d_safe)
        self.collision_steps = 0
        self.min_distance = np.inf

    def before_step(self, state: SwarmState, nbrs: Neighborhood) -> None:
        """Count the pairs closer than ``d_safe`` at ``state.q`` (n, dim) [m].

        Parameters
        ----------
        state : SwarmState
        nbrs : Neighborhood
            Pairs within ``nbrs.radius``; rebuilt at ``d_safe`` when that is shorter.
        """
        q = state.q
        if nbrs.radius < self.d_safe:
            nbrs = Neighborhood.build(q, self.d_safe)
        diff = q[nbrs.i] - q[nbrs.j]
        d2 = np.einsum("ij,ij->i", diff, diff)
        if len(d2) == 0:
            return
        self.collision_steps += int(np.count_nonzero(d2 < self.d_safe * self.d_safe))
        m = float(np.sqrt(d2.min()))
        if m <= nbrs.radius:
            self.min_distance = min(self.min_distance, m)


class MotionMonitor:
    """Peak speed [m/s] and peak acceleration ``||p_k - p_{k-1}|| / dt`` [m/s^2] over the steps."""

    def __init__(self, dt: float) -> None:
        self.dt = float(dt)
        self.peak_speed = 0.0
        self.peak_accel = 0.0
        self._p_prev: FloatArray | None = None

    def before_step(self, state: SwarmState, nbrs: Neighborhood) -> None:
        """Fold the speeds ``state.p`` (n, dim) [m/s], and their change since the last step, in.

        Parameters
        ----------
        state : SwarmState
        nbrs : Neighborhood
            Not used.
        """
        p = state.p
        if len(p) == 0:
            return
        self.peak_speed = max(self.peak_speed, float(np.sqrt(np.einsum("ij,ij->i", p, p).max())))
        if self._p_prev is not None:
            dv = p - self._p_prev
            a = float(np.sqrt(np.einsum("ij,ij->i", dv, dv).max())) / self.dt
            self.peak_accel = max(self.peak_accel, a)
        self._p_prev = p.copy()


class Stepper:
    """A law flying a plant in a world, one fixed step at a time.

    Parameters
    ----------
    law : FlockingLaw
    plant : Plant
        Default: :class:`~flocking.engine.plant.DoubleIntegrator`.
    world : World
    initial : plant state
        For the double integrator a :class:`~flocking.model.world.SwarmState`, ``q``, ``p`` (n,
        dim).
    dt : float, [s]
    skin : float, [m]
        Verlet skin (see :class:`~flocking.core.neighborhood.VerletCache`); results do not depend
        on it.
    reorder : bool or None
        Keep agents internally in Morton order (None: for ``n >= REORDER_MIN``). Only for the
        double integrator with one shared goal; everything the stepper hands out is in the
        caller's order.
    observers : sequence of StepObserver
        Extra observers, called before every step after the built-in monitors.
    d_safe : float, [m]
        Separation the collision monitor counts against.
    """

    def __init__(
        self,
        law: FlockingLaw,
        plant: Plant | None,
        world: World,
        initial: Any,
        dt: float,
        skin: float = 1.0,
        reorder: bool | None = None,
        observers: tuple[StepObserver, ...] = (),
        d_safe: float = D_SAFE,
    ) -> None:
        self.law = law
        self.plant = DoubleIntegrator() if plant is None else plant
        self.world = world
        self.dt = float(dt)
        self.k = 0
        self.t0 = float(initial.t)
        n = initial.q.shape[0]
        can_reorder = isinstance(initial, SwarmState) and not world.per_agent_goals
        want = n >= REORDER_MIN if reorder is None else reorder
        # internal agent a is the caller's agent perm[a]; caller's arrays are internal[inv]
        self.perm = morton_order(initial.q, law.r) if want and can_reorder and n > 1 else None
        self.inv = None if self.perm is None else np.argsort(self.perm).astype(np.intp)
        self._state = (
            initial
            if self.perm is None
            else SwarmState(initial.t, initial.q[self.perm], initial.p[self.perm])
        )
        self.cache = make_cache(law, world, skin)
        self.path = np.zeros(n)
        self.obstacle_monitor = ObstacleMonitor(world, n)
        self.collision_monitor = CollisionMonitor(d_safe)
        self.motion_monitor = MotionMonitor(dt)
        self.observers: tuple[StepObserver, ...] = (
            self.obstacle_monitor,
            self.collision_monitor,
            self.motion_monitor,
            *observers,
        )
        self.labels: NDArray[np.int8] | None = None
        #: which loop steps it: "python" (:meth:`step`) or "compiled" (set by the driver)
        self.loop = "python"

    def user(self, x):
        """An internal per-agent array in the caller's agent order."""
        return x if self.inv is None or x is None else x[self.inv]

    @property
    def internal_state(self) -> Any:
        """The plant state in the stepper's internal agent order."""
        return self._state

    @property
    def state(self) -> SwarmState:
        """``(t, q, p)`` now, in the caller's agent order."""
        s = self.plant.view(self._state)
        if self.inv is None:
            return s
        return SwarmState(s.t, s.q[self.inv], s.p[self.inv])

    def reset(self, state: SwarmState) -> None:
        """Replace the state (given in the caller's agent order) without touching the counters:
        for loops that correct the agents between steps (a guidance reference on a leash)."""
        if self.perm is not None:
            state = SwarmState(state.t, state.q[self.perm], state.p[self.perm])
        self._state = state

    def replace_world(self, world: World) -> None:
        """Fly on in ``world`` from the next step (obstacles that appear, move or grow: a lost
        vehicle's sphere). The neighbour lists are rebuilt for its spheres; the obstacle
        monitor counts against it from now on."""
        had_spheres = self.world.obstacles.n_spheres > 0
        self.world = world
        if had_spheres != (world.obstacles.n_spheres > 0):
            self.cache = make_cache(self.law, world, self.cache.skin)
        self.obstacle_monitor.obstacles = world.obstacles
        self.obstacle_monitor.active = world.obstacles.n_spheres + world.obstacles.n_walls > 0

    def neighborhood(self) -> Neighborhood:
        """The pairs within ``law.r`` at the current positions (internal order)."""
        return cached_neighborhood(self.cache, self.plant.view(self._state).q, self.world)

    def step(self) -> None:
        """Advance one step of ``dt``: observers, then the plant under the law."""
        view = self.plant.view(self._state)
        nbrs = cached_neighborhood(self.cache, view.q, self.world)
        for obs in self.observers:
            obs.before_step(view, nbrs)
        self.k += 1
        t_next = self.t0 + self.k * self.dt  # k dt exactly when t0 = 0: no accumulated drift
        self._state, self.labels = self.plant.advance(
            self._state, self.law, self.world, nbrs, self.dt, t_next
        )
        self.path += np.linalg.norm(self.plant.view(self._state).p, axis=1) * self.dt

    def step_stats(self) -> dict[str, Any]:
        """What the built-in monitors saw over every step so far (see :class:`CollisionMonitor`,
        :class:`MotionMonitor`), plus the safety filter's counters when the plant has one."""
        out = {
            "collision_steps": self.collision_monitor.collision_steps,
            "min_distance": self.collision_monitor.min_distance,
            "peak_speed": self.motion_monitor.peak_speed,
            "peak_accel": self.motion_monitor.peak_accel,
            "loop": self.loop,
        }
        stats = getattr(getattr(self.plant, "velocity_filter", None), "stats", None)
        if stats:
            out.update({f"safety_{k}": v for k, v in stats.items()})
        return out

    def finish(self) -> None:
        """Let the observers see the final state (the safety counts include it)."""
        view = self.plant.view(self._state)
        nbrs = cached_neighborhood(self.cache, view.q, self.world)
        for obs in self.observers:
            obs.before_step(view, nbrs)
