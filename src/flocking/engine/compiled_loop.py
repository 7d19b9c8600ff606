"""The compiled step loop: many steps of a :class:`~flocking.engine.stepper.Stepper` per call into
numba (:mod:`flocking.algorithms.kernels.loop_kernel`), for the common case.

The common case is the double integrator (with or without the safety layer and the actuator
limits) under :class:`~flocking.algorithms.olfati_saber.OlfatiSaber` or
:class:`~flocking.algorithms.fmoa.FMOA` on the numba backend, in a world with at most one shared
destination, with no observer written in Python. Everything else keeps the Python loop. The
choice is made once per run (:func:`choose_loop`) and recorded (``Trajectory.step_stats["loop"]``,
``metrics.json``); it changes nothing else: the kernel runs the same formulas in the same order
as the Python loop on the numba backend, and leaves to the Python reference what it does not do
itself (rebuilding the Verlet lists, and the safety filter on a step whose screen cannot rule
out a binding constraint).

``FLOCKING_LOOP`` (``auto``, ``compiled``, ``python``) overrides the choice: ``python`` forces
the previous loop (benchmarks, conformance tests), ``compiled`` refuses to run a case the kernel
does not cover.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from flocking.base.errors import FlockingError
from flocking.core.compiled import numba_available
from flocking.engine.plant import DoubleIntegrator
from flocking.engine.safety import SafetyFilter
from flocking.engine.stepper import SAFETY_REACH, Stepper, cached_neighborhood
from flocking.model.world import SwarmState

LOOPS = ("auto", "compiled", "python")
#: agents from which the pair sums run on every core (per-agent neighbour lists, see
#: :mod:`flocking.algorithms.kernels.parallel_kernel`); None: only when asked for
#: (``CompiledLoop(parallel=True)``). Measured on the shared 2-core machine the parallel kernels
#: were slower than the serial ones (docs/results/speed-loop-large.md), so they are off until a
#: quiet-machine measurement says otherwise.
PARALLEL_MIN: int | None = None
LOOP_ENV = "FLOCKING_LOOP"


class LoopError(FlockingError):
    """An unknown loop was asked for, or ``compiled`` for a case it does not cover."""


def compiled_unsupported(stepper: Stepper, extra_observers: int = 0) -> str | None:
    """Why the compiled loop cannot run ``stepper`` (None when it can)."""
    from flocking.algorithms.fmoa import FMOA
    from flocking.algorithms.olfati_saber import OlfatiSaber

    if not numba_available():
        return "numba is not importable"
    law, plant, world = stepper.law, stepper.plant, stepper.world
    if type(plant) is not DoubleIntegrator:
        return f"plant {type(plant).__name__} is not the double integrator"
    if plant.velocity_filter is not None and type(plant.velocity_filter) is not SafetyFilter:
        return "a velocity filter other than the safety layer"
    if type(law) not in (OlfatiSaber, FMOA):
        return f"law {type(law).__name__} has no compiled loop"
    if law.backend.name != "numba":
        return "the law's backend is not numba"
    if extra_observers or len(stepper.observers) != 3:
        return "observers written in Python"
    if world.guide is not None or world.per_agent_goals:
        return "a guide or one goal per agent"
    if not isinstance(stepper.internal_state, SwarmState):
        return "the state is not a SwarmState"
    if law.r < stepper.collision_monitor.d_safe:
        return "d_safe beyond the law's range"
    return None


def choose_loop(stepper: Stepper, extra_observers: int = 0, loop: str | None = None) -> str:
    """``"compiled"`` or ``"python"`` for ``stepper``; ``loop`` None reads ``FLOCKING_LOOP``."""
    if loop is None:
        loop = os.environ.get(LOOP_ENV, "auto").strip().lower() or "auto"
    if loop not in LOOPS:
        raise LoopError(f"{LOOP_ENV}: unknown loop {loop!r}; choose from {', '.join(LOOPS)}")
    if loop == "python":
        return "python"
    why = compiled_unsupported(stepper, extra_observers)
    if why is None:
        return "compiled"
    if loop == "compiled":
        raise LoopError(f"the compiled loop cannot run this case: {why}")
    return "python"


def _vec(x, dim: int) -> np.ndarray:
    # writeable as well as contiguous: numba compiles a read-only array as another signature
    return np.require(np.broadcast_to(np.asarray(x, dtype=np.float64), (dim,)), None, ["C", "W"])


class CompiledLoop:
    """Drives ``stepper`` through the loop kernel; :meth:`advance` is ``stepper.step()`` repeated.

    The stepper's objects (state, step count, path, labels, monitors, the safety filter's
    counters) stay the truth between calls, so the Python loop could take over at any step.
    ``parallel`` (None: from :data:`PARALLEL_MIN` agents, if set) runs the pair sums on every
    core; the results then do not depend on the number of threads.
    """

    def __init__(self, stepper: Stepper, parallel: bool | None = None) -> None:
        from flocking.algorithms.fmoa import FMOA
        from flocking.algorithms.kernels import loop_kernel as lk

        self.k = lk
        self.st = stepper
        law: Any = stepper.law  # OlfatiSaber or FMOA (compiled_unsupported)
        plant, world = stepper.plant, stepper.world
        assert isinstance(plant, DoubleIntegrator)
        prm = law.params
        obs = world.obstacles
        dim = stepper.internal_state.q.shape[1]
        fmoa = isinstance(law, FMOA)
        fp = np.zeros(lk.N_FP)
        fp[lk.F_R] = prm.r
        fp[lk.F_EPS] = prm.eps
        fp[lk.F_R_ALPHA] = prm.r_alpha
        fp[lk.F_D_ALPHA] = prm.d_alpha
        fp[lk.F_H_ALPHA] = prm.h_alpha
        fp[lk.F_A] = prm.a
        fp[lk.F_B] = prm.b
        fp[lk.F_C1A] = prm.c1_alpha
        fp[lk.F_C2A] = prm.c2_alpha
        fp[lk.F_R_PRIME] = prm.r_prime
        fp[lk.F_D_BETA] = prm.d_beta
        fp[lk.F_H_BETA] = prm.h_beta
        fp[lk.F_C1B] = prm.c1_beta
        fp[lk.F_C2B] = prm.c2_beta
        fp[lk.F_C1G] = prm.c1_gamma
        fp[lk.F_C2G] = prm.c2_gamma
        fp[lk.F_MAX_ACCEL] = -1.0 if plant.max_accel is None else plant.max_accel
        fp[lk.F_MAX_SPEED] = -1.0 if plant.max_speed is None else plant.max_speed
        fp[lk.F_D_SAFE] = stepper.collision_monitor.d_safe
        fp[lk.F_SPHERE_REACH] = stepper.cache.sphere_reach
        fp[lk.F_MONITOR_REACH] = SAFETY_REACH
        fp[lk.F_SKIN] = stepper.cache.skin
        ip = np.zeros(lk.N_IP, dtype=np.int64)
        ip[lk.I_LAW] = lk.LAW_FMOA if fmoa else lk.LAW_OS
        ip[lk.I_HAS_TARGET] = world.target is not None
        ip[lk.I_IMPLICIT] = plant.integrator == "implicit-damping"
        self.filter = plant.velocity_filter
        ip[lk.I_SAFETY] = self.filter is not None
        if self.filter is not None:
            fp[lk.F_D_SAFE_FILTER] = self.filter.d_safe
            fp[lk.F_RATE] = self.filter.rate
            fp[lk.F_SWEEPS] = self.filter.sweeps
            fp[lk.F_FILTER_MAX_SPEED] = (
                -1.0 if self.filter.max_speed is None else self.filter.max_speed
            )
        ip[lk.I_MONITOR_OBSTACLES] = stepper.obstacle_monitor.active
        if fmoa:
            fp[lk.F_D] = prm.d
            fp[lk.F_DELTA_D] = prm.delta_d
            fp[lk.F_DELTA_V] = prm.delta_v
            fp[lk.F_R_SAFE] = prm.r_safe
            fp[lk.F_STALL_SPEED] = prm.stall_speed
            ip[lk.I_NAVIGATION] = world.steers
            ip[lk.I_BETA_AFTER] = prm.beta == "after"
            ip[lk.I_MAGNITUDE] = {"work": lk.MAG_WORK, "euclidean": lk.MAG_EUCLIDEAN}.get(
                prm.magnitude, lk.MAG_SIGMA
            )
            ip[lk.I_STALL_PULL] = prm.stall == "pull"
        else:
            ip[lk.I_OBSTACLE_TERM] = law.obstacle_term
            ip[lk.I_NAVIGATION] = law.navigation_term and world.steers
        self.fp, self.ip = fp, ip
        f64 = np.float64
        self.centers = np.ascontiguousarray(obs.centers, dtype=f64).reshape(-1, dim)
        self.radii = np.ascontiguousarray(obs.radii, dtype=f64).reshape(-1)
        self.wall_points = np.ascontiguousarray(obs.wall_points, dtype=f64).reshape(-1, dim)
        self.wall_normals = np.ascontiguousarray(obs.wall_normals, dtype=f64).reshape(-1, dim)
        if world.target is not None:
            self.target_q = _vec(world.target.position, dim)
            self.target_v = _vec(world.target.velocity, dim)
        else:
            self.target_q = self.target_v = np.zeros(dim)
        self.empty = np.empty(0, dtype=np.intp)
        n = stepper.internal_state.q.shape[0]
        self.labels = np.zeros(n, dtype=np.int8)
        self.p_next = np.empty((n, dim))
        self.fmoa = fmoa
        if parallel is None:
            parallel = PARALLEL_MIN is not None and n >= PARALLEL_MIN
        self.parallel = bool(parallel)
        ip[lk.I_PARALLEL] = self.parallel
        self._csr_of: object = None
        self._csr = (np.zeros(1, dtype=np.int64), self.empty)

    def neighbour_lists(self, nbrs) -> tuple[np.ndarray, np.ndarray]:
        """Per-agent lists of ``nbrs``'s pairs (built once per Verlet rebuild), or empty ones."""
        if not self.parallel:
            return self._csr
        if self._csr_of is not nbrs:
            from flocking.algorithms.kernels.parallel_kernel import csr_of_pairs

            n = self.st.internal_state.q.shape[0]
            self._csr = csr_of_pairs(nbrs.i, nbrs.j, n)
            self._csr_of = nbrs
        return self._csr

    def advance(self, steps: int) -> None:
        """``steps`` steps of the stepper, as ``stepper.step()`` would make them."""
        st = self.st
        lk = self.k
        state = st.internal_state
        q = np.array(state.q, dtype=np.float64, order="C", copy=True)
        p = np.array(state.p, dtype=np.float64, order="C", copy=True)
        mon_c, mon_m = st.collision_monitor, st.motion_monitor
        acc = np.zeros(lk.N_ACC)
        p_prev = mon_m._p_prev
        p_prev = np.zeros_like(p) if p_prev is None else np.array(p_prev, order="C", copy=True)
        remaining = steps
        while remaining > 0:
            st._state = SwarmState(self.time(st.k), q, p)
            rebuilds = st.cache.rebuilds
            nbrs = cached_neighborhood(st.cache, q, st.world)
            q_ref = st.cache.reference_positions
            sa = self.empty if nbrs.sphere_agent is None else nbrs.sphere_agent
            sk = self.empty if nbrs.sphere_index is None else nbrs.sphere_index
            start, nb = self.neighbour_lists(nbrs)
            acc[:] = (
                mon_c.collision_steps, mon_c.min_distance, mon_m.peak_speed, mon_m.peak_accel,
                float(mon_m._p_prev is not None), 0.0, 0.0, 0.0,
            )  # fmt: skip
            done, status = lk.run_steps(
                q, p, self.p_next, st.path, self.labels, st.t0, st.k, st.dt, remaining, nbrs.i,
                nbrs.j, start, nb, sa, sk, q_ref, self.centers, self.radii, self.wall_points,
                self.wall_normals, self.target_q, self.target_v, self.fp, self.ip,
                st.obstacle_monitor.clearance, st.obstacle_monitor.inside_steps, p_prev, acc,
            )  # fmt: skip
            mon_c.collision_steps = int(acc[lk.A_COLLISIONS])
            mon_c.min_distance = float(acc[lk.A_MIN_DISTANCE])
            mon_m.peak_speed = float(acc[lk.A_PEAK_SPEED])
            mon_m.peak_accel = float(acc[lk.A_PEAK_ACCEL])
            if acc[lk.A_HAS_PREV]:
                mon_m._p_prev = p_prev
            if self.filter is not None:
                self.filter.stats["steps"] += int(acc[lk.A_FILTER_STEPS])
                self.filter.stats["corrected"] += int(acc[lk.A_CORRECTED])
                self.filter.stats["frozen"] += int(acc[lk.A_FROZEN])
            st.k += done
            remaining -= done
            if done and self.fmoa:
                st.labels = self.labels.copy()
            if status == lk.REBUILD:
                if done == 0 and st.cache.rebuilds == rebuilds:
                    # the kernel's rebuild test and the cache's disagree by rounding: one
                    # Python step settles it
                    st._state = SwarmState(self.time(st.k), q, p)
                    mon_m._p_prev = p_prev if acc[lk.A_HAS_PREV] else None
                    st.step()
                    remaining -= 1
                    q, p = st._state.q.copy(), st._state.p.copy()
                    if mon_m._p_prev is not None:
                        p_prev = mon_m._p_prev.copy()
                continue
            if status == lk.FILTER:
                # the monitors and the law are done; the reference filter finishes the step
                before = SwarmState(self.time(st.k), q, p)
                assert self.filter is not None
                p_f = self.filter(before, self.p_next.copy(), nbrs, st.world, st.dt)
                st.k += 1
                remaining -= 1
                q = q + p_f * st.dt
                p = np.array(p_f, dtype=np.float64, order="C", copy=True)
                st.path += np.linalg.norm(p, axis=1) * st.dt
                if self.fmoa:
                    st.labels = self.labels.copy()
        st._state = SwarmState(self.time(st.k), q, p)

    def time(self, k: int) -> float:
        """Time [s] after ``k`` steps, as the stepper counts it."""
        st = self.st
        return st.t0 + k * st.dt if k else st.t0
