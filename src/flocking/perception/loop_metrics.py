"""The perception figures of a closed-loop flight, judged on the true spheres.

From a :class:`~flocking.perception.fleet.PerceptionLog` (every confirmed track at every
processed frame, with the vehicle's true position and velocity at the frame time) and the true
spheres:

- a row *matches* true sphere ``k`` when its centre is within ``max(match, R_k)`` of the true
  centre (the nearest such sphere), as in ``benchmarks/bench_perception.py``;
- *false alarms*, counted two ways: the confirmed obstacles (distinct tracks: vehicle, ident)
  that ever matched no sphere, per 100 processed frames (frame pairs), the issue's count and
  ``benchmarks/bench_perception.py``'s; and the rows matching no sphere per 100 processed
  frames (a false track counts once per frame it stays confirmed: how long the guidance was
  shown phantoms);
- *warning* for each (vehicle, sphere) the vehicle's own tracker confirmed: at the first
  matching row, the true surface range of the body centre ``s = |q - c| - R`` and the true time
  to contact along the line of sight ``s / (v . u)``, ``u`` towards the centre (inf when not
  closing);
- *known at*: for each true sphere, the first time (from ``t0``) a sphere matching it was in
  the list handed to the guidance (None: never);
- centre and radius errors of the matching rows.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from flocking.model.obstacles import Obstacles
from flocking.perception.fleet import PerceptionLog

MATCH = 0.6  # [m]


def _match(centers: np.ndarray, truth: Obstacles, match: float) -> np.ndarray:
    """Index of the true sphere each centre (k, 3) matches, -1 for none."""
    if truth.n_spheres == 0 or len(centers) == 0:
        return np.full(len(centers), -1)
    d = np.linalg.norm(centers[:, None, :] - truth.centers[None], axis=2)  # (k, M)
    ok = d <= np.maximum(match, truth.radii)[None]
    d = np.where(ok, d, np.inf)
    k = np.argmin(d, axis=1)
    return np.where(np.isfinite(d[np.arange(len(k)), k]), k, -1)


def _value(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def perception_metrics(
    log: PerceptionLog, truth: Obstacles, t0: float = 0.0, match: float = MATCH
) -> dict[str, Any]:
    """The ``perception_*`` entries of ``metrics.json`` (module docstring).

    Parameters
    ----------
    log : PerceptionLog
    truth : Obstacles
        The true spheres (3D).
    t0 : float, [s]
        Mission start (times are reported from it).
    match : float, [m]
    """
    a = log.arrays()
    frames = int(sum(log.frames))
    k = _match(a["center"], truth, match)
    false_rows = int(np.count_nonzero(k < 0))
    false_tracks = {(int(v), int(i)) for v, i, kk in zip(a["vehicle"], a["ident"], k,
                                                         strict=True) if kk < 0}  # fmt: skip
    good = k >= 0
    c_err = np.linalg.norm(a["center"][good] - truth.centers[k[good]], axis=1) if good.any() else []
    r_err = np.abs(a["radius"][good] - truth.radii[k[good]]) if good.any() else []
    warn_t, warn_s = [], []
    seen_pairs = set()
    for row in np.flatnonzero(good):
        pair = (int(a["vehicle"][row]), int(k[row]))
        if pair in seen_pairs:
            continue
        seen_pairs.add(pair)
        c, r = truth.centers[k[row]], truth.radii[k[row]]
        rel = c - a["q_true"][row]
        dist = float(np.linalg.norm(rel))
        s = dist - float(r)
        closing = float(a["p_true"][row] @ rel) / max(dist, 1e-12)
        warn_s.append(s)
        warn_t.append(s / closing if closing > 1e-6 else math.inf)
    known: list[float | None] = [None] * truth.n_spheres
    for t, centers, _ in log.merged:
        for kk in _match(centers, truth, match):
            if kk >= 0 and known[kk] is None:
                known[kk] = float(t - t0)
    return {
        "perception_camera": "on",
        "perception_frames": frames,
        "perception_spheres": int(truth.n_spheres),
        "perception_spheres_detected": int(sum(x is not None for x in known)),
        "perception_sphere_known_at": known,
        "perception_confirmed_rows": int(len(k)),
        "perception_false_alarm_rows": false_rows,
        "perception_false_alarms_per_100_frames": 100.0 * false_rows / frames if frames else 0.0,
        "perception_false_alarm_tracks": len(false_tracks),
        "perception_false_alarm_tracks_per_100_frames": (
            100.0 * len(false_tracks) / frames if frames else 0.0
        ),
        "perception_warning_pairs": len(warn_t),
        "perception_warning_time_min": _value(min(warn_t, default=math.nan)),
        "perception_warning_time_median": _value(float(np.median(warn_t)) if warn_t else math.nan),
        "perception_warning_range_min": _value(min(warn_s, default=math.nan)),
        "perception_centre_error_median": _value(
            float(np.median(c_err)) if len(c_err) else math.nan
        ),
        "perception_radius_error_median": _value(
            float(np.median(r_err)) if len(r_err) else math.nan
        ),
    }


__all__ = ["MATCH", "perception_metrics"]
