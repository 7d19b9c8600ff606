"""A vehicle lost mid-mission: the obstacle it leaves for the others, and the slots of the rest.

The lost vehicle as an obstacle
-------------------------------
A vehicle that is no longer heard is somewhere near where it was last heard. Its obstacle is a
sphere at its last observed position ``c`` whose radius grows with the time ``tau`` since that
observation (``Observation.age``)::

    R(tau) = r_v + min(D(tau), cap)

``r_v`` is the vehicle's radius (half its diameter): the sphere bounds its body, and the
others keep their own margins (the beta term's ``d'``, the safety layer's ``d_safe / 2``) off
its surface. ``D(tau)`` bounds the distance a vehicle can fly in ``tau`` from speed
``s0 = ||p_last||`` (the faster of its last reported velocity and the last velocity it was
commanded: an ArduCopter flies on at the commanded one) with accelerations up to ``a_max``
and speeds up to ``v_max = max(max_speed, s0)`` (the plan's limits, which the guidance asked
it to keep):

    D(tau) = s0 tau + a_max tau^2 / 2                     for tau <= t1 = (v_max - s0) / a_max
    D(tau) = D(t1) + v_max (tau - t1)                      after,

the exact reach of a double integrator under those limits. Without a cap the sphere would grow
forever and end up covering the room, so it stops growing at ``cap`` [m]: beyond it the mission
trusts the lost vehicle's autopilot to have stopped. The default cap is

    cap = s0 T_coast + s0^2 / (2 max_accel) + leash:

the vehicle flies on at its last reported speed ``s0`` for ``T_coast``, then brakes to its last
position target, which is at most ``leash`` ahead of it (the guidance's reference runs at most
that far ahead). ``T_coast`` is ``MissionPlan.lost_coast``: 0 for the simulated formation's
lost vehicles (they drop their feed-forward at once), GUID_TIMEOUT (3 s by default) for an
ArduCopter, which keeps a velocity target that long after the last SET_POSITION_TARGET_LOCAL_NED
(the ground station's plan). A fixed ``lost_travel_cap`` replaces the rule. The larger the cap,
the larger the blocked region: a sphere that covers neighbouring slots leaves the others fewer
slots to reach (see below). A vehicle whose link comes back is observed afresh (``age``
near 0), so its sphere shrinks back around it.

A sphere does not cover the column under the vehicle: a lost ArduCopter whose GCS failsafe
lands it descends straight down, out of the bottom of its sphere.

Re-assignment
-------------
When ``m`` of ``n`` vehicles remain, they take ``m`` of the ``n`` slots: the front layers first,
whole layers in order (layer 0, the front, first), then the part of the next layer that the
remaining vehicles fill, chosen among that layer's slots by the plan's assignment rule (the
combination of least objective value, ties to the lowest slot indices). A formation that loses
a vehicle keeps its leader and its shape from the front back, and the remaining vehicles take
those slots by the same rule that assigned them at the start. Slots that a lost vehicle's
sphere (at its cap, with the others' margin) covers are left out while enough others remain,
so no vehicle is sent where it can never arrive; when too few remain, the least covered of them
make up the number. The ``paper`` rule needs exactly one slot in
its front layer; when the chosen slots have no such front (the front slot was left out), the
``sum`` objective (the rule's "shortest path") assigns them instead.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations
from math import comb

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from flocking.formation.assignment import Assignment, assign
from flocking.formation.errors import FormationError
from flocking.model.obstacles import Obstacles

FloatArray = NDArray[np.float64]

ON_LOSS = ("hold", "land", "reassign")


def check_on_loss(value: str, key: str = "on_loss") -> str:
    """``value`` if it is one of :data:`ON_LOSS`, else a :class:`FormationError` naming ``key``."""
    if value not in ON_LOSS:
        raise FormationError(f"{key}: must be one of {', '.join(ON_LOSS)}, got {value!r}")
    return value


def default_travel_cap(
    speed: FloatArray, max_accel: float, leash: float, coast: float = 0.0
) -> FloatArray:
    """``speed coast + speed^2 / (2 max_accel) + leash`` [m]: flying on at the last reported
    ``speed`` [m/s] for ``coast`` [s], then braking to a position target at most ``leash`` [m]
    ahead (see the module docstring)."""
    speed = np.asarray(speed, dtype=float)
    return speed * coast + speed**2 / (2.0 * max_accel) + leash


def possible_travel(
    age: FloatArray, speed: FloatArray, max_speed: float, max_accel: float, cap
) -> FloatArray:
    """Farthest a vehicle can be from where it was seen, ``min(D(age), cap)`` [m].

    Parameters
    ----------
    age : (k,) ndarray, [s]
        Time since each vehicle was last observed (``inf``: never; the cap then).
    speed : (k,) ndarray, [m/s]
        Its speed when last observed.
    max_speed : float, [m/s]
    max_accel : float, [m/s^2]
    cap : float or (k,) ndarray, [m]

    Returns
    -------
    (k,) ndarray, [m]
    """
    tau = np.maximum(np.asarray(age, dtype=float), 0.0)
    s0 = np.nan_to_num(np.asarray(speed, dtype=float), nan=max_speed)
    v = np.maximum(max_speed, s0)
    t1 = (v - s0) / max_accel
    ta = np.minimum(tau, t1)
    with np.errstate(invalid="ignore"):  # inf - inf where age is inf and t1 is inf
        cruise = np.where(tau > t1, v * (tau - t1), 0.0)
    travel = s0 * ta + 0.5 * max_accel * ta**2 + cruise
    return np.minimum(np.nan_to_num(travel, nan=np.inf), cap)


@dataclass(frozen=True)
class LostSpheres:
    """The obstacles of the lost vehicles at one instant.

    Attributes
    ----------
    vehicles : (k,) ndarray of int
        The lost vehicles with a last position.
    centers : (k, 3) ndarray, [m]
        Their last observed positions.
    radii : (k,) ndarray, [m]
        ``r_v + min(D(age), cap)``.
    caps : (k,) ndarray, [m]
        Each one's ``r_v + cap``: its sphere at full size.
    """

    vehicles: NDArray[np.intp]
    centers: FloatArray
    radii: FloatArray
    caps: FloatArray

    def obstacles(self, base: Obstacles) -> Obstacles:
        """``base`` with these spheres appended."""
        return Obstacles(
            np.concatenate([base.centers, self.centers]),
            np.concatenate([base.radii, self.radii]),
            base.wall_points,
            base.wall_normals,
        )

    def radius_row(self, n: int) -> FloatArray:
        """(n,) radii with NaN for vehicles that have no sphere."""
        out = np.full(n, np.nan)
        out[self.vehicles] = self.radii
        return out


def lost_spheres(
    lost: NDArray[np.bool_],
    q: FloatArray,
    p: FloatArray,
    age: FloatArray,
    radius: float,
    max_speed: float,
    max_accel: float,
    cap: float | None,
    leash: float = 0.0,
    coast: float = 0.0,
) -> LostSpheres:
    """The sphere of every ``lost`` vehicle that has a last position.

    Parameters
    ----------
    lost : (n,) bool ndarray
    q, p : (n, 3) ndarray, [m], [m/s]
        Observed (last known) positions and velocities.
    age : (n,) ndarray, [s]
        Time since each position was observed.
    radius : float, [m]
        The vehicle's radius ``r_v``.
    max_speed, max_accel : float
        See :func:`possible_travel`.
    cap : float or None, [m]
        None: :func:`default_travel_cap` of each one's last speed, with ``leash`` [m] and
        ``coast`` [s].
    """
    idx = np.flatnonzero(lost & np.all(np.isfinite(q), axis=1))
    speed = np.nan_to_num(np.linalg.norm(p[idx], axis=1), nan=max_speed)
    if cap is None:
        caps = default_travel_cap(speed, max_accel, leash, coast)
    else:
        caps = np.full(len(idx), float(cap))
    travel = possible_travel(age[idx], speed, max_speed, max_accel, caps)
    return LostSpheres(
        idx.astype(np.intp), np.array(q[idx], dtype=float), radius + travel, radius + caps
    )


def slot_clearance(slots: FloatArray, spheres: LostSpheres, margin: float) -> FloatArray:
    """How far each slot (n,) [m] is outside every lost sphere at full size (``caps``) grown by
    ``margin`` [m] for the vehicle that would fly there; negative: covered (``inf`` without
    spheres)."""
    if len(spheres.vehicles) == 0:
        return np.full(len(slots), np.inf)
    d = np.linalg.norm(slots[:, None, :] - spheres.centers[None, :, :], axis=2)
    return (d - spheres.caps[None, :] - margin).min(axis=1)


def _relabel(layers: NDArray) -> NDArray[np.intp]:
    return np.unique(layers, return_inverse=True)[1].astype(np.intp)


def _assign_subset(q, slots, layers, rule) -> Assignment:
    sub = _relabel(layers)
    if rule == "paper" and np.count_nonzero(sub == 0) != 1:
        rule = "sum"  # no single front slot among them: the paper rule has no shape for it
    return assign(q, slots, rule, sub if rule == "paper" else None)


def remaining_slots(
    q: FloatArray,
    slots: FloatArray,
    layers: NDArray,
    rule: str,
    clearance: FloatArray | None = None,
) -> tuple[NDArray[np.intp], Assignment]:
    """Slots for the ``m`` remaining vehicles at ``q`` out of the ``n`` slots (module docstring).

    Parameters
    ----------
    q : (m, 3) ndarray, [m]
        Observed positions of the remaining vehicles, 1 <= m <= n.
    slots : (n, 3) ndarray, [m]
    layers : (n,) ndarray of int
        Layer of each slot, 0 = front.
    rule : {"paper", "sum", "sumsq", "bottleneck"}
    clearance : (n,) ndarray, optional, [m]
        :func:`slot_clearance`: slots with a negative one are left out while at least ``m``
        others remain; when fewer do, the covered slots of largest clearance make up the
        number.

    Returns
    -------
    slot_of : (m,) ndarray of int
        ``slots[slot_of[k]]`` is remaining vehicle ``k``'s slot.
    assignment : Assignment
        Over the chosen slots (its ``permutation`` indexes ``slots[chosen]``).
    """
    q = np.asarray(q, dtype=float)
    slots = np.asarray(slots, dtype=float)
    layers = np.asarray(layers)
    m, n = len(q), len(slots)
    if not 1 <= m <= n:
        raise FormationError(f"remaining vehicles: need 1..{n}, got {m}")
    usable = np.ones(n, dtype=bool)
    if clearance is not None:
        clearance = np.asarray(clearance, dtype=float)
        usable = clearance >= 0
        short = m - int(usable.sum())
        if short > 0:  # the least covered of the covered slots make up the number
            covered = np.flatnonzero(~usable)
            usable[covered[np.argsort(-clearance[covered], kind="stable")[:short]]] = True
    chosen: list[int] = []
    for layer in np.unique(layers[usable]):
        members = [int(j) for j in np.flatnonzero(usable & (layers == layer))]
        if len(chosen) + len(members) <= m:
            chosen += members
            if len(chosen) == m:
                break
            continue
        k = m - len(chosen)
        if comb(len(members), k) > MAX_SUBSETS:  # a wide layer: the transport choice
            cols = np.array(chosen + _extra_by_transport(q, slots, chosen, members))
            a = _assign_subset(q, slots[cols], layers[cols], rule)
            return cols[a.permutation].astype(np.intp), a
        best = None
        for extra in combinations(members, k):
            cols = np.array(chosen + list(extra))
            a = _assign_subset(q, slots[cols], layers[cols], rule)
            if best is None or a.value < best[1].value - 1e-12:
                best = (cols, a)
        cols, a = best
        return cols[a.permutation].astype(np.intp), a
    cols = np.array(chosen)
    a = _assign_subset(q, slots[cols], layers[cols], rule)
    return cols[a.permutation].astype(np.intp), a


#: more subsets of a layer than this are not tried one by one (20 slots, 10 to fill: 184,756)
MAX_SUBSETS = 2000


def _extra_by_transport(
    q: FloatArray, slots: FloatArray, chosen: list[int], members: list[int]
) -> list[int]:
    """The slots of ``members`` that the vehicles ``q`` (m, 3) take besides ``chosen``, by one
    rectangular assignment minimising the sum of squared distances in which every ``chosen``
    slot must be taken (a bonus larger than any sum of costs): exact for ``"sumsq"``, a good
    choice for the other rules, and polynomial where trying every subset is not."""
    cols = chosen + members
    cost = np.sum((q[:, None, :] - slots[cols][None, :, :]) ** 2, axis=2)
    cost[:, : len(chosen)] -= cost.sum() + 1.0
    _, c = linear_sum_assignment(cost)
    return [cols[j] for j in c if j >= len(chosen)]
