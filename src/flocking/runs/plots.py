"""Figures from run results: the paper's Figure 6 style snapshots, panels and animations.

Only this module (and the CLI) imports matplotlib. Figures are plain
:class:`matplotlib.figure.Figure` objects, not registered with pyplot: this module never picks
or forces a backend (notebooks keep theirs), and nothing has to be closed. Files are written
atomically (:mod:`flocking.base.atomic`).
"""

from __future__ import annotations

import shutil
import warnings
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from flocking.model.obstacles import Obstacles
from flocking.model.trajectory import Trajectory

CASE_COLORS = {
    0: ("black", "none"),
    1: ("tab:green", "(a) head for destination"),
    2: ("tab:olive", "(b) destination in front"),
    3: ("tab:orange", "(c) nearer tangent"),
    4: ("tab:purple", "(d) tangent, p outside cone"),
    5: ("tab:blue", "formed (eq. 9)"),
}


MAX_DRAWN = 20_000  # agents drawn in one frame; larger flocks are subsampled


def _figure(figsize: tuple[float, float]):
    from matplotlib.figure import Figure

    return Figure(figsize=figsize)


ANIMATION_SUFFIXES = (".gif", ".mp4")


def draw_frame(
    ax,
    q: NDArray[np.float64],
    p: NDArray[np.float64],
    obstacles: Obstacles,
    d: float,
    delta_d: float,
    target: NDArray[np.float64] | None = None,
    case: NDArray[np.int8] | None = None,
    arrow_scale: float = 1.0,
    max_agents: int = MAX_DRAWN,
) -> int:
    """One snapshot in the style of the paper's Figure 6 (2D, or the x-y projection in 3D).

    Obstacles are red circles, agents small circles with velocity arrows, blue lines join agents
    at lattice distance (``| ||q_j - q_i|| - d | <= delta_d``). With ``case`` agents are coloured
    by their FMOA case. A flock larger than ``max_agents`` is drawn as a fixed random subset of
    one agent in ``k`` (without lattice lines), so that a million-agent frame stays quick to draw.

    Returns
    -------
    int
        ``k``: 1 when every agent is drawn.
    """
    from matplotlib.collections import LineCollection
    from matplotlib.patches import Circle
    from scipy.spatial import cKDTree

    stride = max(1, -(-len(q) // max_agents))
    # a fixed random subset (not every k-th agent, which aliases with grid placements)
    shown = (
        np.sort(np.random.default_rng(0).choice(len(q), size=len(q) // stride, replace=False))
        if stride > 1
        else slice(None)
    )
    q2, p2 = q[shown, :2], p[shown, :2]
    if case is not None:
        case = case[shown]
    pairs = (
        cKDTree(q2).query_pairs(d + delta_d, output_type="ndarray")
        if stride == 1
        else np.empty((0, 2), dtype=np.intp)
    )
    if len(pairs):
        dist = np.linalg.norm(q2[pairs[:, 1]] - q2[pairs[:, 0]], axis=1)
        lat = pairs[np.abs(dist - d) <= delta_d]
        ax.add_collection(
            LineCollection(
                np.stack([q2[lat[:, 0]], q2[lat[:, 1]]], axis=1),
                colors="tab:blue",
                linewidths=0.6,
                zorder=1,
            )
        )
    for c, rad in zip(obstacles.centers, obstacles.radii, strict=True):
        ax.add_patch(Circle(c[:2], rad, facecolor="none", edgecolor="red", linewidth=1.5))
    colors = np.array(["black"] * len(q2), dtype=object)
    if case is not None:
        for code, (col, _) in CASE_COLORS.items():
            colors[case == code] = col
    ax.scatter(q2[:, 0], q2[:, 1], s=10, facecolors="none", edgecolors=list(colors), zorder=3)
    ax.quiver(
        q2[:, 0],
        q2[:, 1],
        p2[:, 0],
        p2[:, 1],
        color=list(colors),
        angles="xy",
        scale_units="xy",
        scale=1.0 / arrow_scale,
        width=0.002,
        zorder=2,
    )
    if target is not None:
        ax.plot(target[0], target[1], marker="*", color="tab:red", markersize=12, zorder=4)
    ax.set_aspect("equal")
    return stride


def _subsampled(stride: int) -> str:
    return f" (1 agent in {stride} drawn)" if stride > 1 else ""


def _limits(traj: Trajectory, obstacles: Obstacles, frames: list[int]):
    pts = [traj.q[k][:, :2] for k in frames]
    if obstacles.n_spheres:
        pts.append(obstacles.centers[:, :2] + obstacles.radii[:, None])
        pts.append(obstacles.centers[:, :2] - obstacles.radii[:, None])
    if traj.target_q is not None:
        pts.append(traj.target_q[frames][:, :2])
    allp = np.concatenate(pts)
    lo, hi = allp.min(axis=0) - 10, allp.max(axis=0) + 10
    return (lo[0], hi[0]), (lo[1], hi[1])


def _legend(ax, traj: Trajectory) -> None:
    if traj.case is None:
        return
    from matplotlib.lines import Line2D

    present = sorted(set(np.unique(traj.case)) - {0})
    handles = [
        Line2D(
            [], [], marker="o", ls="", mfc="none", mec=CASE_COLORS[c][0], label=CASE_COLORS[c][1]
        )
        for c in present
    ]
    if handles:
        ax.legend(handles=handles, loc="upper left", fontsize=7, framealpha=0.8)


def _draw_path(ax, path: NDArray[np.float64] | None) -> None:
    """A planned path (k, dim) [m] (global guidance), dashed, under the agents."""
    if path is not None and len(path) > 1:
        ax.plot(path[:, 0], path[:, 1], "--", color="tab:green", linewidth=1.2, zorder=0.5)


def snapshot_figure(
    traj: Trajectory,
    obstacles: Obstacles,
    d: float,
    delta_d: float,
    frame: int = -1,
    title="",
    path: NDArray[np.float64] | None = None,
):
    """A single-frame figure of ``traj`` (the last frame by default), with the planned ``path``
    (k, dim) [m] of global guidance when given."""
    xl, yl = _limits(traj, obstacles, list(range(traj.n_frames)))
    fig = _figure((10, 10 * (yl[1] - yl[0]) / (xl[1] - xl[0]) + 1.2))
    ax = fig.subplots()
    k = frame % traj.n_frames
    target = None if traj.target_q is None else traj.target_q[k]
    case = None if traj.case is None else traj.case[k]
    stride = draw_frame(
        ax, traj.q[k], traj.p[k], obstacles, d, delta_d, target, case, arrow_scale=3.0
    )
    _draw_path(ax, path)
    ax.set_xlim(*xl)
    ax.set_ylim(*yl)
    ax.set_title((title or f"t = {traj.t[k]:.1f} s") + _subsampled(stride))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    _legend(ax, traj)
    fig.tight_layout()
    return fig


def panels_figure(
    traj: Trajectory,
    obstacles: Obstacles,
    d: float,
    delta_d: float,
    n_panels: int = 6,
    title="",
    path: NDArray[np.float64] | None = None,
):
    """The paper's Figure 6: snapshots of one run over time, agents coloured by FMOA case (and
    the planned ``path`` (k, dim) [m] of global guidance when given)."""
    frames = np.linspace(0, traj.n_frames - 1, n_panels).round().astype(int).tolist()
    cols = 3
    rows = int(np.ceil(n_panels / cols))
    xl, yl = _limits(traj, obstacles, frames)
    aspect = (yl[1] - yl[0]) / (xl[1] - xl[0])
    fig = _figure((5 * cols, (5 * aspect + 0.7) * rows + 0.5))
    axes = fig.subplots(rows, cols, squeeze=False)
    for ax, k in zip(axes.ravel(), frames, strict=False):
        target = None if traj.target_q is None else traj.target_q[k]
        case = None if traj.case is None else traj.case[k]
        stride = draw_frame(
            ax, traj.q[k], traj.p[k], obstacles, d, delta_d, target, case, arrow_scale=3.0
        )
        _draw_path(ax, path)
        ax.set_xlim(*xl)
        ax.set_ylim(*yl)
        ax.set_title(f"t = {traj.t[k]:.1f} s", fontsize=9)
        ax.tick_params(labelsize=7)
    for ax in axes.ravel()[len(frames) :]:
        ax.set_visible(False)
    _legend(axes.ravel()[0], traj)
    if title or stride > 1:
        fig.suptitle(title + _subsampled(stride))
    fig.tight_layout()
    return fig


def save_figure(fig, path: Path, dpi: int = 110) -> Path:
    """Write ``fig`` to ``path`` atomically (format from the suffix); returns ``path``."""
    from flocking.base.atomic import atomic_write

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fmt = path.suffix.lstrip(".") or "png"
    return atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=dpi, format=fmt))


def animation_path(path: Path) -> Path:
    """The file :func:`animate` writes for ``path``: an ``.mp4`` becomes ``.gif`` without ffmpeg.

    Raises
    ------
    ValueError
        A suffix other than ``.gif`` or ``.mp4``.
    """
    path = Path(path)
    if path.suffix.lower() not in ANIMATION_SUFFIXES:
        raise ValueError(f"must end in .gif or .mp4, got {path.name!r}")
    if path.suffix.lower() == ".mp4" and shutil.which("ffmpeg") is None:
        return path.with_suffix(".gif")
    return path


def animate(
    traj: Trajectory,
    obstacles: Obstacles,
    d: float,
    delta_d: float,
    path: Path,
    fps: int = 15,
    max_frames: int = 200,
) -> Path:
    """Write an animation of ``traj`` atomically: MP4 when ffmpeg is on the PATH and ``path``
    ends in .mp4, a GIF otherwise (:func:`animation_path`). Returns the path written."""
    from matplotlib.animation import FFMpegWriter, FuncAnimation, PillowWriter

    from flocking.base.atomic import atomic_path

    if not (isinstance(fps, int) and fps >= 1):
        raise ValueError(f"fps must be a positive integer, got {fps!r}")
    path = animation_path(path)
    frames = np.unique(
        np.linspace(0, traj.n_frames - 1, min(max_frames, traj.n_frames)).astype(int)
    )
    fig = _figure((8, 4.5))
    ax = fig.subplots()
    xl, yl = _limits(traj, obstacles, frames.tolist())

    def update(k: int):
        ax.clear()
        target = None if traj.target_q is None else traj.target_q[k]
        case = None if traj.case is None else traj.case[k]
        draw_frame(ax, traj.q[k], traj.p[k], obstacles, d, delta_d, target, case)
        ax.set_xlim(*xl)
        ax.set_ylim(*yl)
        ax.set_title(f"t = {traj.t[k]:.1f} s")
        return ()

    anim = FuncAnimation(fig, update, frames=frames, blit=False)
    writer = FFMpegWriter(fps=fps) if path.suffix == ".mp4" else PillowWriter(fps=fps)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        anim.save(tmp, writer=writer)
    return path


def path_length_figure(
    summary: list[dict],
    algorithms: tuple[str, ...],
    ratios: list[dict] | None = None,
    title: str = "",
):
    """The paper's Figure 7: flocking path length per scenario for each algorithm, 95% CI bars.

    Parameters
    ----------
    summary : list of dict
        Rows of :func:`flocking.experiments.summarize` with ``scenario``, ``algorithm`` and
        ``flocking_path_length`` (with ``_lo``/``_hi``).
    ratios : list of dict, optional
        Rows of :func:`flocking.experiments.compare_paired`; adds a panel of the paired ratios
        of each algorithm to the baseline (the last of ``algorithms``).
    """
    scenarios = list(dict.fromkeys(r["scenario"] for r in summary))
    width = 0.8 / max(len(algorithms), 1)
    panels = 2 if ratios else 1
    fig = _figure((max(7, 1.1 * len(scenarios) + 2), 3.6 * panels))
    axes = fig.subplots(panels, 1, squeeze=False)
    ax = axes[0, 0]
    x = np.arange(len(scenarios))

    def value(row: dict, key: str) -> float:
        v = row.get(key)
        return np.nan if v is None else float(v)

    for a, alg in enumerate(algorithms):
        rows = [
            next((r for r in summary if r["scenario"] == s and r["algorithm"] == alg), {})
            for s in scenarios
        ]
        vals = np.array([value(r, "flocking_path_length") for r in rows])
        lo = np.array([value(r, "flocking_path_length_lo") for r in rows])
        hi = np.array([value(r, "flocking_path_length_hi") for r in rows])
        err = np.nan_to_num(np.stack([vals - lo, hi - vals]), nan=0.0)
        pos = x + (a - (len(algorithms) - 1) / 2) * width
        ax.bar(pos, vals, width, yerr=err, capsize=3, label=alg)
        for xp, v in zip(pos, vals, strict=True):
            if not np.isfinite(v):
                ax.text(xp, 0.03, "never\nsettled", ha="center", va="bottom", fontsize=6,
                        rotation=90, transform=ax.get_xaxis_transform())  # fmt: skip
    ax.set_yscale("log")
    ax.set_xticks(x)
    ax.set_xticklabels([Path(s).stem for s in scenarios], rotation=30, ha="right", fontsize=8)
    ax.set_ylabel("flocking path length [m]")
    ax.legend(fontsize=8)
    ax.set_title(title or "Flocking path length (mean, 95% CI; none where no run settled)")
    if ratios:
        ax2 = axes[1, 0]
        base = algorithms[-1]
        for a, alg in enumerate(algorithms[:-1]):
            rows = [
                next((r for r in ratios if r["scenario"] == s and r.get("algorithm") == alg), {})
                for s in scenarios
            ]
            v = np.array([value(r, "flocking_path_length_ratio") for r in rows])
            lo = np.array([value(r, "flocking_path_length_ratio_lo") for r in rows])
            hi = np.array([value(r, "flocking_path_length_ratio_hi") for r in rows])
            err = np.nan_to_num(np.stack([v - lo, hi - v]), nan=0.0)
            ax2.errorbar(x + 0.1 * a, v, yerr=err, fmt="o", capsize=3, label=f"{alg} / {base}")
        ax2.axhline(1.0, color="gray", lw=0.8)
        ax2.set_xticks(x)
        ax2.set_xticklabels([Path(s).stem for s in scenarios], rotation=30, ha="right", fontsize=8)
        ax2.set_ylabel("paired ratio")
        ax2.legend(fontsize=8)
        ax2.set_title("Paired ratio of path lengths (same seeds), geometric mean, 95% CI")
    with warnings.catch_warnings():
        # an all-empty panel (no run settled) leaves nothing to lay out; that is not an error
        warnings.simplefilter("ignore", UserWarning)
        fig.tight_layout()
    return fig
