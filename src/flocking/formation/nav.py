"""Global guidance of a formation (``[guidance] global = "per-agent"``): each vehicle's own
path to its slot, in 3D, round the room's obstacles (:mod:`flocking.navigation`).

The grid covers the vehicles' starts, their slots and every sphere, plus ``margin``, and stops
at the floor (``z >= 0``); obstacles are grown by the clearance the guidance keeps from them,
the largest of the body radius, the beta term's ``d'`` and the safety layer's ``d_safe / 2``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from flocking.model.obstacles import Obstacles
from flocking.navigation.field import Grid, Planner, point_clearance
from flocking.navigation.own_paths import OwnPathGuide

FloatArray = NDArray[np.float64]

GLOBAL_MODES = ("off", "per-agent")


def room_grid(points: FloatArray, obstacles: Obstacles, resolution: float, margin: float) -> Grid:
    """The planning grid round ``points`` (k, 3) [m] (starts and slots, or the corners of the
    start region) and the spheres of ``obstacles``, ``margin`` [m] beyond them, above the floor."""
    pts = np.atleast_2d(np.asarray(points, float))
    lo = [pts.min(axis=0)]
    hi = [pts.max(axis=0)]
    if len(obstacles.radii):
        lo.append((obstacles.centers - obstacles.radii[:, None]).min(axis=0))
        hi.append((obstacles.centers + obstacles.radii[:, None]).max(axis=0))
    lo_ = np.min(lo, axis=0) - margin
    hi_ = np.max(hi, axis=0) + margin
    lo_[2] = max(lo_[2], 0.0)
    return Grid.covering(lo_, hi_, resolution)


def nav_clearance(body_radius: float, law_params: dict, d_safe: float | None) -> float:
    """The clearance [m] the guidance keeps from an obstacle surface (module doc)."""
    return max(
        float(body_radius), float(law_params.get("d_prime", 0.0)), 0.5 * float(d_safe or 0.0)
    )


def slot_in_no_free_cell(
    grid: Grid, slots: FloatArray, obstacles: Obstacles, clearance: float
) -> int | None:
    """The first slot whose grid cell is within ``clearance`` of an obstacle, or None."""
    centre = grid.centre_of(grid.cell_of(np.atleast_2d(slots)))
    bad = np.flatnonzero(point_clearance(centre, obstacles) <= clearance)
    return int(bad[0]) if len(bad) else None


def own_path_guide(
    starts: FloatArray,
    goals: FloatArray,
    obstacles: Obstacles,
    clearance: float,
    resolution: float,
    margin: float,
) -> OwnPathGuide:
    """Each of the vehicles at ``starts`` (n, 3) [m] on its own path to ``goals`` (n, 3) [m]."""
    grid = room_grid(np.vstack([starts, goals]), obstacles, resolution, margin)
    return OwnPathGuide(Planner(grid, obstacles, clearance), goals, snap=True)


__all__ = ["GLOBAL_MODES", "nav_clearance", "own_path_guide", "room_grid", "slot_in_no_free_cell"]
