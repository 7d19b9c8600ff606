"""Geometry of an agent and a circular (spherical) danger region: FMOA paper Sec. 3, Figure 2.

For an agent at ``q`` and an obstacle with centre ``y`` and radius ``R``: the danger radius is
``D = R + r_safe``, ``d_q = y - q``, ``rho = ||d_q||``. The two tangents from ``q`` to the danger
circle make the half-angle ``alpha = asin(D / rho)`` with ``d_q`` and have length
``sqrt(rho^2 - D^2)``. In 2D ``d_t1`` is ``d_q`` turned counter-clockwise by ``alpha`` and ``d_t2``
clockwise (the reading of eq. 9 in which ``det[d_t1, p] < 0 and det[d_t2, p] > 0`` says that ``p``
lies inside the cone between them).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def det2(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """``det[a, b] = a_x b_y - a_y b_x`` along the last axis (eq. 5); > 0 when b is ccw of a."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def rotate2(v: ArrayLike, angle: ArrayLike) -> FloatArray:
    """Rotate 2D vectors ``v`` (..., 2) counter-clockwise by ``angle`` (...,) [rad]."""
    v = np.asarray(v, dtype=float)
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]], axis=-1)


def cone_half_angle(rho: ArrayLike, danger_radius: ArrayLike) -> FloatArray:
    """``alpha = asin(D / rho)`` [rad]; ``pi / 2`` for an agent on or inside the danger circle."""
    rho = np.asarray(rho, dtype=float)
    ratio = np.clip(np.asarray(danger_radius, dtype=float) / np.maximum(rho, 1e-300), 0.0, 1.0)
    return np.arcsin(ratio)


def tangent_vectors(
    q: ArrayLike, center: ArrayLike, danger_radius: ArrayLike
) -> tuple[FloatArray, FloatArray]:
    """The tangent vectors ``d_t1`` (ccw) and ``d_t2`` (cw) from agents to danger circles, 2D.

    Parameters
    ----------
    q : (..., 2) array_like, [m]
    center : (..., 2) array_like, [m]
    danger_radius : (...,) array_like, [m]
        ``D = R + r_safe``; agents must lie outside (``rho > D``).

    Returns
    -------
    d_t1, d_t2 : (..., 2) ndarray, [m]
        From the agent to the two tangent points; each of length ``sqrt(rho^2 - D^2)``.
    """
    d_q = np.asarray(center, dtype=float) - np.asarray(q, dtype=float)
    rho = np.linalg.norm(d_q, axis=-1)
    D = np.asarray(danger_radius, dtype=float)
    alpha = cone_half_angle(rho, D)
    length = np.sqrt(np.maximum(rho * rho - D * D, 0.0))
    unit = d_q / rho[..., None]
    return (
        rotate2(unit, alpha) * length[..., None],
        rotate2(unit, -alpha) * length[..., None],
    )


def ray_hits_disc_after(
    origin_to_center: FloatArray, direction: FloatArray, radius: FloatArray
) -> FloatArray:
    """Distance along a ray to its first crossing of a sphere's surface; ``inf`` when it misses.

    Parameters
    ----------
    origin_to_center : (m, dim) ndarray, [m]
        ``y - q``.
    direction : (m, dim) ndarray
        Unit ray directions.
    radius : (m,) ndarray, [m]
    """
    b = np.einsum("ij,ij->i", origin_to_center, direction)
    c = np.einsum("ij,ij->i", origin_to_center, origin_to_center) - radius * radius
    disc = b * b - c
    hit = np.where(disc >= 0, b - np.sqrt(np.maximum(disc, 0.0)), np.inf)
    return np.where(c <= 0, 0.0, np.where(hit >= 0, hit, np.inf))
