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
    """
    sq = np.sum((q - goals) ** 2, axis=2)
    counted = np.isfinite(sq)
    total = np.where(counted, sq, 0.0).sum(axis=1)
    return np.sqrt(total / np.maximum(counted.sum(axis=1), 1))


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
    """First time [s] after which ``series`` stays below ``tolerance`` to the end, or None."""
    above = np.flatnonzero(series >= tolerance)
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
    """The formation metrics of ``metrics.json``.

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
        Vehicle body diameter: two vehicles closer than it have collided.
    tolerance : float, [m]
        Formation RMS for ``time_to_formation``.
    q_est : (T, n, 3) ndarray or None, [m]
        The positions the mission saw (WSN estimates).
    """
    rms = formation_rms_series(q, goals)
    closest = pair_distances(q)
    step_len = np.linalg.norm(np.diff(q, axis=0), axis=2)
    per_vehicle = step_len.sum(axis=0)
    out = {
        "vehicles": int(q.shape[1]),
        "duration": float(t[-1] - t[0]),
        "formation_rms_final": float(rms[-1]),
        "formation_tolerance": float(tolerance),
        "time_to_formation": time_below(t - t[0], rms, tolerance),
        "min_separation": float(closest.min()),
        "collision_diameter": float(diameter),
        "collision_steps": int((closest < diameter).sum()),
        "collision_time": float((closest < diameter).sum() * (t[1] - t[0])) if len(t) > 1 else 0.0,
        "inside_steps": int((obstacles.clearance(q.reshape(-1, 3)) < 0).sum())
        if obstacles.n_spheres
        else 0,
        "min_clearance": float(obstacles.clearance(q.reshape(-1, 3)).min())
        if obstacles.n_spheres
        else None,
        "path_length": [float(x) for x in per_vehicle],
        "path_length_total": float(per_vehicle.sum()),
        "max_speed": float(np.linalg.norm(p, axis=2).max()),
        "max_tilt_deg": float(tilt_deg(att).max()),
    }
    for mark in (10.0, 20.0, 30.0):
        k = np.searchsorted(t, t[0] + mark)
        out[f"formation_rms_at_{int(mark)}s"] = float(rms[k]) if k < len(t) else None
    if q_est is not None:
        err = np.linalg.norm(q_est - q, axis=2)
        out["localization_rmse"] = float(np.sqrt(np.nanmean(err**2)))
        out["formation_rms_final_estimated"] = float(formation_rms_series(q_est, goals)[-1])
    return out
