"""Figures of a formation flight: a 3D view, a top view, altitudes and the formation error.

They consume the arrays of a flight and return plain matplotlib ``Figure`` objects (no pyplot
state); nothing here picks a backend.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from flocking.formation.metrics import formation_rms_series
from flocking.model.obstacles import Obstacles

FloatArray = NDArray[np.float64]


def _sphere_mesh(center, radius, k: int = 16):
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, k), np.linspace(0, np.pi, k // 2))
    return (
        center[0] + radius * np.cos(u) * np.sin(v),
        center[1] + radius * np.sin(u) * np.sin(v),
        center[2] + radius * np.cos(v),
    )


def flight_figure(
    t: FloatArray,
    q: FloatArray,
    goals: FloatArray,
    obstacles: Obstacles,
    tolerance: float,
    q_est: FloatArray | None = None,
    title: str = "",
    lost: list[tuple[FloatArray, float]] | None = None,
    perceived: list[tuple[FloatArray, float]] | None = None,
    paths: list[FloatArray] | None = None,
):
    """Four panels: 3D paths with slots and obstacles, the top view, altitudes, formation RMS.

    Parameters
    ----------
    t : (T,) ndarray, [s]
    q : (T, n, 3) ndarray, [m]
        True positions.
    goals : (n, 3) or (T, n, 3) ndarray, [m]
        Each vehicle's slot (per frame when slots changed after a loss; NaN: lost). The
        markers show the last slots; a lost vehicle's path ends in an x where it was lost.
    obstacles : Obstacles
    tolerance : float, [m]
        Drawn on the RMS panel.
    q_est : (T, n, 3) ndarray or None, [m]
        Positions the mission saw (WSN estimates), drawn on the RMS panel too.
    lost : list of (centre (3,), radius) or None, [m]
        Lost vehicles' spheres at their largest, drawn dashed on the top view.
    perceived : list of (centre (3,), radius) or None, [m]
        Spheres the cameras reported (each track's last confirmed estimate), drawn as blue
        dashed circles on the top view and blue wire spheres in 3D; the true ones are red.
    paths : list of (k, 3) ndarray or None, [m]
        Each vehicle's planned path (global guidance), dashed in its colour in 3D and on the
        top view.
    """
    import matplotlib
    from matplotlib.figure import Figure
    from matplotlib.patches import Circle

    fig = Figure(figsize=(12, 9))
    colors = matplotlib.rcParams["axes.prop_cycle"].by_key()["color"]
    n = q.shape[1]
    series = np.broadcast_to(goals, q.shape)
    last = series[-1]
    ax3 = fig.add_subplot(2, 2, 1, projection="3d")
    top = fig.add_subplot(2, 2, 2)
    alt = fig.add_subplot(2, 2, 3)
    err = fig.add_subplot(2, 2, 4)
    for i in range(n):
        c = colors[i % len(colors)]
        ax3.plot(q[:, i, 0], q[:, i, 1], q[:, i, 2], color=c, lw=1.2)
        ax3.scatter(*q[0, i], color=c, marker="o", s=18)
        top.plot(q[:, i, 0], q[:, i, 1], color=c, lw=1.2, label=f"vehicle {i}")
        top.plot(*q[0, i, :2], "o", color=c, ms=4)
        alt.plot(t, q[:, i, 2], color=c, lw=1.2)
        if np.all(np.isfinite(last[i])):
            ax3.scatter(*last[i], color=c, marker="*", s=90, edgecolor="k", linewidth=0.5)
            top.plot(*last[i, :2], "*", color=c, ms=12, mec="k", mew=0.5)
            alt.axhline(last[i, 2], color=c, ls=":", lw=0.8)
        else:
            k = int(np.argmax(~np.all(np.isfinite(series[:, i]), axis=1)))
            top.plot(*q[k, i, :2], "x", color=c, ms=10, mew=2)
    for i, path in enumerate(paths or []):
        c = colors[i % len(colors)]
        ax3.plot(path[:, 0], path[:, 1], path[:, 2], color=c, ls="--", lw=0.8)
        top.plot(path[:, 0], path[:, 1], color=c, ls="--", lw=0.8)
    for center, radius in zip(obstacles.centers, obstacles.radii, strict=True):
        ax3.plot_surface(*_sphere_mesh(center, radius), color="tab:red", alpha=0.35, lw=0)
        top.add_patch(Circle(center[:2], radius, color="tab:red", alpha=0.35))
    for center, radius in perceived or []:
        ax3.plot_wireframe(*_sphere_mesh(np.asarray(center), radius, 10), color="tab:blue",
                           lw=0.3, alpha=0.5)  # fmt: skip
        top.add_patch(Circle(center[:2], radius, fill=False, ls="--", lw=0.8, color="tab:blue"))
    for center, radius in lost or []:
        top.add_patch(Circle(center[:2], radius, fill=False, ls="--", color="tab:red"))
    ax3.set(
        xlabel="x [m]",
        ylabel="y [m]",
        zlabel="z [m]",
        title="paths (o start, * slot" + (", dashed: planned)" if paths else ")"),
    )
    top.set(xlabel="x (east) [m]", ylabel="y (north) [m]",
            title="top view" + (" (x lost, dashed: its sphere)" if lost else "")
            + ("\nred: true obstacles, blue dashed: perceived" if perceived else ""))  # fmt: skip
    top.set_aspect("equal", adjustable="datalim")
    top.legend(fontsize=7, loc="best")
    alt.set(xlabel="t [s]", ylabel="altitude z [m]", title="altitude (dotted: slot)")
    rms = formation_rms_series(q, goals)
    err.semilogy(t, np.maximum(rms, 1e-6), label="true")
    if q_est is not None:
        est = formation_rms_series(q_est, goals)
        err.semilogy(t, np.maximum(est, 1e-6), lw=0.8, alpha=0.8, label="as the WSN saw it")
    err.axhline(tolerance, color="k", ls="--", lw=0.8, label=f"tolerance {tolerance:g} m")
    err.set(xlabel="t [s]", ylabel="formation RMS [m]", title="formation error")
    err.legend(fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig
