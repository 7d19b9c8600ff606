"""The fixed-step loop: state -> control -> plant -> record, until a duration or the stop rule.

:func:`simulate` drives a :class:`~flocking.engine.stepper.Stepper` (law + plant + neighbour cache,
with
the per-step safety bookkeeping) with two observers of its own: a :class:`Recorder` of frames and
the :class:`SettleStop` rule. The default plant is the paper's double integrator,
``q' = p``, ``p' = u``, with semi-implicit Euler (:class:`~flocking.engine.plant.DoubleIntegrator`):
``p_{k+1} = p_k + u_k dt`` (then the law's redirect, and the optional speed cap),
``q_{k+1} = q_k + p_{k+1} dt``. Another plant (a batch of quadrotors), another observer or a law
with per-agent goals plugs in without changing this module.

Speed at large ``n`` (none of it changes the results beyond rounding): the loop keeps Verlet
lists between steps in a :class:`~flocking.core.neighborhood.VerletCache` that its stepper owns
(``SimConfig.skin``), and for large flocks it stores the agents internally in a
space-filling-curve order (``SimConfig.reorder``) so that neighbours sit close in memory; every
recorded array is put back in the caller's agent order.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import cast

import numpy as np
from numpy.typing import NDArray

from flocking.algorithms.base import FlockingLaw
from flocking.base.errors import FlockingError
from flocking.core.neighborhood import Neighborhood, VerletCache
from flocking.engine.compiled_loop import CompiledLoop, choose_loop
from flocking.engine.plant import INTEGRATORS, DoubleIntegrator, Plant
from flocking.engine.safety import D_SAFE, SAFETY_MODES, make_safety_filter
from flocking.engine.stepper import (
    REORDER_MIN,
    SAFETY_REACH,
    StepObserver,
    Stepper,
    cached_neighborhood,
    make_cache,
    morton_order,
)
from flocking.model.settle import SettleRule, settled_frame, target_reached
from flocking.model.trajectory import Trajectory
from flocking.model.world import SwarmState, World

FloatArray = NDArray[np.float64]
ProgressFn = Callable[[float, float], None]


class SimulationError(FlockingError):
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
    integrator : {"explicit", "implicit-damping"}
        How the double integrator treats the law's velocity damping (see
        :class:`~flocking.engine.plant.DoubleIntegrator`). The default, implicit, keeps the
        consensus
        update a convex combination of velocities at any neighbour count; explicit Euler is
        unstable once ``dt (c2_alpha sum_j a_ij + c2_gamma) > 2`` (with the default gains
        and ``dt = 0.01`` s, about 34 neighbours at full weight ``a_ij = 1``).
    safety : {"on", "off"}
        The safety layer (:mod:`flocking.engine.safety`) on the default plant: no two agents ever
        closer
        than ``d_safe``, none closer than ``d_safe / 2`` to an obstacle; "off" flies the literal
        law.
    d_safe : float, [m]
        Separation the safety layer keeps and the collision count measures.
    max_accel : float or None, [m/s^2]
        Optional cap on ``||p_i+ - p_i|| / dt`` (an actuator limit); the safety layer may exceed
        it to brake.
    """

    dt: float = 0.01
    duration: float = 400.0
    record_every: int = 25
    max_speed: float | None = None
    stop_when_settled: bool = True
    settle: SettleRule = field(default_factory=SettleRule)
    skin: float = 1.0
    reorder: bool | None = None
    integrator: str = "implicit-damping"
    safety: str = "on"
    d_safe: float = D_SAFE
    max_accel: float | None = None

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
        if self.integrator not in INTEGRATORS:
            raise SimulationError(
                f"integrator must be one of {INTEGRATORS}, got {self.integrator!r}"
            )
        if self.safety not in SAFETY_MODES:
            raise SimulationError(f"safety must be one of {SAFETY_MODES}, got {self.safety!r}")
        if not (np.isfinite(self.d_safe) and self.d_safe > 0):
            raise SimulationError(f"d_safe must be > 0, got {self.d_safe}")
        if self.max_accel is not None and not self.max_accel > 0:
            raise SimulationError(f"max_accel must be > 0, got {self.max_accel}")
        if int(round(self.duration / self.dt)) < 1:
            raise SimulationError(
                f"duration {self.duration:g} s is shorter than one step dt = {self.dt:g} s"
            )


def default_plant(config: SimConfig) -> DoubleIntegrator:
    """The double integrator of ``config``: its integrator, limits and safety layer."""
    return DoubleIntegrator(
        config.max_speed,
        config.integrator,
        velocity_filter=make_safety_filter(config.safety, config.d_safe, config.max_speed),
        max_accel=config.max_accel,
    )


def step(
    law: FlockingLaw,
    state: SwarmState,
    world: World,
    dt: float,
    max_speed: float | None = None,
    nbrs: Neighborhood | None = None,
    cache: VerletCache | None = None,
    plant: Plant | None = None,
) -> tuple[SwarmState, NDArray[np.int8] | None]:
    """One step of ``plant`` (default: the explicit double integrator with ``max_speed``, no
    safety layer); the new state and the law's labels.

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
    plant : Plant, optional
        E.g. :func:`default_plant` of a :class:`SimConfig`.
    """
    if nbrs is None:
        if cache is not None:
            nbrs = cached_neighborhood(cache, state.q, world)
        else:
            nbrs = Neighborhood.build(state.q, law.r)
    plant = DoubleIntegrator(max_speed) if plant is None else plant
    return plant.advance(state, law, world, nbrs, dt, state.t + dt)


class Recorder:
    """Frames of a run, in the caller's agent order: state, path, labels, goal track, channels."""

    def __init__(self, stepper: Stepper, track_goal: bool) -> None:
        self.stepper = stepper
        self.track_goal = track_goal
        self.ts: list[float] = []
        self.qs: list[FloatArray] = []
        self.ps: list[FloatArray] = []
        self.paths: list[FloatArray] = []
        self.labels: list[NDArray[np.int8] | None] = []
        self.goals: list[tuple[FloatArray, FloatArray]] = []
        self.channels: dict[str, list[np.ndarray]] = {}

    def record(self, state, labels: NDArray[np.int8] | None, path: FloatArray) -> None:
        """One frame: plant ``state`` and ``labels``, ``path`` (n,) [m], all internal order."""
        st = self.stepper
        view = st.plant.view(state)
        self.ts.append(view.t)
        self.qs.append(st.user(view.q).copy())
        self.ps.append(st.user(view.p).copy())
        self.paths.append(st.user(path).copy())
        self.labels.append(None if labels is None else st.user(labels).copy())
        if self.track_goal:
            # track_goal: the world has a guide or a target, so a navigation target
            q_g, p_g = cast("tuple[FloatArray, FloatArray]", st.world.navigation(view))
            n, dim = view.q.shape
            self.goals.append(
                (np.broadcast_to(q_g, (n, dim)).copy(), np.broadcast_to(p_g, (n, dim)).copy())
            )
        for name, values in st.plant.channels(state).items():
            self.channels.setdefault(name, []).append(st.user(values).copy())

    def trajectory(self, stop_reason: str, dt: float) -> Trajectory:
        """The recorded frames as a :class:`~flocking.model.trajectory.Trajectory`.

        Parameters
        ----------
        stop_reason : str
            Why the run ended (e.g. ``"duration"``, ``"settled"``).
        dt : float, [s]
            The integration step, stored with the trajectory.

        Returns
        -------
        Trajectory
            ``t`` (T,) [s], ``q`` (T, n, dim) [m], ``p`` (T, n, dim) [m/s], ``path`` (T, n) [m],
            in the caller's agent order, with the monitors' safety counts and the stepper's
            statistics.
        """
        st = self.stepper
        world = st.world
        n = st.path.shape[0]
        labels = None
        if any(c is not None for c in self.labels):
            labels = np.stack([np.zeros(n, np.int8) if c is None else c for c in self.labels])
        tq = tp = None
        if world.target is not None:
            shape = np.broadcast_shapes(
                np.shape(world.target.position), np.shape(world.target.velocity)
            )
            tq = np.stack([np.broadcast_to(world.target.at(t)[0], shape)
                           for t in self.ts])  # fmt: skip
            tp = np.stack([np.broadcast_to(world.target.at(t)[1], shape)
                           for t in self.ts])  # fmt: skip
        channels = {k: np.stack(v) for k, v in self.channels.items()}
        if self.track_goal:
            channels["goal_q"] = np.stack([g[0] for g in self.goals])
            channels["goal_p"] = np.stack([g[1] for g in self.goals])
        mon = st.obstacle_monitor
        return Trajectory(
            t=np.array(self.ts),
            q=np.stack(self.qs),
            p=np.stack(self.ps),
            path=np.stack(self.paths),
            labels=labels,
            target_q=tq,
            target_p=tp,
            stop_reason=stop_reason,
            dt=dt,
            min_clearance_steps=st.user(mon.clearance),
            inside_steps=st.user(mon.inside_steps),
            label_names=dict(st.law.label_names),
            channels=channels,
            step_stats=st.step_stats(),
        )


class SettleStop:
    """The settle/stop rule, judged at recorded frames against the destination."""

    def __init__(self, stepper: Stepper, rule: SettleRule, enabled: bool) -> None:
        self.stepper = stepper
        self.rule = rule
        self.enabled = enabled
        self.radius = max(rule.r, rule.d + rule.delta_d)
        self.run_start: float | None = None

    def settled(self, s: SwarmState) -> bool:
        """Whether frame ``s`` (internal order) is settled."""
        if not self.enabled:
            return False
        world, cache = self.stepper.world, self.stepper.cache
        q_r: FloatArray | None
        p_r: FloatArray | None
        if world.target is not None:
            q_r, p_r = world.target.at(s.t)
            # the cheap tests first: most frames of a long run fail here
            if not target_reached(s.q, s.p, q_r, p_r, self.rule):
                return False
        else:
            q_r = p_r = None
        nbrs = None
        if self.radius <= cache.radius:
            nbrs = cached_neighborhood(cache, s.q, world).exact_pairs(s.q, self.radius)
        return settled_frame(s.q, s.p, q_r, p_r, self.rule, nbrs)

    def should_stop(self, t: float, settled: bool) -> bool:
        """Whether, after a frame at ``t`` [s], the settled condition has held for ``rule.hold``."""
        if not settled:
            self.run_start = None
            return False
        if self.run_start is None:
            self.run_start = t
        return self.enabled and t - self.run_start >= self.rule.hold - 1e-9


def simulate(
    law: FlockingLaw,
    initial,
    world: World,
    config: SimConfig,
    progress: ProgressFn | None = None,
    plant: Plant | None = None,
    observers: tuple[StepObserver, ...] = (),
    loop: str | None = None,
) -> Trajectory:
    """Run the loop from ``initial`` until ``config.duration`` or until the flock settles.

    Parameters
    ----------
    law : FlockingLaw
    initial : SwarmState or the plant's state
        ``q``, ``p`` of shape (n, dim).
    world : World
    config : SimConfig
    progress : callable(t, duration), optional
        Called at every recorded frame; it must not change anything.
    plant : Plant, optional
        Default: :func:`default_plant` of ``config`` (the double integrator with the config's
        limits, integrator and safety layer). A plant given here brings its own safety layer.
    observers : sequence of StepObserver
        Called before every step (internal agent order), e.g. an extra safety monitor.
    loop : {"auto", "compiled", "python"} or None
        Which loop steps the run (:mod:`flocking.engine.compiled_loop`); None reads
        ``FLOCKING_LOOP`` (default ``"auto"``: the compiled loop where it covers the case). The
        results do not depend on it (to rounding); ``Trajectory.step_stats["loop"]`` says which
        ran.

    Returns
    -------
    Trajectory
    """
    n_steps = int(round(config.duration / config.dt))
    if n_steps < 1:
        raise SimulationError(
            f"duration {config.duration:g} s is shorter than one step dt = {config.dt:g} s"
        )
    if plant is None:
        plant = default_plant(config)
    stepper = Stepper(
        law, plant, world, initial, config.dt, config.skin, config.reorder, observers,
        d_safe=config.d_safe,
    )  # fmt: skip
    track_goal = world.per_agent_goals
    recorder = Recorder(stepper, track_goal)
    stop = SettleStop(stepper, config.settle, config.stop_when_settled)
    stop_reason = "duration"
    settled_flags: list[bool] = []

    def record(state, labels, path) -> bool:
        recorder.record(state, labels, path)
        flag = stop.settled(plant.view(state))
        settled_flags.append(flag)
        return flag

    loop_kind = choose_loop(stepper, len(observers), loop)
    stepper.loop = loop_kind
    driver = CompiledLoop(stepper) if loop_kind == "compiled" else None

    def advance(steps: int) -> None:
        if driver is not None:
            driver.advance(steps)
        else:
            for _ in range(steps):
                stepper.step()

    k = 0
    while k < n_steps:
        before = stepper.internal_state
        path_before = stepper.path.copy() if k == 0 else None
        # to the next recorded frame (the first step alone: frame 0 takes its labels)
        nxt = 1 if k == 0 else min((k // config.record_every + 1) * config.record_every, n_steps)
        advance(nxt - k)
        k = nxt
        if k == 1:
            # frame 0 carries the labels the law gave for the initial state
            record(before, stepper.labels, path_before)
        if k % config.record_every == 0 or k == n_steps:
            flag = record(stepper.internal_state, stepper.labels, stepper.path)
            if progress is not None:
                progress(plant.view(stepper.internal_state).t, config.duration)
            if stop.should_stop(recorder.ts[-1], flag):
                stop_reason = "settled"
                break
    stepper.finish()
    return recorder.trajectory(stop_reason, config.dt)


__all__ = [
    "REORDER_MIN",
    "SAFETY_REACH",
    "ProgressFn",
    "Recorder",
    "SettleStop",
    "SimConfig",
    "SimulationError",
    "default_plant",
    "StepObserver",
    "Stepper",
    "cached_neighborhood",
    "make_cache",
    "morton_order",
    "simulate",
    "step",
]
