"""Metrics: pure functions of a recorded trajectory (no I/O, no plotting).

Definitions (n agents, neighbour graph with range ``r``, edges E):

- deviation energy ``E(q) = 1 / (|E| + 1) sum_{(i,j) in E} (||q_j - q_i|| - d)^2``, reported as
  ``E / d^2`` (Olfati-Saber 2006, eq. 67);
- velocity mismatch ``K(p) = 1/2 sum_i ||p_i - p_mean||^2``, reported as ``K / n``;
- relative connectivity ``rank(L) / (n - 1) = (n - components) / (n - 1)``;
- cohesion radius ``max_i ||q_i - q_mean||``;
- order parameter: mean cosine of the angle between neighbours' velocities (1 = aligned);
- flocking path length: the sum over agents of the distance travelled from ``t = 0`` to the time
  the run settled (see :mod:`flocking.model.settle`); undefined (NaN) for a run that never settled;
- safety, checked at every integration step (``Trajectory.step_stats``, not only the recorded
  frames): ``collision_steps``, the sum over steps of the agent pairs closer than ``d_safe``;
  ``min_distance``, the smallest distance between two agents [m]; ``peak_speed`` [m/s] and
  ``peak_accel`` ``max ||p_{k+1} - p_k|| / dt`` [m/s^2].
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, cast

import numpy as np
from numpy.typing import NDArray

from flocking.core.neighborhood import Neighborhood
from flocking.model.obstacles import Obstacles
from flocking.model.settle import (
    SettleRule,
    component_labels,
    formed_agents,
    settle_index,
    settled_frame,
)
from flocking.model.trajectory import Trajectory

if TYPE_CHECKING:
    from scipy.spatial import cKDTree

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class FrameMetrics:
    """Per-frame series, each of shape (T,)."""

    t: FloatArray
    deviation_energy: FloatArray
    velocity_mismatch: FloatArray
    relative_connectivity: FloatArray
    largest_component: FloatArray
    cohesion_radius: FloatArray
    order: FloatArray
    min_distance: FloatArray
    min_clearance: FloatArray
    formed_share: FloatArray
    settled: NDArray[np.bool_]


def frame_metrics(traj: Trajectory, obstacles: Obstacles, rule: SettleRule) -> FrameMetrics:
    """Compute every per-frame series of ``traj``."""
    T, n = traj.n_frames, traj.n
    out = {k: np.full(T, np.nan) for k in FrameMetrics.__dataclass_fields__ if k != "t"}
    out["settled"] = np.zeros(T, dtype=bool)
    radius = max(rule.r, rule.d + rule.delta_d)
    clearance = obstacles.clearance(traj.q).min(axis=1) if n else np.full(T, np.inf)
    for k in range(T):
        q, p = traj.q[k], traj.p[k]
        nb = Neighborhood.build(q, radius)
        dist = np.linalg.norm(q[nb.j] - q[nb.i], axis=1)
        in_r = dist <= rule.r
        out["deviation_energy"][k] = np.sum((dist[in_r] - rule.d) ** 2) / (
            (in_r.sum() + 1) * rule.d**2
        )
        out["velocity_mismatch"][k] = 0.5 * np.sum((p - p.mean(axis=0)) ** 2) / n
        graph = Neighborhood(nb.tree, nb.i[in_r], nb.j[in_r], rule.r)
        ncomp, labels = component_labels(n, graph)
        out["relative_connectivity"][k] = (n - ncomp) / (n - 1) if n > 1 else 1.0
        out["largest_component"][k] = np.bincount(labels).max() / n
        out["cohesion_radius"][k] = np.linalg.norm(q - q.mean(axis=0), axis=1).max()
        pi, pj = p[graph.i], p[graph.j]
        norms = np.linalg.norm(pi, axis=1) * np.linalg.norm(pj, axis=1)
        ok = norms > 0
        out["order"][k] = (
            np.mean(np.einsum("ij,ij->i", pi[ok], pj[ok]) / norms[ok]) if ok.any() else np.nan
        )
        tree = cast("cKDTree", nb.tree)  # Neighborhood.build builds one
        out["min_distance"][k] = tree.query(q, k=2)[0][:, 1].min() if n > 1 else np.inf
        out["min_clearance"][k] = clearance[k]
        out["formed_share"][k] = formed_agents(q, p, nb, rule.d, rule.delta_d, rule.delta_v).mean()
        q_r = None if traj.target_q is None else traj.target_q[k]
        p_r = None if traj.target_p is None else traj.target_p[k]
        out["settled"][k] = settled_frame(q, p, q_r, p_r, rule, nb)
    return FrameMetrics(t=traj.t, **out)


def first_time(mask: NDArray[np.bool_], t: FloatArray) -> float:
    """First time where ``mask`` holds, NaN when never."""
    idx = np.flatnonzero(mask)
    return float(t[idx[0]]) if len(idx) else float("nan")


def summary(
    traj: Trajectory, obstacles: Obstacles, rule: SettleRule, frames: FrameMetrics | None = None
) -> dict[str, Any]:
    """The scalar metrics of a run, as a flat dictionary (NaN where undefined).

    Keys: ``n, dim, t_end, stop_reason, settled, t_settled, t_formed, flocking_path_length,
    path_length_total, path_length_mean, path_length_max, min_distance, min_clearance,
    agent_steps_inside, collision_steps, peak_speed, peak_accel, final_deviation_energy,
    final_velocity_mismatch, final_relative_connectivity, final_largest_component,
    final_cohesion_radius, final_order``, and the safety filter's counters
    (``safety_corrected``, ``safety_frozen``: agent-steps) when it ran, and ``loop``
    (``"compiled"`` or ``"python"``: which step loop ran, :mod:`flocking.engine.compiled_loop`).

    ``collision_steps`` and ``peak_accel`` come from every step (``traj.step_stats``) and are
    None for a trajectory without them (one loaded from disk); ``min_distance`` and
    ``peak_speed`` cover the recorded frames and, when present, every step.
    """
    frames = frame_metrics(traj, obstacles, rule) if frames is None else frames
    k_settle = settle_index(frames.settled, traj.t, rule.hold)
    settled = k_settle is not None
    fpl = float(traj.path[k_settle].sum()) if settled else float("nan")
    min_clear = min(float(np.min(frames.min_clearance)), float(np.min(traj.min_clearance_steps)))
    steps = traj.step_stats
    min_dist = min(float(np.min(frames.min_distance)), float(steps.get("min_distance", np.inf)))
    frame_speed = float(np.sqrt(np.einsum("tnd,tnd->tn", traj.p, traj.p).max())) if traj.n else 0.0
    extra: dict[str, Any] = {
        k: int(v) for k, v in steps.items() if k in ("safety_corrected", "safety_frozen")
    }
    if "loop" in steps:
        extra["loop"] = str(steps["loop"])
    return {
        "n": traj.n,
        "dim": traj.dim,
        "t_end": float(traj.t[-1]),
        "stop_reason": traj.stop_reason,
        "settled": settled,
        "t_settled": float(traj.t[k_settle]) if settled else float("nan"),
        "t_formed": first_time(frames.formed_share >= 1.0, traj.t),
        "flocking_path_length": fpl,
        "path_length_total": float(traj.path[-1].sum()),
        "path_length_mean": float(traj.path[-1].mean()),
        "path_length_max": float(traj.path[-1].max()),
        "min_distance": min_dist,
        "min_clearance": min_clear,
        "agent_steps_inside": int(traj.inside_steps.sum()),
        "collision_steps": int(steps["collision_steps"]) if "collision_steps" in steps else None,
        "peak_speed": max(frame_speed, float(steps.get("peak_speed", 0.0))),
        "peak_accel": float(steps["peak_accel"]) if "peak_accel" in steps else None,
        "final_deviation_energy": float(frames.deviation_energy[-1]),
        "final_velocity_mismatch": float(frames.velocity_mismatch[-1]),
        "final_relative_connectivity": float(frames.relative_connectivity[-1]),
        "final_largest_component": float(frames.largest_component[-1]),
        "final_cohesion_radius": float(frames.cohesion_radius[-1]),
        "final_order": float(frames.order[-1]),
        **extra,
    }


def success_flags(metrics: dict[str, Any]) -> dict[str, bool]:
    """The success rule of comparisons, from a run's :func:`summary`.

    ``safe``: no agent-step inside an obstacle; ``collision_free``: no pair ever closer than
    ``d_safe`` (``collision_steps == 0``; a run without per-step counts is not collision-free);
    ``reached``: the run settled at the destination; ``connected``: one component at the end;
    ``success``: all four.
    """
    flags = {
        "safe": metrics["agent_steps_inside"] == 0,
        "collision_free": metrics.get("collision_steps") == 0,
        "reached": bool(metrics["settled"]),
        "connected": metrics["final_largest_component"] == 1.0,
    }
    flags["success"] = all(flags.values())
    return flags
