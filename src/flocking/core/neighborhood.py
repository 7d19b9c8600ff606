"""The neighbour structure of one step, built once and shared by the law and the metrics.

Two ways to get one:

- :meth:`Neighborhood.build`: a k-d tree on the positions and the exact pairs within a radius;
- :class:`VerletCache`: Verlet lists kept between steps by the simulation loop. Pairs are listed
  within ``radius + skin`` (and agent-sphere candidates within ``reach + skin`` of the sphere
  surface) and kept until some agent has moved more than ``skin / 2`` since they were listed, so
  they always contain every pair within ``radius``. Users of the pairs test the distance.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import cast

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

# build options that make cKDTree's construction about twice as fast on flocks (measured)
TREE_OPTIONS = {"balanced_tree": False, "compact_nodes": False}


@dataclass(frozen=True)
class Neighborhood:
    """Agents' spatial index and the unordered pairs closer than ``radius``.

    Attributes
    ----------
    tree : cKDTree or None
        Built on the positions ``q`` (n, dim); None for Verlet lists (the tree would be stale).
    i, j : (m,) ndarray of int
        Pairs with ``i < j`` and ``||q_j - q_i|| <= radius``; when ``exact`` is False, a superset
        of them (pairs farther apart are included and must be skipped by a distance test).
    radius : float, [m]
    exact : bool
        Whether ``(i, j)`` are exactly the pairs within ``radius``.
    sphere_agent, sphere_index : (s,) ndarray of int or None
        Candidate agent-sphere pairs, sorted by agent then sphere: a superset of those with
        ``||q_i - y_k|| - R_k < sphere_reach``. None when not listed (use ``tree``).
    sphere_reach : float, [m]
    """

    tree: cKDTree | None
    i: IntArray
    j: IntArray
    radius: float
    exact: bool = True
    sphere_agent: IntArray | None = None
    sphere_index: IntArray | None = None
    sphere_reach: float = 0.0

    @classmethod
    def build(cls, q: FloatArray, radius: float) -> Neighborhood:
        """Index ``q`` (n, dim) [m] and list its pairs within ``radius`` [m]."""
        tree = cKDTree(q)
        if len(q) < 2:
            e = np.empty(0, dtype=np.intp)
            return cls(tree, e, e, radius)
        pairs = tree.query_pairs(radius, output_type="ndarray")
        return cls(tree, pairs[:, 0].astype(np.intp), pairs[:, 1].astype(np.intp), radius)

    def has_sphere_candidates(self, reach: float) -> bool:
        """Whether the listed agent-sphere candidates cover surface distances below ``reach``."""
        return self.sphere_agent is not None and reach <= self.sphere_reach

    def exact_pairs(self, q: FloatArray, radius: float) -> Neighborhood:
        """The exact pairs within ``radius <= self.radius`` [m] at positions ``q`` (n, dim)."""
        if self.exact and radius == self.radius:
            return self
        if radius > self.radius:
            raise ValueError(f"radius {radius} exceeds the listed {self.radius}")
        diff = q[self.j] - q[self.i]
        keep = np.einsum("ij,ij->i", diff, diff) <= radius * radius
        return Neighborhood(self.tree, self.i[keep], self.j[keep], radius)


def candidate_spheres(
    tree: cKDTree, centers: FloatArray, radii: FloatArray, reach: float
) -> tuple[IntArray, IntArray]:
    """Agent-sphere pairs with ``||q_i - y_k|| - R_k < reach``, sorted by agent then sphere.

    Parameters
    ----------
    tree : cKDTree
        On the agents' positions (n, dim) [m].
    centers : (m, dim) ndarray, [m]
    radii : (m,) ndarray, [m]
    reach : float, [m]
    """
    if len(radii) == 0 or tree.n == 0:
        e = np.empty(0, dtype=np.intp)
        return e, e
    sdm = tree.sparse_distance_matrix(
        cKDTree(centers), reach + float(radii.max()), output_type="ndarray"
    )
    i = sdm["i"].astype(np.intp)
    k = sdm["j"].astype(np.intp)
    keep = sdm["v"] - radii[k] < reach
    i, k = i[keep], k[keep]
    order = np.lexsort((k, i))
    return i[order], k[order]


@dataclass
class VerletCache:
    """Verlet lists reused between steps while they are valid; owned by the simulation loop.

    The lists are rebuilt when some agent has moved more than ``skin / 2`` since the last build
    (then no pair can have come from beyond ``radius + skin`` to within ``radius``, nor an agent
    from beyond ``sphere_reach + skin`` of a sphere to within ``sphere_reach``), or when the
    number of agents changes.

    Attributes
    ----------
    radius : float, [m]
        Agent-agent range the lists must cover.
    skin : float, [m]
        Extra range listed; 0 rebuilds at every step.
    sphere_reach : float, [m]
        Surface distance the agent-sphere candidates must cover.
    compiled : bool
        Compute the rebuild test with the numba kernel (the law's backend decides; the result is
        the same).
    rebuilds : int
        How many times the lists were built (a diagnostic).
    """

    radius: float
    skin: float = 1.0
    sphere_reach: float = 0.0
    compiled: bool = False
    rebuilds: int = 0
    _q_ref: FloatArray | None = field(default=None, repr=False)
    _nbrs: Neighborhood | None = field(default=None, repr=False)
    _spheres: tuple[FloatArray, FloatArray | None] | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.skin) and self.skin >= 0):
            raise ValueError(f"skin must be >= 0, got {self.skin}")

    @property
    def reference_positions(self) -> FloatArray | None:
        """Positions (n, dim) [m] at the last build (None before the first); not to be changed."""
        return self._q_ref

    def needs_rebuild(self, q: FloatArray) -> bool:
        """Whether the lists built at the last reference positions may miss a pair at ``q``."""
        if self._q_ref is None or self._q_ref.shape != q.shape:
            return True
        if self.skin == 0:
            return not np.array_equal(q, self._q_ref)
        return max_sq_displacement(q, self._q_ref, self.compiled) > (0.5 * self.skin) ** 2

    def get(
        self, q: FloatArray, centers: FloatArray | None = None, radii: FloatArray | None = None
    ) -> Neighborhood:
        """The lists valid at positions ``q`` (n, dim) [m], rebuilt if needed.

        Parameters
        ----------
        q : (n, dim) ndarray, [m]
        centers : (m, dim) ndarray, [m], optional
            Sphere centres; must be the same obstacles at every call.
        radii : (m,) ndarray, [m], optional
        """
        same_spheres = (centers is None and self._spheres is None) or (
            self._spheres is not None and centers is self._spheres[0] and radii is self._spheres[1]
        )
        if self._nbrs is not None and same_spheres and not self.needs_rebuild(q):
            return self._nbrs
        self._q_ref = np.array(q, dtype=np.float64, copy=True)
        self._spheres = None if centers is None else (centers, radii)
        self.rebuilds += 1
        reach = self.radius + self.skin
        tree = cKDTree(self._q_ref, **TREE_OPTIONS)
        if len(q) >= 2:
            pairs = tree.query_pairs(reach, output_type="ndarray").astype(np.intp)
        else:
            pairs = np.empty((0, 2), dtype=np.intp)
        sa = sk = None
        if centers is not None:
            # radii come with the centres (see the docstring)
            sa, sk = candidate_spheres(
                tree, centers, cast(FloatArray, radii), self.sphere_reach + self.skin
            )
        self._nbrs = Neighborhood(
            None,
            np.ascontiguousarray(pairs[:, 0]),
            np.ascontiguousarray(pairs[:, 1]),
            self.radius,
            exact=False,
            sphere_agent=sa,
            sphere_index=sk,
            sphere_reach=self.sphere_reach,
        )
        return self._nbrs


def max_sq_displacement(q: FloatArray, q_ref: FloatArray, compiled: bool = False) -> float:
    """``max_i ||q_i - q_ref_i||^2`` [m^2] over agents, (n, dim) each; ``compiled`` uses the
    numba kernel for large ``n``."""
    if compiled and len(q) > 256:
        from flocking.core.kernels import max_sq_displacement as kernel

        return float(kernel(q, q_ref))
    diff = q - q_ref
    return float(np.einsum("ij,ij->i", diff, diff).max()) if len(q) else 0.0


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
