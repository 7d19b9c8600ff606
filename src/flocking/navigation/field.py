"""A navigation function over the free space: the cost-weighted distance to a destination on a grid.

The grid covers a box with square cells of side ``h``. A cell is *free* when its centre is farther
than ``clearance`` from every obstacle (the obstacles grown by the law's clearance). Neighbouring
free cells (8 in 2D, 26 in 3D) are joined by an edge of weight

    w(u, v) = |x_u - x_v| (c_u + c_v) / 2,   c = 1 + k exp(-(dist - clearance) / s),

where ``dist`` is the distance from the cell centre to the nearest obstacle: the cost ``c`` keeps
paths away from obstacles. ``D`` is the shortest-path (Dijkstra) distance from every free cell to
the destination's cell, computed once per plan with :func:`scipy.sparse.csgraph.dijkstra`.

No local minimum by construction: every reachable free cell ``u`` other than the destination has
a neighbour ``v`` on a shortest path with ``D_v = D_u - w(u, v) < D_u`` (weights are positive), so
following :attr:`NavigationField.successor` from any reachable cell ends at the destination.
"""

from __future__ import annotations

import functools
import itertools
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from flocking.model.obstacles import Obstacles

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

#: bytes of working memory per cell and neighbour offset while the graph is built (the edge
#: arrays: two int64 ends, a float64 weight, and the CSR copy), besides :data:`BYTES_PER_CELL`
BYTES_PER_EDGE = 40
#: segment-sphere pairs of :func:`segment_clearance` per vectorised chunk (memory ~ 100 B each)
_PAIRS_PER_CHUNK = 1 << 20
#: bytes per cell of the fields kept (distances, successor, nearest free cell, masks)
BYTES_PER_CELL = 64


class PlanError(ValueError):
    """A plan that cannot be made (the destination in no free cell, a grid too large)."""


@dataclass(frozen=True)
class Grid:
    """A box of square cells.

    Attributes
    ----------
    lo : (dim,) ndarray, [m]
        Lower corner of the box (the outer edge of cell 0).
    h : float, [m]
        Cell side.
    shape : tuple of int
        Cells along each axis.
    """

    lo: FloatArray
    h: float
    shape: tuple[int, ...]

    @classmethod
    def covering(cls, lo, hi, h: float) -> Grid:
        """The grid of cell side ``h`` [m] whose box contains the box ``[lo, hi]`` [m]."""
        lo = np.asarray(lo, float)
        hi = np.asarray(hi, float)
        shape = tuple(int(k) for k in np.maximum(np.ceil((hi - lo) / h), 1))
        return cls(lo, float(h), shape)

    @property
    def dim(self) -> int:
        """Space dimension."""
        return len(self.shape)

    @property
    def size(self) -> int:
        """Number of cells."""
        return int(np.prod(self.shape, dtype=np.int64))

    @property
    def offsets(self) -> IntArray:
        """Neighbour offsets, (3^dim - 1, dim): every cell sharing a face, edge or corner."""
        return np.array(
            [o for o in itertools.product((-1, 0, 1), repeat=self.dim) if any(o)], dtype=np.intp
        )

    def memory_bytes(self) -> int:
        """Estimated peak memory of a plan on this grid, [bytes]: the fields, the graph, and
        the pointer-jumping tables of line of sight (one int64 per cell and power of two up to
        the longest path, :mod:`flocking.navigation.sight`)."""
        levels = int(np.ceil(np.log2(max(self.size, 2)))) + 1
        return self.size * (BYTES_PER_CELL + BYTES_PER_EDGE * (3**self.dim - 1) + 8 * levels)

    def centres(self) -> FloatArray:
        """Cell centres, (size, dim), [m], in C order of ``shape``."""
        axes = [self.lo[k] + (np.arange(n) + 0.5) * self.h for k, n in enumerate(self.shape)]
        return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, self.dim)

    def cell_of(self, x: FloatArray) -> IntArray:
        """Flat index of the cell holding each point of ``x`` (..., dim) [m], clipped to the box."""
        idx = np.floor((np.asarray(x, float) - self.lo) / self.h).astype(np.intp)
        np.clip(idx, 0, np.asarray(self.shape) - 1, out=idx)
        return idx @ self._strides

    @functools.cached_property
    def _strides(self) -> IntArray:
        """C-order strides of ``shape`` in cells, (dim,)."""
        return np.array(
            [int(np.prod(self.shape[k + 1 :], dtype=np.int64)) for k in range(self.dim)],
            dtype=np.intp,
        )

    def centre_of(self, cell: IntArray) -> FloatArray:
        """Centres of the flat cells ``cell`` (...,), as (..., dim) [m]."""
        idx = np.stack(np.unravel_index(cell, self.shape), axis=-1)
        return self.lo + (idx + 0.5) * self.h


def obstacle_distance(grid: Grid, obstacles: Obstacles, reach: float = np.inf) -> FloatArray:
    """Distance from every cell centre to the nearest obstacle surface, capped at ``reach``,
    (size,) [m].

    Exact for walls (half-spaces) and spheres; 0 inside an obstacle. Each sphere is visited over
    the cells within ``reach`` of it only (obstacles are few, cells many).
    """
    dist = np.full(grid.shape, float(reach))
    if len(obstacles.wall_points):
        x = grid.centres()
        for point, normal in zip(obstacles.wall_points, obstacles.wall_normals, strict=True):
            side = np.maximum((x - point) @ normal, 0.0).reshape(grid.shape)
            np.minimum(dist, side, out=dist)
    shape = np.asarray(grid.shape)
    for c, r in zip(obstacles.centers, obstacles.radii, strict=True):
        span = r + min(reach, float(np.linalg.norm(shape)) * grid.h)
        lo = np.clip(np.floor((c - span - grid.lo) / grid.h).astype(int), 0, shape)
        hi = np.clip(np.ceil((c + span - grid.lo) / grid.h).astype(int) + 1, 0, shape)
        if np.any(hi <= lo):
            continue
        axes = [grid.lo[k] + (np.arange(lo[k], hi[k]) + 0.5) * grid.h - c[k]
                for k in range(grid.dim)]  # fmt: skip
        box = tuple(slice(a, b) for a, b in zip(lo, hi, strict=True))
        sq = sum(np.meshgrid(*[a * a for a in axes], indexing="ij", sparse=True))
        dist[box] = np.minimum(dist[box], np.maximum(np.sqrt(sq) - r, 0.0))
    return dist.reshape(-1)


@dataclass(frozen=True)
class NavigationField:
    """The navigation function of one destination on one grid.

    Attributes
    ----------
    grid : Grid
    free : (size,) bool ndarray
        Cells farther than the clearance from every obstacle.
    distance : (size,) ndarray, [m]
        Cost-weighted path distance ``D`` to the destination's cell; inf where unreachable.
    successor : (size,) int ndarray
        Next cell on a shortest path to the destination (the destination is its own successor;
        -1 where unreachable).
    nearest_free : (size,) int ndarray
        The nearest free cell to each cell (itself when free): where an agent within the
        clearance of an obstacle is looked up.
    goal_cell : int
    goal : (dim,) ndarray, [m]
        The destination the field was planned for.
    """

    grid: Grid
    free: NDArray[np.bool_]
    distance: FloatArray
    successor: IntArray
    nearest_free: IntArray
    goal_cell: int
    goal: FloatArray

    def lookup(self, x: FloatArray) -> IntArray:
        """The free cell each point of ``x`` (n, dim) [m] is judged by, (n,)."""
        return self.nearest_free[self.grid.cell_of(x)]

    def value(self, x: FloatArray) -> FloatArray:
        """``D`` at the points ``x`` (n, dim) [m]: their cell's, plus the distance to its centre."""
        cell = self.lookup(x)
        return self.distance[cell] + np.linalg.norm(x - self.grid.centre_of(cell), axis=-1)

    def ahead(self, cell: IntArray, steps: int) -> IntArray:
        """The cell ``steps`` successors down from each of ``cell`` (the destination stays put)."""
        out = np.asarray(cell, np.intp)
        ok = self.successor[out] >= 0
        for _ in range(steps):
            out = np.where(ok, self.successor[np.where(ok, out, 0)], out)
        return out

    def path_from(self, x: FloatArray) -> FloatArray:
        """Cell centres from the cell of the point ``x`` (dim,) [m] down to the destination,
        (k, dim) [m]; just ``x`` when it cannot reach the destination."""
        cell = int(self.lookup(np.asarray(x, float)[None])[0])
        if self.successor[cell] < 0:
            return np.asarray(x, float)[None].copy()
        cells = [cell]
        while cells[-1] != self.goal_cell:
            cells.append(int(self.successor[cells[-1]]))
        return self.grid.centre_of(np.array(cells))


def segment_clearance(a: FloatArray, b: FloatArray, obstacles: Obstacles) -> FloatArray:
    """Distance from each segment ``[a_i, b_i]`` ((n, dim) each, [m]) to the nearest obstacle
    surface, (n,) [m] (0 when it enters one, inf with no obstacle).

    Spheres: ``|c - (a + t (b - a))| - r`` at the nearest point ``t`` in [0, 1]; walls
    (half-spaces, convex): the smaller signed distance of the two ends.
    """
    a = np.atleast_2d(np.asarray(a, float))
    b = np.atleast_2d(np.asarray(b, float))
    out = np.full(len(a), np.inf)
    for point, normal in zip(obstacles.wall_points, obstacles.wall_normals, strict=True):
        ends = np.minimum((a - point) @ normal, (b - point) @ normal)
        out = np.minimum(out, np.maximum(ends, 0.0))
    if len(obstacles.radii):
        c, r = obstacles.centers, obstacles.radii
        rows = max(1, _PAIRS_PER_CHUNK // len(r))  # (rows, spheres) pairs at a time
        for i in range(0, len(a), rows):
            a_, ab = a[i : i + rows, None, :], (b - a)[i : i + rows, None, :]
            length2 = np.maximum(np.einsum("ijk,ijk->ij", ab, ab), 1e-300)
            t = np.clip(np.einsum("ijk,ijk->ij", c[None] - a_, ab) / length2, 0.0, 1.0)
            gap = np.linalg.norm(a_ + t[..., None] * ab - c[None], axis=2) - r
            out[i : i + rows] = np.minimum(out[i : i + rows], np.maximum(gap.min(axis=1), 0.0))
    return out


def segment_clear(
    a: FloatArray, b: FloatArray, obstacles: Obstacles, clearance: float
) -> NDArray[np.bool_]:
    """Whether each segment ``[a_i, b_i]`` ((n, dim) each, [m]) keeps more than ``clearance``
    [m] from every obstacle: :func:`segment_clearance` ``> clearance``, on squared distances."""
    a = np.atleast_2d(np.asarray(a, float))
    b = np.atleast_2d(np.asarray(b, float))
    ok = np.ones(len(a), dtype=bool)
    for point, normal in zip(obstacles.wall_points, obstacles.wall_normals, strict=True):
        ok &= np.minimum((a - point) @ normal, (b - point) @ normal) > clearance
    if len(obstacles.radii):
        c = obstacles.centers
        reach2 = (obstacles.radii + clearance) ** 2
        rows = max(1, _PAIRS_PER_CHUNK // len(reach2))
        for i in range(0, len(a), rows):
            a_, ab = a[i : i + rows, None, :], (b - a)[i : i + rows, None, :]
            ca = c[None] - a_
            length2 = np.maximum((ab * ab).sum(axis=2), 1e-300)
            t = np.clip((ca * ab).sum(axis=2) / length2, 0.0, 1.0)
            off = ca - t[..., None] * ab
            ok[i : i + rows] &= ((off * off).sum(axis=2) > reach2).all(axis=1)
    return ok


def point_clearance(x: FloatArray, obstacles: Obstacles) -> FloatArray:
    """Distance from each point of ``x`` (n, dim) [m] to the nearest obstacle surface, (n,) [m]
    (0 inside one, inf with no obstacle): the formula of :func:`obstacle_distance`."""
    x = np.atleast_2d(np.asarray(x, float))
    out = np.full(len(x), np.inf)
    for point, normal in zip(obstacles.wall_points, obstacles.wall_normals, strict=True):
        out = np.minimum(out, np.maximum((x - point) @ normal, 0.0))
    if len(obstacles.radii):
        gap = np.linalg.norm(x[:, None, :] - obstacles.centers[None], axis=-1) - obstacles.radii
        out = np.minimum(out, np.maximum(gap.min(axis=1), 0.0))
    return out


class Planner:
    """What a scenario's plans share: the grid, the grown obstacles, the cost and the graph, built
    once; :meth:`field` then runs one Dijkstra search per destination (a re-plan reuses the graph).

    Parameters
    ----------
    grid : Grid
    obstacles : Obstacles
    clearance : float, [m]
        Obstacles are grown by this much (a cell closer to one is not free).
    cost_gain : float
        ``k`` of the cost: a cell at the clearance costs ``1 + k`` per metre.
    cost_scale : float, [m], optional
        ``s`` of the cost, default ``clearance`` (at least one cell).
    """

    def __init__(
        self,
        grid: Grid,
        obstacles: Obstacles,
        clearance: float,
        cost_gain: float = 4.0,
        cost_scale: float | None = None,
    ) -> None:
        t0 = time.perf_counter()
        self.grid = grid
        self.obstacles = obstacles
        self.clearance = float(clearance)
        scale = max(clearance if cost_scale is None else cost_scale, grid.h)
        dist = obstacle_distance(grid, obstacles, reach=clearance + 8.0 * scale)
        self.free = dist > clearance
        cost = 1.0 + cost_gain * np.exp(-(dist - clearance) / scale)
        self.graph = _graph(grid, self.free, cost)
        shaped = self.free.reshape(grid.shape)
        if shaped.all() or not shaped.any():
            self.nearest_free = np.arange(grid.size, dtype=np.intp)
        else:
            _, idx = ndimage.distance_transform_edt(~shaped, return_indices=True)
            self.nearest_free = (
                np.ravel_multi_index(tuple(idx), grid.shape).reshape(-1).astype(np.intp)
            )
        #: wall time spent building the grid, the grown obstacles and the graph, [s]
        self.build_s = time.perf_counter() - t0

    def field(
        self, goal: FloatArray, snap: bool = False, limit: float | None = None
    ) -> NavigationField:
        """The navigation function of ``goal`` (dim,) [m].

        Parameters
        ----------
        goal : (dim,) ndarray, [m]
        snap : bool
            Plan to the nearest free cell when the goal's own cell is not free (a moving
            destination passing an obstacle) instead of refusing.
        limit : float or None, [m]
            Search only the cells with ``D <= limit`` (exact there; ``inf`` and no successor
            beyond): a re-plan for agents that are all nearer than that.

        Raises
        ------
        PlanError
            The destination's cell is not free (and ``snap`` is false).
        """
        goal = np.asarray(goal, float)
        grid = self.grid
        goal_cell = int(grid.cell_of(goal[None])[0])
        if not self.free[goal_cell]:
            if not snap or not self.free.any():
                raise PlanError(
                    f"the destination {goal.tolist()} is within the clearance "
                    f"{self.clearance:g} m of an obstacle on the {grid.h:g} m grid "
                    "(in no free cell)"
                )
            goal_cell = int(self.nearest_free[goal_cell])
        # both directions of every edge are in the graph: D from the goal is D to it
        d, pred = dijkstra(
            self.graph, directed=True, indices=goal_cell, return_predecessors=True,
            limit=np.inf if limit is None else float(limit),
        )  # fmt: skip
        # in the shortest-path tree from the goal, a cell's predecessor is its next cell towards it
        successor = np.where(pred >= 0, pred, -1).astype(np.intp)
        successor[goal_cell] = goal_cell
        return NavigationField(grid, self.free, d, successor, self.nearest_free, goal_cell, goal)


def plan(
    grid: Grid,
    obstacles: Obstacles,
    goal: FloatArray,
    clearance: float,
    cost_gain: float = 4.0,
    cost_scale: float | None = None,
) -> NavigationField:
    """The navigation function of ``goal`` (dim,) [m] on ``grid`` around ``obstacles`` (one
    :class:`Planner`, one search; see there for the parameters).

    Raises
    ------
    PlanError
        The destination's cell is not free.
    """
    return Planner(grid, obstacles, clearance, cost_gain, cost_scale).field(goal)


def _graph(grid: Grid, free: NDArray[np.bool_], cost: FloatArray) -> csr_matrix:
    """The directed grid graph of the free cells (both directions of every edge), weights
    ``|x_u - x_v| (c_u + c_v) / 2``; built row by row in CSR form, without sorting."""
    offsets = grid.offsets
    shape = grid.shape
    strides = np.array([int(np.prod(shape[k + 1 :], dtype=np.int64)) for k in range(grid.dim)])
    shaped = free.reshape(shape)
    ok = np.zeros((grid.size, len(offsets)), dtype=bool)
    for k, off in enumerate(offsets):
        src = tuple(slice(max(0, -o), n - max(0, o)) for o, n in zip(off, shape, strict=True))
        dst = tuple(slice(max(0, o), n - max(0, -o)) for o, n in zip(off, shape, strict=True))
        view = np.zeros(shape, dtype=bool)
        view[src] = shaped[src] & shaped[dst]
        ok[:, k] = view.reshape(-1)
    rows, which = np.nonzero(ok)  # row-major: grouped by row, as CSR wants
    cols = rows + (offsets @ strides)[which]
    length = grid.h * np.linalg.norm(offsets, axis=1)
    weights = length[which] * 0.5 * (cost[rows] + cost[cols])
    indptr = np.concatenate([[0], np.cumsum(ok.sum(axis=1))])
    return csr_matrix((weights, cols, indptr), shape=(grid.size, grid.size))


__all__ = [
    "Grid",
    "NavigationField",
    "PlanError",
    "Planner",
    "obstacle_distance",
    "plan",
    "point_clearance",
    "segment_clear",
    "segment_clearance",
]
