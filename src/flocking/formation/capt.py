"""CAPT reference trajectories (Turpin, Michael & Kumar 2014): assign, then fly in sync.

Every vehicle ``i`` flies the straight line from its start ``x_i`` to its assigned goal
``g_i = slots[p(i)]`` with one common time scaling ``s(t)``:

    x_i(t) = x_i + s(tau) (g_i - x_i),    tau = clip((t - t0) / T, 0, 1),

so all vehicles leave at ``t0`` and arrive together at ``t0 + T``. With the assignment ``p``
minimising ``sum_i ||x_i - g_p(i)||^2`` (the ``sumsq`` objective) and starts and goals each
pairwise more than ``2 sqrt(2) R`` apart, CAPT's theorem keeps vehicles of radius ``R`` more
than ``2 R`` apart along the whole motion. The guarantee holds for these ideal straight,
synchronised trajectories without obstacles; tracking error adds to ``R``.

Time scaling: quintic, ``s = 10 tau^3 - 15 tau^4 + 6 tau^5``, which starts and ends at rest with
zero acceleration. Its peaks are ``max s' = 15/8`` (at ``tau = 1/2``) and ``max |s''| = 10/sqrt(3)``
(at ``tau = 1/2 -+ sqrt(3)/6``), so the longest leg ``D`` meets a speed limit ``v_max`` and an
acceleration limit ``a_max`` with

    T = max(15 D / (8 v_max), sqrt(10 D / (sqrt(3) a_max))),

and every shorter leg stays further inside both limits.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.distance import pdist

from .assignment import Assignment, optimal_assignment
from .errors import FormationError

PEAK_SPEED = 15.0 / 8.0  # max_tau s'(tau)
PEAK_ACCEL = 10.0 / math.sqrt(3.0)  # max_tau |s''(tau)|


def quintic(tau) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Quintic rest-to-rest time scaling and its derivatives in ``tau``.

    Parameters
    ----------
    tau : array_like
        Normalised time, clipped to ``[0, 1]``.

    Returns
    -------
    s, ds, dds : ndarray, same shape as ``tau``
        ``s = 10 tau^3 - 15 tau^4 + 6 tau^5``, ``s' = 30 tau^2 (1 - tau)^2``,
        ``s'' = 60 tau (1 - tau) (1 - 2 tau)``.
    """
    u = np.clip(np.asarray(tau, dtype=float), 0.0, 1.0)
    s = u**3 * (10.0 + u * (-15.0 + 6.0 * u))
    ds = 30.0 * u**2 * (1.0 - u) ** 2
    dds = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u)
    return s, ds, dds


def arrival_time(longest: float, v_max: float, a_max: float) -> float:
    """Common duration ``T`` [s] of a quintic move of length ``longest`` [m] within the limits.

    ``T = max(15 D / (8 v_max), sqrt(10 D / (sqrt(3) a_max)))``; 0 for ``D = 0``.
    """
    if not (math.isfinite(v_max) and v_max > 0):
        raise FormationError(f"v_max: must be a finite speed > 0 [m/s], got {v_max!r}")
    if not (math.isfinite(a_max) and a_max > 0):
        raise FormationError(f"a_max: must be a finite acceleration > 0 [m/s^2], got {a_max!r}")
    return max(PEAK_SPEED * longest / v_max, math.sqrt(PEAK_ACCEL * longest / a_max))


def min_separation_along(starts, goals) -> float:
    """Exact smallest distance between any two vehicles moving in sync on straight lines.

    With a common scaling ``s`` in ``[0, 1]``, the offset of a pair is linear in ``s``,
    ``r_ij(s) = a + s e``, ``a = x_i - x_j``, ``e = (g_i - g_j) - a``; its minimum norm is at
    ``s* = clip(-a.e / e.e, 0, 1)``. The result does not depend on the time scaling.

    Parameters
    ----------
    starts, goals : (n, dim) array_like, [m], n >= 2
        Start and assigned goal of each vehicle.

    Returns
    -------
    float, [m]
    """
    starts = np.asarray(starts, dtype=float)
    goals = np.asarray(goals, dtype=float)
    i, j = np.triu_indices(len(starts), 1)
    a = starts[i] - starts[j]
    e = (goals[i] - goals[j]) - a
    ee = np.einsum("pk,pk->p", e, e)
    s = np.clip(-np.einsum("pk,pk->p", a, e) / np.where(ee > 0, ee, 1.0), 0.0, 1.0)
    return float(np.linalg.norm(a + s[:, None] * e, axis=1).min())


def capt_condition(starts, goals, radius: float) -> bool:
    """CAPT's premise: starts, and goals, each pairwise more than ``2 sqrt(2) R`` apart.

    Parameters
    ----------
    starts, goals : (n, dim) array_like, [m]
    radius : float, [m]
        Vehicle radius ``R``.
    """
    limit = 2.0 * math.sqrt(2.0) * radius
    return bool(pdist(np.asarray(starts, float)).min() > limit) and bool(
        pdist(np.asarray(goals, float)).min() > limit
    )


@dataclass(frozen=True)
class CaptPlan:
    """Synchronised straight-line trajectories from starts to assigned slots.

    Attributes
    ----------
    starts : (n, dim) ndarray, [m]
    goals : (n, dim) ndarray, [m]
        Goal of each vehicle (its assigned slot).
    assignment : Assignment
        The assignment used (``sumsq`` for CAPT).
    t0 : float, [s]
        Departure time of all vehicles.
    duration : float, [s]
        Common travel time ``T``; all arrive at ``t0 + T``.
    v_max, a_max : float, [m/s], [m/s^2]
        Limits that set ``T`` (met by the longest leg, see the module docstring).
    """

    starts: np.ndarray
    goals: np.ndarray
    assignment: Assignment
    t0: float
    duration: float
    v_max: float
    a_max: float

    @property
    def arrival(self) -> float:
        """Common arrival time ``t0 + T`` [s]."""
        return self.t0 + self.duration

    def state(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Reference position, velocity and acceleration of all vehicles at time(s) ``t``.

        Parameters
        ----------
        t : float or array_like of shape (m,...), [s]
            Before ``t0`` the vehicles are at their starts, after ``t0 + T`` at their goals.

        Returns
        -------
        pos, vel, acc : ndarray of shape ``t.shape + (n, dim)``, [m], [m/s], [m/s^2]
            ``x_i + s (g_i - x_i)``, ``s' / T (g_i - x_i)``, ``s'' / T^2 (g_i - x_i)``.
        """
        t = np.asarray(t, dtype=float)
        delta = self.goals - self.starts
        if self.duration == 0.0:
            pos = np.broadcast_to(self.goals, (*t.shape, *delta.shape)).copy()
            zero = np.zeros_like(pos)
            return pos, zero, zero.copy()
        s, ds, dds = quintic((t - self.t0) / self.duration)
        s, ds, dds = (x[..., None, None] for x in (s, ds, dds))
        pos = self.starts + s * delta
        vel = (ds / self.duration) * delta
        acc = (dds / self.duration**2) * delta
        return pos, vel, acc

    def min_separation(self) -> float:
        """Exact smallest distance [m] between two vehicles over the whole motion."""
        return min_separation_along(self.starts, self.goals)


def plan_capt(
    starts,
    slots,
    v_max: float = 1.0,
    a_max: float = 1.0,
    t0: float = 0.0,
    objective: str = "sumsq",
) -> CaptPlan:
    """Assign vehicles to slots and build synchronised straight-line trajectories.

    Parameters
    ----------
    starts : (n, dim) array_like, [m]
        Current vehicle positions.
    slots : (n, dim) array_like, [m]
        Slot positions (world frame).
    v_max : float, [m/s]
        Speed limit of the longest leg.
    a_max : float, [m/s^2]
        Acceleration limit of the longest leg.
    t0 : float, [s]
        Departure time.
    objective : {"sumsq", "sum", "bottleneck"}
        Assignment objective; CAPT's guarantee needs ``sumsq``; the others are there to compare.

    Returns
    -------
    CaptPlan
    """
    if not math.isfinite(t0):
        raise FormationError(f"t0: must be a finite time [s], got {t0!r}")
    result = optimal_assignment(starts, slots, objective)
    starts = np.array(starts, dtype=float)
    goals = result.goals(slots)
    duration = arrival_time(result.max, v_max, a_max)
    for arr in (starts, goals):
        arr.setflags(write=False)
    return CaptPlan(starts, goals, result, float(t0), duration, float(v_max), float(a_max))
