"""Measures of a formation flight, computed on the true states (pure functions of arrays)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from flocking.model.obstacles import Obstacles
from flocking.quad import rotation

FloatArray = NDArray[np.float64]


def formation_rms_series(q: FloatArray, goals: FloatArray) -> FloatArray:
    """RMS distance of the vehicles from their slots at each frame, (T,) [m].

    Parameters
    ----------
    q : (T, n, 3) ndarray, [m]
    goals : (n, 3) or (T, n, 3) ndarray, [m]
        NaN rows: vehicles in no formation (lost), left out of the mean.

    Returns
    -------
    (T,) ndarray, [m]
        NaN at frames where no vehicle counts (every one lost): there is no formation.
    """
    sq = np.sum((q - goals) ** 2, axis=2)
    counted = np.isfinite(sq)
    total = np.where(counted, sq, 0.0).sum(axis=1)
    k = counted.sum(axis=1)
    return np.where(k > 0, np.sqrt(total / np.maximum(k, 1)), np.nan)


def body_clearance(q: FloatArray, obstacles: Obstacles, body_radius: float) -> FloatArray:
    """Distance from each vehicle's body to the nearest obstacle surface, negative inside.

    The body is the ball of radius ``body_radius`` about the vehicle's centre (in 3D), so
    ``clearance_body = clearance_centre - R``: a body touches a sphere ``(c, r)`` once
    ``||q - c|| < r + R``, while its centre may still be outside.

    Parameters
    ----------
    q : (..., n, 3) ndarray, [m]
        Vehicle centres.
    obstacles : Obstacles
    body_radius : float, [m]
        ``QuadParams.body_radius`` of the vehicles' preset.

    Returns
    -------
    (..., n) ndarray, [m]
        ``+inf`` when there are no obstacles.
    """
    return obstacles.clearance(np.asarray(q, dtype=float)) - float(body_radius)


def vehicle_obstacle_counts(
    q: FloatArray, obstacles: Obstacles, body_radius: float
) -> tuple[FloatArray, NDArray[np.int64]]:
    """Each vehicle's least body clearance and its frames with the body inside an obstacle:
    the ``min_clearance_steps`` and ``inside_steps`` of a formation's trajectory.

    Parameters
    ----------
    q : (T, n, 3) ndarray, [m]
    obstacles : Obstacles
    body_radius : float, [m]

    Returns
    -------
    min_clearance : (n,) ndarray, [m]
        ``min_t body_clearance``; ``+inf`` without obstacles.
    inside : (n,) ndarray of int
        Frames with ``body_clearance < 0``.
    """
    c = body_clearance(q, obstacles, body_radius)
    return c.min(axis=0), (c < 0).sum(axis=0).astype(np.int64)


def lost_sphere_clearance(
    t: FloatArray, q: FloatArray, step_t: FloatArray, centers: FloatArray, radii: FloatArray
) -> FloatArray:
    """Clearance of every other vehicle to every lost vehicle's sphere at each guidance step.

    Parameters
    ----------
    t : (T,) ndarray, [s]
    q : (T, n, 3) ndarray, [m]
        The vehicles' true positions.
    step_t : (K,) ndarray, [s]
        Guidance steps.
    centers : (K, n, 3) ndarray, [m]
        Each sphere's centre (the lost vehicle's last observed position).
    radii : (K, n) ndarray, [m]
        Sphere radii, NaN for vehicles not lost at that step.

    Returns
    -------
    (K, n, n) ndarray, [m]
        ``[k, i, j]``: vehicle ``i``'s distance from sphere ``j``'s surface at step ``k``
        (``||q_i - c_j|| - R_j``); NaN unless ``j`` is lost and ``i`` is not.
    """
    frame = np.clip(np.searchsorted(t, step_t - 1e-9), 0, len(t) - 1)
    qi = q[frame]  # (K, n, 3)
    dist = np.linalg.norm(qi[:, :, None, :] - centers[:, None, :, :], axis=3) - radii[:, None, :]
    others = ~np.isfinite(radii)
    return np.where(others[:, :, None] & np.isfinite(radii)[:, None, :], dist, np.nan)


def time_below(t: FloatArray, series: FloatArray, tolerance: float) -> float | None:
    """First time [s] after which ``series`` stays below ``tolerance`` to the end, or None.

    A NaN value (no formation at that frame) is not below the tolerance."""
    above = np.flatnonzero(~(series < tolerance))
    if len(above) == 0:
        return float(t[0])
    if above[-1] == len(series) - 1:
        return None
    return float(t[above[-1] + 1])


def pair_distances(q: FloatArray) -> FloatArray:
    """Smallest distance between two vehicles at each frame, (T,) [m]; q (T, n, 3)."""
    n = q.shape[1]
    if n < 2:
        return np.full(q.shape[0], np.inf)
    i, j = np.triu_indices(n, 1)
    return np.linalg.norm(q[:, i] - q[:, j], axis=2).min(axis=1)


def tilt_deg(att: FloatArray) -> FloatArray:
    """Tilt of each vehicle's thrust axis from vertical, (T, n) [deg]; att (T, n, 4)."""
    cos = np.clip(rotation.body_z(att.reshape(-1, 4))[:, 2], -1.0, 1.0)
    return np.degrees(np.arccos(cos)).reshape(att.shape[:2])


def _value(x: float) -> float | None:
    """``float(x)``, or None when it has no value (NaN or infinite)."""
    x = float(x)
    return x if np.isfinite(x) else None


def flight_metrics(
    t: FloatArray,
    q: FloatArray,
    p: FloatArray,
    att: FloatArray,
    goals: FloatArray,
    obstacles: Obstacles,
    diameter: float,
    tolerance: float,
    q_est: FloatArray | None = None,
) -> dict:
    """The formation metrics of ``metrics.json`` (simulated and flown through the station).

    Every clearance, collision and inside count is the vehicles' bodies': balls of radius
    ``R = diameter / 2`` (``QuadParams.body_radius``) about their centres, in 3D. A metric
    without a value is None (never a placeholder number): ``formation_rms_final`` and
    ``time_to_formation`` when every vehicle is lost, ``formation_rms_at_Ns`` for a mission
    shorter than ``N`` s, ``min_clearance`` without obstacles.

    Parameters
    ----------
    t : (T,) ndarray, [s]
        The mission's frames, from the assignment on: times are reported from ``t[0]``.
    q, p : (T, n, 3) ndarray, [m], [m/s]
        True positions and velocities at the monitor rate.
    att : (T, n, 4) ndarray
        Attitude quaternions.
    goals : (n, 3) or (T, n, 3) ndarray, [m]
        Each vehicle's slot (per frame after a re-assignment; NaN rows: lost vehicles).
    obstacles : Obstacles
    diameter : float, [m]
        Vehicle body diameter ``2 R`` (``QuadParams.diameter``): two vehicles whose centres
        are closer than it have collided.
    tolerance : float, [m]
        Formation RMS for ``time_to_formation``.
    q_est : (T, n, 3) ndarray or None, [m]
        The positions the mission saw (WSN estimates).
    """
    radius = 0.5 * float(diameter)
    rms = formation_rms_series(q, goals)
    closest = pair_distances(q)
    step_len = np.linalg.norm(np.diff(q, axis=0), axis=2)
    per_vehicle = step_len.sum(axis=0)
    frame_dt = float(t[1] - t[0]) if len(t) > 1 else 0.0
    clear = body_clearance(q, obstacles, radius)  # (T, n)
    any_obstacle = bool(obstacles.n_spheres or obstacles.n_walls)
    out = {
        "vehicles": int(q.shape[1]),
        "duration": float(t[-1] - t[0]),
        "formation_rms_final": _value(rms[-1]),
        "formation_tolerance": float(tolerance),
        "time_to_formation": time_below(t - t[0], rms, tolerance),
        "min_separation": float(closest.min()),
        "body_radius": radius,
        "collision_diameter": float(diameter),
        "collision_steps": int((closest < diameter).sum()),
        "collision_time": float((closest < diameter).sum() * frame_dt),
        # vehicle-frames with the body (ball of radius R) inside an obstacle
        "inside_steps": int((clear < 0).sum()),
        "min_clearance": _value(clear.min()) if any_obstacle else None,
        # the same for the centre only (a point vehicle)
        "centre_inside_steps": int((clear + radius < 0).sum()),
        "min_centre_clearance": _value(clear.min() + radius) if any_obstacle else None,
        "path_length": [float(x) for x in per_vehicle],
        "path_length_total": float(per_vehicle.sum()),
        "max_speed": float(np.linalg.norm(p, axis=2).max()),
        "max_tilt_deg": float(tilt_deg(att).max()),
    }
    for mark in (10.0, 20.0, 30.0):
        k = np.searchsorted(t, t[0] + mark - 1e-9)  # the frame at the mark (times in ticks)
        out[f"formation_rms_at_{int(mark)}s"] = _value(rms[k]) if k < len(t) else None
    if q_est is not None:
        err = np.linalg.norm(q_est - q, axis=2)
        out["localization_rmse"] = _value(np.sqrt(np.nanmean(err**2)))
        out["formation_rms_final_estimated"] = _value(formation_rms_series(q_est, goals)[-1])
    return out
