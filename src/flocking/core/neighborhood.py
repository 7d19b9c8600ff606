"""The neighbour structure of one step, built once and shared by the law and the metrics."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


@dataclass(frozen=True)
class Neighborhood:
    """Agents' spatial index and the unordered pairs closer than ``radius``.

    Attributes
    ----------
    tree : cKDTree
        Built on the positions ``q`` (n, dim).
    i, j : (m,) ndarray of int
        Pairs with ``i < j`` and ``||q_j - q_i|| <= radius``.
    radius : float, [m]
    """

    tree: cKDTree
    i: IntArray
    j: IntArray
    radius: float

    @classmethod
    def build(cls, q: FloatArray, radius: float) -> Neighborhood:
        """Index ``q`` (n, dim) [m] and list its pairs within ``radius`` [m]."""
        tree = cKDTree(q)
        if len(q) < 2:
            e = np.empty(0, dtype=np.intp)
            return cls(tree, e, e, radius)
        pairs = tree.query_pairs(radius, output_type="ndarray")
        return cls(tree, pairs[:, 0].astype(np.intp), pairs[:, 1].astype(np.intp), radius)


def scatter_antisymmetric(i: IntArray, j: IntArray, f: FloatArray, n: int) -> FloatArray:
    """Sum pair terms into agents: ``u_i += f_ij`` and ``u_j -= f_ij``.

    Parameters
    ----------
    i, j : (m,) ndarray of int
    f : (m, dim) ndarray
        The term acting on ``i`` from ``j``; the term on ``j`` from ``i`` is ``-f``.
    n : int
        Number of agents.

    Returns
    -------
    (n, dim) ndarray
    """
    dim = f.shape[1]
    out = np.empty((n, dim))
    for c in range(dim):
        out[:, c] = np.bincount(i, weights=f[:, c], minlength=n) - np.bincount(
            j, weights=f[:, c], minlength=n
        )
    return out


def scatter_add(i: IntArray, f: FloatArray, n: int) -> FloatArray:
    """Sum rows of ``f`` (m, dim) into agents ``i`` (m,): returns (n, dim)."""
    dim = f.shape[1]
    out = np.empty((n, dim))
    for c in range(dim):
        out[:, c] = np.bincount(i, weights=f[:, c], minlength=n)
    return out
