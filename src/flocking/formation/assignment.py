"""Assigning vehicles to formation slots: the paper's rule and optimal assignments.

The paper's rule (Sec. 5.3, steps 3-5), as this project reads it
-----------------------------------------------------------------
"Choose a front quadrotor helicopter, so as to make sure that all other quadrotor helicopters
reach the anticipated formation under the shortest path. Choose other two quadrotor
helicopters near the front one as the second layer ones. The other three ... third layer."

Read as: for every vehicle ``f`` taken as the front (slot of layer 0), the remaining vehicles
are ranked by their distance to ``f``'s current (hover) position; the nearest fill layer 1
(two slots), the next layer 2 (three slots), and so on for larger row tables. Within a layer
vehicles go to slots by nearness, read as the within-layer assignment of least total distance
(a 2 x 2 or 3 x 3 problem). Of the ``n`` candidates the one with the least total distance
("the shortest path") is kept; ties go to the lowest vehicle index. The rule is a heuristic:
the layer membership is fixed by nearness to the front, not by where the slots are.

Optimal assignments
-------------------
``sum``
    minimises ``sum_i ||x_i - g_p(i)||`` (total path), by ``linear_sum_assignment``.
``sumsq``
    minimises ``sum_i ||x_i - g_p(i)||^2``: the CAPT assignment (see :mod:`.capt`).
``bottleneck``
    minimises ``max_i ||x_i - g_p(i)||`` exactly: the least threshold ``t`` among the sorted
    distinct costs for which the bipartite graph ``{(i, j): C_ij <= t}`` has a perfect matching
    (binary search, Hopcroft-Karp via ``maximum_bipartite_matching``); among the assignments
    with longest leg ``t`` the one of least sum of squares is returned.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import maximum_bipartite_matching
from scipy.spatial.distance import cdist

from .errors import FormationError
from .slots import row_layers

OBJECTIVES = ("sum", "sumsq", "bottleneck")
RULES = ("paper", *OBJECTIVES)


@dataclass(frozen=True)
class Assignment:
    """Which slot each vehicle flies to, and what it costs.

    Attributes
    ----------
    permutation : (n,) ndarray of int
        ``permutation[i]`` is the slot index of vehicle ``i``.
    objective : str
        The rule that produced it, one of :data:`RULES`.
    value : float
        The objective's value: ``[m]`` for ``sum``, ``bottleneck`` and ``paper`` (total
        distance), ``[m^2]`` for ``sumsq``.
    distances : (n,) ndarray, [m]
        Straight-line distance of each vehicle to its slot.
    total : float, [m]
        ``distances.sum()``.
    max : float, [m]
        ``distances.max()``.
    sum_squares : float, [m^2]
        ``(distances ** 2).sum()``.
    """

    permutation: np.ndarray
    objective: str
    value: float
    distances: np.ndarray
    total: float
    max: float
    sum_squares: float

    def goals(self, slots: np.ndarray) -> np.ndarray:
        """Goal of each vehicle, ``(n, 3)`` [m]: ``slots[permutation]``."""
        return np.asarray(slots, dtype=float)[self.permutation]


def _check(starts, slots) -> tuple[np.ndarray, np.ndarray]:
    starts = np.asarray(starts, dtype=float)
    slots = np.asarray(slots, dtype=float)
    if starts.ndim != 2 or starts.shape[0] < 1:
        raise FormationError(f"starts: need an (n, dim) array, got shape {starts.shape}")
    if slots.shape != starts.shape:
        raise FormationError(f"slots: need the shape of starts {starts.shape}, got {slots.shape}")
    if not (np.isfinite(starts).all() and np.isfinite(slots).all()):
        raise FormationError("starts: positions and slots must be finite")
    return starts, slots


def _result(perm: np.ndarray, objective: str, dist_matrix: np.ndarray) -> Assignment:
    perm = np.asarray(perm, dtype=np.intp)
    d = dist_matrix[np.arange(len(perm)), perm]
    total, longest, sumsq = float(d.sum()), float(d.max()), float((d**2).sum())
    value = {"sumsq": sumsq, "bottleneck": longest}.get(objective, total)
    return Assignment(perm, objective, value, d, total, longest, sumsq)


def _lsa(cost: np.ndarray) -> np.ndarray:
    rows, cols = linear_sum_assignment(cost)
    perm = np.empty(len(rows), dtype=np.intp)
    perm[rows] = cols
    return perm


def _bottleneck(dist: np.ndarray) -> np.ndarray:
    n = dist.shape[0]
    levels = np.unique(dist)

    def perfect(t: float) -> bool:
        match = maximum_bipartite_matching(csr_matrix(dist <= t), perm_type="column")
        return bool((match >= 0).sum() == n)

    lo, hi = 0, len(levels) - 1  # perfect(levels[-1]) holds: the graph is complete
    while lo < hi:
        mid = (lo + hi) // 2
        if perfect(levels[mid]):
            hi = mid
        else:
            lo = mid + 1
    # Tie-break among matchings with max leg <= t*: least sum of squares (inf = forbidden).
    return _lsa(np.where(dist <= levels[lo], dist**2, np.inf))


def optimal_assignment(starts, slots, objective: str = "sumsq") -> Assignment:
    """Optimal assignment of ``n`` vehicles to ``n`` slots.

    Parameters
    ----------
    starts : (n, dim) array_like, [m]
        Current vehicle positions.
    slots : (n, dim) array_like, [m]
        Slot positions (world frame).
    objective : {"sum", "sumsq", "bottleneck"}
        See the module docstring.

    Returns
    -------
    Assignment
    """
    starts, slots = _check(starts, slots)
    dist = cdist(starts, slots)  # C_ij = ||x_i - g_j||
    if objective == "sum":
        perm = _lsa(dist)
    elif objective == "sumsq":
        perm = _lsa(dist**2)
    elif objective == "bottleneck":
        perm = _bottleneck(dist)
    else:
        raise FormationError(
            f"objective: must be one of {', '.join(OBJECTIVES)}, got {objective!r}"
        )
    return _result(perm, objective, dist)


def _check_layers(layers, n: int) -> np.ndarray:
    layers = row_layers(n) if layers is None else np.asarray(layers)
    if layers.shape != (n,) or not np.issubdtype(layers.dtype, np.integer):
        raise FormationError(f"layers: need ({n},) integer layer labels, got {layers!r}")
    sizes = np.bincount(layers) if layers.min() >= 0 else np.zeros(0)
    if len(sizes) == 0 or (sizes == 0).any() or sizes[0] != 1:
        raise FormationError(
            "layers: labels must be 0..m-1, each used, with exactly one front slot (layer 0)"
        )
    return layers


def paper_assignment(starts, slots, layers=None) -> Assignment:
    """The paper's front-then-layers rule, as read in the module docstring.

    Parameters
    ----------
    starts : (n, dim) array_like, [m]
        Current (hover) vehicle positions.
    slots : (n, dim) array_like, [m]
        Slot positions (world frame).
    layers : (n,) array_like of int, optional
        Layer of each slot, 0 = the single front slot; default the row labels of the tables
        in :mod:`.slots` (``[0, 1, 1, 2, 2, 2]`` for six).

    Returns
    -------
    Assignment
        ``objective == "paper"``, ``value`` the total distance.
    """
    starts, slots = _check(starts, slots)
    n = len(starts)
    layers = _check_layers(layers, n)
    dist = cdist(starts, slots)
    between = cdist(starts, starts)
    sizes = np.bincount(layers)
    bounds = np.concatenate([[0], np.cumsum(sizes[1:])])
    slot_sets = [np.flatnonzero(layers == k) for k in range(len(sizes))]
    best, best_total = None, np.inf
    for front in range(n):  # n candidates, each O(n log n): not a per-step hot path
        perm = np.empty(n, dtype=np.intp)
        perm[front] = slot_sets[0][0]
        order = np.argsort(between[front], kind="stable")
        rest = order[order != front]
        for k in range(1, len(sizes)):
            members = rest[bounds[k - 1] : bounds[k]]
            cols = slot_sets[k]
            rows, picked = linear_sum_assignment(dist[np.ix_(members, cols)])
            perm[members[rows]] = cols[picked]
        total = dist[np.arange(n), perm].sum()
        if total < best_total:
            best, best_total = perm, total
    return _result(best, "paper", dist)


def assign(starts, slots, rule: str = "sumsq", layers=None) -> Assignment:
    """Assign vehicles to slots by ``rule``, one of :data:`RULES`.

    ``layers`` is used by the ``paper`` rule only (see :func:`paper_assignment`).
    """
    if rule == "paper":
        return paper_assignment(starts, slots, layers)
    if rule not in OBJECTIVES:
        raise FormationError(f"rule: must be one of {', '.join(RULES)}, got {rule!r}")
    return optimal_assignment(starts, slots, rule)


@dataclass(frozen=True)
class PaperRuleLoss:
    """How much longer the paper rule's total path is than the optimum over random cases.

    Attributes
    ----------
    ratios : (cases,) ndarray
        ``paper total / optimal total`` per case (``>= 1``).
    mean : float
    worst : float
    optimal_fraction : float
        Share of cases where the paper rule is optimal (ratio within 1e-9 of 1).
    """

    ratios: np.ndarray
    mean: float
    worst: float
    optimal_fraction: float


def paper_rule_loss(
    rng: np.random.Generator,
    slots,
    cases: int = 1000,
    low=(-5.0, -5.0, 0.5),
    high=(5.0, 5.0, 3.0),
    layers=None,
) -> PaperRuleLoss:
    """Measure the paper rule against the ``sum`` optimum on random start positions.

    Parameters
    ----------
    rng : numpy.random.Generator
    slots : (n, 3) array_like, [m]
        Slots in the world frame.
    cases : int
        Number of random cases.
    low, high : (3,) array_like, [m]
        Starts are drawn uniformly in the box ``[low, high]``.
    layers : (n,) array_like of int, optional
        Passed to :func:`paper_assignment`.

    Returns
    -------
    PaperRuleLoss
    """
    slots = np.asarray(slots, dtype=float)
    starts = rng.uniform(low, high, size=(cases, *slots.shape))
    ratios = np.array(
        [
            paper_assignment(s, slots, layers).total / optimal_assignment(s, slots, "sum").total
            for s in starts
        ]
    )
    return PaperRuleLoss(
        ratios=ratios,
        mean=float(ratios.mean()),
        worst=float(ratios.max()),
        optimal_fraction=float(np.mean(ratios <= 1.0 + 1e-9)),
    )
