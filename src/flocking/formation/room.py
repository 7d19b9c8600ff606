"""The room a formation flies in (``[room] layout``): the floor and the ceiling the guidance
keeps clear of.

A scenario without a room (``layout = "none"``, the default) flies in free space, as before.
``layout = "paper-room"`` is the 10 x 8 x 3 m room of the paper's Sec. 5.2, the box the cameras
render (:meth:`flocking.perception.scene.Scene.room`, its one definition): its floor ``z = 0``
and its ceiling ``z = 3`` m are handed to the guidance as two walls (hyperplanes, normals into
the room), beside the spheres, so that every part of the guidance that keeps a clearance from
an obstacle keeps it from them as well, with the same distances:

- the beta term (Olfati-Saber 2006, Sec. VII, hyperplane beta-agents
  ``q_hat = q - ((q - y) . a) a``) repels within ``d'``;
- the safety layer keeps each reference agent ``d_safe / 2`` from the plane
  (``h = a . (q - y) - d_safe / 2 >= 0``, :mod:`flocking.engine.safety`);
- global guidance plans its paths ``nav_clearance`` from it (:mod:`flocking.formation.nav`).

FMOA's redirect turns round spheres only; a wall reaches it through the beta term and the
safety layer. The room's side walls are not given to the guidance **(choice)**: only the
ceiling was ever crossed (in ``formation-camera`` the alpha term spread the vehicles that start
high upwards, to 3.1-3.2 m with the spheres known too, where a camera sees only the ceiling:
docs/perception.md), and those vehicles start 0.5 m from the west wall, inside the safety
layer's ``d_safe / 2``. The flight is still judged on the spheres (``metrics.json``'s
clearances); :func:`room_clearance` gives the bodies' clearance to the floor and the ceiling
(``room_min_clearance``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from flocking.model.obstacles import Obstacles

FloatArray = NDArray[np.float64]

ROOMS = ("none", "paper-room")


def room_box(layout: str) -> tuple[FloatArray, FloatArray] | None:
    """The room's corners ``lo``, ``hi`` (3,) [m], or None for ``"none"``."""
    if layout not in ROOMS:
        raise ValueError(f"room: unknown layout {layout!r}; choose from {', '.join(ROOMS)}")
    if layout == "none":
        return None
    from flocking.perception.scene import Scene

    scene = Scene.room()  # floor, ceiling, walls x-, x+, y-, y+
    return scene.plane_points[0].copy(), scene.plane_points[1].copy()


def room_walls(layout: str) -> Obstacles:
    """The room's floor and ceiling as walls for the guidance (none for ``"none"``)."""
    box = room_box(layout)
    if box is None:
        return Obstacles.none(3)
    lo, hi = box
    up = [0.0, 0.0, 1.0]
    down = [0.0, 0.0, -1.0]
    return Obstacles.from_lists(3, walls=[(list(lo), up), (list(hi), down)])


def with_walls(obstacles: Obstacles, walls: Obstacles) -> Obstacles:
    """``obstacles`` with the walls of ``walls`` added after their own."""
    if not walls.n_walls:
        return obstacles
    return Obstacles(
        obstacles.centers,
        obstacles.radii,
        np.vstack([obstacles.wall_points, walls.wall_points]),
        np.vstack([obstacles.wall_normals, walls.wall_normals]),
    )


def room_clearance(q: FloatArray, walls: Obstacles, body_radius: float) -> float | None:
    """Least clearance [m] of the bodies at ``q`` (..., 3) to the room's floor and ceiling
    (:func:`room_walls`); negative when a body crossed one, None without a room."""
    if not walls.n_walls:
        return None
    return float(np.min(walls.clearance(np.asarray(q, float)))) - float(body_radius)


__all__ = ["ROOMS", "room_box", "room_clearance", "room_walls", "with_walls"]
