"""Input checks shared by the estimators: shapes, NaN ranges, duplicate and coplanar nodes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import LocalizationError

__all__ = ["PreparedRanges", "check_anchors", "prepare_ranges"]

#: Relative tolerance below which two nodes coincide or a node set is flat.
RANK_TOL = 1e-9

_FLAT_NAME = {2: "collinear", 3: "coplanar"}


def check_anchors(
    anchors: np.ndarray, *, what: str = "reference nodes", labels: np.ndarray | None = None
) -> np.ndarray:
    """Validate reference-node positions and return them as a float array.

    Parameters
    ----------
    anchors : (m, dim) array_like, [m]
        Reference-node positions, ``dim`` in {2, 3}.
    what : str
        Noun used in error messages.
    labels : (m,) array_like, optional
        Names of the nodes in error messages (default: their row indices).

    Returns
    -------
    (m, dim) ndarray, [m]

    Raises
    ------
    LocalizationError
        Wrong shape, non-finite coordinates, fewer than ``dim + 1`` nodes, two coinciding
        nodes, or all nodes on one line (2D) / one plane (3D).
    """
    a = np.asarray(anchors, dtype=float)
    if a.ndim != 2 or a.shape[1] not in (2, 3):
        raise LocalizationError(f"{what} must be an (m, 2) or (m, 3) array, got shape {a.shape}")
    m, dim = a.shape
    if not np.all(np.isfinite(a)):
        raise LocalizationError(f"{what} positions must be finite")
    if m < dim + 1:
        raise LocalizationError(f"a {dim}D position needs at least {dim + 1} {what}, got {m}")
    centred = a - a.mean(axis=0)
    scale = max(float(np.abs(centred).max()), 1e-300)
    d = np.linalg.norm(a[:, None, :] - a[None, :, :], axis=-1)
    d[np.diag_indices(m)] = np.inf
    i, j = np.unravel_index(int(np.argmin(d)), d.shape)
    if d[i, j] <= RANK_TOL * scale:
        names = np.arange(m) if labels is None else np.asarray(labels)
        i, j = min(i, j), max(i, j)
        raise LocalizationError(f"{what} {names[i]} and {names[j]} coincide")
    # Affine rank: singular values of the centred positions, s_min / s_max.
    s = np.linalg.svd(centred, compute_uv=False)
    if s[-1] <= RANK_TOL * s[0]:
        raise LocalizationError(
            f"{what} are {_FLAT_NAME[dim]}: a {dim}D position is ambiguous (mirror image)"
        )
    return a


@dataclass(frozen=True)
class PreparedRanges:
    """Validated ranges with dropped entries removed.

    Attributes
    ----------
    anchors : (n, dim) ndarray, [m]
        Reference nodes whose range was received.
    ranges : (n,) ndarray, [m]
        Their ranges.
    sigma : (n,) ndarray, [m]
        Their noise standard deviations (ones when not given).
    used : (n,) ndarray of int
        Indices of these nodes in the caller's arrays.
    """

    anchors: np.ndarray
    ranges: np.ndarray
    sigma: np.ndarray
    used: np.ndarray

    @property
    def dim(self) -> int:
        """Space dimension of the anchors."""
        return int(self.anchors.shape[1])


def prepare_ranges(
    anchors: np.ndarray,
    ranges: np.ndarray,
    sigma: float | np.ndarray | None = None,
    *,
    nan_policy: str = "omit",
) -> PreparedRanges:
    """Check ranges against their reference nodes and drop the missing ones.

    Parameters
    ----------
    anchors : (m, dim) array_like, [m]
        Reference-node positions.
    ranges : (m,) array_like, [m]
        Measured ranges; NaN marks a dropped packet.
    sigma : float or (m,) array_like, [m], optional
        Range noise standard deviation per node.
    nan_policy : {"omit", "raise"}
        ``"omit"`` leaves NaN ranges out (dropped packets); ``"raise"`` rejects them.

    Returns
    -------
    PreparedRanges

    Raises
    ------
    LocalizationError
        Shape mismatch, infinite ranges, NaN ranges with ``nan_policy="raise"``, fewer
        than ``dim + 1`` ranges left, or the remaining nodes coincide / are flat.
    """
    if nan_policy not in ("omit", "raise"):
        raise LocalizationError(f"nan_policy must be 'omit' or 'raise', got {nan_policy!r}")
    a = np.asarray(anchors, dtype=float)
    r = np.asarray(ranges, dtype=float)
    if a.ndim != 2 or a.shape[1] not in (2, 3):
        raise LocalizationError(
            f"reference nodes must be an (m, 2) or (m, 3) array, got shape {a.shape}"
        )
    m, dim = a.shape
    if r.shape != (m,):
        raise LocalizationError(
            f"expected {m} ranges (one per reference node), got shape {r.shape}"
        )
    if sigma is None:
        s = np.ones(m)
    else:
        s = np.broadcast_to(np.asarray(sigma, dtype=float), (m,)).copy()
        if not np.all(np.isfinite(s) & (s > 0)):
            raise LocalizationError("sigma must be finite and > 0 for every reference node")
    if np.any(np.isinf(r)):
        raise LocalizationError("ranges must not be infinite")
    nan = np.isnan(r)
    if nan.any() and nan_policy == "raise":
        raise LocalizationError(
            f"{int(nan.sum())} of {m} ranges are NaN (use nan_policy='omit' for dropped packets)"
        )
    used = np.flatnonzero(~nan)
    if used.size < dim + 1:
        raise LocalizationError(
            f"a {dim}D position needs at least {dim + 1} ranges, got {used.size}"
            + (f" ({int(nan.sum())} dropped)" if nan.any() else "")
        )
    a_used = check_anchors(a[used], labels=used)
    return PreparedRanges(anchors=a_used, ranges=r[used], sigma=s[used], used=used)
