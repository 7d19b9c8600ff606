"""Standard range-based estimators: linear and nonlinear least squares."""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

from .errors import LocalizationError
from .geometry import prepare_ranges
from .result import Estimate

__all__ = ["LOSSES", "lls_estimate", "lls_solve", "nls_estimate"]

#: Loss functions accepted by :func:`nls_estimate` (those of ``scipy.optimize.least_squares``).
LOSSES = ("linear", "soft_l1", "huber", "cauchy", "arctan")


def lls_solve(anchors: np.ndarray, ranges: np.ndarray) -> np.ndarray:
    """Linear least squares on differences of squared ranges (no input checks).

    Parameters
    ----------
    anchors : (n, dim) ndarray, [m]
        Reference nodes, already validated (non-flat, ``n >= dim + 1``).
    ranges : (n,) ndarray, [m]
        Their ranges, all finite.

    Returns
    -------
    (dim,) ndarray, [m]
    """
    # |x|^2 - 2 a_i.x + |a_i|^2 = L_i^2; subtracting the mean over i removes |x|^2:
    # 2 (a_i - mean a) . x = (|a_i|^2 - mean |a|^2) - (L_i^2 - mean L^2)
    a2 = np.einsum("ij,ij->i", anchors, anchors)
    r2 = ranges * ranges
    A = 2.0 * (anchors - anchors.mean(axis=0))
    b = (a2 - a2.mean()) - (r2 - r2.mean())
    x, *_ = np.linalg.lstsq(A, b, rcond=None)
    return x


def lls_estimate(anchors: np.ndarray, ranges: np.ndarray, *, nan_policy: str = "omit") -> Estimate:
    """Linear least-squares position from differences of squared ranges.

    Solves ``2 (a_i - mean a) . x = (|a_i|^2 - mean |a|^2) - (L_i^2 - mean L^2)`` in the
    least-squares sense (unweighted). Centring on the mean, rather than differencing
    against one chosen node, makes the result independent of the node order.

    Parameters
    ----------
    anchors : (m, dim) array_like, [m]
        Reference-node positions, ``dim`` in {2, 3}.
    ranges : (m,) array_like, [m]
        Measured ranges; NaN = dropped packet.
    nan_policy : {"omit", "raise"}
        What to do with NaN ranges.

    Returns
    -------
    Estimate
        ``method="lls"``.

    Raises
    ------
    LocalizationError
        Fewer than ``dim + 1`` usable ranges, or the nodes that heard the unknown node are
        coincident / collinear (2D) / coplanar (3D).
    """
    p = prepare_ranges(anchors, ranges, nan_policy=nan_policy)
    return Estimate(position=lls_solve(p.anchors, p.ranges), method="lls", used=p.used)


def nls_estimate(
    anchors: np.ndarray,
    ranges: np.ndarray,
    sigma: float | np.ndarray | None = None,
    *,
    loss: str = "linear",
    f_scale: float = 1.0,
    x0: np.ndarray | None = None,
    nan_policy: str = "omit",
    max_nfev: int | None = None,
) -> Estimate:
    """Nonlinear (maximum-likelihood) least squares on the ranges.

    Minimises ``sum_i rho(r_i^2)`` with ``r_i = (|x - a_i| - L_i) / sigma_i`` using
    ``scipy.optimize.least_squares``: Levenberg-Marquardt (``method="lm"``) for the plain
    squared loss, trust-region reflective (``"trf"``) for the robust losses, which LM does
    not support. Started from the linear least-squares solution unless ``x0`` is given.

    Parameters
    ----------
    anchors : (m, dim) array_like, [m]
        Reference-node positions.
    ranges : (m,) array_like, [m]
        Measured ranges; NaN = dropped packet.
    sigma : float or (m,) array_like, [m], optional
        Range noise standard deviation per node (default 1 for all: unweighted).
    loss : {"linear", "soft_l1", "huber", "cauchy", "arctan"}
        ``"linear"`` is plain least squares; the others down-weight outliers such as
        non-line-of-sight ranges.
    f_scale : float
        Soft margin of the robust loss, in units of ``sigma`` (residuals beyond about
        ``f_scale`` sigma are down-weighted). Ignored for ``loss="linear"``.
    x0 : (dim,) array_like, [m], optional
        Starting point.
    nan_policy : {"omit", "raise"}
        What to do with NaN ranges.
    max_nfev : int, optional
        Iteration cap passed to the solver.

    Returns
    -------
    Estimate
        ``method="nls"`` for the squared loss, ``"nls-<loss>"`` otherwise; ``success`` and
        ``message`` carry the solver status.

    Raises
    ------
    LocalizationError
        As :func:`lls_estimate`, or an unknown ``loss``.
    """
    if loss not in LOSSES:
        raise LocalizationError(f"unknown loss {loss!r}; choose one of {', '.join(LOSSES)}")
    if not (np.isfinite(f_scale) and f_scale > 0):
        raise LocalizationError(f"f_scale must be > 0, got {f_scale}")
    p = prepare_ranges(anchors, ranges, sigma, nan_policy=nan_policy)
    a, r, inv_s = p.anchors, p.ranges, 1.0 / p.sigma
    start = lls_solve(a, r) if x0 is None else np.asarray(x0, dtype=float)
    if start.shape != (p.dim,) or not np.all(np.isfinite(start)):
        raise LocalizationError(f"x0 must be a finite ({p.dim},) array")
    tiny = 1e-12 * (1.0 + float(np.abs(a).max()))

    def residuals(x: np.ndarray) -> np.ndarray:
        # r_i = (|x - a_i| - L_i) / sigma_i
        return (np.linalg.norm(x - a, axis=1) - r) * inv_s

    def jacobian(x: np.ndarray) -> np.ndarray:
        # d r_i / d x = (x - a_i)^T / (|x - a_i| sigma_i)
        d = x - a
        n = np.maximum(np.linalg.norm(d, axis=1), tiny)
        return d * (inv_s / n)[:, None]

    if loss == "linear":
        # LM needs at least as many residuals as unknowns: n >= dim + 1 holds.
        sol = least_squares(residuals, start, jac=jacobian, method="lm", max_nfev=max_nfev)
    else:
        sol = least_squares(
            residuals,
            start,
            jac=jacobian,
            method="trf",
            loss=loss,
            f_scale=f_scale,
            max_nfev=max_nfev,
        )
    name = "nls" if loss == "linear" else f"nls-{loss}"
    return Estimate(
        position=sol.x,
        method=name,
        used=p.used,
        success=bool(sol.success),
        message=str(sol.message),
    )
