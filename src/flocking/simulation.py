"""The fixed-step loop: state -> control -> integrate -> record.

Agents are double integrators, ``q' = p``, ``p' = u``, integrated with semi-implicit Euler:
``p_{k+1} = p_k + u_k dt`` (then the law's redirect, and the optional speed cap),
``q_{k+1} = q_k + p_{k+1} dt``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from flocking.algorithms.base import FlockingLaw
from flocking.core.neighborhood import Neighborhood
from flocking.obstacles import near_clearance
from flocking.settle import SettleRule, settled_frame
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
        The settled test, checked at every recorded frame.
    """

    dt: float = 0.01
    duration: float = 300.0
    record_every: int = 10
    max_speed: float | None = None
    stop_when_settled: bool = True
    settle: SettleRule = field(default_factory=SettleRule)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise SimulationError(f"dt must be > 0, got {self.dt}")
        if not (np.isfinite(self.duration) and self.duration > 0):
            raise SimulationError(f"duration must be > 0, got {self.duration}")
        if self.record_every < 1:
            raise SimulationError(f"record_every must be >= 1, got {self.record_every}")
        if self.max_speed is not None and not self.max_speed > 0:
            raise SimulationError(f"max_speed must be > 0, got {self.max_speed}")


SAFETY_REACH = 10.0  # [m] clearances beyond this are not tracked per step


def step(
    law: FlockingLaw,
    state: SwarmState,
    world: World,
    dt: float,
    max_speed: float | None = None,
    nbrs: Neighborhood | None = None,
) -> tuple[SwarmState, NDArray[np.int8] | None]:
    """One semi-implicit Euler step for all agents; returns the new state and the law's cases."""
    if nbrs is None:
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
    state = initial
    path = np.zeros(initial.n)
    clearance = np.full(initial.n, np.inf)
    inside_steps = np.zeros(initial.n, dtype=np.int64)
    has_obstacles = world.obstacles.n_spheres + world.obstacles.n_walls > 0
    run_start: int | None = None
    ts, qs, ps, paths, cases, settled = [], [], [], [], [], []
    case = None

    def record(s: SwarmState, c: NDArray[np.int8] | None) -> None:
        ts.append(s.t)
        qs.append(s.q.copy())
        ps.append(s.p.copy())
        paths.append(path.copy())
        cases.append(c)
        if world.target is not None:
            q_r, p_r = world.target.at(s.t)
        else:
            q_r = p_r = None
        settled.append(settled_frame(s.q, s.p, q_r, p_r, config.settle))

    def check_safety(q: FloatArray, tree) -> None:
        if has_obstacles:
            c = near_clearance(q, world.obstacles, SAFETY_REACH, tree)
            np.minimum(clearance, c, out=clearance)
            inside_steps[c < 0] += 1

    stop_reason = "duration"
    first_case_recorded = False
    for k in range(1, n_steps + 1):
        nbrs = Neighborhood.build(state.q, law.r)
        check_safety(state.q, nbrs.tree)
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
    check_safety(state.q, None)

    case_arr = None
    if any(c is not None for c in cases):
        n = initial.n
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
