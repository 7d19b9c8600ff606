"""Vectorised geometry of FMOA over all detected agent-obstacle pairs (FMOA paper Sec. 3).

The 2D tests of the paper are stated with determinants; here they are written as angle tests that
hold in 2D and 3D alike. In 2D they are the same tests: ``p`` lies strictly inside the tangent cone
(``det[d_t1, p] < 0 and det[d_t2, p] > 0``) exactly when ``p . d_q > ||p|| ||d_q|| cos(alpha)``.
In 3D the cone is the tangent cone of the danger sphere and the turn happens in the plane spanned
by ``d_q`` and the velocity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from flocking.algorithms.fmoa_cases import CONE_TOL, EDGE_TOL, ESCAPE_MARGIN, PERP_TOL
from flocking.core.geometry import cone_half_angle
from flocking.core.neighborhood import Neighborhood
from flocking.model.obstacles import Obstacles, sphere_pairs

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


@dataclass(frozen=True)
class DangerPairs:
    """Agent-obstacle pairs whose danger circle is detected, ``d' = rho - D <= r``.

    Attributes
    ----------
    agent, sphere : (m,) ndarray of int
    unit : (m, dim) ndarray
        ``d_q / rho``, from the agent towards the obstacle centre.
    rho : (m,) ndarray, [m]
    danger_radius : (m,) ndarray, [m]
        ``D = R_k + r_safe``.
    alpha : (m,) ndarray, [rad]
        Half-angle of the tangent cone, ``asin(D / rho)`` (``pi / 2`` inside the danger circle).
    """

    agent: IntArray
    sphere: IntArray
    unit: FloatArray
    rho: FloatArray
    danger_radius: FloatArray
    alpha: FloatArray

    @property
    def gap(self) -> FloatArray:
        """``d' = rho - D``, the distance to the danger circle, [m]."""
        return self.rho - self.danger_radius

    @property
    def tangent_length(self) -> FloatArray:
        """``sqrt(rho^2 - D^2)``, [m]; 0 inside the danger circle."""
        return np.sqrt(np.maximum(self.rho**2 - self.danger_radius**2, 0.0))


def danger_pairs(
    q: FloatArray,
    obstacles: Obstacles,
    r_safe: float,
    r: float,
    tree: cKDTree | None = None,
    nbrs: Neighborhood | None = None,
) -> DangerPairs:
    """All pairs with ``d' <= r``, sorted by agent.

    Parameters
    ----------
    q : (n, dim) ndarray, [m]
    r_safe : float, [m]
    r : float, [m]
        Detection range.
    tree, nbrs : optional
        See :func:`flocking.model.obstacles.sphere_pairs`.
    """
    # d' = r itself is detected: surface distances up to r + r_safe, inclusive
    agent, sphere, rho = sphere_pairs(q, obstacles, r + r_safe, tree, nbrs, inclusive=True)
    D = obstacles.radii[sphere] + r_safe
    keep = rho - D <= r
    agent, sphere, rho, D = agent[keep], sphere[keep], rho[keep], D[keep]
    unit = (obstacles.centers[sphere] - q[agent]) / np.maximum(rho, 1e-300)[:, None]
    return DangerPairs(agent, sphere, unit, rho, D, cone_half_angle(rho, D))


def in_cone(v: FloatArray, unit: FloatArray, alpha: FloatArray) -> NDArray[np.bool_]:
    """Whether vectors ``v`` (m, dim) point strictly inside cones.

    The cones have axes ``unit`` (m, dim) and half-angles ``alpha`` (m,) [rad].
    """
    norm = np.linalg.norm(v, axis=1)
    return (norm > 0) & (np.einsum("ij,ij->i", v, unit) > norm * np.cos(alpha) + CONE_TOL * norm)


def perpendicular_unit(axis: FloatArray, *candidates: FloatArray) -> FloatArray:
    """A unit vector perpendicular to ``axis`` (m, dim), in the plane of axis and a candidate.

    The first candidate whose component perpendicular to ``axis`` is not negligible is used; when
    none is, a fixed choice: in 2D ``axis`` turned counter-clockwise, in 3D the perpendicular part
    of the first coordinate axis not parallel to ``axis``. This makes the head-on case
    deterministic.
    """
    m, dim = axis.shape
    out = np.zeros((m, dim))
    todo = np.ones(m, dtype=bool)
    for cand in candidates:
        perp = cand - np.einsum("ij,ij->i", cand, axis)[:, None] * axis
        norm = np.linalg.norm(perp, axis=1)
        cand_norm = np.linalg.norm(cand, axis=1)
        ok = todo & (norm > PERP_TOL * np.maximum(cand_norm, 1e-300)) & (cand_norm > 0)
        out[ok] = perp[ok] / norm[ok, None]
        todo &= ~ok
    if todo.any():
        if dim == 2:
            a = axis[todo]
            out[todo] = np.stack([-a[:, 1], a[:, 0]], axis=1)
        else:
            a = axis[todo]
            e = np.zeros_like(a)
            pick = np.argmin(np.abs(a), axis=1)
            e[np.arange(len(a)), pick] = 1.0
            perp = e - np.einsum("ij,ij->i", e, a)[:, None] * a
            out[todo] = perp / np.linalg.norm(perp, axis=1, keepdims=True)
    return out


def first_per_agent(agent: IntArray, key: FloatArray, mask: NDArray[np.bool_], n: int) -> IntArray:
    """Index of the pair with the smallest ``key`` among ``mask`` for each agent; -1 where none."""
    sel = np.flatnonzero(mask)
    out = np.full(n, -1, dtype=np.intp)
    if len(sel) == 0:
        return out
    order = sel[np.lexsort((key[sel], agent[sel]))]
    ag = agent[order]
    first = np.ones(len(order), dtype=bool)
    first[1:] = ag[1:] != ag[:-1]
    out[ag[first]] = order[first]
    return out


def escape_cones(
    direction: FloatArray,
    e1: FloatArray,
    agents: IntArray,
    pairs: DangerPairs,
    margin: float = ESCAPE_MARGIN,
) -> tuple[FloatArray, NDArray[np.bool_]]:
    """Turn directions out of every detected danger cone, always away from ``e1``.

    Each agent turns in the plane of ``e1`` (the axis of the cone it is avoiding) and its current
    direction; every other cone meets that plane in an angular interval (or not at all). The
    direction is rotated, always in the same sense, to the far edge of any interval that contains
    it, until none does. This is how a turn is kept from heading into a second danger region,
    including overlapping and touching obstacles.

    Parameters
    ----------
    direction : (k, dim) ndarray
        Unit directions of the turned agents.
    e1 : (k, dim) ndarray
        Unit axis of each agent's governing cone.
    agents : (k,) ndarray of int
        Agent index of each row (unique).
    pairs : DangerPairs

    Returns
    -------
    direction : (k, dim) ndarray
        Unit directions, outside every cone unless the agent is surrounded.
    blocked : (k,) bool ndarray
        True where every direction in the plane is inside some cone (the agent is surrounded).
    """
    k = len(agents)
    if k == 0:
        return direction, np.zeros(0, dtype=bool)
    e2 = perpendicular_unit(e1, direction)
    row_of_agent = np.full(int(agents.max()) + 1, -1, dtype=np.intp)
    row_of_agent[agents] = np.arange(k)
    sel = np.flatnonzero(pairs.agent <= agents.max())
    sel = sel[row_of_agent[pairs.agent[sel]] >= 0]
    row = row_of_agent[pairs.agent[sel]]
    c = pairs.unit[sel]
    A = np.einsum("ij,ij->i", c, e1[row])
    B = np.einsum("ij,ij->i", c, e2[row])
    M = np.hypot(A, B)
    cos_a = np.cos(pairs.alpha[sel])
    meets = cos_a < M
    center = np.arctan2(B, A)
    half = np.arccos(np.clip(cos_a / np.maximum(M, 1e-300), -1.0, 1.0))
    row, center, half = row[meets], center[meets], half[meets]

    theta = np.arctan2(np.einsum("ij,ij->i", direction, e2), np.einsum("ij,ij->i", direction, e1))
    turned = np.zeros(k)
    blocked = np.zeros(k, dtype=bool)
    for _ in range(len(center) + 1):
        offset = np.angle(np.exp(1j * (theta[row] - center)))
        inside = np.abs(offset) < half - EDGE_TOL
        if not inside.any():
            break
        need = np.zeros(k)
        np.maximum.at(need, row[inside], (half - offset)[inside] + margin)
        theta = theta + need
        turned += need
        blocked |= turned >= 2.0 * np.pi
        if blocked.all():
            break
    out = np.cos(theta)[:, None] * e1 + np.sin(theta)[:, None] * e2
    return np.where(blocked[:, None], direction, out), blocked


def subset(pairs: DangerPairs, keep: NDArray[np.bool_]) -> DangerPairs:
    """The pairs where ``keep`` (m,) holds."""
    return DangerPairs(
        pairs.agent[keep],
        pairs.sphere[keep],
        pairs.unit[keep],
        pairs.rho[keep],
        pairs.danger_radius[keep],
        pairs.alpha[keep],
    )


def escape_nearest_first(
    direction: FloatArray,
    e1: FloatArray,
    agents: IntArray,
    pairs: DangerPairs,
    r: float,
) -> FloatArray:
    """:func:`escape_cones`, and for an agent whose detected cones cover every direction, the same
    with only the nearer danger circles (gap below ``r / 2``, ``r / 4``, then 0); an agent that is
    still surrounded heads straight away from the obstacle it is avoiding (``-e1``).

    Parameters
    ----------
    direction, e1 : (k, dim) ndarray
    agents : (k,) ndarray of int
    pairs : DangerPairs
    r : float, [m]
        Detection range.

    Returns
    -------
    (k, dim) ndarray
        Unit directions.
    """
    out, blocked = escape_cones(direction, e1, agents, pairs)
    for limit in (0.5 * r, 0.25 * r, 0.0):
        if not blocked.any():
            return out
        rows = np.flatnonzero(blocked)
        near = subset(pairs, pairs.gap <= limit)
        out[rows], blocked_rows = escape_cones(direction[rows], e1[rows], agents[rows], near)
        blocked[rows] = blocked_rows
    out[blocked] = -e1[blocked]
    return out
