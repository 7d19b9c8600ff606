"""Obstacles as arrays, and their beta-agents (Olfati-Saber 2006, Sec. VII; FMOA paper eq. 4).

Spheres (circles in 2D) have centres ``y_k`` and radii ``R_k``; walls are hyperplanes through a
point ``y_k`` with a unit normal ``a_k`` pointing into the free side.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import cast

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from flocking.core.neighborhood import Neighborhood

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]


@dataclass(frozen=True)
class Obstacles:
    """Spheres and walls.

    Attributes
    ----------
    centers : (m, dim) ndarray, [m]
    radii : (m,) ndarray, [m]
    wall_points : (w, dim) ndarray, [m]
        A point on each wall's hyperplane.
    wall_normals : (w, dim) ndarray
        Unit normals, pointing away from the wall into the free half-space.
    """

    centers: FloatArray
    radii: FloatArray
    wall_points: FloatArray
    wall_normals: FloatArray

    @classmethod
    def none(cls, dim: int = 2) -> Obstacles:
        """No obstacle in ``dim`` dimensions (empty arrays of the right shapes).

        Parameters
        ----------
        dim : int
            Space dimension.

        Returns
        -------
        Obstacles
            ``centers`` (0, dim), ``radii`` (0,), ``wall_points`` and ``wall_normals`` (0, dim).
        """
        return cls(np.zeros((0, dim)), np.zeros(0), np.zeros((0, dim)), np.zeros((0, dim)))

    @classmethod
    def from_lists(
        cls,
        dim: int,
        spheres: list[tuple[list[float], float]] | None = None,
        walls: list[tuple[list[float], list[float]]] | None = None,
    ) -> Obstacles:
        """Build from ``[(centre, radius), ...]`` and ``[(point, normal), ...]`` (unit normals)."""
        spheres = spheres or []
        walls = walls or []
        centers = np.array([c for c, _ in spheres], dtype=float).reshape(-1, dim)
        radii = np.array([r for _, r in spheres], dtype=float).reshape(-1)
        points = np.array([pt for pt, _ in walls], dtype=float).reshape(-1, dim)
        normals = np.array([nv for _, nv in walls], dtype=float).reshape(-1, dim)
        if len(normals):
            normals = normals / np.linalg.norm(normals, axis=1, keepdims=True)
        return cls(centers, radii, points, normals)

    def same_as(self, other: Obstacles) -> bool:
        """Every sphere and wall equal to ``other``'s, element for element."""
        return all(
            np.array_equal(getattr(self, f.name), getattr(other, f.name)) for f in fields(self)
        )

    @property
    def n_spheres(self) -> int:
        """Number of spheres m."""
        return self.radii.shape[0]

    @property
    def n_walls(self) -> int:
        """Number of walls w."""
        return self.wall_normals.shape[0]

    def clearance(self, q: FloatArray) -> FloatArray:
        """Distance from each agent to the nearest obstacle surface; negative inside.

        Parameters
        ----------
        q : (..., n, dim) ndarray, [m]

        Returns
        -------
        (..., n) ndarray, [m]; ``+inf`` when there are no obstacles.
        """
        out = np.full(q.shape[:-1], np.inf)
        if self.n_spheres:
            # a dense (n, m) block is fine for metrics on few obstacles; chunk over time
            for k in range(self.n_spheres):
                dist = np.linalg.norm(q - self.centers[k], axis=-1) - self.radii[k]
                np.minimum(out, dist, out=out)
        for k in range(self.n_walls):
            dist = (q - self.wall_points[k]) @ self.wall_normals[k]
            np.minimum(out, dist, out=out)
        return out


def near_clearance(
    q: FloatArray,
    obstacles: Obstacles,
    reach: float,
    tree: cKDTree | None = None,
    nbrs: Neighborhood | None = None,
) -> FloatArray:
    """Clearance of each agent to the obstacles within ``reach`` of it, ``inf`` when none is.

    Parameters
    ----------
    q : (n, dim) ndarray, [m]
    reach : float, [m]

    Returns
    -------
    (n,) ndarray, [m]; negative inside an obstacle.
    """
    out = np.full(len(q), np.inf)
    i, k, dist = sphere_pairs(q, obstacles, reach, tree, nbrs)
    np.minimum.at(out, i, dist - obstacles.radii[k])
    for w in range(obstacles.n_walls):
        np.minimum(out, (q - obstacles.wall_points[w]) @ obstacles.wall_normals[w], out=out)
    return out


@dataclass(frozen=True)
class BetaAgents:
    """Beta-agents: the projection of agent ``i`` on an obstacle surface, one row per pair.

    Attributes
    ----------
    agent : (m,) ndarray of int
        Index ``i`` of the alpha-agent of each pair.
    obstacle : (m,) ndarray of int
        Sphere index ``k``, or ``n_spheres + w`` for wall ``w``.
    q_hat : (m, dim) ndarray, [m]
    p_hat : (m, dim) ndarray, [m/s]
    """

    agent: IntArray
    obstacle: IntArray
    q_hat: FloatArray
    p_hat: FloatArray


def sphere_pairs(
    q: FloatArray,
    obstacles: Obstacles,
    reach: float,
    tree: cKDTree | None = None,
    nbrs: Neighborhood | None = None,
    inclusive: bool = False,
) -> tuple[IntArray, IntArray, FloatArray]:
    """Agent-sphere pairs whose surface distance is below ``reach`` (or equal, ``inclusive``).

    Parameters
    ----------
    q : (n, dim) ndarray, [m]
    reach : float, [m]
        Maximum distance from the agent to the sphere surface.
    tree : cKDTree, optional
        A tree already built on ``q``.
    nbrs : Neighborhood, optional
        When it lists agent-sphere candidates covering ``reach`` (Verlet lists), they are
        filtered instead of searching a tree.

    Returns
    -------
    agent, sphere : (m,) int ndarrays
        Sorted by agent, then sphere.
    centre_distance : (m,) ndarray, [m]
        ``||q_i - y_k||``.
    """
    if obstacles.n_spheres == 0 or len(q) == 0:
        e = np.empty(0, dtype=np.intp)
        return e, e, np.empty(0)
    if nbrs is not None and nbrs.has_sphere_candidates(reach):
        # has_sphere_candidates: both lists are there
        i, k = cast(IntArray, nbrs.sphere_agent), cast(IntArray, nbrs.sphere_index)
        dist = np.linalg.norm(q[i] - obstacles.centers[k], axis=1)
        gap = dist - obstacles.radii[k]
        keep = gap <= reach if inclusive else gap < reach
        return i[keep], k[keep], dist[keep]
    if tree is None and nbrs is not None:
        tree = nbrs.tree
    tree = cKDTree(q) if tree is None else tree
    obs_tree = cKDTree(obstacles.centers)
    sdm = tree.sparse_distance_matrix(
        obs_tree, reach + float(obstacles.radii.max()), output_type="ndarray"
    )
    i = sdm["i"].astype(np.intp)
    k = sdm["j"].astype(np.intp)
    dist = sdm["v"]
    gap = dist - obstacles.radii[k]
    keep = gap <= reach if inclusive else gap < reach
    order = np.lexsort((k[keep], i[keep]))
    return i[keep][order], k[keep][order], dist[keep][order]


def beta_agents(
    q: FloatArray,
    p: FloatArray,
    obstacles: Obstacles,
    r_prime: float,
    tree: cKDTree | None = None,
    nbrs: Neighborhood | None = None,
) -> BetaAgents:
    """Beta-agents within ``r_prime`` of each alpha-agent (the neighbour set ``N_i^beta``).

    Spheres, FMOA paper eq. (4): ``mu = R_k / ||q_i - y_k||``,
    ``a_k = (q_i - y_k) / ||q_i - y_k||``,
    ``P = I - a_k a_k^T``, ``q_hat = mu q_i + (1 - mu) y_k``, ``p_hat = mu P p_i``.
    Walls (Olfati-Saber eq. 60): ``P = I - a_k a_k^T``, ``q_hat = P q_i + (I - P) y_k``,
    ``p_hat = P p_i``.

    Parameters
    ----------
    q : (n, dim) ndarray, [m]
    p : (n, dim) ndarray, [m/s]
    r_prime : float, [m]
        Interaction range with obstacles, ``||q_hat - q_i|| < r'``.
    tree, nbrs : optional
        See :func:`sphere_pairs`.
    """
    i, k, dist = sphere_pairs(q, obstacles, r_prime, tree, nbrs)
    qi, pi = q[i], p[i]
    y = obstacles.centers[k]
    mu = obstacles.radii[k] / dist
    a = (qi - y) / dist[:, None]
    q_hat = mu[:, None] * qi + (1.0 - mu)[:, None] * y
    # P p = p - a (a . p)
    p_hat = mu[:, None] * (pi - a * np.einsum("ij,ij->i", a, pi)[:, None])

    if obstacles.n_walls:
        # signed distance of every agent to every wall, (w, n); walls are few
        sd = (
            obstacles.wall_normals @ q.T
            - np.einsum("wd,wd->w", obstacles.wall_normals, obstacles.wall_points)[:, None]
        )
        w_idx, a_idx = np.nonzero(np.abs(sd) < r_prime)
        nrm = obstacles.wall_normals[w_idx]
        qa, pa = q[a_idx], p[a_idx]
        # q_hat = P q + (I - P) y = q - a a.(q - y)
        qh_w = qa - nrm * sd[w_idx, a_idx][:, None]
        ph_w = pa - nrm * np.einsum("ij,ij->i", nrm, pa)[:, None]
        i = np.concatenate([i, a_idx.astype(np.intp)])
        k = np.concatenate([k, (obstacles.n_spheres + w_idx).astype(np.intp)])
        q_hat = np.concatenate([q_hat, qh_w])
        p_hat = np.concatenate([p_hat, ph_w])
    return BetaAgents(i, k, q_hat, p_hat)
