"""Numba helpers of the kernels: one row's distances, the pieces every pair and obstacle loop
starts with.

Each sums over the coordinates in index order, as the loops that call them did inline, so a
kernel that calls them gives the same numbers to the last bit. They are inlined into their
callers by numba (``inline="always"``): called as functions, each call would pass its arrays
with their reference counts, and a pair loop through them ran several times slower. Importing
this module requires numba.
"""

from __future__ import annotations

import math

from flocking.core.compiled import kernel


@kernel(inline="always")
def sq_dist(x, a, b) -> float:
    """``||x_a - x_b||^2`` of two rows of ``x`` (n, dim) (e.g. [m^2] for positions)."""
    s2 = 0.0
    for d in range(x.shape[1]):
        y = x[a, d] - x[b, d]
        s2 += y * y
    return s2


@kernel(inline="always")
def centre_dist(q, a, centers, k) -> float:
    """``||q_a - y_k||`` [m]: agent ``a`` of ``q`` (n, dim) to the centre ``y_k`` of sphere ``k``
    of ``centers`` (m, dim)."""
    s2 = 0.0
    for d in range(q.shape[1]):
        y = q[a, d] - centers[k, d]
        s2 += y * y
    return math.sqrt(s2)


@kernel(inline="always")
def wall_height(q, a, points, normals, w) -> float:
    """``(q_a - y_w) . a_w`` [m]: agent ``a``'s signed height over the plane of wall ``w``
    (point ``points[w]``, unit normal ``normals[w]``, both (m, dim)); negative behind it."""
    h = 0.0
    for d in range(q.shape[1]):
        h += (q[a, d] - points[w, d]) * normals[w, d]
    return h


@kernel(inline="always")
def row_norm(x, a) -> float:
    """``||x_a||`` of row ``a`` of ``x`` (n, dim)."""
    s = 0.0
    for d in range(x.shape[1]):
        s += x[a, d] * x[a, d]
    return math.sqrt(s)
