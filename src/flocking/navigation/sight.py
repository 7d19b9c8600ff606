"""The farthest point of each cell's own shortest path that is in line of sight: the grid path
pulled taut.

A shortest path on an 8- (26-) neighbour grid is not the straight line: from ``(0, 80)`` to
``(260, 40)`` it may run diagonally to ``(40, 40)`` and then along the axis, 34 m off the line.
Steering at a point a few cells down that path follows its bends. Steering instead at the
*farthest* cell of the path whose segment from the cell's centre keeps more than ``clearance``
from every obstacle (or at the destination itself when it is in sight) goes straight wherever
the way is open, and round an obstacle's grown edge where it is not.

The chain ``u, s(u), s(s(u)), ...`` of successors is walked by pointer jumping: ``jump[j][u]``
is the cell ``2^j`` successors down, so the ``k``-th cell costs ``log2 k`` look-ups, and the
farthest visible one is found by a binary search on ``k`` (taken as monotone: a path that has
left the view of its start does not come back into it). Cells are computed the first time an
agent is in them, in one vectorised batch per call, and kept.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from flocking.model.obstacles import Obstacles
from flocking.navigation.field import Grid, NavigationField, segment_clear

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

#: the destination itself is in sight (a value of :attr:`Sight.target`)
DESTINATION = -2
_UNKNOWN = -1


def sees_goal(
    grid: Grid, cell: IntArray, goal: FloatArray, obstacles: Obstacles, clearance: float
) -> NDArray[np.bool_]:
    """Whether the centre of each of ``cell`` (k,) sees ``goal`` (dim,) [m]: the segment between
    them keeps more than ``clearance`` [m] from every obstacle. :class:`Sight` steers such a
    cell at the destination itself, with any plan of that destination."""
    x0 = grid.centre_of(cell)
    return segment_clear(x0, np.broadcast_to(goal, x0.shape), obstacles, clearance)


class Sight:
    """Line-of-sight targets of one navigation function.

    Parameters
    ----------
    field : NavigationField
    obstacles : Obstacles
        The obstacles the field was planned around.
    clearance : float, [m]
        A segment is in sight when it keeps more than this from every obstacle: the planner's
        clearance plus half a cell diagonal, so that it also holds from any point of the cell.
    min_steps : int
        The target is at least this many cells down the path (or the destination), so that an
        agent is never steered at its own cell.
    """

    def __init__(
        self, field: NavigationField, obstacles: Obstacles, clearance: float, min_steps: int = 2
    ) -> None:
        self.field = field
        self.obstacles = obstacles
        self.clearance = float(clearance)
        self.min_steps = int(min_steps)
        # the reached cells only (a search with a limit reaches part of the grid)
        self._cells = np.flatnonzero(field.successor >= 0)
        self._local = np.full(field.grid.size, -1, dtype=np.intp)
        self._local[self._cells] = np.arange(len(self._cells))
        succ = self._local[field.successor[self._cells]]
        own = np.arange(len(self._cells))
        # list ranking by pointer jumping: depth[u] = successors from u to the goal
        depth = (succ != own).astype(np.int64)
        ptr = succ
        jumps = [succ]
        while not np.array_equal(ptr[ptr], ptr):
            depth = depth + depth[ptr]
            ptr = ptr[ptr]
            jumps.append(ptr)
        self.jumps = jumps
        #: successors from each cell to the destination, (size,); 0 where not reached
        self.depth = np.zeros(field.grid.size, dtype=np.int64)
        self.depth[self._cells] = depth
        self.target = np.full(field.grid.size, _UNKNOWN, dtype=np.intp)

    def ahead(self, cell: IntArray, k: IntArray) -> IntArray:
        """The cell ``k`` successors down from each of ``cell`` (the destination stays put; a
        cell the search did not reach stays put too)."""
        cell = np.asarray(cell, np.intp)
        local = self._local[cell]
        out = np.maximum(local, 0)
        k = np.asarray(k, np.int64)
        for j, table in enumerate(self.jumps):
            bit = ((k >> j) & 1).astype(bool)
            out = np.where(bit, table[out], out)
        return np.where(local >= 0, self._cells[out], cell)

    def targets(self, cell: IntArray) -> IntArray:
        """The sight target of each of ``cell`` (free, reachable cells): a cell, or
        :data:`DESTINATION`."""
        cell = np.asarray(cell, np.intp)
        unknown = self.target[cell] == _UNKNOWN
        if unknown.any():
            todo = np.unique(cell[unknown])
            self.target[todo] = self._compute(todo)
        return self.target[cell]

    def _compute(self, u: IntArray) -> IntArray:
        f = self.field
        x0 = f.grid.centre_of(u)
        seen = sees_goal(f.grid, u, f.goal, self.obstacles, self.clearance)
        top = self.depth[u]
        lo = np.minimum(self.min_steps, top)  # taken as seen: a few cells down its free path
        hi = top + 1  # invariant: cell lo in sight, cell hi (past the goal) not
        while True:
            open_ = hi - lo > 1
            if not open_.any():
                break
            mid = (lo + hi) // 2
            c = self.ahead(u, mid)
            vis = segment_clear(x0, f.grid.centre_of(c), self.obstacles, self.clearance)
            lo = np.where(open_ & vis, mid, lo)
            hi = np.where(open_ & ~vis, mid, hi)
        out = self.ahead(u, lo)
        return np.where(seen, DESTINATION, out)


__all__ = ["DESTINATION", "Sight", "sees_goal"]
