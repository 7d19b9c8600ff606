"""No two agents closer than ``d_safe``, by construction: a discrete-time barrier filter on the
velocities each step produces, over neighbour pairs only.

The barrier. For agents ``i, j`` at ``q_ij = q_i - q_j`` with ``h_ij = ||q_ij|| - d_safe`` and unit
``n_ij = q_ij / ||q_ij||``, the next relative position is ``q_ij+ = q_ij + (p_i+ - p_j+) dt`` and
``||q_ij+|| >= n_ij . q_ij+`` (Cauchy-Schwarz), so the linear constraint on the new velocities::

    n_ij . (p_i+ - p_j+) >= -gamma h_ij / dt,      gamma = min(1, rate dt)          (1)

gives ``h_ij+ >= (1 - gamma) h_ij``: the discrete-time control-barrier condition (Agrawal and
Sreenath, RSS 2017) of the pairwise barrier of Wang, Ames and Egerstedt (IEEE T-RO 2017), whose
continuous form ``dh/dt >= -rate h`` the choice of ``gamma`` recovers as ``dt -> 0``. Each
pair's correction is split reciprocally, half to each agent, as in Wang et al. and in ORCA (van
den Berg et al. 2011). Obstacles are constraints of the same form on one agent, which takes the
whole correction: a sphere ``(c, R)`` with ``h = ||q_i - c|| - R - d_safe / 2`` and
``n = (q_i - c) / ||q_i - c||``, a wall ``(w, a)`` with ``h = a . (q_i - w) - d_safe / 2`` and
``n = a`` (an agent is a ball of diameter ``d_safe``). A state with ``h < 0`` (a start closer than
``d_safe``) is pushed apart at the rate ``gamma`` per step and never closer.

The solver. The constraints (1) near contact are few; they are met by averaged projections
(Cimmino's method): each sweep projects every violated constraint's two velocities onto its
half-space at once and moves each agent by the mean of its projections. The guarantee does not
rest on that solver's convergence: afterwards the true next distances of every pair that could
come within ``d_safe`` in one step (``||q_ij|| < d_safe + 2 v_max dt``) are checked exactly, and an
agent in a pair that would end closer than ``min(d_safe, ||q_ij||)`` keeps zero velocity; the
frozen set grows until no pair violates. That terminates (at most ``n`` rounds) and is safe
because the present state is: two frozen agents keep their present distance.

Why this mechanism. A barrier potential that grows without bound at contact makes the dynamics
stiff (the acceleration blow-up that crowded runs already show) and guarantees nothing at a
finite step; ORCA needs a small linear program per agent (a per-agent loop). The filter changes
velocities only of pairs about to cross ``d_safe``, so the literal laws act unchanged elsewhere,
and everything is vectorised over the pair list the law already uses.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from flocking.core.compiled import resolve_backend
from flocking.core.neighborhood import Neighborhood
from flocking.model.obstacles import Obstacles, sphere_pairs
from flocking.model.world import SwarmState, World

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

SAFETY_MODES = ("on", "off")
D_SAFE = 1.0  # [m] default separation at the paper's scale (d = 7 m)
TOL = 1e-9  # relative margin the projection aims inside the barrier, against rounding


@dataclass(frozen=True)
class Constraints:
    """Linear constraints ``n . (p_i - p_j) >= b`` (pairs) and ``n . p_a >= b`` (obstacles).

    Attributes
    ----------
    i, j : (m,) int ndarrays
        Pair endpoints.
    n : (m, dim) ndarray
        Unit normals, from ``j`` to ``i``.
    b : (m,) ndarray, [m/s]
    agent : (k,) int ndarray
        Agent of each obstacle constraint.
    n_obs : (k, dim) ndarray
        Unit normals away from the obstacle.
    b_obs : (k,) ndarray, [m/s]
    """

    i: IntArray
    j: IntArray
    n: FloatArray
    b: FloatArray
    agent: IntArray
    n_obs: FloatArray
    b_obs: FloatArray


def unit_or_axis(v: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Row norms of ``v`` (m, dim) and unit rows; a zero row gets the first axis."""
    norm = np.linalg.norm(v, axis=1)
    unit = np.zeros_like(v)
    ok = norm > 0
    unit[ok] = v[ok] / norm[ok, None]
    if not ok.all():
        unit[~ok, 0] = 1.0
    return norm, unit


def close_pairs(q: FloatArray, nbrs: Neighborhood, reach: float) -> tuple[IntArray, IntArray]:
    """Pairs closer than ``reach`` [m] at ``q`` (n, dim): from ``nbrs`` when it covers ``reach``
    (its pairs within ``nbrs.radius`` are complete), else from a fresh k-d tree search."""
    if reach <= nbrs.radius:
        i, j = nbrs.i, nbrs.j
        diff = q[i] - q[j]
        keep = np.einsum("ij,ij->i", diff, diff) < reach * reach
        return i[keep], j[keep]
    if len(q) < 2:
        e = np.empty(0, dtype=np.intp)
        return e, e
    nb = Neighborhood.build(q, reach)
    return nb.i, nb.j


def obstacle_rows(
    q: FloatArray, obstacles: Obstacles, margin: float, reach: float, nbrs: Neighborhood | None
) -> tuple[IntArray, IntArray, FloatArray, FloatArray]:
    """Agent-obstacle rows within ``reach`` [m] of the surface inflated by ``margin`` [m].

    Returns
    -------
    agent, obstacle : (k,) int ndarrays
        Agent, and sphere index ``k`` or ``n_spheres + w`` for wall ``w``; spheres first.
    h : (k,) ndarray, [m]
        ``clearance - margin``.
    normal : (k, dim) ndarray
        Unit normal away from the obstacle at the agent.
    """
    dim = q.shape[1]
    agents, index, hs, ns = [], [], [], []
    if obstacles.n_spheres:
        a, k, dist = sphere_pairs(q, obstacles, margin + reach, nbrs=nbrs)
        _, unit = unit_or_axis(q[a] - obstacles.centers[k])
        agents.append(a)
        index.append(k)
        hs.append(dist - obstacles.radii[k] - margin)
        ns.append(unit)
    for w in range(obstacles.n_walls):
        normal = obstacles.wall_normals[w]
        h = (q - obstacles.wall_points[w]) @ normal - margin
        a = np.flatnonzero(h < reach)
        agents.append(a)
        index.append(np.full(len(a), obstacles.n_spheres + w))
        hs.append(h[a])
        ns.append(np.broadcast_to(normal, (len(a), dim)))
    if not agents:
        e = np.empty(0, dtype=np.intp)
        return e, e, np.empty(0), np.empty((0, dim))
    return (
        np.concatenate(agents).astype(np.intp),
        np.concatenate(index).astype(np.intp),
        np.concatenate(hs),
        np.concatenate(ns).reshape(-1, dim),
    )


@dataclass(frozen=True)
class Candidates:
    """Every pair and obstacle row that velocities up to ``vmax`` could bring within the barrier
    in one step, with their present geometry.

    Attributes
    ----------
    vmax : float, [m/s]
    i, j : (m,) int ndarrays
    dist : (m,) ndarray, [m]
        ``||q_i - q_j||``.
    n : (m, dim) ndarray
        Unit ``(q_i - q_j) / ||q_i - q_j||``.
    agent, obstacle : (k,) int ndarrays
    h : (k,) ndarray, [m]
        Clearance minus ``d_safe / 2``.
    n_obs : (k, dim) ndarray
    """

    vmax: float
    i: IntArray
    j: IntArray
    dist: FloatArray
    n: FloatArray
    agent: IntArray
    obstacle: IntArray
    h: FloatArray
    n_obs: FloatArray


def candidates(
    q: FloatArray, vmax: float, nbrs: Neighborhood, obstacles: Obstacles, dt: float, d_safe: float
) -> Candidates:
    """The :class:`Candidates` at positions ``q`` (n, dim) for speeds up to ``vmax``.

    A pair farther than ``d_safe (1 + TOL) + 2 vmax dt`` cannot end within ``d_safe`` after one
    step, nor an agent farther than ``d_safe / 2 + vmax dt`` from an obstacle within ``d_safe / 2``
    of it.
    """
    step = vmax * dt
    i, j = close_pairs(q, nbrs, d_safe * (1.0 + TOL) + 2.0 * step)
    dist, n = unit_or_axis(q[i] - q[j])
    a, k, h, n_obs = obstacle_rows(q, obstacles, 0.5 * d_safe, step + TOL * d_safe, nbrs)
    return Candidates(vmax, i, j, dist, n, a, k, h, n_obs)


@dataclass(frozen=True)
class SafetyFilter:
    """The barrier filter as a :class:`~flocking.engine.plant.DoubleIntegrator` ``velocity_filter``.

    Attributes
    ----------
    d_safe : float, [m]
        Smallest distance between two agents' positions; obstacles keep ``d_safe / 2`` off
        their surfaces.
    rate : float, [1/s]
        Barrier rate: ``h`` may shrink by at most ``min(1, rate dt)`` of itself per step.
    sweeps : int
        Most projection sweeps before the exact check.
    max_speed : float or None, [m/s]
        Re-applied after the projections (the fallback only slows agents down).
    stats : dict
        Counters over the filter's life: ``steps``, ``corrected`` (agent-steps changed by the
        projections), ``frozen`` (agent-steps stopped by the fallback).
    """

    d_safe: float = D_SAFE
    rate: float = 2.0
    sweeps: int = 30
    max_speed: float | None = None
    stats: dict = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.d_safe) and self.d_safe > 0):
            raise ValueError(f"d_safe must be > 0, got {self.d_safe}")
        if not (np.isfinite(self.rate) and self.rate > 0):
            raise ValueError(f"rate must be > 0, got {self.rate}")
        for k in ("steps", "corrected", "frozen"):
            self.stats.setdefault(k, 0)

    def __call__(
        self, state: SwarmState, p_next: FloatArray, nbrs: Neighborhood, world: World, dt: float
    ) -> FloatArray:
        """Filter the velocities ``p_next`` so that no pair and no obstacle row breaks its barrier.

        Parameters
        ----------
        state : SwarmState
            The state before the step: positions ``q`` (n, dim) [m].
        p_next : (n, dim) ndarray, [m/s]
            Velocities proposed by the plant, after its limits.
        nbrs : Neighborhood
            Pairs within the law's range at ``state.q``.
        world : World
            Its obstacles are kept ``d_safe / 2`` off.
        dt : float, [s]

        Returns
        -------
        (n, dim) ndarray, [m/s]
            The filtered velocities; the counters in ``stats`` are updated.
        """
        p, corrected, frozen = filter_velocities(
            state.q, p_next, nbrs, world.obstacles, dt, self.d_safe, self.rate, self.sweeps,
            self.max_speed,
        )  # fmt: skip
        self.stats["steps"] += 1
        self.stats["corrected"] += corrected
        self.stats["frozen"] += frozen
        return p


def build_constraints(cand: Candidates, dt: float, d_safe: float, rate: float) -> Constraints:
    """Constraints (1) of the candidate pairs and obstacle rows, aimed ``TOL d_safe`` inside."""
    gamma = min(1.0, rate * dt)
    b = -gamma * (cand.dist - d_safe * (1.0 + TOL)) / dt
    b_obs = -gamma * (cand.h - TOL * d_safe) / dt
    return Constraints(cand.i, cand.j, cand.n, b, cand.agent, cand.n_obs, b_obs)


def project(p: FloatArray, c: Constraints, sweeps: int) -> FloatArray:
    """Averaged projections of ``p`` (n, dim) [m/s] onto the constraints ``c``, at most
    ``sweeps`` sweeps (stops early once none is violated)."""
    p = p.copy()
    n_agents = len(p)
    for _ in range(sweeps):
        s = c.b - np.einsum("ij,ij->i", c.n, p[c.i] - p[c.j])
        s_obs = c.b_obs - np.einsum("ij,ij->i", c.n_obs, p[c.agent])
        on, on_obs = s > 0, s_obs > 0
        if not (on.any() or on_obs.any()):
            break
        i, j, a = c.i[on], c.j[on], c.agent[on_obs]
        half = 0.5 * s[on, None] * c.n[on]
        full = s_obs[on_obs, None] * c.n_obs[on_obs]
        corr = np.zeros_like(p)
        np.add.at(corr, i, half)
        np.subtract.at(corr, j, half)
        np.add.at(corr, a, full)
        count = np.bincount(np.concatenate([i, j, a]), minlength=n_agents)
        p += corr / np.maximum(count, 1)[:, None]
    return p


def cap_speed(p: FloatArray, max_speed: float | None) -> FloatArray:
    """``p`` with every ``||p_i|| > max_speed`` scaled down to it."""
    if max_speed is None:
        return p
    speed = np.linalg.norm(p, axis=1, keepdims=True)
    return np.where(speed > max_speed, p * (max_speed / np.maximum(speed, 1e-300)), p)


def violations(
    q: FloatArray, p: FloatArray, cand: Candidates, obstacles: Obstacles, dt: float, d_safe: float
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Which candidate pairs and obstacle rows would end closer than allowed after a step with
    ``p`` (n, dim) [m/s]: a pair closer than ``min(d_safe, ||q_ij||)``, an agent closer than
    ``min(d_safe / 2, its clearance)`` to the obstacle. Computed from the true next positions."""
    qn = q + p * dt
    nxt = np.linalg.norm(qn[cand.i] - qn[cand.j], axis=1)
    bad = nxt < np.minimum(d_safe, cand.dist)
    h_next = obstacle_clearance(qn[cand.agent], obstacles, cand.obstacle, cand.n_obs)
    bad_obs = h_next - 0.5 * d_safe < np.minimum(0.0, cand.h)
    return bad, bad_obs


def obstacle_clearance(
    x: FloatArray, obstacles: Obstacles, k: IntArray, normal: FloatArray
) -> FloatArray:
    """Clearance [m] of points ``x`` (k, dim) to obstacle ``k`` (sphere index, or
    ``n_spheres + w`` for wall ``w``, whose unit normal is the row of ``normal``)."""
    m = obstacles.n_spheres
    out = np.empty(len(x))
    s = k < m
    out[s] = np.linalg.norm(x[s] - obstacles.centers[k[s]], axis=1) - obstacles.radii[k[s]]
    w = ~s
    if w.any():
        out[w] = np.einsum("ij,ij->i", x[w] - obstacles.wall_points[k[w] - m], normal[w])
    return out


def max_speed_of(p: FloatArray, compiled: bool = False) -> float:
    """``max_i ||p_i||`` [m/s]; refuses non-finite velocities (a blown-up step)."""
    if compiled:
        from flocking.algorithms.kernels.safety_kernel import max_speed

        v = float(max_speed(p))
    else:
        v = float(np.sqrt(np.max(np.einsum("ij,ij->i", p, p))))
    if not np.isfinite(v):
        raise FloatingPointError("non-finite velocity reached the safety filter")
    return v


def might_bind(
    q: FloatArray, vmax: float, nbrs: Neighborhood, obstacles: Obstacles, dt: float, d_safe: float
) -> bool:
    """A compiled screen: False when :func:`candidates` is surely empty (no pair and no obstacle
    row within reach), so the filter has nothing to do. Thresholds are a hair wider than the
    numpy tests', so "False" is never wrong; True when it cannot tell (e.g. no sphere lists)."""
    from flocking.algorithms.kernels import safety_kernel as k

    wide = 1.0 + 1e-6
    step = vmax * dt
    reach = (d_safe * (1.0 + TOL) + 2.0 * step) * wide
    if reach > nbrs.radius:
        return True
    if k.any_pair_within(q, nbrs.i, nbrs.j, reach):
        return True
    obs_reach = (0.5 * d_safe + step + TOL * d_safe) * wide
    if obstacles.n_spheres:
        if not nbrs.has_sphere_candidates(obs_reach):
            return True
        if k.any_sphere_within(
            q, nbrs.sphere_agent, nbrs.sphere_index, obstacles.centers, obstacles.radii, obs_reach
        ):
            return True
    return bool(obstacles.n_walls) and bool(
        k.any_wall_within(q, obstacles.wall_points, obstacles.wall_normals, obs_reach)
    )


def filter_velocities(
    q: FloatArray,
    p_next: FloatArray,
    nbrs: Neighborhood,
    obstacles: Obstacles,
    dt: float,
    d_safe: float,
    rate: float = 2.0,
    sweeps: int = 30,
    max_speed: float | None = None,
) -> tuple[FloatArray, int, int]:
    """Safe velocities: the barrier filter of this module.

    Parameters
    ----------
    q : (n, dim) ndarray, [m]
        Present positions.
    p_next : (n, dim) ndarray, [m/s]
        Velocities the law and the plant want for the next step.
    nbrs : Neighborhood
        Pairs within ``nbrs.radius`` at ``q`` (a superset is fine); with agent-sphere candidates
        when the world has spheres (else a tree is built).
    obstacles : Obstacles
    dt : float, [s]
    d_safe : float, [m]
    rate : float, [1/s]
    sweeps : int
    max_speed : float or None, [m/s]

    Returns
    -------
    p : (n, dim) ndarray, [m/s]
        With ``q + p dt``, no pair closer than ``min(d_safe, its present distance)`` and no agent
        closer than ``min(d_safe / 2, its present clearance)`` to an obstacle.
    corrected : int
        Agents whose velocity the projections changed.
    frozen : int
        Agents the fallback stopped.
    """
    if len(q) == 0:
        return p_next, 0, 0
    compiled = resolve_backend() == "numba"
    vmax = max_speed_of(p_next, compiled)
    if compiled and not might_bind(q, vmax, nbrs, obstacles, dt, d_safe):
        return p_next, 0, 0
    cand = candidates(q, vmax, nbrs, obstacles, dt, d_safe)
    if len(cand.i) + len(cand.agent) == 0:
        return p_next, 0, 0
    c = build_constraints(cand, dt, d_safe, rate)
    p = project(p_next, c, sweeps)
    changed = np.any(p != p_next, axis=1)
    p[changed] = cap_speed(p[changed], max_speed)
    corrected = int(np.count_nonzero(changed))
    vmax = max_speed_of(p, compiled)
    if vmax > cand.vmax:  # the projections sped someone up: widen the exact check
        cand = candidates(q, vmax, nbrs, obstacles, dt, d_safe)
    frozen = np.zeros(len(q), dtype=bool)
    while True:
        bad, bad_obs = violations(q, p, cand, obstacles, dt, d_safe)
        if not (bad.any() or bad_obs.any()):
            break
        frozen[cand.i[bad]] = True
        frozen[cand.j[bad]] = True
        frozen[cand.agent[bad_obs]] = True
        p[frozen] = 0.0
    return p, corrected, int(np.count_nonzero(frozen))


def make_safety_filter(
    safety: str, d_safe: float, max_speed: float | None = None
) -> SafetyFilter | None:
    """The filter for ``safety = "on"``, None for ``"off"`` (the literal laws)."""
    if safety not in SAFETY_MODES:
        raise ValueError(f"safety must be one of {SAFETY_MODES}, got {safety!r}")
    return SafetyFilter(d_safe=d_safe, max_speed=max_speed) if safety == "on" else None
