"""When a flock has formed and when a run has settled: one definition for every algorithm.

A frame is *formed* when every agent has a neighbour ``j`` with ``| ||q_j - q_i|| - d | <= delta_d``
and ``||p_j - p_i|| <= delta_v`` (the FMOA paper, Sec. 3). A frame is *settled* when it is formed,
the neighbour graph (range ``r``) is one connected component, every velocity is within
``speed_tol`` of the destination's, and the flock's centre is within ``radius`` of it. The run
settles at the start of the last unbroken stretch of settled frames, provided that stretch lasts at
least ``hold`` seconds; the flocking path length is the distance travelled up to that time.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import csr_array
from scipy.sparse.csgraph import connected_components

from flocking.core.neighborhood import Neighborhood

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class SettleRule:
    """Tolerances of the formed and settled tests.

    Attributes
    ----------
    d : float, [m]
        Lattice distance.
    r : float, [m]
        Neighbour range for connectivity.
    delta_d : float, [m]
        Tolerance on the distance to a lattice neighbour.
    delta_v : float, [m/s]
        Tolerance on the velocity difference to that neighbour.
    speed_tol : float, [m/s]
        Largest ``||p_i - p_r||`` of a settled flock.
    radius : float, [m]
        Largest distance from the flock's centre to the destination.
    hold : float, [s]
        How long the settled condition must hold.
    """

    d: float = 7.0
    r: float = 8.8
    delta_d: float = 1.0
    delta_v: float = 0.5
    speed_tol: float = 0.5
    radius: float = 7.0
    hold: float = 5.0


def formed_agents(
    q: FloatArray,
    p: FloatArray,
    nbrs: Neighborhood,
    d: float,
    delta_d: float,
    delta_v: float,
) -> NDArray[np.bool_]:
    """Per-agent flocking-formed status.

    Parameters
    ----------
    q : (n, dim) ndarray, [m]
    p : (n, dim) ndarray, [m/s]
    nbrs : Neighborhood
        Pairs within ``nbrs.radius`` (or a superset: only pairs within it count).

    Returns
    -------
    (n,) bool ndarray
        True where some neighbour is at ``d +- delta_d`` with velocity within ``delta_v``.
    """
    return formed_numpy(q, p, nbrs, d, delta_d, delta_v)


def formed_numpy(
    q: FloatArray, p: FloatArray, nbrs: Neighborhood, d: float, delta_d: float, delta_v: float
) -> NDArray[np.bool_]:
    """The numpy reference of :func:`formed_agents`."""
    i, j = nbrs.i, nbrs.j
    out = np.zeros(len(q), dtype=bool)
    dist = np.linalg.norm(q[j] - q[i], axis=1)
    dv = np.linalg.norm(p[j] - p[i], axis=1)
    ok = (np.abs(dist - d) <= delta_d) & (dv <= delta_v)
    if not nbrs.exact:
        ok &= dist <= nbrs.radius
    out[i[ok]] = True
    out[j[ok]] = True
    return out


def component_labels(n: int, nbrs: Neighborhood) -> tuple[int, NDArray[np.int32]]:
    """Connected components of the neighbour graph: (count, labels (n,)).

    Each pair is one edge of a directed graph, built straight into CSR; its weakly connected
    components are the undirected graph's (called for every recorded frame of a run: this
    skips scipy's COO conversion and the symmetric copy of the undirected path).
    """
    i = np.asarray(nbrs.i, dtype=np.intp)
    order = np.argsort(i, kind="stable")
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(i, minlength=n), out=indptr[1:])
    indices = np.asarray(nbrs.j, dtype=np.int64)[order]
    g = csr_array((np.ones(len(i)), indices, indptr), shape=(n, n))
    return connected_components(g, directed=True, connection="weak")


def largest_component_share(n: int, nbrs: Neighborhood) -> float:
    """Share of agents in the largest connected component, in (0, 1]."""
    if n == 0:
        return 0.0
    _, labels = component_labels(n, nbrs)
    return float(np.bincount(labels).max() / n)


def target_reached(
    q: FloatArray, p: FloatArray, q_r: FloatArray, p_r: FloatArray, rule: SettleRule
) -> bool:
    """The destination part of the settled test: the flock's centre within ``rule.radius`` of
    ``q_r`` and every ``||p_i - p_r|| <= rule.speed_tol``; O(n), no neighbour search. With one
    destination per agent (a formation), every agent within ``rule.radius`` of its own.

    Parameters
    ----------
    q, p : (n, dim) ndarray, [m], [m/s]
    q_r, p_r : (dim,) or (n, dim) ndarray, [m], [m/s]
    """
    if np.ndim(q_r) == 2:
        if np.max(np.linalg.norm(q - q_r, axis=1)) > rule.radius:
            return False
    elif np.linalg.norm(q.mean(axis=0) - q_r) > rule.radius:
        return False
    return not np.max(np.linalg.norm(p - p_r, axis=1)) > rule.speed_tol


def settled_frame(
    q: FloatArray,
    p: FloatArray,
    q_r: FloatArray | None,
    p_r: FloatArray | None,
    rule: SettleRule,
    nbrs: Neighborhood | None = None,
) -> bool:
    """Whether one frame meets the settled condition (see the module docstring).

    Parameters
    ----------
    q, p : (n, dim) ndarray, [m], [m/s]
    q_r, p_r : (dim,) ndarray or None
        The destination; without one, only formed and connected are required.
    nbrs : Neighborhood, optional
        Pairs within ``max(r, d + delta_d)``; built when not given.
    """
    # q_r and p_r are given together (see the docstring)
    if q_r is not None and not target_reached(q, p, q_r, cast(FloatArray, p_r), rule):
        return False
    if nbrs is None:
        nbrs = Neighborhood.build(q, max(rule.r, rule.d + rule.delta_d))
    if not formed_agents(q, p, nbrs, rule.d, rule.delta_d, rule.delta_v).all():
        return False
    return largest_component_share(len(q), nbrs) == 1.0


def settle_index(settled: NDArray[np.bool_], t: FloatArray, hold: float) -> int | None:
    """Index of the frame where the run settled, or None.

    Parameters
    ----------
    settled : (T,) bool ndarray
        :func:`settled_frame` of each recorded frame.
    t : (T,) ndarray, [s]
    hold : float, [s]

    Returns
    -------
    int or None
        Start of the last unbroken run of True that reaches the last frame and lasts ``>= hold``.
    """
    if len(settled) == 0 or not settled[-1]:
        return None
    false_idx = np.flatnonzero(~settled)
    start = int(false_idx[-1] + 1) if len(false_idx) else 0
    return start if t[-1] - t[start] >= hold - 1e-9 else None
