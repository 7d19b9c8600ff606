"""Cramer-Rao lower bound for range-only localization with Gaussian range noise."""

from __future__ import annotations

import numpy as np

from .errors import LocalizationError

__all__ = ["crlb_rmse", "fisher_information"]


def fisher_information(
    anchors: np.ndarray,
    positions: np.ndarray,
    sigma: float | np.ndarray,
    mask: np.ndarray | None = None,
) -> np.ndarray:
    """Fisher information of the position from unbiased Gaussian ranges.

    Parameters
    ----------
    anchors : (m, dim) array_like, [m]
        Reference-node positions.
    positions : (n, dim) or (dim,) array_like, [m]
        Unknown-node positions.
    sigma : float or (m,) array_like, [m]
        Range noise standard deviation per node.
    mask : (n, m) or (m,) array_like of bool, optional
        Which ranges are available (False = dropped).

    Returns
    -------
    (n, dim, dim) ndarray, [1/m^2]
        ``J = sum_i u_i u_i^T / sigma_i^2`` with ``u_i`` the unit vector from node ``i`` to
        the position; (dim, dim) for a single position.
    """
    a = np.asarray(anchors, dtype=float)
    x = np.asarray(positions, dtype=float)
    single = x.ndim == 1
    x = np.atleast_2d(x)
    if a.ndim != 2 or x.shape[1] != a.shape[1]:
        raise LocalizationError(
            f"positions {x.shape} and reference nodes {a.shape} differ in dimension"
        )
    s = np.broadcast_to(np.asarray(sigma, dtype=float), (a.shape[0],))
    if not np.all(np.isfinite(s) & (s > 0)):
        raise LocalizationError("sigma must be finite and > 0")
    d = x[:, None, :] - a[None, :, :]
    u = d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-300)
    w = np.broadcast_to(1.0 / s**2, (x.shape[0], a.shape[0]))
    if mask is not None:
        w = w * np.broadcast_to(np.asarray(mask, dtype=bool), w.shape)
    # J = sum_i u_i u_i^T / sigma_i^2
    J = np.einsum("nm,nma,nmb->nab", w, u, u)
    return J[0] if single else J


def crlb_rmse(
    anchors: np.ndarray,
    positions: np.ndarray,
    sigma: float | np.ndarray,
    mask: np.ndarray | None = None,
) -> np.ndarray | float:
    """Cramer-Rao bound on the position RMSE, ``sqrt(tr(J^-1))``.

    Parameters
    ----------
    anchors : (m, dim) array_like, [m]
    positions : (n, dim) or (dim,) array_like, [m]
    sigma : float or (m,) array_like, [m]
    mask : (n, m) or (m,) array_like of bool, optional
        Available ranges.

    Returns
    -------
    (n,) ndarray or float, [m]
        ``inf`` where ``J`` is singular (position not identifiable to first order).
    """
    J = fisher_information(anchors, positions, sigma, mask)
    lam = np.linalg.eigvalsh(J)
    scale = np.maximum(lam[..., -1:], 1e-300)
    ok = lam[..., 0] > 1e-12 * scale[..., 0]
    with np.errstate(divide="ignore"):
        tr = np.where(ok, np.sum(1.0 / np.where(ok[..., None], lam, 1.0), axis=-1), np.inf)
    out = np.sqrt(tr)
    return float(out) if out.ndim == 0 else out
