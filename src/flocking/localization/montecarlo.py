"""Monte Carlo evaluation of the estimators against the Cramer-Rao bound (pure: no I/O)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from .bounds import crlb_rmse
from .errors import LocalizationError
from .layouts import Layout
from .least_squares import lls_estimate, nls_estimate
from .paper_estimator import (
    DEFAULT_OMEGA_DEG,
    DEFAULT_PHI_DEG,
    DEFAULT_THETA_DEG,
    paper_estimate,
)
from .ranging import RangingModel, simulate_ranges
from .result import Estimate

__all__ = [
    "METHODS",
    "MapResult",
    "MethodSummary",
    "MonteCarloConfig",
    "MonteCarloResult",
    "error_map",
    "estimate",
    "run_monte_carlo",
    "sample_positions",
]

#: Estimator names accepted by :func:`estimate` and the ``--methods`` option.
METHODS = ("paper", "lls", "nls", "nls-soft_l1", "nls-huber", "nls-cauchy")

#: ``progress(done, total)`` callback type.
Progress = Callable[[int, int], None]


@dataclass(frozen=True)
class MonteCarloConfig:
    """What to simulate and which estimators to run.

    Attributes
    ----------
    methods : tuple of str
        Names from :data:`METHODS`.
    n_trials : int
        Number of random unknown-node positions (one range draw each).
    model : RangingModel
        Ranging error model (bias, clock offset, NLOS, drops).
    margin : float, [m]
        Positions are drawn uniformly in the room shrunk by this much on every side.
    phi_deg, theta_deg, omega_deg : float, [deg]
        Paper estimator windows.
    f_scale : float, [sigma]
        Soft margin of the robust NLS losses.
    """

    methods: tuple[str, ...] = ("paper", "lls", "nls")
    n_trials: int = 1000
    model: RangingModel = field(default_factory=RangingModel)
    margin: float = 0.5
    phi_deg: float = DEFAULT_PHI_DEG
    theta_deg: float = DEFAULT_THETA_DEG
    omega_deg: float = DEFAULT_OMEGA_DEG
    f_scale: float = 1.0

    def __post_init__(self) -> None:
        methods = tuple(self.methods)
        object.__setattr__(self, "methods", methods)
        if not methods:
            raise LocalizationError("no methods given")
        bad = [m for m in methods if m not in METHODS]
        if bad:
            raise LocalizationError(f"unknown method {bad[0]!r}; choose from {', '.join(METHODS)}")
        if len(set(methods)) != len(methods):
            raise LocalizationError("a method is listed twice")
        if isinstance(self.n_trials, bool) or not isinstance(self.n_trials, int | np.integer):
            raise LocalizationError("n_trials must be an integer")
        if self.n_trials < 1:
            raise LocalizationError(f"n_trials must be >= 1, got {self.n_trials}")
        if not (np.isfinite(self.margin) and self.margin >= 0):
            raise LocalizationError(f"margin must be >= 0, got {self.margin}")
        for name in ("phi_deg", "theta_deg", "omega_deg", "f_scale"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise LocalizationError(f"{name} must be >= 0, got {v}")


def estimate(
    method: str,
    anchors: np.ndarray,
    ranges: np.ndarray,
    sigma: float | np.ndarray,
    config: MonteCarloConfig | None = None,
) -> Estimate:
    """Run one named estimator.

    Parameters
    ----------
    method : str
        One of :data:`METHODS`.
    anchors : (m, dim) ndarray, [m]
    ranges : (m,) ndarray, [m]
        NaN = dropped.
    sigma : float or (m,) ndarray, [m]
        Noise standard deviations (weights of the NLS methods).
    config : MonteCarloConfig, optional
        Paper windows and robust ``f_scale``; defaults otherwise.

    Returns
    -------
    Estimate
    """
    cfg = config if config is not None else MonteCarloConfig(methods=(method,))
    if method == "paper":
        return paper_estimate(
            anchors,
            ranges,
            phi_deg=cfg.phi_deg,
            theta_deg=cfg.theta_deg,
            omega_deg=cfg.omega_deg,
        )
    if method == "lls":
        return lls_estimate(anchors, ranges)
    if method == "nls":
        return nls_estimate(anchors, ranges, sigma)
    if method.startswith("nls-") and method in METHODS:
        return nls_estimate(anchors, ranges, sigma, loss=method[4:], f_scale=cfg.f_scale)
    raise LocalizationError(f"unknown method {method!r}; choose from {', '.join(METHODS)}")


def sample_positions(
    layout: Layout, n: int, rng: np.random.Generator, margin: float = 0.5
) -> np.ndarray:
    """Uniform random positions inside the room, ``margin`` away from every wall.

    Parameters
    ----------
    layout : Layout
    n : int
    rng : numpy.random.Generator
    margin : float, [m]

    Returns
    -------
    (n, dim) ndarray, [m]
    """
    lo, hi = _inner_box(layout, margin)
    return rng.uniform(lo, hi, size=(n, layout.dim))


def _inner_box(layout: Layout, margin: float) -> tuple[np.ndarray, np.ndarray]:
    lo = np.asarray(layout.room_min) + margin
    hi = np.asarray(layout.room_max) - margin
    if np.any(hi <= lo):
        raise LocalizationError(f"margin {margin} m leaves no room inside layout {layout.name!r}")
    return lo, hi


@dataclass(frozen=True)
class MethodSummary:
    """Error statistics of one estimator over a Monte Carlo run.

    Attributes
    ----------
    method : str
    n_trials : int
    n_failed : int
        Trials where the estimator raised (e.g. too many dropped ranges).
    n_fallback : int
        Paper estimator: trials that used the fallback subset.
    rmse, median, p95 : float, [m]
        Over the trials that did not fail.
    crlb_rmse : float, [m]
        ``sqrt(mean(tr(J^-1)))`` over the same trials.
    ratio : float, [-]
        ``rmse / crlb_rmse``.
    """

    method: str
    n_trials: int
    n_failed: int
    n_fallback: int
    rmse: float
    median: float
    p95: float
    crlb_rmse: float
    ratio: float


@dataclass(frozen=True)
class MonteCarloResult:
    """Errors of every estimator at every sampled position.

    Attributes
    ----------
    layout : Layout
        Layout with the sigmas that were simulated.
    config : MonteCarloConfig
    positions : (n, dim) ndarray, [m]
        True positions.
    crlb : (n,) ndarray, [m]
        Bound ``sqrt(tr(J^-1))`` per trial from the ranges that were received.
    n_received : (n,) ndarray of int
        Ranges received per trial (the rest were dropped).
    errors : mapping str -> (n,) ndarray, [m]
        Position error ``|x_hat - x|`` per method; NaN where it failed.
    fallback : mapping str -> (n,) ndarray of bool
        Per method, trials that used the paper estimator's fallback.
    """

    layout: Layout
    config: MonteCarloConfig
    positions: np.ndarray
    crlb: np.ndarray
    n_received: np.ndarray
    errors: Mapping[str, np.ndarray]
    fallback: Mapping[str, np.ndarray]

    def summary(self) -> tuple[MethodSummary, ...]:
        """One :class:`MethodSummary` per method, in ``config.methods`` order."""
        out = []
        for m in self.config.methods:
            e = self.errors[m]
            ok = np.isfinite(e)
            n_ok = int(ok.sum())
            if n_ok:
                rmse = float(np.sqrt(np.mean(e[ok] ** 2)))
                med = float(np.median(e[ok]))
                p95 = float(np.percentile(e[ok], 95))
                bound = float(np.sqrt(np.mean(self.crlb[ok] ** 2)))
            else:
                rmse = med = p95 = bound = float("nan")
            out.append(
                MethodSummary(
                    method=m,
                    n_trials=int(e.size),
                    n_failed=int(e.size - n_ok),
                    n_fallback=int(self.fallback[m].sum()),
                    rmse=rmse,
                    median=med,
                    p95=p95,
                    crlb_rmse=bound,
                    ratio=rmse / bound if bound > 0 else float("nan"),
                )
            )
        return tuple(out)


def _run_trials(
    layout: Layout,
    config: MonteCarloConfig,
    positions: np.ndarray,
    rng: np.random.Generator,
    progress: Progress | None,
    progress_offset: int,
    progress_total: int,
) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray], dict[str, np.ndarray]]:
    a, sig = layout.anchors, layout.sigmas
    batch = simulate_ranges(positions, a, sig, config.model, rng)
    n = positions.shape[0]
    # Bound from the received ranges only; a trial without enough ranges has an infinite bound.
    crlb = np.asarray(crlb_rmse(a, positions, sig, batch.received), dtype=float)
    errors = {m: np.full(n, np.nan) for m in config.methods}
    fallback = {m: np.zeros(n, dtype=bool) for m in config.methods}
    step = max(1, progress_total // 100)
    for t in range(n):
        for m in config.methods:
            try:
                est = estimate(m, a, batch.ranges[t], sig, config)
            except LocalizationError:
                continue
            errors[m][t] = float(np.linalg.norm(est.position - positions[t]))
            fallback[m][t] = est.fallback
        done = progress_offset + t + 1
        if progress is not None and (done % step == 0 or done == progress_total):
            progress(done, progress_total)
    return crlb, batch.received.sum(axis=1), errors, fallback


def run_monte_carlo(
    layout: Layout,
    config: MonteCarloConfig,
    rng: np.random.Generator,
    progress: Progress | None = None,
) -> MonteCarloResult:
    """Draw ``config.n_trials`` positions in the room, simulate ranges, run every estimator.

    Parameters
    ----------
    layout : Layout
        Reference nodes (with their sigmas) and room.
    config : MonteCarloConfig
    rng : numpy.random.Generator
        Sole source of randomness.
    progress : callable(done, total), optional
        Called about 100 times during the run.

    Returns
    -------
    MonteCarloResult
    """
    if not isinstance(rng, np.random.Generator):
        raise TypeError("rng must be a numpy.random.Generator")
    pos = sample_positions(layout, config.n_trials, rng, config.margin)
    crlb, n_rx, errors, fallback = _run_trials(
        layout, config, pos, rng, progress, 0, config.n_trials
    )
    return MonteCarloResult(
        layout=layout,
        config=config,
        positions=pos,
        crlb=crlb,
        n_received=n_rx,
        errors=errors,
        fallback=fallback,
    )


@dataclass(frozen=True)
class MapResult:
    """Bound and achieved RMSE on a grid over a horizontal slice of the room.

    Attributes
    ----------
    xs : (nx,) ndarray, [m]
    ys : (ny,) ndarray, [m]
    height : float or None, [m]
        z of the slice (None in 2D).
    crlb : (ny, nx) ndarray, [m]
        ``sqrt(tr(J^-1))`` at each grid point, all ranges received.
    rmse : mapping str -> (ny, nx) ndarray, [m]
        Achieved RMSE per method over ``trials_per_cell`` draws (NaN if all failed).
    trials_per_cell : int
    """

    xs: np.ndarray
    ys: np.ndarray
    height: float | None
    crlb: np.ndarray
    rmse: Mapping[str, np.ndarray]
    trials_per_cell: int


def error_map(
    layout: Layout,
    config: MonteCarloConfig,
    rng: np.random.Generator,
    *,
    height: float | None = None,
    resolution: float = 0.5,
    trials_per_cell: int = 5,
    progress: Progress | None = None,
) -> MapResult:
    """Bound and achieved RMSE over a grid (a horizontal slice in 3D, the floor in 2D).

    Parameters
    ----------
    layout : Layout
    config : MonteCarloConfig
        Methods, ranging model and margin (``n_trials`` is not used).
    rng : numpy.random.Generator
    height : float, [m], optional
        z of the slice in 3D; default mid-height of the room.
    resolution : float, [m]
        Grid spacing.
    trials_per_cell : int
        Range draws per grid point.
    progress : callable(done, total), optional

    Returns
    -------
    MapResult
    """
    if not (np.isfinite(resolution) and resolution > 0):
        raise LocalizationError(f"map resolution must be > 0, got {resolution}")
    if trials_per_cell < 1:
        raise LocalizationError(f"trials per map cell must be >= 1, got {trials_per_cell}")
    lo, hi = _inner_box(layout, config.margin)
    xs = np.arange(lo[0], hi[0] + 1e-9, resolution)
    ys = np.arange(lo[1], hi[1] + 1e-9, resolution)
    gx, gy = np.meshgrid(xs, ys)
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    z = None
    if layout.dim == 3:
        z = 0.5 * (layout.room_min[2] + layout.room_max[2]) if height is None else float(height)
        if not (layout.room_min[2] <= z <= layout.room_max[2]):
            raise LocalizationError(f"map height {z} m is outside the room")
        pts = np.column_stack([pts, np.full(pts.shape[0], z)])
    bound = np.asarray(crlb_rmse(layout.anchors, pts, layout.sigmas), dtype=float)
    rep = np.repeat(pts, trials_per_cell, axis=0)
    _, _, errors, _ = _run_trials(layout, config, rep, rng, progress, 0, rep.shape[0])
    rmse = {}
    for m, e in errors.items():
        e2 = e.reshape(-1, trials_per_cell) ** 2
        ok = np.isfinite(e2)
        with np.errstate(invalid="ignore"):
            r = np.sqrt(np.where(ok, e2, 0.0).sum(axis=1) / ok.sum(axis=1))
        rmse[m] = r.reshape(gx.shape)
    return MapResult(
        xs=xs,
        ys=ys,
        height=z,
        crlb=bound.reshape(gx.shape),
        rmse=rmse,
        trials_per_cell=int(trials_per_cell),
    )
