"""Figures: error CDF and the bound / achieved-error map.

Plain matplotlib ``Figure`` objects, written atomically; no backend is chosen here (only the
command line picks one), so these work in notebooks too.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .layouts import Layout
from .montecarlo import MapResult, MonteCarloResult

__all__ = ["plot_error_cdf", "plot_error_map"]


def _figure(figsize: tuple[float, float]):
    from matplotlib.figure import Figure

    return Figure(figsize=figsize)


def _save(fig, path: str | Path) -> Path:
    from flocking.base.atomic import atomic_write

    return atomic_write(Path(path), lambda tmp: fig.savefig(tmp, dpi=120, format="png"))


def plot_error_cdf(result: MonteCarloResult, path: str | Path, *, title: str = "") -> Path:
    """Empirical CDF of the position error of every method, with the bound's RMSE marked.

    Parameters
    ----------
    result : MonteCarloResult
    path : str or Path
        PNG file to write.
    title : str

    Returns
    -------
    Path
    """
    fig = _figure((6.4, 4.2))
    ax = fig.subplots()
    for m in result.config.methods:
        e = np.sort(result.errors[m][np.isfinite(result.errors[m])])
        if e.size:
            ax.step(e, np.arange(1, e.size + 1) / e.size, where="post", label=m)
    bound = float(np.sqrt(np.mean(result.crlb[np.isfinite(result.crlb)] ** 2)))
    ax.axvline(bound, color="k", ls="--", lw=1, label=f"CRLB RMSE {bound:.3f} m")
    ax.set_xlabel("position error [m]")
    ax.set_ylabel("fraction of trials")
    ax.set_ylim(0, 1)
    ax.set_xlim(left=0)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    ax.set_title(title or f"{result.layout.name}: error CDF ({result.positions.shape[0]} trials)")
    fig.tight_layout()
    return _save(fig, path)


def plot_error_map(result: MapResult, layout: Layout, path: str | Path, *, title: str = "") -> Path:
    """Maps of the Cramer-Rao bound and of each method's achieved RMSE over the slice.

    All panels share one colour scale (metres); reference nodes are drawn as white
    triangles (projected onto the slice in 3D).

    Parameters
    ----------
    result : MapResult
    layout : Layout
    path : str or Path
        PNG file to write.
    title : str

    Returns
    -------
    Path
    """
    panels = [("CRLB sqrt(tr J^-1)", result.crlb)] + [
        (f"{m} RMSE", v) for m, v in result.rmse.items()
    ]
    vals = np.concatenate([v[np.isfinite(v)].ravel() for _, v in panels])
    vmax = float(np.percentile(vals, 99)) if vals.size else 1.0
    n = len(panels)
    ncol = min(n, 2)
    nrow = (n + ncol - 1) // ncol
    fig = _figure((5.2 * ncol, 3.9 * nrow))
    axes = fig.subplots(nrow, ncol, squeeze=False)
    ext = [
        result.xs[0] - 0.5 * _step(result.xs),
        result.xs[-1] + 0.5 * _step(result.xs),
        result.ys[0] - 0.5 * _step(result.ys),
        result.ys[-1] + 0.5 * _step(result.ys),
    ]
    a = layout.anchors
    im = None
    for ax, (name, v) in zip(axes.ravel(), panels, strict=False):
        im = ax.imshow(
            v, origin="lower", extent=ext, vmin=0, vmax=vmax, cmap="viridis", aspect="equal"
        )
        ax.plot(a[:, 0], a[:, 1], "w^", ms=5, mec="k", mew=0.5)
        ax.set_xlim(layout.room_min[0], layout.room_max[0])
        ax.set_ylim(layout.room_min[1], layout.room_max[1])
        ax.set_title(name, fontsize=10)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    if im is not None:
        fig.colorbar(im, ax=axes.ravel().tolist(), label="[m]", shrink=0.85)
    where = f"z = {result.height:g} m" if result.height is not None else "2D"
    fig.suptitle(
        title
        or f"{layout.name}: bound and achieved error, {where} "
        f"({result.trials_per_cell} draws per cell)",
        fontsize=11,
    )
    return _save(fig, path)


def _step(v: np.ndarray) -> float:
    return float(v[1] - v[0]) if v.size > 1 else 1.0
