"""The fixed-step loop: state -> control -> integrate -> record.

Agents are double integrators, ``q' = p``, ``p' = u``, integrated with semi-implicit Euler:
``p_{k+1} = p_k + u_k dt`` (then the law's redirect, and the optional speed cap),
``q_{k+1} = q_k + p_{k+1} dt``.

Speed at large ``n`` (none of it changes the results beyond rounding): the loop keeps Verlet
lists between steps in a :class:`~flocking.core.neighborhood.VerletCache` that it owns and passes
to :func:`step` (``SimConfig.skin``), and for large flocks it stores the agents internally in a
space-filling-curve order (``SimConfig.reorder``) so that neighbours sit close in memory; every
recorded array is put back in the caller's agent order.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from flocking.algorithms.base import FlockingLaw
from flocking.core.neighborhood import Neighborhood, VerletCache
from flocking.obstacles import near_clearance
from flocking.settle import SettleRule, settled_frame, target_reached
from flocking.trajectory import Trajectory
from flocking.world import SwarmState, World

FloatArray = NDArray[np.float64]
ProgressFn = Callable[[float, float], None]


class SimulationError(ValueError):
    """Bad simulation settings."""


@dataclass(frozen=True)
class SimConfig:
    """Settings of the fixed-step loop.

    Attributes
    ----------
    dt : float, [s]
        Integration step, > 0.
    duration : float, [s]
        Longest simulated time.
    record_every : int
        Record one frame every this many steps (the first and last states are always recorded).
    max_speed : float or None, [m/s]
        Optional cap on ``||p_i||`` after each step; off by default.
    stop_when_settled : bool
        End the run once the settled condition has held for ``settle.hold`` seconds.
    settle : SettleRule
        The settled test, checked at every recorded frame (only when ``stop_when_settled``).
    skin : float, [m]
        Verlet skin: neighbour lists cover ``r + skin`` and are rebuilt only when some agent has
        moved more than ``skin / 2``; 0 rebuilds them at every step. Results do not depend on it.
    reorder : bool or None
        Store agents internally in Morton (Z-curve) order of their start cells; None means for
        ``n >= REORDER_MIN`` agents. Results do not depend on it (beyond rounding).
    """

    dt: float = 0.01
    duration: float = 300.0
    record_every: int = 10
    max_speed: float | None = None
    stop_when_settled: bool = True
    settle: SettleRule = field(default_factory=SettleRule)
    skin: float = 1.0
    reorder: bool | None = None

    def __post_init__(self) -> None:
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise SimulationError(f"dt must be > 0, got {self.dt}")
        if not (np.isfinite(self.duration) and self.duration > 0):
            raise SimulationError(f"duration must be > 0, got {self.duration}")
        if self.record_every < 1:
            raise SimulationError(f"record_every must be >= 1, got {self.record_every}")
        if self.max_speed is not None and not self.max_speed > 0:
            raise SimulationError(f"max_speed must be > 0, got {self.max_speed}")
        if not (np.isfinite(self.skin) and self.skin >= 0):
            raise SimulationError(f"skin must be >= 0, got {self.skin}")


SAFETY_REACH = 10.0  # [m] clearances beyond this are not tracked per step
REORDER_MIN = 1024  # agents from which SimConfig.reorder=None reorders


def make_cache(law: FlockingLaw, world: World, skin: float = 1.0) -> VerletCache:
    """A :class:`VerletCache` for ``law`` in ``world``: pairs within ``law.r``, and agent-sphere
    candidates as far as the law (and the loop's safety bookkeeping) look at obstacles."""
    reach = max(float(getattr(law, "obstacle_reach", 0.0)), SAFETY_REACH)
    return VerletCache(law.r, skin, reach if world.obstacles.n_spheres else 0.0)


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


def step(
    law: FlockingLaw,
    state: SwarmState,
    world: World,
    dt: float,
    max_speed: float | None = None,
    nbrs: Neighborhood | None = None,
    cache: VerletCache | None = None,
) -> tuple[SwarmState, NDArray[np.int8] | None]:
    """One semi-implicit Euler step for all agents; returns the new state and the law's cases.

    Parameters
    ----------
    law : FlockingLaw
    state : SwarmState
    world : World
    dt : float, [s]
    max_speed : float or None, [m/s]
    nbrs : Neighborhood, optional
        Pairs within ``law.r`` at ``state.q``; taken from ``cache`` or built when not given.
    cache : VerletCache, optional
        Verlet lists kept by the caller between steps (see :func:`make_cache`).
    """
    if nbrs is None:
        if cache is not None:
            nbrs = cached_neighborhood(cache, state.q, world)
        else:
            nbrs = Neighborhood.build(state.q, law.r)
    u = law.control(state, world, nbrs)
    p_next = state.p + u * dt
    p_next, case = law.redirect(state, world, nbrs, p_next)
    if max_speed is not None:
        speed = np.linalg.norm(p_next, axis=1, keepdims=True)
        p_next = np.where(
            speed > max_speed, p_next * (max_speed / np.maximum(speed, 1e-300)), p_next
        )
    return SwarmState(state.t + dt, state.q + p_next * dt, p_next), case


def simulate(
    law: FlockingLaw,
    initial: SwarmState,
    world: World,
    config: SimConfig,
    progress: ProgressFn | None = None,
) -> Trajectory:
    """Run the loop from ``initial`` until ``config.duration`` or until the flock settles.

    Parameters
    ----------
    law : FlockingLaw
    initial : SwarmState
        ``q``, ``p`` of shape (n, dim).
    world : World
    config : SimConfig
    progress : callable(t, duration), optional
        Called at every recorded frame; it must not change anything.

    Returns
    -------
    Trajectory
    """
    n_steps = int(round(config.duration / config.dt))
    n = initial.n
    reorder = n >= REORDER_MIN if config.reorder is None else config.reorder
    # internal agent a is the caller's agent perm[a]; caller's arrays are internal[inv]
    perm = morton_order(initial.q, law.r) if reorder and n > 1 else None
    inv = None if perm is None else np.argsort(perm).astype(np.intp)

    def user(x):
        return x if inv is None or x is None else x[inv]

    state = initial if perm is None else SwarmState(initial.t, initial.q[perm], initial.p[perm])
    cache = make_cache(law, world, config.skin)
    path = np.zeros(n)
    clearance = np.full(n, np.inf)
    inside_steps = np.zeros(n, dtype=np.int64)
    has_obstacles = world.obstacles.n_spheres + world.obstacles.n_walls > 0
    settle_radius = max(config.settle.r, config.settle.d + config.settle.delta_d)
    run_start: int | None = None
    ts, qs, ps, paths, cases, settled = [], [], [], [], [], []
    case = None

    def settled_now(s: SwarmState) -> bool:
        if not config.stop_when_settled:
            return False
        if world.target is not None:
            q_r, p_r = world.target.at(s.t)
            # the cheap tests first: most frames of a long run fail here
            if not target_reached(s.q, s.p, q_r, p_r, config.settle):
                return False
        else:
            q_r = p_r = None
        nbrs = None
        if settle_radius <= cache.radius:
            nbrs = cached_neighborhood(cache, s.q, world).exact_pairs(s.q, settle_radius)
        return settled_frame(s.q, s.p, q_r, p_r, config.settle, nbrs)

    def record(s: SwarmState, c: NDArray[np.int8] | None) -> None:
        ts.append(s.t)
        qs.append(user(s.q).copy())
        ps.append(user(s.p).copy())
        paths.append(user(path).copy())
        cases.append(None if c is None else user(c).copy())
        settled.append(settled_now(s))

    def check_safety(q: FloatArray, nbrs: Neighborhood | None) -> None:
        if has_obstacles:
            c = near_clearance(q, world.obstacles, SAFETY_REACH, nbrs=nbrs)
            np.minimum(clearance, c, out=clearance)
            inside_steps[c < 0] += 1

    stop_reason = "duration"
    first_case_recorded = False
    for k in range(1, n_steps + 1):
        nbrs = cached_neighborhood(cache, state.q, world)
        check_safety(state.q, nbrs)
        new_state, case = step(law, state, world, config.dt, config.max_speed, nbrs)
        if not first_case_recorded:
            # frame 0 carries the case the law found for the initial state
            record(state, case)
            first_case_recorded = True
        path += np.linalg.norm(new_state.p, axis=1) * config.dt
        state = SwarmState(k * config.dt, new_state.q, new_state.p)
        if k % config.record_every == 0 or k == n_steps:
            record(state, case)
            if progress is not None:
                progress(state.t, config.duration)
            if not settled[-1]:
                run_start = None
            elif run_start is None:
                run_start = len(ts) - 1
            if (
                config.stop_when_settled
                and run_start is not None
                and ts[-1] - ts[run_start] >= config.settle.hold - 1e-9
            ):
                stop_reason = "settled"
                break
    check_safety(state.q, cached_neighborhood(cache, state.q, world))
    clearance = user(clearance)
    inside_steps = user(inside_steps)

    case_arr = None
    if any(c is not None for c in cases):
        case_arr = np.stack([np.zeros(n, np.int8) if c is None else c for c in cases])
    tq = tp = None
    if world.target is not None:
        tq = np.stack([world.target.at(t)[0] for t in ts])
        tp = np.stack([world.target.at(t)[1] for t in ts])
    return Trajectory(
        t=np.array(ts),
        q=np.stack(qs),
        p=np.stack(ps),
        path=np.stack(paths),
        case=case_arr,
        target_q=tq,
        target_p=tp,
        stop_reason=stop_reason,
        dt=config.dt,
        min_clearance_steps=clearance,
        inside_steps=inside_steps,
    )
